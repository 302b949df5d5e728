"""Raw LSTM inputs against a per-sample, per-step, per-item reference."""

from __future__ import annotations

import numpy as np
import pytest
from features_random import layouts, random_recording, sample_times
from features_reference import frame_at
from hypothesis import given, settings
from numpy.testing import assert_allclose, assert_array_equal

from hara.features import sequence_inputs
from hara.scene import PROPERTIES


@settings(max_examples=25, deadline=None)
@given(layout=layouts(max_frames=120))
def test_sequence_inputs_match_the_reference(layout):
    recording = random_recording(layout)
    scene = recording.scene
    times = sample_times(np.random.default_rng(layout.seed), recording, 3)
    inputs = sequence_inputs(recording, times)
    count, joints = len(scene.objects), len(scene.skeleton.joints)
    assert inputs.objects.shape == (times.size, 11, count, 15) and inputs.objects.dtype == np.float32
    assert inputs.joints.shape == (times.size, 11, joints, 7 + joints)
    assert inputs.gaze.shape == (times.size, 11, 6)
    aligned = recording.aligned_gaze
    for s, t in enumerate(times):
        for k in range(11):
            step_time = t - 1.0 + 0.1 * k
            assert inputs.step_times_s[s, k] == np.float64(t) + (k - 10) * 0.1
            frame = frame_at(recording, step_time)
            for i, obj in enumerate(scene.objects):
                pose = recording.object_poses[frame, i] if frame >= 0 else np.full(7, np.nan)
                tracked = bool(np.all(np.isfinite(pose)))
                assert inputs.objects_valid[s, k, i] == tracked
                expected = np.concatenate([pose if tracked else np.zeros(7),
                                           [1.0 if p in obj.properties else 0.0 for p in PROPERTIES]])
                assert_allclose(inputs.objects[s, k, i], expected, rtol=1e-6, atol=1e-6)
            for j in range(joints):
                pose = recording.joint_poses[frame, j] if frame >= 0 else np.full(7, np.nan)
                tracked = bool(np.all(np.isfinite(pose)))
                assert inputs.joints_valid[s, k, j] == tracked
                one_hot = np.eye(joints)[j]
                assert_allclose(inputs.joints[s, k, j], np.concatenate([pose if tracked else np.zeros(7), one_hot]),
                                rtol=1e-6, atol=1e-6)
            gaze_ok = frame >= 0 and bool(aligned.valid[frame])
            assert inputs.gaze_valid[s, k] == gaze_ok
            expected_gaze = np.concatenate([aligned.origins[frame], aligned.far_points[frame]]) if gaze_ok else 0.0
            assert_allclose(inputs.gaze[s, k], expected_gaze, rtol=1e-6, atol=1e-6)


def test_simple_and_structural_inputs(recording):
    inputs = sequence_inputs(recording, recording.times_s[[-1, 100]])
    simple = inputs.simple()
    n, j = 9, 13
    assert simple.values.shape == (2, 11, 15 * n + (7 + j) * j + 6) == simple.valid.shape
    assert len(simple.columns) == simple.values.shape[-1] == len(set(simple.columns))
    for name in ("cup.qw", "cup.props.movable", "RHand.id.RHand", "gaze.point.z", "table.x"):
        assert name in simple.columns
    column = simple.columns.index("cup.x")
    assert_array_equal(simple.values[..., column], inputs.objects[..., 2, 0])
    assert_array_equal(simple.valid[..., column], inputs.objects_valid[..., 2])
    assert simple.valid[..., simple.columns.index("cup.props.movable")].all()

    groups = inputs.structural()
    assert groups.objects.values.shape == (2, 11, n, 15)
    assert groups.joints.values.shape == (2, 11, j, 7 + j)
    assert groups.gaze.values.shape == (2, 11, 1, 6)
    assert groups.object_object.values.shape == (2, 11, n * (n - 1) // 2, 30)
    assert groups.object_joint.values.shape == (2, 11, n * 3, 15 + 7 + j)
    assert groups.joint_joint.values.shape == (2, 11, 3, 2 * (7 + j))
    assert groups.object_joint.names[:3] == ("table|Head", "table|LHand", "table|RHand")
    assert groups.joint_joint.names == ("Head|LHand", "Head|RHand", "LHand|RHand")
    pair = groups.object_object.names.index("cup|bowl")
    assert_array_equal(groups.object_object.values[:, :, pair, :15], inputs.objects[:, :, 2])
    assert_array_equal(groups.object_object.values[:, :, pair, 15:], inputs.objects[:, :, 3])
    assert_array_equal(groups.object_object.valid[:, :, pair], inputs.objects_valid[:, :, 2] & inputs.objects_valid[:, :, 3])


def test_steps_before_the_recording_are_missing(recording):
    inputs = sequence_inputs(recording, [recording.times_s[0] + 0.25])
    assert not inputs.objects_valid[0, :7].any() and inputs.objects_valid[0, 8:].all()
    assert not inputs.objects[0, :7, :, :7].any()
    assert inputs.objects[0, :7, :, 7:].any()  # the properties stay


def test_bad_steps_are_refused(recording):
    from hara.errors import HaraInputError

    with pytest.raises(HaraInputError, match="whole number of steps >= 1 and a positive step"):
        sequence_inputs(recording, [1.0], steps=0)
    with pytest.raises(HaraInputError, match="Got steps=11, step_s=-0.1 instead"):
        sequence_inputs(recording, [1.0], step_s=-0.1)
    assert sequence_inputs(recording, [1.0], steps=3, step_s=0.25).objects.shape == (1, 3, 9, 15)
