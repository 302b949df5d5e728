"""Propose each object's frame offset (tracked rigid-body frame -> box frame) from a recording.

Motive puts a rigid body's frame wherever its markers put it: a bottle's local y may point
up, its pivot may sit at its neck. Features assume local z is the top and the box is centred
on the pivot. :func:`fit_frame_offsets` looks at the frames where an object is tracked and
still and proposes the correction:

- the up axis: the local axis (and sign) most aligned with world +z on average over the still
  frames; the correction turns it onto local +z (the smallest such turn, about x or y);
- the centre: where the object rests on a plane object (its footprint under the object), the
  lowest point of its box should touch the plane's top; the median gap is taken off along the
  up axis.

An object without still frames, or resting on no plane of the scene, keeps what it had and
the proposal says so; so does an object whose box as given already rests on a plane although
its local z is not up (a scrubber on its side), and a lid (its frame is its hinge's).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara.geometry import (
    axis_angle_quaternions,
    compose_poses,
    inverse_transform_points,
    matrices_from_quaternions,
    rest_height,
    rotate_vectors,
)
from hara.recording import Recording
from hara.scene import IDENTITY_POSE, Scene

#: An object moving slower than this (m/s) in a tracked frame counts as still.
STILL_SPEED_M_S = 0.03

#: The span over which that speed is measured, seconds.
STILL_WINDOW_S = 0.1

#: A box whose lowest point lies within this of a plane's top rests on it as given, metres.
REST_TOLERANCE_M = 0.01

#: Fewest still frames that make a proposal.
MIN_STILL_FRAMES = 5

_AXES = ("x", "y", "z")

# Per (axis index, sign): the axis and angle (deg) of the turn that carries local +z onto it.
_TURNS: dict[tuple[int, int], tuple[tuple[float, float, float], float]] = {
    (2, 1): ((1.0, 0.0, 0.0), 0.0),
    (2, -1): ((1.0, 0.0, 0.0), 180.0),
    (1, 1): ((1.0, 0.0, 0.0), -90.0),
    (1, -1): ((1.0, 0.0, 0.0), 90.0),
    (0, 1): ((0.0, 1.0, 0.0), 90.0),
    (0, -1): ((0.0, 1.0, 0.0), -90.0),
}


@dataclass(frozen=True)
class OffsetProposal:
    """The correction proposed for one object.

    Attributes
    ----------
    name : str
    correction : ndarray, shape (7,)
        The new box frame in the recording's current box frame (position m, quaternion x y z w);
        identity when nothing is proposed.
    still_frames : int
        Frames where the object was tracked and still.
    up_axis : str
        The current local axis found up, "+z", "-y", ...; "" without still frames.
    up_fraction : float
        Share of the still frames whose most upward local axis is ``up_axis``.
    centre_shift_m : float or None
        How far below the pivot (along the up axis) the box centre lies; None when the object
        rests on no plane.
    plane : str
        The plane object it rests on ("" for none).
    kept : bool
        Its box as given rests on the plane (within :data:`REST_TOLERANCE_M`), so it is left
        unchanged: upright (a smaller shift is tracking noise), or lying on its side (its up
        axis is not local +z).
    lid : bool
        A lid (its frame is its hinge's; it rests closed or hinged open): not fitted.
    """

    name: str
    correction: NDArray[np.float64]
    still_frames: int
    up_axis: str = ""
    up_fraction: float = 0.0
    centre_shift_m: float | None = None
    plane: str = ""
    kept: bool = False
    lid: bool = False

    @property
    def changed(self) -> bool:
        return not np.allclose(self.correction, IDENTITY_POSE, atol=1e-9)

    def describe(self) -> str:
        """One line: "bottle: local -y is up (rotate 90 deg about x); centre 3.1 cm below the pivot"."""
        if self.lid:
            return f"{self.name}: a lid (resting closed or hinged open says nothing of its frame): not fitted, unchanged."
        if self.still_frames < MIN_STILL_FRAMES:
            return (f"{self.name}: unchanged; tracked and still (< {100 * STILL_SPEED_M_S:g} cm/s) in "
                    f"{self.still_frames} frames, fewer than {MIN_STILL_FRAMES}.")
        if self.kept and self.up_axis == "+z":
            shift = 100 * (self.centre_shift_m or 0.0)
            return (f"{self.name}: local +z is up and its box as given rests on {self.plane} ({shift:+.1f} cm, within "
                    f"{100 * REST_TOLERANCE_M:g} cm): unchanged.")
        if self.kept:
            return (f"{self.name}: local {self.up_axis} is up, but its box as given rests on {self.plane} "
                    f"(within {100 * REST_TOLERANCE_M:g} cm): lying on its side, unchanged.")
        index, sign = _AXES.index(self.up_axis[1]), 1 if self.up_axis[0] == "+" else -1
        axis, angle = _TURNS[(index, sign)]
        turn = "unchanged" if angle == 0 else f"rotate {angle:g} deg about {_AXES[int(np.argmax(axis))]}"
        up = f"local {self.up_axis} is up ({turn}; {100 * self.up_fraction:.0f} % of {self.still_frames} still frames)"
        if self.centre_shift_m is None:
            return f"{self.name}: {up}; rests on no plane object, centre unchanged."
        shift = self.centre_shift_m
        where = "below" if shift >= 0 else "above"
        return f"{self.name}: {up}; centre {100 * abs(shift):.1f} cm {where} the pivot (resting on {self.plane})."


def still_frames(
    recording: Recording, *, speed_m_s: float = STILL_SPEED_M_S, window_s: float = STILL_WINDOW_S
) -> NDArray[np.bool_]:
    """Per frame and object, whether it is tracked and moves slower than ``speed_m_s``, shape (T, N).

    The speed is the displacement over ``window_s`` (to the frame that far ahead, and from the
    frame that far back, both slow), so that tracking noise of a frame does not read as motion.
    """
    poses = recording.object_poses
    tracked = np.isfinite(poses).all(axis=-1)
    count = poses.shape[0]
    if count < 2:
        return np.zeros(tracked.shape, dtype=bool)
    times = recording.times_s
    span = max(1, min(count - 1, int(round(window_s / float(np.median(np.diff(times)))))))
    speed = np.linalg.norm(poses[span:, :, :3] - poses[:-span, :, :3], axis=-1) / (times[span:] - times[:-span])[:, None]
    with np.errstate(invalid="ignore"):
        slow = speed < speed_m_s  # NaN (untracked at either end) is not slow
    ahead = np.zeros(tracked.shape, dtype=bool)
    behind = np.zeros(tracked.shape, dtype=bool)
    ahead[:-span], behind[span:] = slow, slow
    ahead[-span:], behind[:span] = behind[-span:], ahead[:span]  # the ends have one side only
    return ahead & behind & tracked


def _turn_quaternion(index: int, sign: int) -> NDArray[np.float64]:
    axis, angle = _TURNS[(index, sign)]
    return axis_angle_quaternions(np.asarray(axis), np.radians(angle))


def _rest_gap(
    scene: Scene, turned: NDArray[np.float64], own: NDArray[np.float64], obj: int, frames: NDArray[np.intp]
) -> tuple[float, str] | None:
    """Median height of the object's lowest box point above the top of the plane it rests on.

    ``turned`` (T, N, 7): every object's poses with its up axis turned onto local z, so that a
    plane's extent is measured in its corrected frame; ``own`` (S, 7): the object's poses in
    the ``frames`` to test. The plane it rests on in a frame: of the plane objects under the
    object's centre whose top lies below that centre, the highest. The plane named is the one
    it rests on in most of those frames; None when it rests on none in MIN_STILL_FRAMES frames.
    """
    size = np.asarray(scene.objects[obj].size)
    position = own[:, :3]
    lowest = position[:, 2] - rest_height(own[:, 3:], size)
    planes = [plane for plane in scene.with_properties("plane") if plane != obj]
    tops = np.full((len(planes), frames.size), -np.inf)
    for row, plane in enumerate(planes):
        plane_poses = turned[frames, plane]
        ok = np.isfinite(plane_poses).all(axis=-1)
        if not ok.any():
            continue
        local = inverse_transform_points(plane_poses[ok], position[ok])
        half = 0.5 * np.asarray(scene.objects[plane].size)
        top = plane_poses[ok, 2] + rest_height(plane_poses[ok, 3:], half * 2)
        under = (np.abs(local[:, 0]) <= half[0]) & (np.abs(local[:, 1]) <= half[1]) & (top < position[ok, 2])
        tops[row, np.flatnonzero(ok)[under]] = top[under]
    if not planes:
        return None
    resting = np.isfinite(tops.max(axis=0))
    if resting.sum() < MIN_STILL_FRAMES:
        return None
    chosen = np.argmax(tops[:, resting], axis=0)
    gap = float(np.median(lowest[resting] - tops[chosen, np.flatnonzero(resting)]))
    return gap, scene.objects[planes[int(np.bincount(chosen).argmax())]].name


def _up_axis(q: NDArray[np.float64]) -> tuple[int, int, float]:
    """The local axis index and sign most aligned with world +z over orientations ``q`` (S, 4), and the
    share of them whose most upward axis it is."""
    world_z_of_axes = matrices_from_quaternions(q)[:, 2, :]  # (S, 3): world z of local x, y, z
    mean = world_z_of_axes.mean(axis=0)
    index = int(np.argmax(np.abs(mean)))
    sign = 1 if mean[index] >= 0 else -1
    per_frame = np.argmax(np.abs(world_z_of_axes), axis=1)
    agree = (per_frame == index) & (np.sign(world_z_of_axes[np.arange(q.shape[0]), per_frame]) == sign)
    return index, sign, float(agree.mean())


def fit_frame_offsets(recording: Recording, *, speed_m_s: float = STILL_SPEED_M_S) -> list[OffsetProposal]:
    """One :class:`OffsetProposal` per scene object, in scene order.

    First every object's up axis (from its still frames), then each centre against the planes
    as turned by their own proposals.
    """
    still = still_frames(recording, speed_m_s=speed_m_s)
    names = recording.scene.object_names
    ups: dict[int, tuple[int, int, float]] = {}
    rotations = np.tile(np.asarray(IDENTITY_POSE), (len(names), 1))
    for obj in range(len(names)):
        frames = np.flatnonzero(still[:, obj])
        if frames.size >= MIN_STILL_FRAMES and recording.scene.objects[obj].lid is None:
            ups[obj] = _up_axis(recording.object_poses[frames, obj, 3:])
            rotations[obj, 3:] = _turn_quaternion(*ups[obj][:2])
    turned = compose_poses(recording.object_poses, np.broadcast_to(rotations, recording.object_poses.shape))
    proposals = []
    for obj, name in enumerate(names):
        frames = np.flatnonzero(still[:, obj])
        if obj not in ups:
            lid = recording.scene.objects[obj].lid is not None
            proposals.append(OffsetProposal(name, np.asarray(IDENTITY_POSE), int(frames.size), lid=lid))
            continue
        index, sign, agree = ups[obj]
        rest = _rest_gap(recording.scene, turned, turned[frames, obj], obj, frames)
        correction = rotations[obj].copy()
        if (index, sign) != (2, 1):
            as_given = _rest_gap(recording.scene, turned, recording.object_poses[frames, obj], obj, frames)
            if as_given is not None and abs(as_given[0]) <= REST_TOLERANCE_M:
                # its box as given already lies on the plane (a scrubber on its side): keep the frame
                proposals.append(OffsetProposal(name, np.asarray(IDENTITY_POSE), int(frames.size),
                                                f"{'+' if sign > 0 else '-'}{_AXES[index]}", agree, as_given[0],
                                                as_given[1], kept=True))
                continue
        if (index, sign) == (2, 1) and rest is not None and abs(rest[0]) <= REST_TOLERANCE_M:
            # upright and resting on the plane as given: a shift this small is tracking noise
            proposals.append(OffsetProposal(name, np.asarray(IDENTITY_POSE), int(frames.size), "+z", agree, rest[0],
                                            rest[1], kept=True))
            continue
        if rest is not None:
            correction[:3] = rotate_vectors(correction[3:], np.array([0.0, 0.0, -rest[0]]))
        proposals.append(OffsetProposal(
            name, correction, int(frames.size), f"{'+' if sign > 0 else '-'}{_AXES[index]}", agree,
            None if rest is None else rest[0], "" if rest is None else rest[1],
        ))
    return proposals


def fitted_scene(scene: Scene, proposals: list[OffsetProposal]) -> Scene:
    """The scene with each object's offset followed by its correction (``offset * correction``)."""
    objects = []
    for obj, proposal in zip(scene.objects, proposals, strict=True):
        offset = compose_poses(np.asarray(obj.frame_offset), proposal.correction)
        offset[3:] /= np.linalg.norm(offset[3:])
        values = tuple(float(v) for v in offset)
        objects.append(dataclasses.replace(obj, frame_offset=(values[0], values[1], values[2], values[3], values[4],
                                                              values[5], values[6])))
    return scene.replace_objects(objects)


def corrected_recording(recording: Recording, proposals: list[OffsetProposal]) -> Recording:
    """The recording as if imported with the fitted scene: box poses times each correction."""
    corrections = np.stack([p.correction for p in proposals])
    poses = compose_poses(recording.object_poses, np.broadcast_to(corrections, recording.object_poses.shape))
    return dataclasses.replace(recording, scene=fitted_scene(recording.scene, proposals), object_poses=poses)


def most_still_time(recording: Recording) -> float:
    """The time of the frame where the most objects are still (the first such frame)."""
    still = still_frames(recording)
    return float(recording.times_s[int(np.argmax(still.sum(axis=1)))]) if len(recording) else 0.0
