"""Motion primitives: minimum-jerk profiles, keyframes, Fitts durations, tilts and tracks."""

import numpy as np
import pytest

from hara.geometry import tilt_angles, yaw_quaternions
from hara.sim.motion import (
    arc_poses,
    fitts_duration_s,
    keyframe_profile,
    minimum_jerk,
    tilt_about_pivot,
    wrap_angle,
)
from hara.sim.tracks import BasePath, Fixations, ObjectTrack, Transport


def test_minimum_jerk_ends_at_rest_and_is_symmetric() -> None:
    s = np.linspace(0.0, 1.0, 1001)
    x = minimum_jerk(s)
    assert x[0] == 0.0 and x[-1] == 1.0
    np.testing.assert_allclose(x + x[::-1], 1.0, atol=1e-12)
    speed = np.gradient(x, s)
    assert speed[0] == pytest.approx(0.0, abs=1e-3) and speed[-1] == pytest.approx(0.0, abs=1e-3)
    assert np.argmax(speed) == 500  # one bell-shaped peak in the middle
    assert speed.max() == pytest.approx(1.875, rel=1e-3)


def _keyframe_profile_slow(times, key_times, key_values):
    out = []
    for t in times:
        if t <= key_times[0]:
            out.append(key_values[0])
            continue
        if t >= key_times[-1]:
            out.append(key_values[-1])
            continue
        k = max(i for i in range(len(key_times) - 1) if key_times[i] <= t)
        s = (t - key_times[k]) / (key_times[k + 1] - key_times[k])
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        out.append(key_values[k] + (key_values[k + 1] - key_values[k]) * s)
    return np.array(out)


def test_keyframe_profile_matches_a_slow_reference() -> None:
    rng = np.random.default_rng(0)
    key_times = np.cumsum(rng.uniform(0.1, 1.0, 6))
    key_values = rng.normal(size=6)
    times = np.linspace(key_times[0] - 0.5, key_times[-1] + 0.5, 400)
    np.testing.assert_allclose(
        keyframe_profile(times, key_times, key_values), _keyframe_profile_slow(times, key_times, key_values), atol=1e-12
    )


def test_fitts_durations_grow_with_distance_and_speed_shortens_them() -> None:
    def duration(distance: float, speed: float = 1.0) -> float:
        return fitts_duration_s(
            distance,
            0.05,
            intercept_s=0.25,
            slope_s=0.15,
            speed=speed,
            variability=0.0,
            rng=np.random.default_rng(0),
        )

    assert duration(0.1) < duration(0.4) < duration(0.8)
    assert duration(0.4, speed=2.0) == pytest.approx(duration(0.4) / 2.0)
    spread = [
        fitts_duration_s(
            0.4, 0.05, intercept_s=0.25, slope_s=0.15, speed=1.0, variability=0.15, rng=np.random.default_rng(k)
        )
        for k in range(200)
    ]
    assert 0.08 < np.std(np.log(spread)) < 0.22


def test_arc_poses_lift_in_the_middle_and_keep_the_ends() -> None:
    start = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    end = np.concatenate([[0.5, 0.0, 1.0], yaw_quaternions(1.0)])
    poses = arc_poses(np.array([0.0, 0.5, 1.0]), start, end, 0.1)
    np.testing.assert_allclose(poses[0], start, atol=1e-12)
    np.testing.assert_allclose(poses[2], end, atol=1e-12)
    assert poses[1, 2] == pytest.approx(1.1)


def test_tilt_about_pivot_keeps_the_pivot_and_tilts_the_top() -> None:
    upright = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    pivot = np.array([0.04, 0.0, 0.10])  # the rim toward +x
    poses = tilt_about_pivot(upright, pivot, np.array([0.0, 1.0, 0.0]), np.radians([0.0, 90.0, 145.0]))
    np.testing.assert_allclose(np.degrees(tilt_angles(poses[:, 3:])), [0.0, 90.0, 145.0], atol=1e-9)
    rim_local = np.array([0.04, 0.0, 0.05])
    from hara.geometry import transform_points

    np.testing.assert_allclose(transform_points(poses, rim_local), np.tile(pivot, (3, 1)), atol=1e-12)
    # The top turns toward +x: the cup pours to that side.
    from hara.geometry import top_normals

    assert top_normals(poses[1, 3:])[0] == pytest.approx(1.0)


def test_wrap_angle() -> None:
    np.testing.assert_allclose(
        wrap_angle([0.0, 3 * np.pi / 2, -3 * np.pi / 2, 2 * np.pi]), [0, -np.pi / 2, np.pi / 2, 0], atol=1e-12
    )


def test_object_track_rests_between_pieces_and_renders_like_pose_at() -> None:
    a = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0, 1.0])
    b = np.array([0.3, 0.2, 0.8, 0.0, 0.0, 0.0, 1.0])
    track = ObjectTrack(initial=a)
    track.add(Transport(1.0, 2.0, a, b, 0.05))
    times = np.arange(0, 360) / 120.0
    rendered = track.render(times)
    np.testing.assert_allclose(rendered[times < 1.0], np.tile(a, ((times < 1.0).sum(), 1)))
    np.testing.assert_allclose(rendered[times >= 2.0], np.tile(b, ((times >= 2.0).sum(), 1)))
    for k in (0, 150, 200, 359):
        np.testing.assert_allclose(rendered[k], track.pose_at(times[k]), atol=1e-12)


def test_base_path_walks_with_the_shortest_turn() -> None:
    path = BasePath.standing(0.0, 0.0, np.radians(170.0))
    path.walk(1.0, 3.0, 1.0, 0.0, np.radians(-170.0))
    yaw = path.at(np.array([0.0, 2.0, 3.0]))[:, 2]
    assert np.degrees(yaw[1]) == pytest.approx(180.0)
    assert np.degrees(yaw[2]) == pytest.approx(190.0)


def test_later_fixations_replace_planned_ones() -> None:
    fixations = Fixations()
    fixations.look(0.0, -1, np.zeros(3))
    fixations.look(2.0, -1, np.ones(3))
    fixations.look(1.0, -1, np.full(3, 2.0))
    assert fixations.start_s == [0.0, 1.0]
