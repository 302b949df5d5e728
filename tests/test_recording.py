import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.recording import GazeStream, Recording, align_gaze
from hara.scene import default_scene
from hara_testing import make_recording


def _reference_alignment(times, frame_times, values, max_gap):
    out = []
    for t in frame_times:
        exact = np.flatnonzero(times == t)
        if exact.size:
            out.append(values[exact[0]])
            continue
        before = np.flatnonzero(times < t)
        after = np.flatnonzero(times > t)
        if after.size == 0 and before.size and t - times[before[-1]] <= max_gap:
            out.append(values[before[-1]])  # the newest sample is held
            continue
        if before.size == 0 or after.size == 0 or times[after[0]] - times[before[-1]] > max_gap:
            out.append(np.full(values.shape[1], np.nan))
            continue
        t0, t1 = times[before[-1]], times[after[0]]
        w = (t - t0) / (t1 - t0)
        out.append((1 - w) * values[before[-1]] + w * values[after[0]])
    return np.array(out)


def test_gaze_alignment_matches_a_per_frame_reference():
    rng = np.random.default_rng(1)
    times = np.sort(rng.uniform(0, 2, 400))
    times = np.concatenate([times[times < 0.8], times[times > 0.9]])  # a 100 ms blink gap
    origins = rng.normal(size=(times.size, 3))
    far = rng.normal(size=(times.size, 3))
    conf = np.ones(times.size)
    conf[::17] = 0.0  # dropouts
    frame_times = np.arange(0, 2.05, 1 / 120)
    aligned = align_gaze(GazeStream(times, origins, far, conf), frame_times)
    keep = conf > 0
    expected = _reference_alignment(times[keep], frame_times, np.concatenate([origins, far], 1)[keep], 0.025)
    np.testing.assert_allclose(aligned.origins, expected[:, :3], atol=1e-12)
    np.testing.assert_allclose(aligned.far_points, expected[:, 3:], atol=1e-12)
    np.testing.assert_array_equal(aligned.valid, np.isfinite(expected[:, 0]))
    in_gap = (frame_times > 0.81) & (frame_times < 0.89)
    assert not aligned.valid[in_gap].any()
    assert aligned.valid.mean() > 0.8


def test_gaze_alignment_without_samples():
    aligned = align_gaze(GazeStream.empty(), np.arange(5) / 120)
    assert not aligned.valid.any() and np.isnan(aligned.origins).all()


def test_recording_views(recording):
    assert len(recording) == 240
    assert recording.frame_rate_hz == pytest.approx(120.0)
    assert recording.duration_s == pytest.approx(2.0)
    np.testing.assert_array_equal(recording.object_tracked_fraction(), np.ones(9))
    ids = recording.frame_label_ids()
    assert ids[0] == 0 and ids[100] == 1 and ids[-1] == 2
    window = recording.window(0.5, 1.0)
    assert len(window) == 60 and window.times_s[0] == pytest.approx(0.5)
    assert (window.gaze.times_s >= 0.5).all() and (window.gaze.times_s < 1.0).all()


def test_tracked_fraction_counts_nan_frames():
    rec = make_recording(100)
    poses = rec.object_poses.copy()
    poses[:25, 2] = np.nan
    rec2 = Recording(rec.scene, rec.times_s, poses, rec.joint_poses)
    assert rec2.object_tracked_fraction()[2] == pytest.approx(0.75)


def test_shapes_are_checked():
    scene = default_scene()
    with pytest.raises(HaraInputError, match=r"object_poses must have shape \(3, 9, 7\)"):
        Recording(scene, np.arange(3.0), np.zeros((3, 8, 7)), np.zeros((3, 13, 7)))
    with pytest.raises(HaraInputError, match=r"joint_poses must have shape \(3, 13, 7\)"):
        Recording(scene, np.arange(3.0), np.zeros((3, 9, 7)), np.zeros((3, 12, 7)))
    with pytest.raises(HaraInputError, match="strictly increasing"):
        Recording(scene, np.array([0.0, 0.0, 1.0]), np.zeros((3, 9, 7)), np.zeros((3, 13, 7)))


def test_live_window_holds_the_newest_gaze_sample():
    gaze = GazeStream(np.array([0.0, 0.005, 0.010]), np.zeros((3, 3)), np.ones((3, 3)) * [[1], [2], [3]], np.ones(3))
    aligned = align_gaze(gaze, np.array([0.012, 0.030, 0.040]))
    np.testing.assert_array_equal(aligned.valid, [True, True, False])
    np.testing.assert_allclose(aligned.far_points[:2, 0], [3.0, 3.0])
