"""Tracking realism: marker jitter, rigid-body dropouts and head glitches at the set rates."""

import dataclasses

import numpy as np
import pytest

from hara.geometry import angles_between_normals, compose_quaternions, invert_quaternions
from hara.sim import Scenario, TrackingNoise, simulate_session_with_truth
from hara.sim.tracking import random_runs

MINUTES = 6.0


@pytest.fixture(scope="module")
def session():
    tracking = TrackingNoise(
        marker_jitter_m=0.0005, dropouts_per_min=2.0, dropout_mean_s=0.25, head_glitches_per_min=1.0
    )
    scenario = dataclasses.replace(Scenario(), tracking=tracking)
    return simulate_session_with_truth(duration_s=MINUTES * 60.0, seed=6, scenario=scenario)


def nan_runs(mask: np.ndarray) -> int:
    return int(np.count_nonzero(np.diff(np.concatenate([[0], mask.astype(int)])) == 1))


def test_dropouts_are_nan_runs_at_the_configured_rate(session) -> None:
    recording, _ = session
    lost = np.isnan(recording.object_poses).any(axis=2)
    assert np.array_equal(lost, np.isnan(recording.object_poses).all(axis=2))  # a whole pose goes missing
    runs = sum(nan_runs(lost[:, k]) for k in range(lost.shape[1]))
    rate = runs / MINUTES / lost.shape[1]
    assert 1.4 <= rate <= 2.6
    mean_length_s = lost.sum() / runs / 120.0
    assert 0.15 <= mean_length_s <= 0.35


def test_marker_jitter_is_about_half_a_millimetre(session) -> None:
    recording, truth = session
    tracked = np.isfinite(recording.object_poses).all(axis=2)
    error = (recording.object_poses - truth.object_poses)[tracked][:, :3]
    assert np.std(error) == pytest.approx(0.0005, rel=0.05)
    joints = recording.joint_poses[:, :, :3] - truth.joint_poses[:, :, :3]
    head = recording.scene.skeleton.joints.index("Head")
    assert np.std(np.delete(joints, head, axis=1)) == pytest.approx(0.0005, rel=0.05)


def test_the_head_orientation_glitches_near_the_headset(session) -> None:
    recording, truth = session
    head = recording.scene.skeleton.joints.index("Head")
    measured, exact = recording.joint_poses[:, head, 3:], truth.joint_poses[:, head, 3:]
    relative = compose_quaternions(invert_quaternions(exact), measured)
    error_deg = np.degrees(2 * np.arccos(np.clip(np.abs(relative[:, 3]), 0.0, 1.0)))
    glitched = error_deg > 20.0
    assert 3 <= nan_runs(glitched) <= 12  # 1 per minute configured
    position_error = np.linalg.norm(recording.joint_poses[:, head, :3] - truth.joint_poses[:, head, :3], axis=1)
    assert position_error.max() < 0.005  # only the orientation is wrong
    assert np.median(angles_between_normals(measured[~glitched], exact[~glitched])) < 1.0


def test_a_noise_free_scenario_has_no_noise() -> None:
    recording, truth = simulate_session_with_truth(duration_s=30.0, seed=6, scenario=Scenario().without_noise())
    np.testing.assert_array_equal(recording.object_poses, truth.object_poses)
    np.testing.assert_array_equal(recording.joint_poses, truth.joint_poses)
    assert (recording.gaze.confidence > 0).all()


def test_random_runs_cover_the_expected_share() -> None:
    mask = random_runs(600_000, rate_per_min=3.0, mean_s=0.2, frame_rate_hz=120.0, rng=np.random.default_rng(1))
    assert mask.mean() == pytest.approx(3.0 / 60 * 0.2, rel=0.15)
