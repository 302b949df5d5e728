"""Timelines of the simulated lab: pieces of motion planned by the script, rendered per frame.

The script plans the session as pieces (a transport of an object, a tilt, scrubbing strokes,
a hand movement, a hand holding an object, a walk of the actor's base, a fixation of the
gaze). Each piece is a small immutable record that computes its poses for an array of
times, so rendering is vectorized over the frames of each piece. A track is the ordered list
of one body's pieces: between pieces, an object keeps its last pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hara.geometry import axis_angle_quaternions, compose_poses
from hara.sim.motion import arc_poses, keyframe_profile, progress, tilt_about_pivot, wrap_angle

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------------------
# The actor's base: floor position and heading


@dataclass
class BasePath:
    """Keyframes of the actor's floor position (x, y) and heading (yaw, radians).

    Between keyframes the base moves with a minimum-jerk profile; equal neighbours hold.
    """

    key_times_s: list[float]
    key_values: list[FloatArray]

    @classmethod
    def standing(cls, x: float, y: float, yaw: float) -> BasePath:
        return cls([0.0], [np.array([x, y, yaw])])

    @property
    def latest(self) -> FloatArray:
        """The base at the last keyframe, shape (3,)."""
        return self.key_values[-1]

    def walk(self, start_s: float, end_s: float, x: float, y: float, yaw: float) -> None:
        """Walk from the latest keyframe (held until ``start_s``) to (x, y, yaw) at ``end_s``."""
        last = self.key_values[-1]
        if start_s > self.key_times_s[-1]:
            self.key_times_s.append(start_s)
            self.key_values.append(last.copy())
        yaw_unwrapped = last[2] + float(wrap_angle(yaw - last[2]))
        self.key_times_s.append(end_s)
        self.key_values.append(np.array([x, y, yaw_unwrapped]))

    def at(self, times_s: FloatArray) -> FloatArray:
        """Base (x, y, yaw) at the given times, shape (T, 3)."""
        return keyframe_profile(times_s, np.array(self.key_times_s), np.array(self.key_values))

    def forget_before(self, time_s: float) -> None:
        """Drop keyframes that no time from ``time_s`` on needs; :meth:`at` stays the same there."""
        drop = _keyframes_before(self.key_times_s, time_s)
        del self.key_times_s[:drop], self.key_values[:drop]

    def poses_at(self, times_s: FloatArray) -> FloatArray:
        """Base frames on the floor as poses, shape (T, 7)."""
        return base_poses(self.at(times_s))


def _keyframes_before(key_times_s: list[float], time_s: float) -> int:
    """How many leading keyframes :func:`keyframe_profile` never uses from ``time_s`` on.

    A keyframe goes when the next one is at or before ``time_s``; two always stay, so that
    the profile interpolates between the same two keyframes as with the whole list.
    """
    drop = 0
    while len(key_times_s) - drop >= 3 and key_times_s[drop + 1] <= time_s:
        drop += 1
    return drop


def base_poses(base: FloatArray) -> FloatArray:
    """Poses (T, 7) of base states (T, 3): position on the floor, rotation about z."""
    half = 0.5 * base[:, 2]
    zero = np.zeros_like(half)
    return np.stack([base[:, 0], base[:, 1], zero, zero, zero, np.sin(half), np.cos(half)], axis=-1)


# --------------------------------------------------------------------------------------
# Object pieces


@dataclass(frozen=True)
class Transport:
    """An object carried along a lifted straight path with a minimum-jerk profile."""

    start_s: float
    end_s: float
    start: FloatArray
    end: FloatArray
    lift_m: float

    def poses(self, times_s: FloatArray) -> FloatArray:
        return arc_poses(progress(times_s, self.start_s, self.end_s), self.start, self.end, self.lift_m)

    @property
    def end_pose(self) -> FloatArray:
        return self.end


@dataclass(frozen=True)
class Tilt:
    """An object rotated about a horizontal world axis through a fixed pivot (pouring, drinking).

    The angle follows minimum-jerk moves between keyframes; ``upright`` is the pose at angle 0.
    """

    start_s: float
    end_s: float
    upright: FloatArray
    pivot: FloatArray
    axis: FloatArray
    key_times_s: FloatArray
    key_angles: FloatArray

    def poses(self, times_s: FloatArray) -> FloatArray:
        angles = keyframe_profile(times_s, self.key_times_s, self.key_angles)
        return tilt_about_pivot(self.upright, self.pivot, self.axis, angles)

    @property
    def end_pose(self) -> FloatArray:
        return self.poses(np.array([self.end_s]))[0]


@dataclass(frozen=True)
class Strokes:
    """Scrubbing: the scrubber's tip moves back and forth about a centre, orientation fixed.

    The stroke amplitude ramps up and down over ``ramp_s`` at both ends, so the tip starts
    and ends at the centre.
    """

    start_s: float
    end_s: float
    tip_centre: FloatArray
    stroke_axis: FloatArray
    sway_axis: FloatArray
    amplitude_m: float
    sway_m: float
    frequency_hz: float
    orientation: FloatArray
    tip_local: FloatArray
    ramp_s: float = 0.3

    def poses(self, times_s: FloatArray) -> FloatArray:
        from hara.geometry import rotate_vectors

        elapsed = times_s - self.start_s
        ramp = np.clip(np.minimum(elapsed, self.end_s - times_s) / self.ramp_s, 0.0, 1.0)
        phase = 2.0 * np.pi * self.frequency_hz * elapsed
        tip = (
            self.tip_centre
            + (self.amplitude_m * ramp * np.sin(phase))[:, None] * self.stroke_axis
            + (self.sway_m * ramp * np.sin(0.31 * phase))[:, None] * self.sway_axis
        )
        centre = tip - rotate_vectors(self.orientation, self.tip_local)
        return np.concatenate([centre, np.broadcast_to(self.orientation, (times_s.size, 4))], axis=-1)

    @property
    def end_pose(self) -> FloatArray:
        return self.poses(np.array([self.end_s]))[0]


ObjectPiece = Transport | Tilt | Strokes


@dataclass
class ObjectTrack:
    """One object's pieces in time order; between pieces it rests at the last pose."""

    initial: FloatArray
    pieces: list[ObjectPiece] = field(default_factory=list)

    def add(self, piece: ObjectPiece) -> None:
        self.pieces.append(piece)

    def pose_at(self, time_s: float) -> FloatArray:
        """The pose at one time, shape (7,)."""
        for piece in reversed(self.pieces):
            if piece.start_s <= time_s:
                if time_s < piece.end_s:
                    return piece.poses(np.array([time_s]))[0]
                return piece.end_pose
        return self.initial

    def render(self, times_s: FloatArray) -> FloatArray:
        """Poses at every frame time, shape (T, 7)."""
        out = np.empty((times_s.size, 7))
        cursor, resting = 0, self.initial
        for piece in self.pieces:
            i0 = int(np.searchsorted(times_s, piece.start_s))
            if i0 == times_s.size:
                break  # this piece and the later ones start after the last frame
            i1 = int(np.searchsorted(times_s, piece.end_s))
            out[cursor:i0] = resting
            if i1 > i0:
                out[i0:i1] = piece.poses(times_s[i0:i1])
            cursor, resting = max(i1, cursor), piece.end_pose
        out[cursor:] = resting
        return out

    def forget_before(self, time_s: float) -> None:
        """Drop the pieces that end by ``time_s``; poses from ``time_s`` on stay the same."""
        drop = 0
        while drop < len(self.pieces) and self.pieces[drop].end_s <= time_s:
            drop += 1
        if drop:
            self.initial = self.pieces[drop - 1].end_pose
            del self.pieces[:drop]


# --------------------------------------------------------------------------------------
# Lids: a hinge angle relative to the base they close


@dataclass
class LidTrack:
    """A lid's hinge angle over time; its pose follows its base object.

    Attributes
    ----------
    base_index : int
        The object the lid closes (it sits on that object's top when closed).
    closed_in_base : ndarray, shape (7,)
        The closed lid's pose in the base's frame.
    hinge_axis, hinge_point : ndarray, shape (3,)
        In the lid's frame.
    key_times_s, key_angles : list of float
        Hinge angle keyframes (radians, 0 = closed).
    """

    base_index: int
    closed_in_base: FloatArray
    hinge_axis: FloatArray
    hinge_point: FloatArray
    key_times_s: list[float]
    key_angles: list[float]

    @property
    def angle(self) -> float:
        """The latest planned hinge angle, radians."""
        return self.key_angles[-1]

    def turn(self, start_s: float, end_s: float, angle: float) -> None:
        if start_s > self.key_times_s[-1]:
            self.key_times_s.append(start_s)
            self.key_angles.append(self.key_angles[-1])
        self.key_times_s.append(end_s)
        self.key_angles.append(angle)

    def angles_at(self, times_s: FloatArray) -> FloatArray:
        return keyframe_profile(times_s, np.array(self.key_times_s), np.array(self.key_angles))

    def forget_before(self, time_s: float) -> None:
        """Drop keyframes that no time from ``time_s`` on needs."""
        drop = _keyframes_before(self.key_times_s, time_s)
        del self.key_times_s[:drop], self.key_angles[:drop]

    def lid_in_base(self, angles: FloatArray) -> FloatArray:
        """The lid's pose in its base's frame for hinge angles (T,), shape (T, 7)."""
        from hara.geometry import rotate_vectors

        rotation = axis_angle_quaternions(np.broadcast_to(self.hinge_axis, angles.shape + (3,)), angles)
        offset = self.hinge_point - rotate_vectors(rotation, self.hinge_point)
        hinged = np.concatenate([offset, rotation], axis=-1)
        return compose_poses(self.closed_in_base, hinged)

    def poses(self, times_s: FloatArray, base_poses_: FloatArray) -> FloatArray:
        """Lid poses given its base's poses at the same times, shape (T, 7)."""
        return compose_poses(base_poses_, self.lid_in_base(self.angles_at(times_s)))


# --------------------------------------------------------------------------------------
# Hands


@dataclass(frozen=True)
class HandRest:
    """The hand hangs at its rest place beside the hip, moving with the body."""

    start_s: float


@dataclass(frozen=True)
class HandMove:
    """A hand movement with a minimum-jerk profile along a lifted path.

    With ``in_body`` the start and end poses are in the actor's base frame (a retraction that
    moves with the body); otherwise in the world. After ``end_s`` the hand holds the end pose.
    """

    start_s: float
    end_s: float
    start: FloatArray
    end: FloatArray
    lift_m: float
    in_body: bool = False


@dataclass(frozen=True)
class HandHold:
    """The hand stays still at a world pose (it has just let go of an object)."""

    start_s: float
    pose: FloatArray


@dataclass(frozen=True)
class HandAttached:
    """The hand holds an object: its pose is the object's pose times a fixed offset."""

    start_s: float
    object_index: int
    hand_in_object: FloatArray


HandPiece = HandRest | HandMove | HandHold | HandAttached


class PoseSource(Protocol):
    """What a hand track needs to know about the rest of the scene."""

    def base_poses_at(self, times_s: FloatArray) -> FloatArray: ...

    def rest_hand_in_base(self, side: str) -> FloatArray: ...

    def object_pose_at(self, index: int, time_s: float) -> FloatArray: ...


@dataclass
class HandTrack:
    """One hand's pieces; each lasts until the next one starts."""

    side: str
    pieces: list[HandPiece] = field(default_factory=lambda: [HandRest(0.0)])

    def add(self, piece: HandPiece) -> None:
        # A later plan replaces what an earlier one left open after its start.
        while self.pieces and self.pieces[-1].start_s > piece.start_s:
            self.pieces.pop()
        self.pieces.append(piece)

    @property
    def current(self) -> HandPiece:
        return self.pieces[-1]

    def pose_at(self, time_s: float, source: PoseSource) -> FloatArray:
        """The hand's pose at one time during planning, shape (7,)."""
        piece = self.pieces[0]
        for candidate in reversed(self.pieces):
            if candidate.start_s <= time_s:
                piece = candidate
                break
        times = np.array([time_s])
        held = None
        if isinstance(piece, HandAttached):
            held = source.object_pose_at(piece.object_index, time_s)[None]
        base = source.base_poses_at(times)
        return _hand_piece_poses(piece, times, base, source.rest_hand_in_base(self.side), held)[0]

    def render(
        self, times_s: FloatArray, base_poses_: FloatArray, rest_in_base: FloatArray, object_poses: FloatArray
    ) -> FloatArray:
        """Hand poses at every frame, shape (T, 7).

        Parameters
        ----------
        times_s : ndarray, shape (T,)
        base_poses_ : ndarray, shape (T, 7)
        rest_in_base : ndarray, shape (7,)
            The hand's rest pose in the base frame.
        object_poses : ndarray, shape (T, N, 7)
        """
        out = np.empty((times_s.size, 7))
        count = times_s.size
        for k, piece in enumerate(self.pieces):
            i0 = int(np.searchsorted(times_s, piece.start_s))
            if i0 == count:
                break  # this piece and the later ones start after the last frame
            i1 = int(np.searchsorted(times_s, self.pieces[k + 1].start_s)) if k + 1 < len(self.pieces) else count
            if i1 <= i0:
                continue
            held = object_poses[i0:i1, piece.object_index] if isinstance(piece, HandAttached) else None
            out[i0:i1] = _hand_piece_poses(piece, times_s[i0:i1], base_poses_[i0:i1], rest_in_base, held)
        return out

    def forget_before(self, time_s: float) -> None:
        """Drop the pieces that the next one replaced by ``time_s``; poses from then on stay the same."""
        drop = 0
        while drop + 1 < len(self.pieces) and self.pieces[drop + 1].start_s <= time_s:
            drop += 1
        del self.pieces[:drop]


def _hand_piece_poses(
    piece: HandPiece, times_s: FloatArray, base: FloatArray, rest_in_base: FloatArray, held: FloatArray | None
) -> FloatArray:
    if isinstance(piece, HandRest):
        return compose_poses(base, rest_in_base)
    if isinstance(piece, HandHold):
        return np.broadcast_to(piece.pose, (times_s.size, 7)).copy()
    if isinstance(piece, HandMove):
        poses = arc_poses(progress(times_s, piece.start_s, piece.end_s), piece.start, piece.end, piece.lift_m)
        return compose_poses(base, poses) if piece.in_body else poses
    assert held is not None
    return compose_poses(held, piece.hand_in_object)


# --------------------------------------------------------------------------------------
# Gaze fixations

#: Anchor codes of a fixation target besides an object index.
WORLD_ANCHOR = -1
BODY_ANCHOR = -2


@dataclass
class Fixations:
    """Where the actor looks: fixation start times and targets.

    A target is a point in an object's frame (anchor = object index), in the world
    (``WORLD_ANCHOR``) or in the actor's base frame (``BODY_ANCHOR``). A fixation lasts
    until the next one starts; the gaze saccades to it at its start time.

    Fixations are numbered from the session's first; ``first_index`` is the number of the
    first one still held (see :meth:`forget_before`).
    """

    start_s: list[float] = field(default_factory=list)
    anchors: list[int] = field(default_factory=list)
    points: list[tuple[float, float, float]] = field(default_factory=list)
    first_index: int = 0

    def look(self, time_s: float, anchor: int, point: FloatArray) -> None:
        """Fixate ``point`` from ``time_s`` on, replacing fixations planned after it."""
        while self.start_s and self.start_s[-1] >= time_s:
            self.start_s.pop()
            self.anchors.pop()
            self.points.pop()
        self.start_s.append(float(time_s))
        self.anchors.append(int(anchor))
        self.points.append((float(point[0]), float(point[1]), float(point[2])))

    def targets(
        self,
        times_s: FloatArray,
        frame_index: NDArray[np.int64],
        object_poses: FloatArray,
        base_poses_: FloatArray,
        *,
        previous: bool = False,
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """World target points of the fixation active at each time (or the one before it).

        Parameters
        ----------
        times_s : ndarray, shape (G,)
        frame_index : ndarray of int, shape (G,)
            The motion-capture frame nearest each time, for object and body anchors.
        object_poses : ndarray, shape (T, N, 7)
        base_poses_ : ndarray, shape (T, 7)
        previous : bool
            Give the target of the fixation before the active one (for saccades).

        Returns
        -------
        points : ndarray, shape (G, 3)
        fixation : ndarray of int, shape (G,)
            Number of the fixation whose target was taken (counted from the session's first).
        """
        from hara.geometry import transform_points

        starts = np.array(self.start_s)
        held = np.searchsorted(starts, times_s, side="right") - 1 - int(previous)
        fixation = np.clip(held + self.first_index, 0, self.first_index + starts.size - 1) - self.first_index
        anchors = np.array(self.anchors)[fixation]
        local = np.array(self.points)[fixation]
        points = local.copy()
        on_object = anchors >= 0
        if on_object.any():
            poses = object_poses[frame_index[on_object], anchors[on_object]]
            points[on_object] = transform_points(poses, local[on_object])
        on_body = anchors == BODY_ANCHOR
        if on_body.any():
            points[on_body] = transform_points(base_poses_[frame_index[on_body]], local[on_body])
        return points, (fixation + self.first_index).astype(np.int64)

    def start_times_s(self, fixation: NDArray[np.int64]) -> FloatArray:
        """Start times of fixations by number (as :meth:`targets` gives them), shape like ``fixation``."""
        return np.asarray(self.start_s)[fixation - self.first_index]

    def forget_before(self, time_s: float) -> None:
        """Drop fixations that no time from ``time_s`` on needs, also as the previous one."""
        drop = 0
        while drop + 2 < len(self.start_s) and self.start_s[drop + 2] <= time_s:
            drop += 1
        del self.start_s[:drop], self.anchors[:drop], self.points[:drop]
        self.first_index += drop
