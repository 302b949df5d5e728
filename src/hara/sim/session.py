"""Simulated sessions: run the script, render every timeline into frames, add tracking noise.

:func:`simulate_session` gives one labeled :class:`hara.recording.Recording`;
:func:`simulate` yields several, with the actors alternating; :func:`write_simulated_session`
writes one to a file chunk by chunk, in memory that does not grow with its length. All of
them put together the chunks of :mod:`hara.sim.chunks`. Everything is deterministic for a
given seed, session index and scenario: each stage draws from its own generator seeded
with ``(seed, session_index, stage)``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.recording import GazeStream, Recording
from hara.sim.actions import SimEvent
from hara.sim.chunks import SIMULATOR_VERSION, SimChunk, SimulatedSession
from hara.sim.scenario import Scenario

FloatArray = NDArray[np.float64]

__all__ = [
    "SIMULATOR_VERSION",
    "SessionTruth",
    "simulate",
    "simulate_session",
    "simulate_session_with_truth",
    "simulated_dataset",
    "write_simulated_session",
]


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
    duration_s = _session_duration_s(minutes, sessions)
    for index in range(sessions):
        yield simulate_session(duration_s=duration_s, seed=seed, scenario=scenario, session_index=index)


def simulated_dataset(folder: str | Path, *, minutes: float, sessions: int, seed: int) -> Path:
    """``folder`` holding the sessions of :func:`simulate` as ``session_000.h5``, ...; simulated once.

    A marker file records the parameters and the simulator version; a folder whose marker
    matches is reused as it is, anything else is simulated (again) and overwritten. Each
    session is written chunk by chunk (see :func:`write_simulated_session`).
    """
    out = Path(folder)
    marker = out / ".hara-simulated"
    stamp = f"minutes={minutes:g} sessions={sessions} seed={seed} simulator={SIMULATOR_VERSION}\n"
    if marker.exists() and marker.read_text(encoding="utf-8") == stamp:
        return out
    duration_s = _session_duration_s(minutes, sessions)
    out.mkdir(parents=True, exist_ok=True)
    marker.unlink(missing_ok=True)
    paths = [out / f"session_{index:03d}.h5" for index in range(sessions)]
    for stale in set(out.glob("session_*.h5")) - set(paths):  # from an earlier run with more sessions
        stale.unlink()
    for index, path in enumerate(paths):
        write_simulated_session(path, duration_s=duration_s, seed=seed, session_index=index, force=True)
    marker.write_text(stamp, encoding="utf-8")
    return out


def write_simulated_session(
    path: str | Path,
    *,
    duration_s: float,
    seed: int,
    scenario: Scenario | None = None,
    session_index: int = 0,
    force: bool = False,
    chunk_s: float = 10.0,
    on_chunk: Callable[[SimChunk], None] | None = None,
) -> int:
    """Simulate one session into a new recording file, chunk by chunk.

    The file holds what :func:`hara.recording_file.write_recording` of
    :func:`simulate_session` would; memory holds a chunk at a time, not the session.

    Parameters
    ----------
    path : path
        The new file.
    duration_s, seed, scenario, session_index
        As for :func:`simulate_session`.
    force : bool
        Overwrite an existing file.
    chunk_s : float
        Seconds simulated and written at a time.
    on_chunk : callable, optional
        Called with each chunk once it is written (progress).

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, its folder is missing, or the session is
        shorter than 10 s. A session that fails half-way leaves no file behind.
    """
    from hara.recording_file import RecordingWriter

    session = SimulatedSession(
        duration_s=duration_s, seed=seed, scenario=scenario, session_index=session_index, chunk_s=chunk_s
    )
    writer = RecordingWriter(
        path,
        session.scene,
        source="simulator",
        start_time_unix=0.0,
        metadata=session.metadata,
        vocabulary=LabelVocabulary(),
        force=force,
    )
    labels: Segments | None = None
    try:
        for chunk in session.chunks():
            writer.append_frames(chunk.times_s, chunk.object_poses, chunk.joint_poses)
            gaze = chunk.gaze
            writer.append_gaze(gaze.times_s, gaze.origins, gaze.far_points, gaze.confidence)
            labels = chunk.labels
            if on_chunk is not None:
                on_chunk(chunk)
    except BaseException:
        writer.close()
        Path(path).unlink(missing_ok=True)
        raise
    writer.close(labels)
    return writer.frames_written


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
        the whole session and ``source="simulator"``: the chunks of
        :func:`hara.sim.chunks.simulate_chunks` put together.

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
    session = SimulatedSession(duration_s=duration_s, seed=seed, scenario=scenario, session_index=session_index)
    events = tuple(session.plan.events)
    fixation_starts = np.array(session.plan.fixations.start_s)
    chunks = list(session.chunks())
    labels, exact = chunks[-1].labels, chunks[-1].truth.labels
    assert labels is not None and exact is not None
    gaze = GazeStream(
        times_s=np.concatenate([c.gaze.times_s for c in chunks]),
        origins=np.concatenate([c.gaze.origins for c in chunks]),
        far_points=np.concatenate([c.gaze.far_points for c in chunks]),
        confidence=np.concatenate([c.gaze.confidence for c in chunks]),
    )
    recording = Recording(
        scene=session.scene,
        times_s=np.concatenate([c.times_s for c in chunks]),
        object_poses=np.concatenate([c.object_poses for c in chunks]),
        joint_poses=np.concatenate([c.joint_poses for c in chunks]),
        gaze=gaze,
        labels=labels,
        source="simulator",
        metadata=session.metadata,
    )
    truth = SessionTruth(
        object_poses=np.concatenate([c.truth.object_poses for c in chunks]),
        joint_poses=np.concatenate([c.truth.joint_poses for c in chunks]),
        eyes=np.concatenate([c.truth.eyes for c in chunks]),
        base=np.concatenate([c.truth.base for c in chunks]),
        labels=exact,
        events=events,
        fixation_starts_s=fixation_starts,
    )
    return recording, truth


def _session_duration_s(minutes: float, sessions: int) -> float:
    if not minutes > 0:
        raise HaraInputError(f"--minutes must be a positive number. Got {minutes!r} instead.")
    if isinstance(sessions, bool) or not isinstance(sessions, int) or sessions < 1:
        raise HaraInputError(f"--sessions must be a whole number of at least 1. Got {sessions!r} instead.")
    return minutes * 60.0 / sessions
