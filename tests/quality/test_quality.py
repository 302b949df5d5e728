"""Tracking quality: teleports, frozen stretches and id swaps injected into smooth tracks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hara.quality import (
    FROZEN_MIN_FRAMES,
    TELEPORT_SPEED_M_S,
    quality_summary,
    recording_quality,
    track_quality,
)
from hara.recording import Recording
from hara.scene import Scene, SceneObject, Skeleton

RATE_HZ = 120.0


def smooth_recording(frames: int = 1200, *, seed: int = 0) -> Recording:
    """Four objects 0.5 m apart drifting at 0.1 m/s with 0.1 mm noise, one tracked hand joint."""
    rng = np.random.default_rng(seed)
    objects = tuple(
        SceneObject(i + 1, name, "thing", "cube", (0.1, 0.1, 0.1), (0.5, 0.5, 0.5, 1.0), ("movable",))
        for i, name in enumerate(("cup", "bowl", "box", "bigbox"))
    )
    scene = Scene(objects, Skeleton(joints=("RHand",), head=None, left_hand=None, right_hand="RHand"))
    times = np.arange(frames) / RATE_HZ
    bodies = len(objects) + 1
    start = np.array([[0.5 * i, 0.0, 1.0] for i in range(bodies)])
    drift = 0.1 * times[:, None, None] * np.array([1.0, 0.0, 0.0])
    positions = start[None] + drift + rng.normal(0, 1e-4, (frames, bodies, 3))
    quats = np.array([0.0, 0.0, 0.0, 1.0]) + rng.normal(0, 1e-4, (frames, bodies, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    poses = np.concatenate([positions, quats], axis=-1)
    return Recording(scene, times, poses[:, :-1], poses[:, -1:], source="test")


def with_object_poses(recording: Recording, poses: np.ndarray) -> Recording:
    return dataclasses.replace(recording, object_poses=poses)


def test_smooth_tracks_have_no_problems():
    report = recording_quality(smooth_recording())
    for body in report.bodies:
        assert (body.teleports, body.frozen_stretches, body.id_swaps) == (0, 0, 0)
        assert body.plausible_fraction == body.tracked_fraction == 1.0
        assert 0.05 < body.worst_speed_m_s < 0.2 + 3e-4 * RATE_HZ
    assert report.plausible.shape == (1200, 5) and report.plausible.all()
    assert [b.kind for b in report.bodies] == ["object"] * 4 + ["joint"]


def test_a_one_frame_glitch_is_two_jumps_and_one_untracked_frame():
    rec = smooth_recording()
    poses = rec.object_poses.copy()
    poses[100, 0, :3] += [0.0, 0.0, 2.0]  # 2 m in 8 ms: 240 m/s, and back
    report = recording_quality(with_object_poses(rec, poses))
    cup = report.body("cup")
    assert cup.teleports == 2
    assert cup.worst_speed_m_s == pytest.approx(2.0 * RATE_HZ, rel=0.01)
    assert cup.tracked_fraction == 1.0
    assert cup.plausible_fraction == pytest.approx(1 - 1 / 1200)
    assert not report.plausible[100, 0] and report.plausible[101, 0]


def test_a_jump_that_stays_untracks_only_its_landing_and_counts_across_a_gap():
    rec = smooth_recording()
    poses = rec.object_poses.copy()
    poses[600:, 1, :3] += [1.0, 0.0, 0.0]  # the bowl jumps 1 m and stays there
    poses[300:310, 2] = np.nan  # the box is lost for 10 frames and comes back 3 m away
    poses[310:, 2, :3] += [0.0, 3.0, 0.0]
    report = recording_quality(with_object_poses(rec, poses))
    bowl, box = report.body("bowl"), report.body("box")
    assert (bowl.teleports, box.teleports) == (1, 1)
    assert bowl.plausible_fraction == pytest.approx(1 - 1 / 1200)
    # 3 m over the 11 frame periods from the last sample before the gap
    assert box.worst_speed_m_s == pytest.approx(3.0 / (11 / RATE_HZ), rel=0.01)
    assert box.tracked_fraction == pytest.approx(1 - 10 / 1200)
    assert box.plausible_fraction == pytest.approx(1 - 11 / 1200)


def test_frozen_stretches_count_their_repeats_as_untracked():
    rec = smooth_recording()
    poses = rec.object_poses.copy()
    poses[200:212, 0] = poses[200, 0]  # 12 identical frames
    poses[500:505, 0] = poses[500, 0]  # 5 identical frames
    poses[800:802, 0] = poses[800, 0]  # 2 identical frames: fewer than FROZEN_MIN_FRAMES
    poses[900:920, 3] = poses[900, 3]
    report = recording_quality(with_object_poses(rec, poses))
    cup, bigbox = report.body("cup"), report.body("bigbox")
    assert FROZEN_MIN_FRAMES == 3
    assert cup.frozen_stretches == 2 and bigbox.frozen_stretches == 1
    assert cup.frozen_s == pytest.approx((11 + 4) / RATE_HZ)
    assert cup.plausible_fraction == pytest.approx(1 - 15 / 1200)
    assert bigbox.plausible_fraction == pytest.approx(1 - 19 / 1200)
    assert report.plausible[200, 0] and not report.plausible[201:212, 0].any() and report.plausible[212, 0]
    assert cup.teleports == 0  # the jump back from a held pose is slow here


def test_an_id_swap_is_found_and_named_for_both_bodies():
    rec = smooth_recording()
    poses = rec.object_poses.copy()
    box, bigbox = rec.scene.index("box"), rec.scene.index("bigbox")
    poses[400:700, [box, bigbox]] = poses[400:700, [bigbox, box]]  # swapped for 2.5 s, then back
    report = recording_quality(with_object_poses(rec, poses))
    for name, other in (("box", "bigbox"), ("bigbox", "box")):
        body = report.body(name)
        assert body.id_swaps == 2 and body.swapped_with == (other,)
        assert body.teleports == 2
        assert body.plausible_fraction == pytest.approx(1 - 2 / 1200)
    assert report.body("cup").id_swaps == 0


def test_thresholds_are_parameters():
    rec = smooth_recording()
    poses = rec.object_poses.copy()
    poses[100:, 0, :3] += [0.05, 0.0, 0.0]  # 6 m/s: below the default, above 5 m/s
    rec = with_object_poses(rec, poses)
    assert recording_quality(rec).body("cup").teleports == 0
    assert recording_quality(rec, speed_threshold_m_s=5.0).body("cup").teleports == 1
    assert TELEPORT_SPEED_M_S == 10.0


def test_the_summary_names_counts_and_the_plausible_share():
    rec = smooth_recording()
    assert quality_summary(rec).startswith("quality  ok:")
    poses = rec.object_poses.copy()
    poses[100, 0, :3] += [0.0, 0.0, 2.0]
    poses[200:260, 1] = poses[200, 1]
    lines = quality_summary(with_object_poses(rec, poses)).splitlines()
    assert len(lines) == 2
    assert "2 of 5 tracked bodies" in lines[0] and "2 jumps faster than 10 m/s" in lines[0]
    assert "(worst 240 m/s, cup)" in lines[0] and "1 frozen poses (0.5 s)" in lines[0]
    assert "0 likely id swaps" in lines[0]
    expected = 100 * (1 - (1 + 59) / (5 * 1200))
    assert f"tracked (plausible) {expected:.1f} %" in lines[1] and "100.0 % raw" in lines[1]


def test_an_untracked_recording_says_so():
    rec = smooth_recording(10)
    rec = dataclasses.replace(rec, object_poses=np.full_like(rec.object_poses, np.nan),
                              joint_poses=np.full_like(rec.joint_poses, np.nan))
    assert quality_summary(rec) == "quality  no body is tracked in any frame"
    assert all(b.plausible_fraction == 0 and b.teleports == 0 for b in recording_quality(rec).bodies)


def _reference(times, poses, threshold, min_frames):
    """Frame-by-frame loops: jumps, worst speed and frozen runs of each body."""
    frames, bodies = poses.shape[:2]
    result = []
    for b in range(bodies):
        jumps, worst, runs, last, run = 0, 0.0, 0, None, 1
        for t in range(frames):
            if not np.all(np.isfinite(poses[t, b])):
                if run >= min_frames:
                    runs += 1
                run = 1
                continue
            if last is not None:
                speed = np.linalg.norm(poses[t, b, :3] - poses[last, b, :3]) / (times[t] - times[last])
                jumps += speed > threshold
                worst = max(worst, speed)
                if last == t - 1 and np.array_equal(poses[t, b], poses[last, b]):
                    run += 1
                else:
                    runs += run >= min_frames
                    run = 1
            last = t
        runs += run >= min_frames
        result.append((jumps, worst, runs))
    return result


def test_matches_a_frame_by_frame_reference():
    rng = np.random.default_rng(4)
    frames, bodies = 400, 4
    times = np.cumsum(rng.uniform(0.5, 1.5, frames)) / RATE_HZ
    poses = np.concatenate([np.cumsum(rng.normal(0, 0.02, (frames, bodies, 3)), axis=0),
                            rng.normal(size=(frames, bodies, 4))], axis=-1)
    poses[rng.uniform(size=(frames, bodies)) < 0.1] = np.nan
    for start in rng.integers(0, frames - 8, 12):
        poses[start : start + rng.integers(2, 8), rng.integers(0, bodies)] = poses[start, rng.integers(0, bodies)]
    names = tuple(f"b{i}" for i in range(bodies))
    report = track_quality(times, poses, names, ("object",) * bodies)
    expected = _reference(times, poses, TELEPORT_SPEED_M_S, FROZEN_MIN_FRAMES)
    got = [(b.teleports, b.worst_speed_m_s, b.frozen_stretches) for b in report.bodies]
    assert [g[0] for g in got] == [e[0] for e in expected]
    assert [g[1] for g in got] == pytest.approx([e[1] for e in expected])
    assert [g[2] for g in got] == [e[2] for e in expected]
    assert sum(e[0] for e in expected) > 5 and sum(e[2] for e in expected) > 3
