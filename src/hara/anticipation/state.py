"""The current state an anticipation starts from: poses now and 250 ms ago, held objects, lids.

Thesis 5.1: only movable and openable objects are candidates; for each hand the nearest
movable and the nearest openable object within 20 cm are candidate objects, and without any
candidate the person is about to reach.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from hara import geometry
from hara.anticipation import sampler_kernels
from hara.errors import HaraInputError
from hara.features.frames import frame_indices_at
from hara.jit import compiled_or_reference
from hara.recording import Recording
from hara.scene import Scene

FloatArray = NDArray[np.float64]
Constants = TypeVar("Constants")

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

        An object near both hands is listed once, with the nearer hand. The distances come from
        a compiled kernel (:meth:`reference_candidates` where kernels are off or do not compile).
        """
        return compiled_or_reference("scene candidates", lambda: self._compiled_candidates(hold_distance_m),
                                     lambda: self.reference_candidates(hold_distance_m=hold_distance_m))

    def _compiled_candidates(self, hold_distance_m: float) -> tuple[Candidate, ...]:
        if not self.hands:
            return ()
        sizes, has_property = scene_constants(self.scene, _candidate_constants)
        index, distance = sampler_kernels.nearest_objects(self.joints, np.array(self.hands, dtype=np.int64),
                                                          self.objects, sizes, has_property)
        found: dict[int, Candidate] = {}
        for objects, distances in zip(index.tolist(), distance.tolist(), strict=True):
            for obj, d, hand in zip(objects, distances, self.hands, strict=True):
                if obj >= 0 and d <= hold_distance_m and (obj not in found or d < found[obj].distance_m):
                    found[obj] = Candidate(obj, hand, d)
        return tuple(sorted(found.values(), key=lambda c: c.object_index))

    def reference_candidates(self, *, hold_distance_m: float = HOLD_DISTANCE_M) -> tuple[Candidate, ...]:
        """:meth:`candidates` in NumPy, from :meth:`hand_distances` (the reference of the compiled path)."""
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


_SCENE_CONSTANTS: dict[tuple[int, Any], tuple[weakref.ref[Scene], Any]] = {}


def scene_constants(scene: Scene, build: Callable[[Scene], Constants]) -> Constants:
    """``build(scene)``, computed once per scene object (a scene is immutable) and kept while it lives."""
    key = (id(scene), build)
    entry = _SCENE_CONSTANTS.get(key)
    if entry is not None and entry[0]() is scene:
        out: Constants = entry[1]
        return out
    value = build(scene)

    def forget(_: object) -> None:
        _SCENE_CONSTANTS.pop(key, None)

    _SCENE_CONSTANTS[key] = (weakref.ref(scene, forget), value)
    return value


def _candidate_constants(scene: Scene) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The sizes (N, 3) and which objects are movable (row 0) and openable (row 1), (2, N)."""
    has_property = np.array([[prop in obj.properties for obj in scene.objects] for prop in ("movable", "openable")],
                            dtype=np.bool_).reshape(2, len(scene.objects))
    return np.ascontiguousarray(scene.sizes), has_property


def scene_state(recording: Recording, time_s: float, *, lookback_s: float = MOTION_LOOKBACK_S) -> SceneState:
    """The state of ``recording`` at ``time_s``.

    The poses are gathered by a compiled kernel (:func:`reference_scene_state` where kernels are
    off or do not compile).

    Raises
    ------
    HaraInputError
        When no frame lies at or before ``time_s``.
    """
    now, before = frame_indices_at(recording.times_s, [time_s, time_s - lookback_s]).tolist()
    if now < 0:
        raise HaraInputError(f"The recording has no frame at or before {time_s:.3f} s to anticipate from.")

    def compiled() -> SceneState:
        hands, head = scene_constants(recording.scene, _skeleton_joints)
        objects, joints, objects_before, joints_before, tracked = sampler_kernels.state_poses(
            recording.object_poses, recording.joint_poses, now, before if before >= 0 else now, hands)
        return SceneState(scene=recording.scene, time_s=float(time_s), objects=objects, joints=joints,
                          objects_before=objects_before, joints_before=joints_before,
                          hands=tuple(hand for hand, ok in zip(hands.tolist(), tracked.tolist(), strict=True) if ok),
                          head=head)

    return compiled_or_reference("scene state", compiled,
                                 lambda: reference_scene_state(recording, time_s, lookback_s=lookback_s))


def _skeleton_joints(scene: Scene) -> tuple[NDArray[np.int64], int | None]:
    """The joint indices of the hands (left first; those the skeleton tracks) and of the head."""
    skeleton = scene.skeleton
    hands = [i for i in (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand)) if i is not None]
    return np.array(hands, dtype=np.int64), skeleton.index(skeleton.head)


def reference_scene_state(recording: Recording, time_s: float, *,
                          lookback_s: float = MOTION_LOOKBACK_S) -> SceneState:
    """:func:`scene_state` in NumPy (the reference of the compiled path)."""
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
