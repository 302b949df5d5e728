"""The compiled samplers against their NumPy reference: the same draws, the same trajectories."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from anticipation_scenes import thesis_state

from hara import jit
from hara.anticipation import compiled_samplers, sampler_kernels
from hara.anticipation.rollout import future_times
from hara.anticipation.samplers import ACTIVITIES, SamplerConfig, reference_trajectories, sample_trajectories
from hara.anticipation.state import SceneState, reference_scene_state, scene_constants, scene_state
from hara.anticipation.trajectories import bernstein_basis
from hara.jit import CompileWarning
from hara.recording_file import read_recording

#: Poses agree to this relative tolerance (in practice bit for bit: every arctan2 runs in NumPy).
RTOL = 1e-12


@pytest.fixture(autouse=True)
def kernels_on(monkeypatch):
    monkeypatch.setenv(jit.ENVIRONMENT_VARIABLE, "1")


def _both(state: SceneState, seed: int, times: np.ndarray, horizon_s: float, **options):
    """(compiled, reference) trajectories from generators of one seed, and both generators' next draw."""
    out = []
    for sample in (sample_trajectories, reference_trajectories):
        rng = np.random.default_rng(seed)
        out.append((sample(state, rng, times, horizon_s, **options), rng.random()))
    return out


def _assert_same(state: SceneState, seed: int, horizon_s: float = 1.0, **options) -> None:
    times = future_times(horizon_s)
    (compiled, next_compiled), (reference, next_reference) = _both(state, seed, times, horizon_s, **options)
    assert compiled.activities == reference.activities
    for field in ("moves", "object_index", "hand", "times_s"):
        np.testing.assert_array_equal(getattr(compiled, field), getattr(reference, field), err_msg=field)
        assert getattr(compiled, field).dtype == getattr(reference, field).dtype
    np.testing.assert_allclose(compiled.poses, reference.poses, rtol=RTOL, atol=RTOL)
    assert np.array_equal(np.isnan(compiled.poses), np.isnan(reference.poses))
    assert next_compiled == next_reference  # the same draws were made


@pytest.fixture(scope="module")
def sessions(sim_split):
    return [read_recording(info.path) for info in sim_split.validation.sessions + sim_split.train.sessions]


def test_the_compiled_samplers_give_the_reference_trajectories_on_simulated_sessions(sessions):
    rng = np.random.default_rng(7)
    seen: set[str] = set()
    for recording in sessions:
        for time_s in rng.uniform(recording.times_s[0], recording.times_s[-1], 150):
            state = scene_state(recording, float(time_s))
            seed = int(rng.integers(2**62))
            horizon_s = float(rng.choice([0.5, 1.0, 2.0]))
            _assert_same(state, seed, horizon_s)
            seen |= set(sample_trajectories(state, np.random.default_rng(seed), future_times(horizon_s),
                                            horizon_s).activities)
    assert seen >= {"reaching", "placing", "drinking", "pouring", "null"}


def test_the_compiled_scene_state_and_candidates_are_the_reference_ones(sessions):
    rng = np.random.default_rng(3)
    recording = sessions[0]
    start = recording.times_s[0]
    # Times before the lookback's first frame (the earlier poses are now's), and between frames.
    for time_s in np.concatenate([start + rng.uniform(0.0, 0.25, 5), rng.uniform(start, recording.times_s[-1], 40)]):
        compiled, reference = scene_state(recording, float(time_s)), reference_scene_state(recording, float(time_s))
        for field in ("objects", "joints", "objects_before", "joints_before"):
            np.testing.assert_array_equal(getattr(compiled, field), getattr(reference, field))
        assert (compiled.hands, compiled.head, compiled.time_s) == (reference.hands, reference.head, reference.time_s)
        assert compiled.candidates() == compiled.reference_candidates()
        for hold_m in (0.05, 0.5):
            assert compiled.candidates(hold_distance_m=hold_m) == compiled.reference_candidates(hold_distance_m=hold_m)


def test_a_recording_with_untracked_frames_gives_the_reference_state(sessions):
    recording = sessions[0]
    object_poses, joint_poses = recording.object_poses.copy(), recording.joint_poses.copy()
    object_poses[100:200, 1] = np.nan
    joint_poses[150:250, :3] = np.nan
    holey = dataclasses.replace(recording, object_poses=object_poses, joint_poses=joint_poses)
    for time_s in recording.times_s[[120, 160, 210, 260]]:
        compiled, reference = scene_state(holey, float(time_s)), reference_scene_state(holey, float(time_s))
        np.testing.assert_array_equal(compiled.objects_before, reference.objects_before)
        np.testing.assert_array_equal(compiled.joints_before, reference.joints_before)
        assert compiled.hands == reference.hands
        _assert_same(compiled, 11, 1.0)


def _untracked(state: SceneState, *names: str) -> SceneState:
    objects = state.objects.copy()
    for name in names:
        objects[state.scene.index(name)] = np.nan
    return dataclasses.replace(state, objects=objects)


def _hand_states() -> list[SceneState]:
    cup = thesis_state(right_hand_at="cup", hand_motion=(0.02, -0.01, 0.005))
    scrubber = thesis_state(right_hand_at="scrubber", hand_motion=(0.0, 0.03, 0.0))
    states = [
        thesis_state(), thesis_state(hand_motion=(0.03, 0.0, 0.01)), cup, scrubber,
        thesis_state(right_hand_at="bowl"), thesis_state(right_hand_at="box"),
        *(thesis_state(left_hand_at="openable_lid", lid_deg=deg) for deg in (0.0, 3.0, 60.0, 120.0, 179.0, 200.0)),
        thesis_state(right_hand_at="cup", left_hand_at="openable_lid", lid_deg=100.0),
        thesis_state(right_hand_at="scrubber", left_hand_at="cup"),
        dataclasses.replace(cup, head=None),  # no head: no drinking
        dataclasses.replace(cup, hands=cup.hands[1:]),  # one hand
        dataclasses.replace(thesis_state(), hands=()),  # no hand: nothing to reach with
        _untracked(cup, "bowl", "box"),  # untracked containers and planes
        _untracked(scrubber, "table"), _untracked(scrubber, "bowl", "box", "table", "bigtable"),
        _untracked(thesis_state(), "cup", "box"),
        _untracked(thesis_state(left_hand_at="openable_lid", lid_deg=60.0), "openable_base"),
    ]
    tilted = cup.objects.copy()
    tilted[cup.scene.index("cup"), 3:] = [0.3, -0.2, 0.4, 0.8]  # tilted in the hand
    states.append(dataclasses.replace(cup, objects=tilted))
    return states


@pytest.mark.parametrize("state", _hand_states())
def test_the_compiled_samplers_agree_on_hand_placed_states(state):
    assert state.candidates() == state.reference_candidates()
    for seed in range(25):
        _assert_same(state, seed, 1.0)
    _assert_same(state, 99, 0.5, config=SamplerConfig(always_reach=True, samples_per_activity=9, scrub_points=3))
    _assert_same(state, 5, 1.0, activities=("closing", "scrubbing", "null"))
    _assert_same(state, 6, 2.0, activities=tuple(a for a in ACTIVITIES if a != "null"))


def test_the_state_with_the_cup_and_lid_in_hand_samples_every_object_activity():
    state = thesis_state(right_hand_at="cup", left_hand_at="openable_lid", lid_deg=100.0)
    trajectories = sample_trajectories(state, np.random.default_rng(0), future_times(1.0), 1.0)
    assert set(trajectories.activities) >= {"placing", "drinking", "pouring", "opening", "closing", "null"}
    scrubbing = sample_trajectories(thesis_state(right_hand_at="scrubber"), np.random.default_rng(0),
                                    future_times(1.0), 1.0)
    assert "scrubbing" in scrubbing.activities


def test_hara_compiled_0_runs_the_reference_path(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("a compiled kernel ran")

    state = thesis_state(right_hand_at="cup", left_hand_at="openable_lid", lid_deg=100.0)
    expected = reference_trajectories(state, np.random.default_rng(4), future_times(1.0), 1.0)
    monkeypatch.setenv(jit.ENVIRONMENT_VARIABLE, "0")
    monkeypatch.setattr(compiled_samplers, "compiled_trajectories", fail)
    for name in ("nearest_objects", "state_poses"):
        monkeypatch.setattr(sampler_kernels, name, fail)
    assert not compiled_samplers.ready()
    got = sample_trajectories(state, np.random.default_rng(4), future_times(1.0), 1.0)
    assert got.activities == expected.activities
    np.testing.assert_array_equal(got.poses, expected.poses)
    assert state.candidates() == state.reference_candidates()


def test_kernels_that_do_not_compile_leave_the_reference_path_with_one_warning(monkeypatch):
    from numba.core.errors import NumbaError

    def broken() -> bool:
        raise NumbaError("no such machine code")

    monkeypatch.setattr(jit, "_failed", {})
    monkeypatch.setattr(compiled_samplers, "_READY", [])
    monkeypatch.setattr(compiled_samplers, "warm_up", broken)
    state = thesis_state(right_hand_at="cup")
    with pytest.warns(CompileWarning, match="anticipation samplers"):
        assert not compiled_samplers.ready()
    got = sample_trajectories(state, np.random.default_rng(2), future_times(1.0), 1.0)
    expected = reference_trajectories(state, np.random.default_rng(2), future_times(1.0), 1.0)
    np.testing.assert_array_equal(got.poses, expected.poses)


def test_the_bernstein_basis_sums_to_one_and_weighs_the_ends():
    s = np.linspace(0.0, 1.0, 9)
    basis = bernstein_basis(s)
    assert basis.shape == (4, 9)
    np.testing.assert_allclose(basis.sum(axis=0), 1.0, atol=1e-15)
    np.testing.assert_array_equal(basis[:, 0], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(basis[:, -1], [0.0, 0.0, 0.0, 1.0])


def test_scene_constants_are_built_once_per_scene_and_follow_each_scene():
    state = thesis_state()
    built = []

    def build(scene):
        built.append(scene)
        return len(built)

    assert scene_constants(state.scene, build) == 1
    assert scene_constants(state.scene, build) == 1
    other = dataclasses.replace(state.scene, name="other")
    assert scene_constants(other, build) == 2
    assert built == [state.scene, other]
