"""Simulated sessions: run the script, render every timeline into frames, add tracking noise.

:func:`simulate_session` gives one labeled :class:`hara.recording.Recording`;
:func:`simulate` yields several, with the actors alternating. Everything is deterministic for
a given seed, session index and scenario: each stage draws from its own generator seeded
with ``(seed, session_index, stage)``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.recording import Recording
from hara.sim.actions import Plan, SimEvent
from hara.sim.actor import Body, skeleton_poses
from hara.sim.gaze import gaze_sample_times, look_targets_at_frames, render_gaze
from hara.sim.scenario import Scenario
from hara.sim.script import SessionScript
from hara.sim.tracking import jittered, with_dropouts, with_head_glitches
from hara.sim.tracks import base_poses

FloatArray = NDArray[np.float64]

#: Version of the simulator's generative process, stored in each recording's metadata.
SIMULATOR_VERSION = "1"

_PLAN, _GAZE, _TRACKING, _LABELS = range(4)


@dataclass(frozen=True)
class SessionTruth:
    """What really happened in a simulated session (for tests and evaluation).

    Attributes
    ----------
    object_poses : ndarray, shape (T, N, 7)
        Noise-free object poses.
    joint_poses : ndarray, shape (T, J, 7)
        Noise-free joint poses in the scene's joint order (NaN for joints the simulator does
        not know).
    eyes : ndarray, shape (T, 3)
        Midpoint between the eyes.
    base : ndarray, shape (T, 3)
        The actor's floor position and heading.
    labels : Segments
        The exact segments (before annotator jitter).
    events : tuple of SimEvent
        Grasps and releases in time order.
    fixation_starts_s : ndarray, shape (F,)
        When each planned fixation starts.
    """

    object_poses: FloatArray
    joint_poses: FloatArray
    eyes: FloatArray
    base: FloatArray
    labels: Segments
    events: tuple[SimEvent, ...]
    fixation_starts_s: FloatArray


def simulate(*, minutes: float, sessions: int, seed: int, scenario: Scenario | None = None) -> Iterator[Recording]:
    """Simulate ``sessions`` sessions with ``minutes`` of activity in all, one at a time.

    Parameters
    ----------
    minutes : float
        Total length, split evenly over the sessions.
    sessions : int
        Number of sessions; the scenario's actors take turns.
    seed : int
    scenario : Scenario, optional
        The thesis's lab when None.

    Yields
    ------
    Recording

    Raises
    ------
    HaraInputError
        When ``minutes`` is not positive or ``sessions`` is below 1.
    """
    if not minutes > 0:
        raise HaraInputError(f"--minutes must be a positive number. Got {minutes!r} instead.")
    if isinstance(sessions, bool) or not isinstance(sessions, int) or sessions < 1:
        raise HaraInputError(f"--sessions must be a whole number of at least 1. Got {sessions!r} instead.")
    duration_s = minutes * 60.0 / sessions
    for index in range(sessions):
        yield simulate_session(duration_s=duration_s, seed=seed, scenario=scenario, session_index=index)


def simulated_dataset(folder: str | Path, *, minutes: float, sessions: int, seed: int) -> Path:
    """``folder`` holding the sessions of :func:`simulate` as ``session_000.h5``, ...; simulated once.

    A marker file records the parameters and the simulator version; a folder whose marker
    matches is reused as it is, anything else is simulated (again) and overwritten.
    """
    from hara.recording_file import write_recording

    out = Path(folder)
    marker = out / ".hara-simulated"
    stamp = f"minutes={minutes:g} sessions={sessions} seed={seed} simulator={SIMULATOR_VERSION}\n"
    if marker.exists() and marker.read_text(encoding="utf-8") == stamp:
        return out
    out.mkdir(parents=True, exist_ok=True)
    marker.unlink(missing_ok=True)
    paths = [out / f"session_{index:03d}.h5" for index in range(sessions)]
    for stale in set(out.glob("session_*.h5")) - set(paths):  # from an earlier run with more sessions
        stale.unlink()
    for path, recording in zip(paths, simulate(minutes=minutes, sessions=sessions, seed=seed), strict=True):
        write_recording(path, recording, force=True)
    marker.write_text(stamp, encoding="utf-8")
    return out


def simulate_session(
    *, duration_s: float, seed: int, scenario: Scenario | None = None, session_index: int = 0
) -> Recording:
    """Simulate one labeled session.

    Parameters
    ----------
    duration_s : float
        Length of the session, seconds (at least 10).
    seed : int
    scenario : Scenario, optional
        The thesis's lab when None.
    session_index : int
        Picks the actor (they alternate) and, with the seed, the random draws.

    Returns
    -------
    Recording
        Frames at the scenario's frame rate from 0, the raw gaze stream, the labels covering
        the whole session and ``source="simulator"``.

    Raises
    ------
    HaraInputError
        When ``duration_s`` is shorter than 10 s.
    """
    recording, _ = simulate_session_with_truth(
        duration_s=duration_s, seed=seed, scenario=scenario, session_index=session_index
    )
    return recording


def simulate_session_with_truth(
    *, duration_s: float, seed: int, scenario: Scenario | None = None, session_index: int = 0
) -> tuple[Recording, SessionTruth]:
    """Like :func:`simulate_session`, and also the noise-free ground truth."""
    if not duration_s >= 10.0:
        raise HaraInputError(f"A simulated session must last at least 10 s. Got {duration_s!r} s instead.")
    scenario = scenario or Scenario()
    actor = scenario.actors[session_index % len(scenario.actors)]
    generators = [np.random.default_rng((seed, session_index, stage)) for stage in range(4)]
    plan = SessionScript(scenario, actor, generators[_PLAN], duration_s).run()

    rate = scenario.frame_rate_hz
    times = np.arange(int(np.floor(duration_s * rate + 1e-9))) / rate
    base = plan.base.at(times)
    base_pose = base_poses(base)
    object_poses = _render_objects(plan, times, len(scenario.scene.objects))
    body = Body.from_height(actor.height_m)
    hands = {
        side: plan.hands[side].render(times, base_pose, body.rest_hand_in_base(side), object_poses)
        for side in ("L", "R")
    }
    look = look_targets_at_frames(plan.fixations, times, object_poses, base_pose)
    walk_speed = np.hypot(*np.gradient(base[:, :2], axis=0).T) * rate
    skeleton = skeleton_poses(body, base, hands, look, walk_speed=walk_speed, times_s=times, frame_rate_hz=rate)
    joint_names = scenario.scene.skeleton.joints
    joint_poses = np.full((times.size, len(joint_names), 7), np.nan)
    for k, name in enumerate(joint_names):
        if name in skeleton.joint_poses:
            joint_poses[:, k] = skeleton.joint_poses[name]

    gaze_times = gaze_sample_times(duration_s, scenario.gaze, generators[_GAZE])
    gaze = render_gaze(
        plan.fixations,
        times_s=gaze_times,
        frame_times_s=times,
        eyes=skeleton.eyes,
        object_poses=object_poses,
        base_poses=base_pose,
        model=scenario.gaze,
        rng=generators[_GAZE],
    )

    exact = _segments(plan, duration_s)
    labels = _with_annotator_jitter(exact, scenario.annotator_jitter_s, generators[_LABELS])

    noise, rng = scenario.tracking, generators[_TRACKING]
    noisy_objects = with_dropouts(jittered(object_poses, noise.marker_jitter_m, rng), noise, rate, rng)
    noisy_joints = jittered(joint_poses, noise.marker_jitter_m, rng)
    head = scenario.scene.skeleton.index(scenario.scene.skeleton.head)
    if head is not None:
        noisy_joints[:, head] = with_head_glitches(noisy_joints[:, head], noise, rate, rng)

    metadata = {
        "actor": actor.name,
        "actor_height_m": f"{actor.height_m:.2f}",
        "actor_speed": f"{actor.speed:.2f}",
        "seed": str(seed),
        "session_index": str(session_index),
        "scenario": scenario.name,
        "gaze_lead_s": f"{scenario.gaze.lead_s[0]:g}-{scenario.gaze.lead_s[1]:g}",
        "annotator_jitter_s": f"{scenario.annotator_jitter_s:g}",
        "grasps": str(sum(e.kind == "grasp" for e in plan.events)),
        "simulator_version": SIMULATOR_VERSION,
    }
    recording = Recording(
        scene=scenario.scene,
        times_s=times,
        object_poses=noisy_objects,
        joint_poses=noisy_joints,
        gaze=gaze,
        labels=labels,
        source="simulator",
        metadata=metadata,
    )
    truth = SessionTruth(
        object_poses=object_poses,
        joint_poses=joint_poses,
        eyes=skeleton.eyes,
        base=base,
        labels=exact,
        events=tuple(plan.events),
        fixation_starts_s=np.array(plan.fixations.start_s),
    )
    return recording, truth


def _render_objects(plan: Plan, times: FloatArray, count: int) -> FloatArray:
    poses = np.empty((times.size, count, 7))
    for index in range(count):
        if index not in plan.lids:
            poses[:, index] = plan.objects[index].render(times)
    for index, lid in plan.lids.items():
        poses[:, index] = lid.poses(times, poses[:, lid.base_index])
    return poses


def _segments(plan: Plan, duration_s: float) -> Segments:
    vocabulary = LabelVocabulary()
    bounds = [plan.segments[0][0]] + [end for _, end, _ in plan.segments]
    bounds[-1] = duration_s
    labels = [label for _, _, label in plan.segments]
    keep = np.diff(bounds) > 1e-6
    kept_bounds = np.concatenate([[bounds[0]], np.asarray(bounds[1:])[keep]])
    kept_labels = [label for label, k in zip(labels, keep, strict=True) if k]
    return Segments.from_labels(kept_bounds, kept_labels, vocabulary).merged_runs()


def _with_annotator_jitter(segments: Segments, jitter_s: float, rng: np.random.Generator) -> Segments:
    """Segments whose inner boundaries moved by Gaussian noise, never past a neighbour's middle."""
    if jitter_s <= 0 or len(segments) < 2:
        return segments
    bounds = segments.boundaries_s.copy()
    durations = np.diff(bounds)
    room = 0.45 * np.minimum(durations[:-1], durations[1:])
    bounds[1:-1] += np.clip(jitter_s * rng.standard_normal(room.size), -room, room)
    return Segments(bounds, segments.label_ids, segments.vocabulary)
