"""A simulated session made in chunks, so memory stays flat however long it runs.

:class:`SimulatedSession` plans a session (all of it at once for a known length, as it goes
for an endless one) and renders it in chunks of frames: each :class:`SimChunk` holds the
motion-capture frames of a span, the gaze samples between its first frame and the next
chunk's, and the labels that are final so far. Memory holds a chunk or two and the plan,
never whole-session arrays; an endless session forgets the plan behind it as it goes.

For a session of known length the chunks put together are exactly, bit for bit, the session
that :func:`hara.sim.simulate_session` gives, whatever the chunk length: every random
number comes from the same place of the same stream (see :mod:`hara.sim.streams`). An
endless session draws the same plan (up to the end game of a finite one) but its noise from
other streams, since there is no whole session to draw it for.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import Segments
from hara.recording import GazeStream
from hara.scene import Scene
from hara.sim.actions import Plan
from hara.sim.actor import Body, SkeletonFilters, skeleton_poses
from hara.sim.annotation import LabelTracker
from hara.sim.gaze import FrameWindow, GazeRenderer, look_targets_at_frames
from hara.sim.scenario import ActorSpec, Scenario
from hara.sim.script import SessionScript
from hara.sim.tracking import MotionCaptureNoise
from hara.sim.tracks import base_poses

FloatArray = NDArray[np.float64]

#: Version of the simulator's generative process, stored in each recording's metadata.
SIMULATOR_VERSION = "1"

_PLAN, _GAZE, _TRACKING, _LABELS = range(4)

#: How far (seconds) an endless session plans ahead of the frames it renders.
_PLAN_AHEAD_S = 2.0

#: Frames after a chunk that its gaze samples may need (the nearest frame, interpolation).
_LOOKAHEAD_FRAMES = 2


@dataclass(frozen=True)
class ChunkTruth:
    """What really happened during a chunk (for tests and evaluation).

    Attributes
    ----------
    object_poses : ndarray, shape (T, N, 7)
        Noise-free object poses.
    joint_poses : ndarray, shape (T, J, 7)
        Noise-free joint poses (NaN for joints the simulator does not know).
    eyes : ndarray, shape (T, 3)
        Midpoint between the eyes.
    base : ndarray, shape (T, 3)
        The actor's floor position and heading.
    labels : Segments or None
        The exact segments (before annotator jitter) final so far, from the session's start.
    """

    object_poses: FloatArray
    joint_poses: FloatArray
    eyes: FloatArray
    base: FloatArray
    labels: Segments | None


@dataclass(frozen=True)
class SimChunk:
    """One chunk of a simulated session.

    Attributes
    ----------
    index : int
        0 for the first chunk.
    start_s, end_s : float
        The span: from the chunk's first frame to the next chunk's first frame (the
        session's end for the last chunk).
    times_s : ndarray, shape (T,)
        Frame times, seconds from the session's start.
    object_poses : ndarray, shape (T, N, 7)
    joint_poses : ndarray, shape (T, J, 7)
        As tracked: with noise, dropouts (NaN) and head glitches.
    gaze : GazeStream
        The gaze samples with ``start_s <= t < end_s``.
    labels : Segments or None
        The labels (with annotator jitter) final so far, from the session's start; on the
        last chunk of a session of known length, the labels of the whole session. None while
        no segment is final yet. (The one thing that grows with an endless session: a few
        numbers per segment.)
    truth : ChunkTruth
    """

    index: int
    start_s: float
    end_s: float
    times_s: FloatArray
    object_poses: FloatArray
    joint_poses: FloatArray
    gaze: GazeStream
    labels: Segments | None
    truth: ChunkTruth


@dataclass(frozen=True)
class _Block:
    """Noise-free frames, rendered one chunk ahead of the chunk they belong to."""

    first_frame: int
    times_s: FloatArray
    base: FloatArray
    base_poses: FloatArray
    object_poses: FloatArray
    joint_poses: FloatArray
    eyes: FloatArray


class SimulatedSession:
    """One simulated session, made chunk by chunk (see :meth:`chunks`).

    Parameters
    ----------
    duration_s : float or None
        Length of the session, seconds (at least 10); None for an endless session (a live
        stand-in for the devices).
    seed : int
    scenario : Scenario, optional
        The thesis's lab when None.
    session_index : int
        Picks the actor (they alternate) and, with the seed, the random draws.
    chunk_s : float
        Length of a chunk, seconds (at least one frame).

    Attributes
    ----------
    scenario : Scenario
    scene : Scene
    actor : ActorSpec
    frame_rate_hz : float
    frame_count : int or None
        Frames of the session; None when endless.
    metadata : dict of str to str
        What the recording's metadata holds.

    Raises
    ------
    HaraInputError
        When ``duration_s`` is shorter than 10 s or ``chunk_s`` shorter than one frame.
    """

    def __init__(
        self,
        *,
        duration_s: float | None,
        seed: int,
        scenario: Scenario | None = None,
        session_index: int = 0,
        chunk_s: float = 10.0,
    ) -> None:
        if duration_s is not None and not duration_s >= 10.0:
            raise HaraInputError(f"A simulated session must last at least 10 s. Got {duration_s!r} s instead.")
        self.scenario = scenario or Scenario()
        self.scene: Scene = self.scenario.scene
        rate = self.frame_rate_hz = self.scenario.frame_rate_hz
        if not chunk_s * rate >= 1.0:
            raise HaraInputError(f"chunk_s must be at least one frame ({1.0 / rate:.4g} s). Got {chunk_s!r} instead.")
        self.duration_s = duration_s
        self.chunk_frames = max(1, int(round(chunk_s * rate)))
        self.actor: ActorSpec = self.scenario.actors[session_index % len(self.scenario.actors)]
        generators = [np.random.default_rng((seed, session_index, stage)) for stage in range(4)]
        self._script = SessionScript(
            self.scenario, self.actor, generators[_PLAN], math.inf if duration_s is None else duration_s
        )
        scene, noise = self.scene, self.scenario.tracking
        head = scene.skeleton.index(scene.skeleton.head)
        self.frame_count: int | None
        if duration_s is None:
            self._script.begin()
            self.frame_count = None
            self._gaze = GazeRenderer.endless(self.scenario.gaze, generators[_GAZE], frame_rate_hz=rate)
            self._noise = MotionCaptureNoise.endless(
                noise, generators[_TRACKING], objects=len(scene.objects), head=head, frame_rate_hz=rate
            )
        else:
            self._script.run()
            self.frame_count = int(np.floor(duration_s * rate + 1e-9))
            self._gaze = GazeRenderer.for_session(
                self.scenario.gaze,
                generators[_GAZE],
                duration_s=duration_s,
                frame_count=self.frame_count,
                frame_rate_hz=rate,
            )
            self._noise = MotionCaptureNoise.for_session(
                noise,
                generators[_TRACKING],
                frame_count=self.frame_count,
                objects=len(scene.objects),
                joints=len(scene.skeleton.joints),
                head=head,
                frame_rate_hz=rate,
            )
        self._labels = LabelTracker(self.scenario.annotator_jitter_s, generators[_LABELS])
        self._body = Body.from_height(self.actor.height_m)
        self._filters: SkeletonFilters | None = None
        self._started = False
        self.metadata = {
            "actor": self.actor.name,
            "actor_height_m": f"{self.actor.height_m:.2f}",
            "actor_speed": f"{self.actor.speed:.2f}",
            "seed": str(seed),
            "session_index": str(session_index),
            "scenario": self.scenario.name,
            "gaze_lead_s": f"{self.scenario.gaze.lead_s[0]:g}-{self.scenario.gaze.lead_s[1]:g}",
            "annotator_jitter_s": f"{self.scenario.annotator_jitter_s:g}",
            "simulator_version": SIMULATOR_VERSION,
        }
        if duration_s is not None:
            self.metadata["grasps"] = str(sum(e.kind == "grasp" for e in self.plan.events))
        else:
            self.metadata["duration"] = "endless"

    @property
    def plan(self) -> Plan:
        """The plan: all of it for a session of known length before :meth:`chunks` runs;
        what is still ahead (and a little behind) while it runs."""
        return self._script.plan

    def chunks(self) -> Iterator[SimChunk]:
        """The session's chunks in time order (endless for an endless session); once per session.

        Raises
        ------
        HaraInputError
            When called a second time.
        """
        if self._started:
            raise HaraInputError("A simulated session gives its chunks once; make a new SimulatedSession.")
        self._started = True
        return self._chunks()

    def _chunks(self) -> Iterator[SimChunk]:
        count = self.frame_count
        block, index = self._render_block(0), 0
        while True:
            stop = block.first_frame + block.times_s.size
            following = self._render_block(stop) if count is None or stop < count else None
            yield self._finish(index, block, following)
            if following is None:
                return
            block, index = following, index + 1

    # ----------------------------------------------------------------------------------

    def _render_block(self, first: int) -> _Block:
        """The noise-free frames of the chunk that starts at frame ``first``."""
        rate, count, plan = self.frame_rate_hz, self.frame_count, self.plan
        stop = first + self.chunk_frames if count is None else min(first + self.chunk_frames, count)
        if count is None:
            self._script.extend_to((stop + _LOOKAHEAD_FRAMES) / rate + _PLAN_AHEAD_S)
        times = np.arange(first, stop) / rate
        # One frame on each side, for the walking speed (a central difference).
        padded_from = max(first - 1, 0)
        padded_to = stop + 1 if count is None else min(stop + 1, count)
        padded_base = plan.base.at(np.arange(padded_from, padded_to) / rate)
        inside = slice(first - padded_from, first - padded_from + times.size)
        base = padded_base[inside]
        walk_speed = np.hypot(*np.gradient(padded_base[:, :2], axis=0).T)[inside] * rate
        base_pose = base_poses(base)
        object_poses = _render_objects(plan, times, len(self.scene.objects))
        hands = {
            side: plan.hands[side].render(times, base_pose, self._body.rest_hand_in_base(side), object_poses)
            for side in ("L", "R")
        }
        look = look_targets_at_frames(plan.fixations, times, object_poses, base_pose)
        skeleton = skeleton_poses(
            self._body,
            base,
            hands,
            look,
            walk_speed=walk_speed,
            times_s=times,
            frame_rate_hz=rate,
            filters=self._filters,
        )
        self._filters = skeleton.filters
        joint_names = self.scene.skeleton.joints
        joint_poses = np.full((times.size, len(joint_names), 7), np.nan)
        for k, name in enumerate(joint_names):
            if name in skeleton.joint_poses:
                joint_poses[:, k] = skeleton.joint_poses[name]
        return _Block(first, times, base, base_pose, object_poses, joint_poses, skeleton.eyes)

    def _finish(self, index: int, block: _Block, following: _Block | None) -> SimChunk:
        """The chunk of ``block``: its gaze (which needs the first frames of ``following``),
        its tracking noise and the labels so far."""
        plan = self.plan
        start_s = float(block.times_s[0])
        if following is not None:
            end_s = float(following.times_s[0])
        else:
            assert self.duration_s is not None  # only a session of known length ends
            end_s = self.duration_s
        ahead = following if following is not None else block
        take = _LOOKAHEAD_FRAMES if following is not None else 0
        window = FrameWindow(
            first_frame=block.first_frame,
            times_s=np.concatenate([block.times_s, ahead.times_s[:take]]),
            eyes=np.concatenate([block.eyes, ahead.eyes[:take]]),
            object_poses=np.concatenate([block.object_poses, ahead.object_poses[:take]]),
            base_poses=np.concatenate([block.base_poses, ahead.base_poses[:take]]),
        )
        gaze_times = self._gaze.sample_times(end_s if following is not None else math.inf)
        gaze = self._gaze.render(gaze_times, plan.fixations, window)
        objects, joints = self._noise.apply(block.first_frame, block.object_poses, block.joint_poses)

        done = 0
        while done < len(plan.segments) and plan.segments[done][1] <= end_s:
            done += 1
        if following is None:
            done = len(plan.segments)
        self._labels.add(plan.segments[:done])
        del plan.segments[:done]
        if following is None:
            self._labels.finish(end_s)
        else:
            plan.forget_before(end_s)
            plan.events[:] = [event for event in plan.events if event.time_s >= end_s]
        return SimChunk(
            index=index,
            start_s=start_s,
            end_s=end_s,
            times_s=block.times_s,
            object_poses=objects,
            joint_poses=joints,
            gaze=gaze,
            labels=self._labels.labels(),
            truth=ChunkTruth(block.object_poses, block.joint_poses, block.eyes, block.base, self._labels.exact_labels()),
        )


def simulate_chunks(
    *,
    duration_s: float | None,
    seed: int,
    scenario: Scenario | None = None,
    session_index: int = 0,
    chunk_s: float = 10.0,
) -> Iterator[SimChunk]:
    """The chunks of one simulated session (see :class:`SimulatedSession`).

    Parameters
    ----------
    duration_s : float or None
        Length of the session, seconds (at least 10); None for an endless session.
    seed : int
    scenario : Scenario, optional
        The thesis's lab when None.
    session_index : int
    chunk_s : float
        Length of a chunk, seconds.

    Yields
    ------
    SimChunk

    Raises
    ------
    HaraInputError
        When ``duration_s`` is shorter than 10 s or ``chunk_s`` shorter than one frame.
    """
    return SimulatedSession(
        duration_s=duration_s, seed=seed, scenario=scenario, session_index=session_index, chunk_s=chunk_s
    ).chunks()


def _render_objects(plan: Plan, times: FloatArray, count: int) -> FloatArray:
    poses = np.empty((times.size, count, 7))
    for index in range(count):
        if index not in plan.lids:
            poses[:, index] = plan.objects[index].render(times)
    for index, lid in plan.lids.items():
        poses[:, index] = lid.poses(times, poses[:, lid.base_index])
    return poses
