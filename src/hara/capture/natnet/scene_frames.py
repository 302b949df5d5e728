"""Between a hara scene and NatNet: model definitions for a scene, frames from poses and poses from frames.

What a hara scene looks like to a NatNet client (what the stand-in Motive streams)
---------------------------------------------------------------------------------
- Every scene object is a rigid body with its ``body_id`` and name (parent -1, as Motive sends
  free rigid bodies).
- A joint that a rigid body stands in for (``scene.skeleton.rigid_bodies``) is a rigid body with
  that id, named after the joint.
- The gaze headset (``scene.headset_id``), when the scene has one, is a rigid body named
  :data:`HEADSET_NAME`; a recording holds no headset poses, so it is sent untracked unless
  poses are given.
- The other joints are the bones of one skeleton (id :data:`SKELETON_ID`, name
  :data:`SKELETON_NAME`). Bone ``j + 1`` is joint ``j`` of ``scene.skeleton.joints``. Each bone's
  parent follows Motive's upper-body template (:data:`hara.scene.MOTIVE_UPPER_BODY_BONES`: Hip is
  the root, Ab, Chest, Neck, Head a chain from it, each shoulder hangs off Chest, then upper arm,
  forearm, hand); a joint the template does not name (or whose template parent is not listed
  before it) hangs off the joint listed before it. As in
  Motive, the root's parent is 0 (bone ids start at 1) and a frame's bone ids carry the skeleton
  id in their high 16 bits. Bone offsets are zero: a recording holds no rest pose.

- An object whose scene gives a ``frame_offset`` is sent in its tracked rigid-body frame (the
  recording's box-frame pose times the inverse offset), as Motive would send it; reading a frame
  composes the offset again, so clients see box-frame poses.

An untracked pose (any NaN) is sent with ``tracking_valid`` False and a zero position and
identity orientation; reading a frame, an untracked or absent body gives NaN.

Reading a frame back (:class:`SceneMapping`), a scene object takes the rigid body that Motive's
model definitions give its name, else the one with its ``body_id`` (unless another object claimed
that body by name); a joint takes its stand-in rigid body by id, else the skeleton bone of its
name (a bone name may carry the skeleton's name and an underscore in front, as older Motive
versions write them).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.capture.natnet.descriptions import ModelDefinitions, RigidBodyDescription, SkeletonDescription
from hara.capture.natnet.frames import (
    NO_MARKERS,
    NO_POSITIONS,
    FrameOfData,
    RigidBodyArrays,
    SkeletonData,
    trusted_constructor,
)
from hara.errors import HaraInputError
from hara.recording import Recording
from hara.scene import MOTIVE_UPPER_BODY_BONES, Scene, box_frame_poses, tracked_frame_poses

SKELETON_ID = 1
SKELETON_NAME = "Skeleton"
HEADSET_NAME = "headset"
_UNTRACKED = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # what an untracked body is sent as: origin, identity
_BONE_ID_MASK = 0xFFFF


@dataclass(frozen=True)
class _StreamLayout:
    """Which rows of a frame's rigid bodies and bones come from which scene poses (server side)."""

    body_ids: NDArray[np.int32]  # (R,): objects, then stand-in joints, then the headset
    standin_joints: NDArray[np.intp]  # (S,) joint indices streamed as rigid bodies
    has_headset: bool
    bone_joints: NDArray[np.intp]  # (B,) joint indices streamed as skeleton bones
    bone_ids: NDArray[np.int32]  # (B,) frame ids: skeleton id << 16 | bone id
    scene: Scene | None = None  # set when an object has a frame offset (objects are sent in tracked frames)


def _layout(scene: Scene) -> _StreamLayout:
    joints = scene.skeleton.joints
    standins = {joint: body for joint, body in scene.skeleton.rigid_bodies.items() if joint in joints}
    ids = list(scene.body_ids) + list(standins.values())
    if scene.headset_id is not None:
        ids.append(scene.headset_id)
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise HaraInputError(
            f"The objects, joint stand-ins and headset of scene {scene.name!r} must have distinct rigid-body ids "
            f"to be streamed over NatNet. Got {duplicates} more than once."
        )
    bone_joints = [j for j, joint in enumerate(joints) if joint not in standins]
    return _StreamLayout(
        body_ids=np.asarray(ids, dtype=np.int32),
        standin_joints=np.asarray([joints.index(joint) for joint in standins], dtype=np.intp),
        has_headset=scene.headset_id is not None,
        bone_joints=np.asarray(bone_joints, dtype=np.intp),
        bone_ids=np.asarray([(SKELETON_ID << 16) | (j + 1) for j in bone_joints], dtype=np.int32),
        scene=scene if scene.has_frame_offsets else None,
    )


def joint_parents(joints: tuple[str, ...]) -> tuple[int, ...]:
    """The parent bone id of each joint as one NatNet skeleton's bones (joint ``j`` is bone ``j + 1``).

    Parents follow Motive's upper-body template where it names both joints and the parent is
    listed first (so no order of joints makes a cycle); any other joint hangs off the joint listed
    before it; the first joint (the root) has parent 0.
    """
    template = {child: parent for parent, child in MOTIVE_UPPER_BODY_BONES}
    parents = []
    for j, joint in enumerate(joints):
        parent = template.get(joint)
        if parent is not None and parent in joints[:j]:
            parents.append(joints.index(parent) + 1)
        else:
            parents.append(j)  # the joint before it (bone id j), or 0 for the first
    return tuple(parents)


def model_definitions_for(scene: Scene) -> ModelDefinitions:
    """The NatNet model definitions under which the stand-in Motive streams ``scene`` (see the module docstring).

    Raises
    ------
    HaraInputError
        When two of the scene's objects, joint stand-ins and headset share a rigid-body id.
    """
    layout = _layout(scene)
    joints = scene.skeleton.joints
    names = list(scene.object_names) + [joints[j] for j in layout.standin_joints]
    if layout.has_headset:
        names.append(HEADSET_NAME)
    bodies = [RigidBodyDescription(name, int(i)) for name, i in zip(names, layout.body_ids, strict=True)]
    descriptions: list[RigidBodyDescription | SkeletonDescription] = list(bodies)
    if layout.bone_joints.size:
        parents = joint_parents(joints)
        bones = tuple(
            RigidBodyDescription(
                joints[j], int(j) + 1, parent_id=parents[j] if parents[j] - 1 in layout.bone_joints else 0
            )
            for j in layout.bone_joints
        )
        descriptions.append(SkeletonDescription(SKELETON_NAME, SKELETON_ID, bones))
    return ModelDefinitions(tuple(descriptions))


#: The stand-in makes a frame per frame (up to 1200 a second at 10x): its arrays have their dtypes and
#: shapes by construction, so the checks of the public constructor are skipped.
_new_rigid_body_arrays = trusted_constructor(RigidBodyArrays)


def _rigid_body_arrays(ids: NDArray[np.int32], poses: NDArray[np.float64]) -> RigidBodyArrays:
    valid = np.asarray(np.isfinite(poses).all(axis=1), dtype=np.bool_)
    sent = np.where(valid[:, None], poses, _UNTRACKED).astype(np.float32)
    return _new_rigid_body_arrays(ids, sent[:, :3], sent[:, 3:], np.zeros(len(ids), dtype=np.float32), valid)


def _frame(
    layout: _StreamLayout,
    frame_number: int,
    timestamp_s: float,
    object_poses: NDArray[np.float64],
    joint_poses: NDArray[np.float64],
    headset_pose: NDArray[np.float64] | None,
    params: int = 0,
) -> FrameOfData:
    if layout.scene is not None:
        object_poses = tracked_frame_poses(object_poses, layout.scene)
    parts = [object_poses, joint_poses[layout.standin_joints]]
    if layout.has_headset:
        parts.append(np.full((1, 7), np.nan) if headset_pose is None else headset_pose.reshape(1, 7))
    bodies = _rigid_body_arrays(layout.body_ids, np.concatenate(parts).reshape(-1, 7))
    skeletons: tuple[SkeletonData, ...] = ()
    if layout.bone_joints.size:
        skeletons = (SkeletonData(SKELETON_ID, _rigid_body_arrays(layout.bone_ids, joint_poses[layout.bone_joints])),)
    return FrameOfData(
        frame_number, rigid_bodies=bodies, skeletons=skeletons, timestamp_s=float(timestamp_s), params=params,
        other_markers=NO_POSITIONS, labeled_markers=NO_MARKERS,
    )


def _poses(value: npt.ArrayLike, count: int, what: str) -> NDArray[np.float64]:
    poses = np.asarray(value, dtype=np.float64)
    if poses.shape != (count, 7):
        raise HaraInputError(f"The {what} must have shape ({count}, 7). Got {poses.shape} instead.")
    return poses


def frame_from_poses(
    frame_number: int,
    timestamp_s: float,
    object_poses: npt.ArrayLike,
    joint_poses: npt.ArrayLike,
    scene: Scene,
    *,
    headset_pose: npt.ArrayLike | None = None,
) -> FrameOfData:
    """The NatNet frame that carries one recording frame of ``scene``.

    Parameters
    ----------
    frame_number : int
    timestamp_s : float
        The frame's timestamp, seconds.
    object_poses : array_like, shape (N, 7)
        Per scene object: position (m) and quaternion (x, y, z, w); NaN = untracked.
    joint_poses : array_like, shape (J, 7)
        Per skeleton joint, as ``object_poses``.
    scene : Scene
    headset_pose : array_like, shape (7,), optional
        The gaze headset's pose when the scene has one; untracked when None.

    Returns
    -------
    FrameOfData
        Rigid bodies and the skeleton as :func:`model_definitions_for` defines them, float32.

    Raises
    ------
    HaraInputError
        When a pose array has the wrong shape, or rigid-body ids collide.
    """
    headset = None if headset_pose is None else _poses(np.reshape(headset_pose, (1, -1)), 1, "headset pose")
    return _frame(
        _layout(scene),
        frame_number,
        timestamp_s,
        _poses(object_poses, len(scene.objects), "object poses"),
        _poses(joint_poses, len(scene.skeleton.joints), "joint poses"),
        headset,
    )


class FrameMaker:
    """The NatNet frames of one scene's poses, as :func:`frame_from_poses` makes them, for a stream: the
    layout is worked out once and the poses are not checked (they come from a recording of the scene).

    Raises
    ------
    HaraInputError
        When rigid-body ids collide (see :func:`model_definitions_for`).
    """

    def __init__(self, scene: Scene) -> None:
        self._layout = _layout(scene)

    def frame(self, frame_number: int, timestamp_s: float, object_poses: NDArray[np.float64],
              joint_poses: NDArray[np.float64], headset_pose: NDArray[np.float64] | None = None) -> FrameOfData:
        """The frame of object poses (N, 7), joint poses (J, 7) and the headset's (7,) or None (untracked)."""
        return _frame(self._layout, frame_number, timestamp_s, object_poses, joint_poses, headset_pose)


def _rows(ids: NDArray[np.int32], wanted: NDArray[np.int64]) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """For each wanted id (-1 = none) its row in ``ids`` and whether it is there."""
    if ids.size == 0:
        return np.zeros(wanted.shape, dtype=np.intp), np.zeros(wanted.shape, dtype=bool)
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    at = np.clip(np.searchsorted(sorted_ids, wanted), 0, ids.size - 1)
    return order[at], (sorted_ids[at] == wanted) & (wanted >= 0)


def body_poses(bodies: RigidBodyArrays, ids: npt.ArrayLike) -> NDArray[np.float64]:
    """Poses of the rigid bodies with the given ids, shape (K, 7); NaN where a body is absent or untracked.

    Parameters
    ----------
    bodies : RigidBodyArrays
        A frame's rigid bodies (or, with bone ids, a skeleton's bones).
    ids : array_like of int, shape (K,)
        Streaming ids; a negative id gives NaN.
    """
    wanted = np.asarray(ids, dtype=np.int64).reshape(-1)
    rows, found = _rows(bodies.ids, wanted)
    if len(bodies):
        poses = np.concatenate([bodies.positions, bodies.orientations], axis=1).astype(np.float64)[rows]
        found &= bodies.tracking_valid[rows]
    else:
        poses = np.zeros((wanted.size, 7))
    poses[~found] = np.nan
    return poses


def _bone_name(bone: str, skeleton: str) -> str:
    prefix = skeleton + "_"
    return bone[len(prefix) :] if bone.startswith(prefix) else bone


@dataclass(frozen=True)
class SceneMapping:
    """Which NatNet rigid body and skeleton bone each object and joint of a scene reads (client side).

    Build it once per (scene, model definitions) with :meth:`from_definitions` and read every frame with
    :meth:`poses`.

    Attributes
    ----------
    object_ids : ndarray of int64, shape (N,)
        The rigid-body id each scene object reads, -1 for none.
    joint_body_ids : ndarray of int64, shape (J,)
        The stand-in rigid body each joint reads, -1 for none.
    skeleton_id : int
        The NatNet skeleton the joints read (-1 when the definitions have none with a joint's name).
    joint_bone_ids : ndarray of int64, shape (J,)
        The bone id (low 16 bits) each joint reads, -1 for none.
    scene : Scene or None
        The scene, when an object has a ``frame_offset``: object poses are composed with it
        (tracked * offset), so they come out in box frames.
    """

    object_ids: NDArray[np.int64]
    joint_body_ids: NDArray[np.int64]
    skeleton_id: int
    joint_bone_ids: NDArray[np.int64]
    scene: Scene | None = None

    @classmethod
    def from_definitions(cls, scene: Scene, definitions: ModelDefinitions | None) -> SceneMapping:
        """The mapping of ``scene`` onto a server's model definitions (by id alone when there are none yet)."""
        described = definitions.rigid_bodies if definitions is not None else ()
        by_name = {body.name: body.id for body in described}
        named = {by_name[name] for name in scene.object_names if name in by_name}
        object_ids = [by_name.get(obj.name, -1 if obj.body_id in named else obj.body_id) for obj in scene.objects]
        joints = scene.skeleton.joints
        stand_ins = scene.skeleton.rigid_bodies
        skeleton_id = -1
        bone_ids: dict[str, int] = {}
        for skeleton in definitions.skeletons if definitions is not None else ():
            names = {_bone_name(bone.name, skeleton.name): bone.id for bone in skeleton.bones}
            if any(joint in names for joint in joints):
                skeleton_id, bone_ids = skeleton.id, names
                break
        return cls(
            object_ids=np.asarray(object_ids, dtype=np.int64).reshape(-1),
            joint_body_ids=np.asarray([stand_ins.get(joint, -1) for joint in joints], dtype=np.int64).reshape(-1),
            skeleton_id=skeleton_id,
            joint_bone_ids=np.asarray(
                [-1 if joint in stand_ins else bone_ids.get(joint, -1) for joint in joints], dtype=np.int64
            ).reshape(-1),
            scene=scene if scene.has_frame_offsets else None,
        )

    def poses(self, frame: FrameOfData) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Object poses (N, 7) and joint poses (J, 7) of one frame, float64; NaN where untracked or absent."""
        objects, joints, _ = self.poses_of_frames([frame])
        return objects[0], joints[0]

    def poses_of_frames(
        self, frames: Sequence[FrameOfData], *, headset_id: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Object poses (n, N, 7), joint poses (n, J, 7) and headset poses (n, 7) of ``frames``, float64.

        NaN where untracked or absent (the headset's everywhere when ``headset_id`` is None).
        Frames that carry the same rigid bodies in the same order (Motive sends every frame
        alike until its models change) are read together, as arrays.
        """
        objects = self.object_ids.size
        wanted = np.concatenate([self.object_ids, self.joint_body_ids, [-1 if headset_id is None else headset_id]])
        from_bodies = _poses_by_layout([frame.rigid_bodies for frame in frames], wanted, mask=None)
        joints = from_bodies[:, objects:-1]
        bone_joints = np.flatnonzero(self.joint_bone_ids >= 0)
        if bone_joints.size:
            skeletons = [next((s.bones for s in frame.skeletons if s.id == self.skeleton_id), None) for frame in frames]
            present = np.flatnonzero([bones is not None for bones in skeletons])
            joints[:, bone_joints] = np.nan  # a frame without the skeleton has none of its joints
            if present.size:
                found = _poses_by_layout([skeletons[i] for i in present], self.joint_bone_ids[bone_joints],
                                         mask=_BONE_ID_MASK)
                joints[np.ix_(present, bone_joints)] = found
        object_poses = from_bodies[:, :objects]
        if self.scene is not None:
            object_poses = box_frame_poses(object_poses, self.scene)
        return object_poses, joints, from_bodies[:, -1]


def _poses_by_layout(
    parts: Sequence[RigidBodyArrays | None], wanted: NDArray[np.int64], *, mask: int | None
) -> NDArray[np.float64]:
    """Poses (n, K, 7) of the bodies with the ``wanted`` ids (K,) in each of ``parts``; NaN where absent or untracked.

    ``mask`` keeps only those bits of the ids (a skeleton's bone ids carry the skeleton's id high).
    """
    out = np.full((len(parts), wanted.size, 7), np.nan)
    groups: dict[bytes, list[int]] = {}
    for row, bodies in enumerate(parts):
        if bodies is not None and len(bodies):
            groups.setdefault(bodies.ids.tobytes(), []).append(row)
    for rows in groups.values():
        first = parts[rows[0]]
        assert first is not None
        ids = first.ids if mask is None else first.ids & mask
        at, found = _rows(ids, wanted)
        if not found.any():
            continue
        columns, sources = np.flatnonzero(found), at[found]
        members = [parts[row] for row in rows]
        positions = np.stack([b.positions for b in members if b is not None])[:, sources]
        orientations = np.stack([b.orientations for b in members if b is not None])[:, sources]
        valid = np.stack([b.tracking_valid for b in members if b is not None])[:, sources]
        block = np.concatenate([positions, orientations], axis=2).astype(np.float64)
        block[~valid] = np.nan
        out[np.ix_(np.asarray(rows, dtype=np.intp), columns)] = block
    return out


def poses_from_frame(
    frame: FrameOfData, scene: Scene, definitions: ModelDefinitions | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Object poses (N, 7) and joint poses (J, 7) of ``scene`` in one frame; NaN where untracked.

    A shortcut for ``SceneMapping.from_definitions(scene, definitions).poses(frame)``; a stream
    should build the :class:`SceneMapping` once.
    """
    return SceneMapping.from_definitions(scene, definitions).poses(frame)


class RecordingFeed:
    """A recording as the stand-in Motive streams it: frame numbers from 1, timestamps the recording's times.

    Parameters
    ----------
    recording : Recording
    loop : bool
        Start again after the last frame, for ever: frame numbers keep counting up and each lap's
        timestamps continue from the previous lap's end (``recording.duration_s`` later).
    headset_poses : array_like, shape (T, 7), optional
        Poses of the scene's gaze headset per frame; without them the headset body is sent untracked.

    Raises
    ------
    HaraInputError
        When ``loop`` is asked of an empty recording, ``headset_poses`` has the wrong shape, or
        rigid-body ids collide (see :func:`model_definitions_for`).
    """

    def __init__(self, recording: Recording, *, loop: bool = False, headset_poses: npt.ArrayLike | None = None) -> None:
        if loop and len(recording) == 0:
            raise HaraInputError("A looping NatNet feed needs a recording with at least one frame. Got none.")
        self.recording = recording
        self.loop = loop
        self._layout = _layout(recording.scene)
        self.headset_poses = None if headset_poses is None else _poses(headset_poses, len(recording), "headset poses")
        self.definitions = model_definitions_for(recording.scene)

    @property
    def frame_rate_hz(self) -> float:
        """The recording's frame rate (from its median frame period)."""
        return self.recording.frame_rate_hz

    @property
    def frame_count(self) -> int | None:
        """Frames in the feed; None when it loops for ever."""
        return None if self.loop else len(self.recording)

    def frame_at(self, index: int) -> FrameOfData:
        """The frame at position ``index`` (0-based) of the stream; its frame number is ``index + 1``.

        Raises
        ------
        IndexError
            When a feed that does not loop has no frame ``index``.
        """
        count = len(self.recording)
        if index < 0 or (not self.loop and index >= count):
            raise IndexError(f"The feed has frames 0 to {count - 1}. Got index {index}.")
        lap, row = divmod(index, count)
        timestamp = self.recording.times_s[row] + lap * self.recording.duration_s
        headset = None if self.headset_poses is None else self.headset_poses[row]
        return _frame(
            self._layout,
            index + 1,
            float(timestamp),
            self.recording.object_poses[row],
            self.recording.joint_poses[row],
            headset,
        )

    def __iter__(self) -> Iterator[FrameOfData]:
        index = 0
        while self.loop or index < len(self.recording):
            yield self.frame_at(index)
            index += 1
