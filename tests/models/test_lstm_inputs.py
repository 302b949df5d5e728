"""The LSTMs' item vectors against SequenceInputs.simple() and .structural()."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the LSTM recognizers need torch")

from lstm_fixtures import gappy_recording  # noqa: E402
from numpy.testing import assert_allclose, assert_array_equal  # noqa: E402

from hara.features.sequences import sequence_inputs  # noqa: E402
from hara.models.lstm import SimpleLstmNetwork, scene_sizes  # noqa: E402
from hara.models.lstm_inputs import ItemEncoder, PairIndex, object_properties, sequence_tensors  # noqa: E402
from hara.models.lstm_structural import ITEM_TYPES, StructuralLstmNetwork  # noqa: E402


@pytest.fixture
def inputs(recording):
    recording = gappy_recording(recording)
    return sequence_inputs(recording, np.linspace(0.3, recording.times_s[-1], 7))


def _plain_encoder(inputs, **options):
    return ItemEncoder(object_properties(inputs), len(inputs.joint_names), **options)


def test_simple_step_vectors_equal_sequence_inputs_simple(inputs):
    network = SimpleLstmNetwork(_plain_encoder(inputs), len(inputs.object_names), len(inputs.joint_names), 5)
    vectors = network.step_vectors(sequence_tensors(inputs)).numpy()
    assert_array_equal(vectors, inputs.simple().values)
    assert network(sequence_tensors(inputs)).shape == (7, 5)


def test_structural_groups_equal_sequence_inputs_structural(inputs):
    pairs = PairIndex.of(len(inputs.object_names), inputs.pair_joints)
    network = StructuralLstmNetwork(_plain_encoder(inputs), pairs, 4)
    groups = network.item_groups(sequence_tensors(inputs))
    reference = inputs.structural()
    assert network.present == ITEM_TYPES
    for name in ITEM_TYPES:
        values, valid = groups[name]
        assert_array_equal(values.numpy(), getattr(reference, name).values, err_msg=name)
        assert_array_equal(valid.numpy(), getattr(reference, name).valid, err_msg=name)
    assert network(sequence_tensors(inputs)).shape == (7, 4)


def test_structural_sum_skips_items_never_observed(inputs):
    """An object untracked for the whole sequence changes nothing, whatever its values."""
    pairs = PairIndex.of(len(inputs.object_names), inputs.pair_joints)
    torch.manual_seed(0)
    network = StructuralLstmNetwork(_plain_encoder(inputs), pairs, 3).eval()
    batch = sequence_tensors(inputs)
    assert not batch["object_valid"][:, :, 2].any()
    changed = dict(batch, object_poses=batch["object_poses"].clone())
    changed["object_poses"][:, :, 2] = 5.0
    with torch.no_grad():
        assert_allclose(network(changed).numpy(), network(batch).numpy(), atol=1e-6)


def test_improved_items_add_sizes_flags_and_normalize(inputs):
    sizes = scene_sizes(inputs.object_names)
    assert sizes is not None and sizes.shape == (9, 3)
    assert scene_sizes(("cup",)) is None
    encoder = _plain_encoder(inputs, sizes=sizes, normalize=True, validity=True, canonical_quaternions=True)
    batch = sequence_tensors(inputs)
    encoder.fit_statistics(batch)
    items = encoder(batch)
    assert items.objects.shape[-1] == encoder.object_width == 7 + 8 + 3 + 1
    assert items.joints.shape[-1] == encoder.joint_width == 7 + 13 + 1
    assert items.gaze.shape[-1] == encoder.gaze_width == 7
    valid = items.object_valid.numpy()
    objects = items.objects.numpy()
    assert_array_equal(objects[..., -1], valid.astype(np.float32))
    assert_allclose(objects[..., 7:10][0, 0], inputs.objects[0, 0, :, 7:10])
    assert_allclose(objects[..., 15:18][0, 0], sizes, rtol=1e-6)
    assert np.all(objects[..., :7][~valid] == 0)
    # Valid normalized poses have mean 0 and deviation 1 per coordinate (over the fitted batch).
    assert_allclose(objects[..., :7][valid].mean(axis=0), 0, atol=1e-4)
    assert_allclose(objects[..., :7][valid].std(axis=0, ddof=1), 1, atol=1e-3)


def test_canonical_quaternions_flip_to_nonnegative_w(inputs):
    encoder = _plain_encoder(inputs, canonical_quaternions=True)
    batch = sequence_tensors(inputs)
    poses = encoder(batch).joints[..., :7].numpy()
    raw = inputs.joints[..., :7]
    assert np.all(poses[..., 6] >= 0)
    flipped = raw[..., 6] < 0
    assert flipped.any()
    assert_allclose(poses[flipped][:, 3:], -raw[flipped][:, 3:])
    assert_allclose(poses[..., :3], raw[..., :3])


def test_pair_index_matches_structural_names(inputs):
    pairs = PairIndex.of(len(inputs.object_names), inputs.pair_joints)
    names = inputs.structural()
    objects, joints = inputs.object_names, inputs.joint_names
    assert [f"{objects[a]}|{objects[b]}" for a, b in pairs.object_object.T] == list(names.object_object.names)
    assert [f"{objects[a]}|{joints[b]}" for a, b in pairs.object_joint.T] == list(names.object_joint.names)
    assert [f"{joints[a]}|{joints[b]}" for a, b in pairs.joint_joint.T] == list(names.joint_joint.names)
