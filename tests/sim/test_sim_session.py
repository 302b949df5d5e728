"""Simulated sessions: complete, deterministic recordings with the right streams."""

import dataclasses

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary
from hara.scene import MOTIVE_UPPER_BODY_JOINTS, parse_scene
from hara.sim import Scenario, simulate, simulate_session


@pytest.fixture(scope="module")
def recording():
    return simulate_session(duration_s=90.0, seed=5)


def test_a_session_has_every_stream(recording) -> None:
    count = int(90.0 * 120)
    assert recording.source == "simulator"
    np.testing.assert_allclose(recording.times_s, np.arange(count) / 120.0)
    assert recording.object_poses.shape == (count, 9, 7)
    assert recording.joint_poses.shape == (count, len(MOTIVE_UPPER_BODY_JOINTS), 7)
    assert recording.scene.object_names == Scenario().scene.object_names
    labels = recording.labels
    assert labels.vocabulary == LabelVocabulary()
    assert labels.boundaries_s[0] == 0.0 and labels.boundaries_s[-1] == pytest.approx(90.0)
    assert labels.labels[0] == "null" and labels.labels[-1] == "null"
    assert labels.durations_s[0] <= 1.5 and labels.durations_s[-1] <= 10.0
    assert {"actor", "seed", "scenario", "session_index"} <= set(recording.metadata)
    assert recording.metadata["actor"] == "actor1" and recording.metadata["seed"] == "5"


def test_the_gaze_stream_has_its_own_irregular_200_hz_clock(recording) -> None:
    gaze = recording.gaze
    intervals = np.diff(gaze.times_s)
    assert np.all(intervals > 0)
    assert len(gaze) / 90.0 == pytest.approx(200.0, rel=0.05)
    assert 0.1 < intervals.std() / intervals.mean() < 0.5
    assert not np.isin(gaze.times_s, recording.times_s).mean() > 0.01
    valid = gaze.confidence > 0
    assert gaze.confidence[valid].min() >= 0.8 and gaze.confidence.max() <= 1.0
    ray = np.linalg.norm(gaze.far_points - gaze.origins, axis=1)
    np.testing.assert_allclose(ray, 10.0, rtol=1e-9)


def test_the_gaze_starts_between_the_eyes(recording) -> None:
    head = recording.joint_poses[:, recording.scene.skeleton.joints.index("Head"), :3]
    frame = np.clip(np.rint(recording.gaze.times_s * 120).astype(int), 0, len(recording) - 1)
    offset = np.linalg.norm(recording.gaze.origins - head[frame], axis=1)
    ok = np.isfinite(offset)
    assert 0.08 < np.median(offset[ok]) < 0.2


def test_same_seed_same_session_and_different_seeds_differ() -> None:
    first = simulate_session(duration_s=30.0, seed=11)
    second = simulate_session(duration_s=30.0, seed=11)
    other = simulate_session(duration_s=30.0, seed=12)
    np.testing.assert_array_equal(first.object_poses, second.object_poses)
    np.testing.assert_array_equal(first.joint_poses, second.joint_poses)
    np.testing.assert_array_equal(first.gaze.far_points, second.gaze.far_points)
    np.testing.assert_array_equal(first.labels.boundaries_s, second.labels.boundaries_s)
    assert not np.array_equal(first.labels.boundaries_s, other.labels.boundaries_s)
    assert not np.allclose(first.object_poses[0], other.object_poses[0], equal_nan=True)


def test_simulate_splits_the_minutes_and_alternates_the_actors() -> None:
    recordings = list(simulate(minutes=1.0, sessions=3, seed=3))
    assert [r.duration_s for r in recordings] == pytest.approx([20.0] * 3, abs=0.01)
    assert [r.metadata["actor"] for r in recordings] == ["actor1", "actor2", "actor1"]
    assert [r.metadata["session_index"] for r in recordings] == ["0", "1", "2"]
    # Placements are drawn per session; the scene's objects stay the same.
    assert not np.allclose(recordings[0].object_poses[0, 2], recordings[1].object_poses[0, 2], equal_nan=True)
    assert all(r.scene == recordings[0].scene for r in recordings)


def test_a_session_uses_the_scenario_scene_and_skeleton() -> None:
    scene = parse_scene(
        {
            "name": "tiny",
            "objects": {
                1: {"name": "bench", "size": [1.2, 0.6, 0.04], "properties": ["plane", "scrubbable"]},
                2: {"name": "mug", "size": [0.08, 0.08, 0.1], "properties": ["movable", "pourable", "drinkable"]},
                3: {"name": "pot", "size": [0.2, 0.2, 0.1], "properties": ["movable", "pourto"]},
            },
            "skeleton": {"joints": ["Head", "LHand", "RHand", "Spine2"]},
        }
    )
    scenario = dataclasses.replace(Scenario(), scene=scene, layout={})
    recording = simulate_session(duration_s=60.0, seed=2, scenario=scenario)
    assert recording.object_poses.shape[1] == 3 and recording.joint_poses.shape[1] == 4
    assert np.isnan(recording.joint_poses[:, 3]).all()  # a joint the simulator does not know is missing data
    assert {"reaching", "placing"} <= set(recording.labels.labels)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"minutes": 0, "sessions": 1}, r"--minutes must be a positive number"),
        ({"minutes": 1, "sessions": 0}, r"--sessions must be a whole number of at least 1"),
    ],
)
def test_simulate_refuses_bad_sizes(kwargs, message) -> None:
    with pytest.raises(HaraInputError, match=message):
        next(simulate(seed=1, **kwargs))


def test_a_session_must_last_10_s() -> None:
    with pytest.raises(HaraInputError, match=r"must last at least 10 s"):
        simulate_session(duration_s=5.0, seed=1)


def test_annotator_jitter_moves_the_inner_boundaries() -> None:
    scenario = dataclasses.replace(Scenario(), annotator_jitter_s=0.1)
    from hara.sim import simulate_session_with_truth

    recording, truth = simulate_session_with_truth(duration_s=120.0, seed=9, scenario=scenario)
    assert recording.labels.labels == truth.labels.labels
    moved = recording.labels.boundaries_s - truth.labels.boundaries_s
    assert moved[0] == 0.0 and moved[-1] == 0.0
    assert 0.05 < np.std(moved[1:-1]) < 0.12
