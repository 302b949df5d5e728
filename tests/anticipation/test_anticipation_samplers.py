"""The hand-made samplers of thesis 5.1: candidates, targets, curves and their geometry."""

from __future__ import annotations

import numpy as np
import pytest
from anticipation_scenes import TABLE_TOP_Z, thesis_state

from hara import geometry
from hara.anticipation.rollout import future_times
from hara.anticipation.samplers import (
    SamplerConfig,
    importance_sample,
    lid_poses,
    rest_height,
    sample_drinking,
    sample_lid,
    sample_placing,
    sample_pouring,
    sample_reaching,
    sample_scrubbing,
    sample_trajectories,
)
from hara.anticipation.state import lid_angle
from hara.anticipation.trajectories import MOVES, cubic_bezier

TIMES = future_times(1.0)
CONFIG = SamplerConfig()


def _candidate(state, name):
    found = [c for c in state.candidates() if state.scene.objects[c.object_index].name == name]
    assert found, f"{name} is no candidate"
    return found[0]


def test_future_times_hold_the_display_grid_and_every_input_offset():
    # The SVM vector at 1 s reads 0.75, 0.5 and 0 s (lags 250, 500, 1000 ms); the sequences every 100 ms.
    np.testing.assert_allclose(future_times(1.0), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.9, 1.0])
    assert future_times(0.5)[-1] == pytest.approx(0.5) and future_times(0.5)[0] == pytest.approx(0.1)


def test_cubic_bezier_matches_de_casteljau():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(4, 5, 3))
    s = np.linspace(0, 1, 7)
    curve = cubic_bezier(*p, s)
    for k in range(5):
        for j, t in enumerate(s):
            points = [p[i, k] for i in range(4)]
            while len(points) > 1:
                points = [(1 - t) * a + t * b for a, b in zip(points[:-1], points[1:], strict=True)]
            np.testing.assert_allclose(curve[k, j], points[0], atol=1e-12)


def test_importance_sampling_follows_the_values_and_gives_nothing_for_zeros():
    rng = np.random.default_rng(1)
    values = np.array([0.0, 0.1, 0.3, 0.6])
    draws = importance_sample(values, 20_000, rng)
    share = np.bincount(draws, minlength=4) / draws.size
    np.testing.assert_allclose(share, values / values.sum(), atol=0.015)
    assert importance_sample(np.zeros(5), 3, rng).size == 0
    assert importance_sample(np.array([np.nan, 0.5]), 10, rng).tolist() == [1] * 10


def test_candidates_are_movable_or_openable_objects_within_20_cm_of_a_hand():
    assert thesis_state().candidates() == ()
    state = thesis_state(right_hand_at="cup", left_hand_at="openable_lid")
    names = sorted(state.scene.objects[c.object_index].name for c in state.candidates())
    assert names == ["cup", "openable_base", "openable_lid"]  # the base is the left hand's nearest movable
    cup = _candidate(state, "cup")
    assert state.scene.skeleton.joints[cup.hand] == "RHand" and cup.distance_m == pytest.approx(0.03, abs=1e-9)


def test_without_a_candidate_only_reaching_and_null_are_sampled():
    trajectories = sample_trajectories(thesis_state(), np.random.default_rng(0), TIMES, 1.0)
    assert sorted(set(trajectories.activities)) == ["null", "reaching"]
    assert trajectories.activities.count("reaching") == 5 and trajectories.activities[-1] == "null"


def test_the_cup_in_hand_allows_placing_drinking_pouring_and_the_option_to_reach_again():
    state = thesis_state(right_hand_at="cup")
    thesis = sample_trajectories(state, np.random.default_rng(0), TIMES, 1.0)
    assert {a: thesis.activities.count(a) for a in set(thesis.activities)} == {
        "placing": 5, "drinking": 5, "pouring": 5, "null": 1}
    extended = sample_trajectories(state, np.random.default_rng(0), TIMES, 1.0, SamplerConfig(always_reach=True))
    assert extended.activities.count("reaching") == 5
    only = sample_trajectories(state, np.random.default_rng(0), TIMES, 1.0, activities=("pouring", "null"))
    assert set(only.activities) == {"pouring", "null"}


def test_reaching_ends_5_cm_out_from_a_movable_objects_side_and_starts_along_the_recent_motion():
    state = thesis_state(hand_motion=(0.02, 0.0, 0.0))
    trajectories = sample_reaching(state, np.random.default_rng(3), TIMES, 1.0, CONFIG)
    assert len(trajectories) == 5
    scene = state.scene
    for k in range(5):
        hand, obj = int(trajectories.hand[k]), int(trajectories.object_index[k])
        assert trajectories.moves[k] == MOVES.index("hand") and scene.objects[obj].has("movable")
        end = trajectories.poses[k, -1, :3]
        distance = geometry.point_box_distances(end, state.objects[obj], scene.sizes[obj])
        assert distance == pytest.approx(0.05, abs=1e-6)
        # Not above or below the object: a side face.
        local = geometry.inverse_transform_points(state.objects[obj], end)
        assert abs(local[2]) <= scene.sizes[obj][2] / 2 + 1e-9
        # The curve leaves the hand in the direction it was moving (first control point).
        first = trajectories.poses[k, 0, :3] - state.joints[hand, :3]
        expected = cubic_bezier(state.joints[hand, :3][None], (state.joints[hand, :3] + [0.02, 0, 0])[None],
                                (end + 0.1 * (end - geometry.transform_points(
                                    state.objects[obj], np.clip(local, -scene.sizes[obj] / 2,
                                                                scene.sizes[obj] / 2))) / 0.05)[None],
                                end[None], [0.1])[0, 0]
        np.testing.assert_allclose(trajectories.poses[k, 0, :3], expected, atol=1e-9)
        assert first[0] > 0  # moving on in +x
        np.testing.assert_allclose(trajectories.poses[k, :, 3:], np.broadcast_to(state.joints[hand, 3:], (11, 4)))


def test_placing_targets_rest_on_a_plane_top_in_the_canonical_orientation():
    state = thesis_state(right_hand_at="cup")
    state.objects[state.scene.index("cup"), 2] += 0.15  # lifted
    trajectories = sample_placing(state, _candidate(state, "cup"), np.random.default_rng(4), TIMES, 1.0, CONFIG)
    assert len(trajectories) == 5
    cup_size = state.scene.sizes[state.scene.index("cup")]
    for end in trajectories.poses[:, -1]:
        assert geometry.tilt_angles(end[3:]) == pytest.approx(0.0, abs=1e-9)
        planes = [i for i in state.scene.with_properties("plane") if i != state.scene.index("cup")]
        on = []
        for plane in planes:
            local = geometry.points_in_plane_frames(end[:3], state.objects[plane], state.scene.sizes[plane])
            half = state.scene.sizes[plane][:2] / 2
            if np.all(np.abs(local[:2]) <= half + 1e-9) and local[2] == pytest.approx(cup_size[2] / 2, abs=1e-9):
                on.append(plane)
        assert on, f"{end[:3]} rests on no plane top"
    # The scrubber is placed on its side.
    state = thesis_state(right_hand_at="scrubber")
    scrubber = sample_placing(state, _candidate(state, "scrubber"), np.random.default_rng(5), TIMES, 1.0, CONFIG)
    np.testing.assert_allclose(geometry.tilt_angles(scrubber.poses[:, -1, 3:]), np.pi / 2, atol=1e-9)
    heights = scrubber.poses[:, -1, 2]
    radius = float(rest_height(scrubber.poses[0, -1, 3:], state.scene.sizes[state.scene.index("scrubber")]))
    assert radius == pytest.approx(0.015)
    assert np.any(np.isclose(heights, TABLE_TOP_Z + radius, atol=1e-9))


def test_pouring_tilts_near_145_degrees_over_a_container_within_a_metre():
    state = thesis_state(right_hand_at="cup")
    rng = np.random.default_rng(6)
    tilts, containers = [], set()
    for _ in range(40):
        trajectories = sample_pouring(state, _candidate(state, "cup"), rng, TIMES, 1.0, CONFIG)
        assert len(trajectories) == 5
        tilts.append(np.degrees(geometry.tilt_angles(trajectories.poses[:, -1, 3:])))
        for end in trajectories.poses[:, -1, :3]:
            over = [i for i in state.scene.with_properties("pourto")
                    if np.linalg.norm(end[:2] - state.objects[i, :2]) < 0.25]
            containers.update(over)
            assert over, "pouring ends over no container"
    tilts = np.concatenate(tilts)
    assert abs(tilts.mean() - 145.0) < 2.0 and 7.0 < tilts.std() < 13.0
    assert {state.scene.objects[i].name for i in containers} == {"bowl", "openable_base"}


def test_drinking_brings_the_cup_before_the_face_tilted_about_90_degrees_towards_it():
    state = thesis_state(right_hand_at="cup")
    rng = np.random.default_rng(7)
    ends = np.concatenate([sample_drinking(state, _candidate(state, "cup"), rng, TIMES, 1.0, CONFIG).poses[:, -1]
                           for _ in range(40)])
    head = state.joints[state.head, :3]
    tilt = np.degrees(geometry.tilt_angles(ends[:, 3:]))
    assert abs(tilt.mean() - 90.0) < 2.0 and 3.0 < tilt.std() < 7.0
    mouth = head + np.array([0.12, 0.0, -0.08]) * [np.sign(state.objects[2, 0] - head[0]), 1, 1]
    assert np.linalg.norm(ends[:, :3].mean(axis=0) - mouth) < 0.02
    # The top of the cup turns towards the face.
    tops = geometry.top_normals(ends[:, 3:])
    towards_face = (head - ends[:, :3]) * [1, 1, 0]
    assert np.all(np.sum(tops * towards_face, axis=1) > 0)


def test_opening_stays_on_the_hinge_circle_and_closing_returns_to_zero():
    state = thesis_state(left_hand_at="openable_lid", lid_deg=60.0)
    lid = state.scene.index("openable_lid")
    assert np.degrees(lid_angle(state, lid)) == pytest.approx(60.0)
    trajectories = sample_lid(state, _candidate(state, "openable_lid"), np.random.default_rng(8), TIMES, 1.0, CONFIG)
    assert trajectories.activities == ("opening",) * 5 + ("closing",)
    obj = state.scene.objects[lid]
    hinge_local = np.asarray(obj.lid.hinge_point)
    hinge_world = geometry.transform_points(state.objects[lid], hinge_local)
    corner_local = np.array([0.1, 0.1, 0.0])
    radius = np.linalg.norm(np.cross(corner_local - hinge_local, obj.lid.hinge_axis))
    for poses in trajectories.poses:
        np.testing.assert_allclose(geometry.transform_points(poses, hinge_local), np.broadcast_to(hinge_world, (11, 3)),
                                   atol=1e-9)
        corner = geometry.transform_points(poses, corner_local)
        axis = geometry.rotate_vectors(state.objects[lid, 3:], obj.lid.hinge_axis)
        np.testing.assert_allclose(np.linalg.norm(np.cross(corner - hinge_world, axis), axis=1), radius, atol=1e-9)
    final = [lid_angle(type(state)(**{**state.__dict__, "objects": _with(state.objects, lid, p[-1])}), lid)
             for p in trajectories.poses]
    assert all(np.radians(60) <= a <= np.pi + 1e-9 for a in final[:5]) and final[5] == pytest.approx(0.0, abs=1e-9)
    closed = thesis_state(left_hand_at="openable_lid", lid_deg=3.0)
    assert sample_lid(closed, _candidate(closed, "openable_lid"), np.random.default_rng(0), TIMES, 1.0,
                      CONFIG).activities == ("opening",) * 5
    np.testing.assert_allclose(lid_poses(state, lid, np.radians(60.0)), state.objects[lid], atol=1e-12)


def _with(objects, index, pose):
    out = objects.copy()
    out[index] = pose
    return out


def test_scrubbing_strokes_touch_the_table_top_or_stay_inside_a_container():
    state = thesis_state(right_hand_at="scrubber")
    scrubber = state.scene.index("scrubber")
    length = state.scene.sizes[scrubber][2]
    rng = np.random.default_rng(9)
    targets = set()
    for _ in range(10):
        trajectories = sample_scrubbing(state, _candidate(state, "scrubber"), rng, TIMES, 1.0, CONFIG)
        for poses in trajectories.poses:
            ends = np.stack([geometry.transform_points(poses, [0, 0, length / 2]),
                             geometry.transform_points(poses, [0, 0, -length / 2])], axis=1)
            # The stroke points are reached every 1/6 s; 0.5 s and 1 s are on the time grid.
            for column in np.flatnonzero(np.isclose(TIMES, 0.5) | np.isclose(TIMES, 1.0)):
                found = []
                for point in ends[column]:
                    on_table = abs(point[2] - TABLE_TOP_Z) < 1e-6 and any(np.all(np.abs(
                        geometry.points_in_plane_frames(point, state.objects[t], state.scene.sizes[t])[:2])
                        <= state.scene.sizes[t][:2] / 2 + 1e-9) for t in (0, 1))
                    inside = [state.scene.objects[t].name for t in state.scene.with_properties("scrubbable")
                              if t not in (0, 1) and geometry.point_box_distances(
                                  point, state.objects[t], state.scene.sizes[t]) < 1e-9]
                    found += (["table"] if on_table else []) + inside
                assert found, ends[column]
                targets.update(found)
    assert "table" in targets and targets & {"cup", "bowl"}


def test_null_moves_nothing_and_sampling_is_deterministic_given_the_seed():
    state = thesis_state(right_hand_at="cup", left_hand_at="openable_lid", lid_deg=100.0)
    a = sample_trajectories(state, np.random.default_rng(11), TIMES, 1.0)
    b = sample_trajectories(state, np.random.default_rng(11), TIMES, 1.0)
    c = sample_trajectories(state, np.random.default_rng(12), TIMES, 1.0)
    assert a.activities == b.activities
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.allclose(np.nan_to_num(a.poses), np.nan_to_num(c.poses))
    null = a.activities.index("null")
    assert a.moves[null] == MOVES.index("nothing") and np.isnan(a.poses[null]).all()
