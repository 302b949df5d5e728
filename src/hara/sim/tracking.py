"""Motion-capture realism (thesis A.1): marker jitter, rigid-body dropouts, head glitches.

Pure functions over arrays, vectorized over frames; :class:`MotionCaptureNoise` holds one
session's noise and adds it to the frames piece by piece: for a session of known length with
exactly the numbers that the whole session drawn at once would (see :mod:`hara.sim.streams`),
for an endless one from a stream per kind of draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara.geometry import axis_angle_quaternions, compose_quaternions
from hara.sim.actor import head_glitch_rotation
from hara.sim.scenario import TrackingNoise
from hara.sim.streams import forked, normals, skip

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Typical spread of a rigid body's markers; sets the orientation noise that matches the jitter.
MARKER_SPREAD_M = 0.05


def jittered_with(
    poses: FloatArray, jitter_m: float, position_noise: FloatArray, rotation_noise: FloatArray
) -> FloatArray:
    """Poses (T, K, 7) with position noise and the matching orientation noise.

    Parameters
    ----------
    poses : ndarray, shape (T, K, 7)
    jitter_m : float
        Standard deviation of the position noise per axis, metres (positive).
    position_noise, rotation_noise : ndarray, shape (T, K, 3)
        Standard normal draws.
    """
    out = poses.copy()
    out[..., :3] += jitter_m * position_noise
    rotation_vector = (jitter_m / MARKER_SPREAD_M) * rotation_noise
    angle = np.linalg.norm(rotation_vector, axis=-1)
    axis = rotation_vector / np.maximum(angle, 1e-12)[..., None]
    out[..., 3:] = compose_quaternions(axis_angle_quaternions(axis, angle), poses[..., 3:])
    return out


@dataclass(frozen=True)
class Runs:
    """Runs of frames ``[start, end)``, sorted by start.

    Attributes
    ----------
    starts, ends : ndarray of int, shape (R,)
    """

    starts: IntArray
    ends: IntArray

    @classmethod
    def none(cls) -> Runs:
        return cls(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    def mask(self, first_frame: int, count: int) -> NDArray[np.bool_]:
        """Frames ``first_frame`` ... ``first_frame + count - 1`` inside a run, shape (count,)."""
        marks = np.zeros(count + 1, dtype=np.int64)
        np.add.at(marks, np.clip(self.starts - first_frame, 0, count), 1)
        np.add.at(marks, np.clip(self.ends - first_frame, 0, count), -1)
        return np.cumsum(marks[:-1]) > 0

    def merged(self) -> Runs:
        """The maximal runs of the frames inside any run (overlapping or touching runs join)."""
        if self.starts.size == 0:
            return self
        order = np.argsort(self.starts, kind="stable")
        starts, ends = self.starts[order], np.maximum.accumulate(self.ends[order])
        new = np.concatenate([[True], starts[1:] > ends[:-1]])
        last = np.concatenate([np.nonzero(new)[0][1:] - 1, [starts.size - 1]])
        return Runs(starts[new], ends[last])

    def joined(self, other: Runs) -> Runs:
        return Runs(np.concatenate([self.starts, other.starts]), np.concatenate([self.ends, other.ends]))

    def after(self, frame: int) -> Runs:
        """The runs that end after ``frame``."""
        keep = self.ends > frame
        return Runs(self.starts[keep], self.ends[keep])


def draw_runs(
    first_frame: int,
    count_frames: int,
    *,
    rate_per_min: float,
    mean_s: float,
    frame_rate_hz: float,
    rng: np.random.Generator,
    clip: bool = True,
) -> Runs:
    """Runs with Poisson onsets over ``count_frames`` frames and gamma lengths.

    With ``clip`` the runs end by the last of the frames; without, they may go on past it.
    """
    minutes = count_frames / frame_rate_hz / 60.0
    count = rng.poisson(rate_per_min * minutes) if rate_per_min > 0 else 0
    if count == 0:
        return Runs.none()
    starts = first_frame + rng.integers(0, count_frames, count)
    lengths = np.maximum(1, np.rint(rng.gamma(2.0, mean_s / 2.0, count) * frame_rate_hz).astype(np.int64))
    ends = np.minimum(starts + lengths, first_frame + count_frames) if clip else starts + lengths
    return Runs(starts, ends)


def random_runs(
    count_frames: int, *, rate_per_min: float, mean_s: float, frame_rate_hz: float, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """Frames inside runs with Poisson onsets and gamma lengths, shape (count_frames,)."""
    runs = draw_runs(0, count_frames, rate_per_min=rate_per_min, mean_s=mean_s, frame_rate_hz=frame_rate_hz, rng=rng)
    return runs.mask(0, count_frames)


@dataclass
class _Glitches:
    """Head glitches: maximal runs of frames, each with its wrong rotation (R, 4)."""

    runs: Runs
    rotations: FloatArray


class MotionCaptureNoise:
    """Adds one session's tracking noise to its frames, piece by piece (see :meth:`apply`).

    Use :meth:`for_session` or :meth:`endless`.
    """

    def __init__(
        self,
        noise: TrackingNoise,
        *,
        frame_rate_hz: float,
        head: int | None,
        streams: dict[str, np.random.Generator],
        dropouts: list[Runs],
        glitches: _Glitches,
        event_rng: np.random.Generator | None,
    ) -> None:
        self.noise = noise
        self.frame_rate_hz = frame_rate_hz
        self.head = head
        self._streams = streams
        self._dropouts = dropouts
        self._glitches = glitches
        self._event_rng = event_rng

    @classmethod
    def for_session(
        cls,
        noise: TrackingNoise,
        rng: np.random.Generator,
        *,
        frame_count: int,
        objects: int,
        joints: int,
        head: int | None,
        frame_rate_hz: float,
    ) -> MotionCaptureNoise:
        """The noise of a session of ``frame_count`` frames, drawing what the session drawn at once would.

        The order: object jitter (positions, then rotations), the dropouts of each object,
        joint jitter, the head glitches and their rotations.
        """
        streams: dict[str, np.random.Generator] = {}
        jitter = noise.marker_jitter_m > 0
        if jitter:
            for name in ("object_positions", "object_rotations"):
                streams[name] = forked(rng)
                skip(rng, normals, frame_count * objects * 3)
        dropouts = [
            draw_runs(
                0,
                frame_count,
                rate_per_min=noise.dropouts_per_min,
                mean_s=noise.dropout_mean_s,
                frame_rate_hz=frame_rate_hz,
                rng=rng,
            )
            for _ in range(objects)
        ]
        if jitter:
            for name in ("joint_positions", "joint_rotations"):
                streams[name] = forked(rng)
                skip(rng, normals, frame_count * joints * 3)
        glitches = _Glitches(Runs.none(), np.zeros((0, 4)))
        if head is not None:
            runs = draw_runs(
                0,
                frame_count,
                rate_per_min=noise.head_glitches_per_min,
                mean_s=noise.head_glitch_mean_s,
                frame_rate_hz=frame_rate_hz,
                rng=rng,
            ).merged()
            if runs.starts.size:
                glitches = _Glitches(runs, head_glitch_rotation(rng, runs.starts.size))
        return cls(
            noise,
            frame_rate_hz=frame_rate_hz,
            head=head,
            streams=streams,
            dropouts=dropouts,
            glitches=glitches,
            event_rng=None,
        )

    @classmethod
    def endless(
        cls, noise: TrackingNoise, rng: np.random.Generator, *, objects: int, head: int | None, frame_rate_hz: float
    ) -> MotionCaptureNoise:
        """The noise of an endless session; each kind of draw has a stream spawned from ``rng``."""
        names = ("object_positions", "object_rotations", "joint_positions", "joint_rotations")
        *jitter, events = rng.spawn(len(names) + 1)
        streams = dict(zip(names, jitter, strict=True)) if noise.marker_jitter_m > 0 else {}
        return cls(
            noise,
            frame_rate_hz=frame_rate_hz,
            head=head,
            streams=streams,
            dropouts=[Runs.none() for _ in range(objects)],
            glitches=_Glitches(Runs.none(), np.zeros((0, 4))),
            event_rng=events,
        )

    def apply(self, first_frame: int, object_poses: FloatArray, joint_poses: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Noisy copies of the next frames of the session.

        Parameters
        ----------
        first_frame : int
            Index of the first of the frames in the session; the frames follow the previous call's.
        object_poses : ndarray, shape (T, N, 7)
        joint_poses : ndarray, shape (T, J, 7)
            Noise-free poses.

        Returns
        -------
        object_poses, joint_poses : ndarray
            Jittered; objects NaN where dropped out, the head's orientation wrong in glitches.
        """
        count = object_poses.shape[0]
        if self._event_rng is not None:
            self._draw_events(first_frame, count)
        jitter = self.noise.marker_jitter_m
        if not self._streams:
            objects, joints = object_poses.copy(), joint_poses.copy()
        else:
            shape = object_poses.shape[:-1] + (3,)
            objects = jittered_with(
                object_poses,
                jitter,
                self._streams["object_positions"].standard_normal(shape),
                self._streams["object_rotations"].standard_normal(shape),
            )
            shape = joint_poses.shape[:-1] + (3,)
            joints = jittered_with(
                joint_poses,
                jitter,
                self._streams["joint_positions"].standard_normal(shape),
                self._streams["joint_rotations"].standard_normal(shape),
            )
        for body, runs in enumerate(self._dropouts):
            objects[runs.mask(first_frame, count), body] = np.nan
        if self.head is not None and self._glitches.runs.starts.size:
            glitched = self._glitches.runs.mask(first_frame, count)
            if glitched.any():
                frames = first_frame + np.nonzero(glitched)[0]
                run = np.searchsorted(self._glitches.runs.starts, frames, side="right") - 1
                head = joints[:, self.head]
                head[glitched, 3:] = compose_quaternions(head[glitched, 3:], self._glitches.rotations[run])
        self._forget_before(first_frame + count)
        return objects, joints

    def _draw_events(self, first_frame: int, count: int) -> None:
        assert self._event_rng is not None
        rng, noise = self._event_rng, self.noise
        rate = self.frame_rate_hz
        self._dropouts = [
            runs.joined(
                draw_runs(
                    first_frame,
                    count,
                    rate_per_min=noise.dropouts_per_min,
                    mean_s=noise.dropout_mean_s,
                    frame_rate_hz=rate,
                    rng=rng,
                    clip=False,
                )
            )
            for runs in self._dropouts
        ]
        if self.head is None:
            return
        new = draw_runs(
            first_frame,
            count,
            rate_per_min=noise.head_glitches_per_min,
            mean_s=noise.head_glitch_mean_s,
            frame_rate_hz=rate,
            rng=rng,
            clip=False,
        )
        # A glitch that starts inside one still going on joins it and keeps its rotation.
        old = self._glitches.runs
        runs = old.joined(new).merged()
        kept = np.isin(runs.starts, old.starts)
        rotations = np.empty((runs.starts.size, 4))
        rotations[kept] = self._glitches.rotations[np.searchsorted(old.starts, runs.starts[kept])]
        rotations[~kept] = head_glitch_rotation(rng, int((~kept).sum()))
        self._glitches = _Glitches(runs, rotations)

    def _forget_before(self, frame: int) -> None:
        self._dropouts = [runs.after(frame) for runs in self._dropouts]
        keep = self._glitches.runs.ends > frame
        self._glitches = _Glitches(self._glitches.runs.after(frame), self._glitches.rotations[keep])
