"""The compiled SVM vector against the NumPy reference ``svm_features``: same slots, mask and values."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from features_random import Layout, layouts, random_recording, random_scene, sample_times
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from hara import jit
from hara.errors import HaraInputError
from hara.features import svm_features
from hara.features.compiled import svm_feature_arrays, svm_features_compiled, svm_kernel_inputs
from hara.recording import GazeStream, Recording
from hara.recording_file import read_recording
from hara.scene import MOTIVE_UPPER_BODY_JOINTS, Scene, SceneObject, Skeleton

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.differing_executors])


def assert_same(compiled, reference):
    """Slots and mask equal, values within 1e-9 relative; bit-identical except angle columns
    (NumPy's SIMD arctan2 may differ from the C library's in the last bit)."""
    assert compiled.schema == reference.schema
    assert_array_equal(compiled.times_s, reference.times_s)
    assert_array_equal(compiled.primaries, reference.primaries)
    assert_array_equal(compiled.references, reference.references)
    assert_array_equal(compiled.valid, reference.valid)
    a, b = compiled.values, reference.values
    assert a.dtype == b.dtype == np.float64
    assert np.all(np.abs(a - b) <= 1e-9 * np.maximum(1.0, np.abs(b)))
    exact = ~np.array(["angle" in column for column in reference.schema.columns])
    assert_array_equal(a[:, exact], b[:, exact])


def compare(recording, times, *, gaze=True):
    compiled = svm_features_compiled(recording, times, gaze=gaze)
    assert_same(compiled, svm_features(recording, times, gaze=gaze))
    return compiled


@SETTINGS
@given(layout=layouts(max_objects=9), gaze=st.booleans(), count=st.integers(1, 24))
def test_random_scenes_match_the_reference(layout, gaze, count):
    # Layouts cover untracked objects and joints, no gaze or gaps in it, a skeleton without a
    # left hand, gaze aimed through boxes and hands inside them (ties), times before the start.
    recording = random_recording(layout)
    compare(recording, sample_times(np.random.default_rng(layout.seed), recording, count), gaze=gaze)


@pytest.mark.parametrize("objects", [0, 1, 2])
def test_scenes_with_few_objects(objects):
    layout = Layout(seed=5, objects=max(objects, 1), frames=80, rate_hz=60.0, missing_fraction=0.1, gaze="gaps",
                    skeleton="full", aimed_gaze=True, hands_inside=True)
    recording = random_recording(layout)
    if objects == 0:
        recording = dataclasses.replace(recording, scene=dataclasses.replace(recording.scene, objects=()),
                                        object_poses=recording.object_poses[:, :0])
    features = compare(recording, sample_times(np.random.default_rng(1), recording, 12))
    if objects == 0:
        assert np.all(features.primaries == -1) and not features.valid.any()
    if objects == 1:
        assert np.all(features.references == -1)


def _box(index: int, size: float = 0.5) -> SceneObject:
    return SceneObject(body_id=index + 1, name=f"box{index}", type="thing", shape="cube", size=(size, size, size),
                       color=(0.5, 0.5, 0.5, 1.0), properties=("movable",) if index % 2 else ("plane",))


def test_exact_ties_go_to_the_same_objects():
    # Four equal axis-aligned boxes on a line, hands inside the middle ones and gaze along the
    # line: hand, gaze and corner distances tie exactly, so only the tie rules decide.
    scene = Scene(objects=tuple(_box(i) for i in range(4)), skeleton=Skeleton(), name="ties")
    frames = 130
    times = np.arange(frames) / 120.0
    centres = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0], [1.0, 0.0, 1.0], [1.5, 0.0, 1.0]])  # touching
    poses = np.zeros((frames, 4, 7))
    poses[..., :3] = centres
    poses[..., 6] = 1.0
    joints = np.zeros((frames, len(scene.skeleton.joints), 7))
    joints[..., 6] = 1.0
    joints[:, scene.skeleton.index("LHand"), :3] = [0.75, 0.0, 1.0]  # on the face boxes 1 and 2 share
    joints[:, scene.skeleton.index("RHand"), :3] = [0.5, 0.0, 1.0]  # inside box 1, as far from 0 as from 2
    joints[:, scene.skeleton.index("Head"), :3] = [-1.0, 0.0, 1.0]
    gaze_times = np.arange(0.0, 1.2, 0.005)
    gaze = GazeStream(gaze_times, np.tile([-1.0, 0.0, 1.0], (gaze_times.size, 1)),
                      np.tile([3.0, 0.0, 1.0], (gaze_times.size, 1)), np.full(gaze_times.size, 0.9))
    recording = Recording(scene=scene, times_s=times, object_poses=poses, joint_poses=joints, gaze=gaze)
    features = compare(recording, np.array([0.5, 1.05, 0.2, -0.3]))
    assert features.primaries[0].tolist() == [0, 1, 2, 1, 2, 0, 1, 0, 2]


def test_recording_without_hands_or_gaze():
    # A skeleton that names no hands (rigid bodies absent) and an empty gaze stream.
    layout = Layout(seed=9, objects=5, frames=100, rate_hz=120.0, missing_fraction=0.15, gaze="none",
                    skeleton="full", aimed_gaze=False, hands_inside=False)
    recording = random_recording(layout)
    scene = dataclasses.replace(recording.scene, skeleton=Skeleton(joints=("Hip",), head=None, left_hand=None,
                                                                  right_hand=None))
    recording = dataclasses.replace(recording, scene=scene, joint_poses=recording.joint_poses[:, :1])
    features = compare(recording, sample_times(np.random.default_rng(2), recording, 10))
    assert np.all(features.primaries == -1)


def test_a_recording_without_frames_gives_missing_rows(recording):
    empty = dataclasses.replace(recording, times_s=recording.times_s[:0], object_poses=recording.object_poses[:0],
                                joint_poses=recording.joint_poses[:0])
    features = compare(empty, np.array([0.0, 1.0]))
    assert not features.valid.any()


def test_simulated_session_matches_the_reference(sim_dir):
    recording = read_recording(sim_dir / "session_000.h5")
    rng = np.random.default_rng(4)
    for count in (8, 40):
        times = np.sort(rng.uniform(-0.5, recording.duration_s, count))
        compare(recording, times)
        compare(recording, times, gaze=False)
    compare(recording, recording.times_s[0] + np.arange(0.0, 20.0, 0.1))


def test_the_array_kernel_reads_frames_without_a_recording(recording):
    times = np.array([-0.5, 0.3, 0.9, 1.7])
    inputs = svm_kernel_inputs(recording, times)
    values, valid, primaries, references = svm_feature_arrays(
        inputs.object_poses, inputs.joint_positions, inputs.gaze_origins, inputs.gaze_far_points,
        half_sizes=inputs.half_sizes, properties=inputs.properties, frame_table=inputs.frame_table)
    reference = svm_features(recording, times)
    assert_array_equal(primaries, reference.primaries)
    assert_array_equal(references, reference.references)
    assert_array_equal(valid, reference.valid)
    assert np.all(np.abs(values - reference.values) <= 1e-9 * np.maximum(1.0, np.abs(reference.values)))
    assert inputs.frame_table[0].tolist() == [-1, -1, -1, -1]
    # No gaze: the gaze slots stay empty, as in the vector without gaze.
    _, _, primaries, _ = svm_feature_arrays(
        inputs.object_poses, inputs.joint_positions, None, None,
        half_sizes=inputs.half_sizes, properties=inputs.properties, frame_table=inputs.frame_table)
    assert np.all(primaries[:, :3] == -1)
    assert_array_equal(primaries[:, 3:], svm_features(recording, times, gaze=False).primaries)


def test_the_array_kernel_refuses_shapes_that_do_not_fit(recording):
    inputs = svm_kernel_inputs(recording, np.array([0.5]))
    arrays = (inputs.object_poses, inputs.joint_positions, inputs.gaze_origins, inputs.gaze_far_points)
    with pytest.raises(HaraInputError, match=r"half sizes \(N, 3\)"):
        svm_feature_arrays(*arrays, half_sizes=inputs.half_sizes[:2], properties=inputs.properties,
                           frame_table=inputs.frame_table)
    with pytest.raises(HaraInputError, match="frame rows from -1"):
        svm_feature_arrays(*arrays, half_sizes=inputs.half_sizes, properties=inputs.properties,
                           frame_table=inputs.frame_table + 100)


def test_bad_sample_times_are_refused(recording):
    with pytest.raises(HaraInputError, match="finite seconds"):
        svm_features_compiled(recording, [0.1, np.nan])


def test_with_compiled_kernels_off_the_reference_runs(recording, monkeypatch):
    times = np.array([0.2, 1.1, 1.9])
    monkeypatch.setenv(jit.ENVIRONMENT_VARIABLE, "0")
    calls = []
    monkeypatch.setattr("hara.features.compiled.svm_feature_arrays", lambda *a, **k: calls.append(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        features = svm_features_compiled(recording, times, gaze=False)
    reference = svm_features(recording, times, gaze=False)
    assert not calls
    assert_array_equal(features.values, reference.values)
    assert_array_equal(features.valid, reference.valid)
    assert_array_equal(features.primaries, reference.primaries)


def test_joint_stand_ins_are_read_like_the_reference():
    # Hands tracked by rigid bodies standing in for the skeleton's hand joints.
    rng = np.random.default_rng(3)
    skeleton = Skeleton(joints=MOTIVE_UPPER_BODY_JOINTS, rigid_bodies={"LHand": 101, "RHand": 102})
    scene = dataclasses.replace(random_scene(rng, 6), skeleton=skeleton)
    layout = Layout(seed=3, objects=6, frames=90, rate_hz=60.0, missing_fraction=0.0, gaze="valid",
                    skeleton="full", aimed_gaze=True, hands_inside=True)
    recording = dataclasses.replace(random_recording(layout), scene=scene)
    compare(recording, sample_times(rng, recording, 9))
