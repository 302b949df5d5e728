"""The current state an anticipation starts from: poses now and 250 ms ago, held objects, lids.

Thesis 5.1: only movable and openable objects are candidates; for each hand the nearest
movable and the nearest openable object within 20 cm are candidate objects, and without any
candidate the person is about to reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara import geometry
from hara.errors import HaraInputError
from hara.features.frames import frame_indices_at
from hara.recording import Recording
from hara.scene import Scene

FloatArray = NDArray[np.float64]

#: A movable or openable object this close to a hand (box surface to joint) is a candidate, metres.
HOLD_DISTANCE_M = 0.2
#: How far back the recent motion that the Bezier curves continue is measured, seconds.
MOTION_LOOKBACK_S = 0.25


@dataclass(frozen=True)
class Candidate:
    """An object a hand holds or touches, so that activities on it are possible next.

    Attributes
    ----------
    object_index : int
        On the scene's object axis.
    hand : int
        The nearest hand, on the skeleton's joint axis.
    distance_m : float
        From the hand joint to the object's box.
    """

    object_index: int
    hand: int
    distance_m: float


@dataclass(frozen=True)
class SceneState:
    """Poses at the anticipation time and shortly before, from a recording or live window.

    Attributes
    ----------
    scene : Scene
    time_s : float
        The anticipation time (the frame at or before it is "now").
    objects, joints : ndarray, shape (N, 7) and (J, 7)
        Poses now; NaN rows are untracked.
    objects_before, joints_before : ndarray, shape (N, 7) and (J, 7)
        Poses :data:`MOTION_LOOKBACK_S` earlier (the current ones where that frame is missing).
    hands : tuple of int
        Joint indices of the tracked hands (left first).
    head : int or None
        Joint index of the head.
    """

    scene: Scene
    time_s: float
    objects: FloatArray
    joints: FloatArray
    objects_before: FloatArray
    joints_before: FloatArray
    hands: tuple[int, ...]
    head: int | None

    def hand_distances(self) -> FloatArray:
        """Distance from each hand (rows, :attr:`hands` order) to each object's box, shape (H, N); NaN untracked."""
        if not self.hands:
            return np.zeros((0, len(self.scene.objects)))
        points = self.joints[list(self.hands), :3][:, None, :]
        return geometry.point_box_distances(points, self.objects[None], self.scene.sizes[None])

    def candidates(self, *, hold_distance_m: float = HOLD_DISTANCE_M) -> tuple[Candidate, ...]:
        """For each hand its nearest movable and nearest openable object within ``hold_distance_m``.

        An object near both hands is listed once, with the nearer hand.
        """
        distances = self.hand_distances()
        found: dict[int, Candidate] = {}
        for prop in ("movable", "openable"):
            indices = np.array(self.scene.with_properties(prop), dtype=np.int64)
            if indices.size == 0:
                continue
            for row, hand in enumerate(self.hands):
                row_d = distances[row, indices]
                if not np.isfinite(row_d).any():
                    continue
                best = int(np.nanargmin(row_d))
                d = float(row_d[best])
                obj = int(indices[best])
                if d <= hold_distance_m and (obj not in found or d < found[obj].distance_m):
                    found[obj] = Candidate(obj, hand, d)
        return tuple(sorted(found.values(), key=lambda c: c.object_index))


def scene_state(recording: Recording, time_s: float, *, lookback_s: float = MOTION_LOOKBACK_S) -> SceneState:
    """The state of ``recording`` at ``time_s``.

    Raises
    ------
    HaraInputError
        When no frame lies at or before ``time_s``.
    """
    now, before = frame_indices_at(recording.times_s, [time_s, time_s - lookback_s])
    if now < 0:
        raise HaraInputError(f"The recording has no frame at or before {time_s:.3f} s to anticipate from.")
    objects, joints = recording.object_poses[now], recording.joint_poses[now]
    if before < 0:
        before = now
    objects_before = np.where(np.isfinite(recording.object_poses[before]), recording.object_poses[before], objects)
    joints_before = np.where(np.isfinite(recording.joint_poses[before]), recording.joint_poses[before], joints)
    skeleton = recording.scene.skeleton
    hands = tuple(i for i in (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand))
                  if i is not None and np.isfinite(joints[i]).all())
    return SceneState(scene=recording.scene, time_s=float(time_s), objects=objects.copy(), joints=joints.copy(),
                      objects_before=objects_before, joints_before=joints_before, hands=hands,
                      head=skeleton.index(skeleton.head))


def lid_angle(state: SceneState, lid: int) -> float:
    """The hinge angle of an openable lid relative to its base, radians (0 closed, positive open).

    The lid's rotation in its base's frame, about the hinge axis of the scene's lid entry;
    NaN when the lid or its base is untracked or the lid has no base in the scene.
    """
    obj = state.scene.objects[lid]
    if obj.lid is None:
        return float("nan")
    base = state.scene.index(obj.lid.base)
    relative = geometry.compose_quaternions(geometry.invert_quaternions(state.objects[base, 3:]), state.objects[lid, 3:])
    axis = np.asarray(obj.lid.hinge_axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    angle = 2.0 * np.arctan2(float(relative[:3] @ axis), float(relative[3]))
    return float(np.pi - np.mod(np.pi - angle, 2.0 * np.pi))
