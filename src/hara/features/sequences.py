"""Raw inputs of the neural models: 11 time steps 100 ms apart (thesis 4.2, DESIGN.md 6).

For a sample time ``t`` the steps are ``t - 1.0 s, t - 0.9 s, ..., t``, each reading the
frame at or before it. Per step:

* each object: its pose (position 3, quaternion ``x y z w`` 4, as recorded) and its
  0/1 properties (8): 15 values;
* each skeleton joint: its pose (7) and a one-hot joint id (J): ``7 + J`` values;
* gaze: the ray origin (3) and far point (3): 6 values.

Missing data (an untracked object or joint, invalid gaze, a step before the recording)
is 0 with False in the validity mask beside it; properties and joint ids stay, they are
known. Arrays are float32, the precision the networks use.

The simple LSTM reads the concatenation of everything per step
(:meth:`SequenceInputs.simple`); the structural LSTM reads item groups
(:meth:`SequenceInputs.structural`): objects, joints, gaze, and the pairs object-object
(unordered, ``i < j``), object-joint and joint-joint, where the joints in pairs are the
head and the hands (those the features use; absent ones are left out). A pair item is the
concatenation of its two items' vectors, so one shared LSTM sees both poses and both
identities. Call it per batch of sample times: the pair groups are large.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.features.frames import check_sample_times, frame_indices_at, gaze_at_frames, take_frames
from hara.recording import Recording
from hara.scene import PROPERTIES

Float32Array = NDArray[np.float32]
BoolArray = NDArray[np.bool_]

#: Steps per sequence and their spacing (seconds): 11 steps cover the last second.
SEQUENCE_STEPS = 11
SEQUENCE_STEP_S = 0.1
#: Skeleton roles whose joints form the object-joint and joint-joint pairs.
PAIR_JOINT_ROLES: tuple[str, ...] = ("head", "left_hand", "right_hand")
POSE_COLUMNS: tuple[str, ...] = ("x", "y", "z", "qx", "qy", "qz", "qw")


@dataclass(frozen=True)
class ItemGroup:
    """Items of one type for one shared LSTM of the structural model.

    Attributes
    ----------
    values : ndarray of float32, shape (S, T, K, D)
        Per sample, step and item, the item's vector; 0 where missing.
    valid : ndarray of bool, shape (S, T, K)
        Whether the item was observed at that step (both items, for a pair).
    names : tuple of str
        The K items, e.g. ``"cup"``, ``"cup|bowl"``, ``"cup|RHand"``.
    """

    values: Float32Array
    valid: BoolArray
    names: tuple[str, ...]


@dataclass(frozen=True)
class StructuralInputs:
    """The structural LSTM's item groups (each an :class:`ItemGroup`).

    Attributes
    ----------
    objects : ItemGroup
        (S, T, N, 15)
    joints : ItemGroup
        (S, T, J, 7 + J)
    gaze : ItemGroup
        (S, T, 1, 6): one item.
    object_object : ItemGroup
        (S, T, N (N - 1) / 2, 30): unordered pairs ``i < j`` in scene order.
    object_joint : ItemGroup
        (S, T, N * P, 15 + 7 + J) for the P pair joints (head, left hand, right hand).
    joint_joint : ItemGroup
        (S, T, P (P - 1) / 2, 2 (7 + J)).
    """

    objects: ItemGroup
    joints: ItemGroup
    gaze: ItemGroup
    object_object: ItemGroup
    object_joint: ItemGroup
    joint_joint: ItemGroup


@dataclass(frozen=True)
class SimpleInputs:
    """The simple LSTM's input: one vector per step.

    Attributes
    ----------
    values : ndarray of float32, shape (S, T, D)
        ``D = 15 N + (7 + J) J + 6``: all objects, all joints, gaze; 0 where missing.
    valid : ndarray of bool, shape (S, T, D)
        False for the pose values of an unobserved item (properties and ids stay valid).
    columns : tuple of str
        The D column names, e.g. ``cup.qx``, ``cup.props.movable``, ``RHand.id.RHand``,
        ``gaze.point.z``.
    """

    values: Float32Array
    valid: BoolArray
    columns: tuple[str, ...]


@dataclass(frozen=True)
class SequenceInputs:
    """Per-step raw inputs at sample times.

    Attributes
    ----------
    times_s : ndarray, shape (S,)
        The sample times (the last step), seconds.
    step_times_s : ndarray, shape (S, T)
        The step times, oldest first.
    objects : ndarray of float32, shape (S, T, N, 15)
        Pose (7) and properties (8) per object.
    objects_valid : ndarray of bool, shape (S, T, N)
    joints : ndarray of float32, shape (S, T, J, 7 + J)
        Pose (7) and one-hot joint id (J) per joint.
    joints_valid : ndarray of bool, shape (S, T, J)
    gaze : ndarray of float32, shape (S, T, 6)
        Gaze origin (3) and far point (3).
    gaze_valid : ndarray of bool, shape (S, T)
    object_names, joint_names : tuple of str
    pair_joints : tuple of int
        Indices (on the joint axis) of the joints used in pairs.
    """

    times_s: NDArray[np.float64]
    step_times_s: NDArray[np.float64]
    objects: Float32Array
    objects_valid: BoolArray
    joints: Float32Array
    joints_valid: BoolArray
    gaze: Float32Array
    gaze_valid: BoolArray
    object_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    pair_joints: tuple[int, ...]

    #: Fields whose first axis is the sample axis.
    ROW_FIELDS: ClassVar[tuple[str, ...]] = ("times_s", "step_times_s", "objects", "objects_valid", "joints",
                                             "joints_valid", "gaze", "gaze_valid")

    def __len__(self) -> int:
        return int(self.times_s.size)

    def take(self, rows: npt.ArrayLike) -> SequenceInputs:
        """The samples ``rows`` (an integer index array or a boolean mask)."""
        index = np.asarray(rows)
        taken: dict[str, Any] = {name: getattr(self, name)[index] for name in self.ROW_FIELDS}
        return dataclasses.replace(self, **taken)

    @classmethod
    def concat(cls, parts: Sequence[SequenceInputs]) -> SequenceInputs:
        """The samples of several parts of one scene, one after the other.

        Raises
        ------
        HaraInputError
            When ``parts`` is empty, or the parts differ in objects, joints or steps.
        """
        if not parts:
            raise HaraInputError("Cannot concatenate an empty list of sequence inputs.")
        first = parts[0]
        for part in parts[1:]:
            if (part.object_names, part.joint_names, part.pair_joints) != (
                    first.object_names, first.joint_names, first.pair_joints):
                raise HaraInputError(f"Sequence inputs of the objects {list(part.object_names)} and joints "
                                     f"{list(part.joint_names)} cannot follow those of {list(first.object_names)} "
                                     f"and {list(first.joint_names)}.")
            if part.step_times_s.shape[1:] != first.step_times_s.shape[1:]:
                raise HaraInputError(f"Sequences of {part.step_times_s.shape[1]} steps cannot follow sequences of "
                                     f"{first.step_times_s.shape[1]}.")
        rows: dict[str, Any] = {name: np.concatenate([getattr(p, name) for p in parts]) for name in cls.ROW_FIELDS}
        return dataclasses.replace(first, **rows)

    def simple(self) -> SimpleInputs:
        """All items of a step concatenated: the simple LSTM's input."""
        samples, steps = self.gaze_valid.shape
        pose = len(POSE_COLUMNS)
        object_valid = np.concatenate([
            np.broadcast_to(self.objects_valid[..., None], self.objects_valid.shape + (pose,)),
            np.ones(self.objects_valid.shape + (self.objects.shape[-1] - pose,), dtype=bool),
        ], axis=-1)
        joint_valid = np.concatenate([
            np.broadcast_to(self.joints_valid[..., None], self.joints_valid.shape + (pose,)),
            np.ones(self.joints_valid.shape + (self.joints.shape[-1] - pose,), dtype=bool),
        ], axis=-1)
        values = np.concatenate([
            self.objects.reshape(samples, steps, -1),
            self.joints.reshape(samples, steps, -1),
            self.gaze,
        ], axis=-1)
        valid = np.concatenate([
            object_valid.reshape(samples, steps, -1),
            joint_valid.reshape(samples, steps, -1),
            np.broadcast_to(self.gaze_valid[..., None], self.gaze.shape),
        ], axis=-1)
        columns = [f"{name}.{c}" for name in self.object_names
                   for c in (*POSE_COLUMNS, *(f"props.{p}" for p in PROPERTIES))]
        columns += [f"{name}.{c}" for name in self.joint_names
                    for c in (*POSE_COLUMNS, *(f"id.{j}" for j in self.joint_names))]
        columns += [f"gaze.{part}.{axis}" for part in ("origin", "point") for axis in "xyz"]
        return SimpleInputs(values=values, valid=valid, columns=tuple(columns))

    def structural(self) -> StructuralInputs:
        """The structural LSTM's item groups."""
        objects = ItemGroup(self.objects, self.objects_valid, self.object_names)
        joints = ItemGroup(self.joints, self.joints_valid, self.joint_names)
        gaze = ItemGroup(self.gaze[:, :, None, :], self.gaze_valid[:, :, None], ("gaze",))
        count = len(self.object_names)
        first, second = np.triu_indices(count, k=1)
        object_object = _pairs(objects, first, objects, second)
        pair_joints = np.array(self.pair_joints, dtype=np.int64)
        obj_index = np.repeat(np.arange(count), pair_joints.size)
        joint_index = np.tile(pair_joints, count)
        object_joint = _pairs(objects, obj_index, joints, joint_index)
        a, b = np.triu_indices(pair_joints.size, k=1)
        joint_joint = _pairs(joints, pair_joints[a], joints, pair_joints[b])
        return StructuralInputs(objects, joints, gaze, object_object, object_joint, joint_joint)


def _pairs(group_a: ItemGroup, index_a: NDArray[np.int64], group_b: ItemGroup, index_b: NDArray[np.int64]) -> ItemGroup:
    values = np.concatenate([group_a.values[:, :, index_a], group_b.values[:, :, index_b]], axis=-1)
    valid = group_a.valid[:, :, index_a] & group_b.valid[:, :, index_b]
    names = tuple(f"{group_a.names[i]}|{group_b.names[j]}" for i, j in zip(index_a, index_b, strict=True))
    return ItemGroup(values, valid, names)


def sequence_inputs(
    recording: Recording,
    sample_times_s: npt.ArrayLike,
    *,
    steps: int = SEQUENCE_STEPS,
    step_s: float = SEQUENCE_STEP_S,
) -> SequenceInputs:
    """Raw per-step inputs of the neural models at sample times.

    Parameters
    ----------
    recording : Recording
        A whole session or a live window (of at least ``(steps - 1) * step_s`` seconds).
    sample_times_s : array_like, shape (S,)
        The time of each sequence's last step, seconds from the session start.
    steps : int
        Steps per sequence (default 11).
    step_s : float
        Time between steps, seconds (default 0.1).

    Returns
    -------
    SequenceInputs

    Raises
    ------
    HaraInputError
        When the sample times are not a 1-D array of finite numbers, or the steps are not
        a positive count and a positive duration.
    """
    times = check_sample_times(sample_times_s)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1 or not (np.isfinite(step_s) and step_s > 0):
        raise HaraInputError(
            f"A sequence needs a whole number of steps >= 1 and a positive step in seconds. "
            f"Got steps={steps!r}, step_s={step_s!r} instead."
        )
    offsets = (np.arange(steps) - (steps - 1)) * step_s
    step_times = times[:, None] + offsets[None, :]
    frames = frame_indices_at(recording.times_s, step_times)
    unique, inverse = np.unique(frames, return_inverse=True)
    inverse = inverse.reshape(frames.shape)
    present = unique >= 0
    scene = recording.scene
    skeleton = scene.skeleton

    object_poses = take_frames(recording.object_poses, unique, present)[inverse]  # (S, T, N, 7)
    objects_valid = np.all(np.isfinite(object_poses), axis=-1)
    properties = np.broadcast_to(scene.property_matrix, object_poses.shape[:-1] + (len(PROPERTIES),))
    objects = np.concatenate([np.where(objects_valid[..., None], object_poses, 0.0), properties], axis=-1)

    joint_poses = take_frames(recording.joint_poses, unique, present)[inverse]  # (S, T, J, 7)
    joints_valid = np.all(np.isfinite(joint_poses), axis=-1)
    count = len(skeleton.joints)
    one_hot = np.broadcast_to(np.eye(count), joint_poses.shape[:-1] + (count,))
    joints = np.concatenate([np.where(joints_valid[..., None], joint_poses, 0.0), one_hot], axis=-1)

    origins, far_points = gaze_at_frames(recording, unique)
    gaze = np.concatenate([origins, far_points], axis=-1)[inverse]  # (S, T, 6)
    gaze_valid = np.all(np.isfinite(gaze), axis=-1)
    pair_joints = tuple(
        index for index in (skeleton.index(getattr(skeleton, role)) for role in PAIR_JOINT_ROLES)
        if index is not None
    )
    return SequenceInputs(
        times_s=times,
        step_times_s=step_times,
        objects=objects.astype(np.float32),
        objects_valid=objects_valid,
        joints=joints.astype(np.float32),
        joints_valid=joints_valid,
        gaze=np.where(gaze_valid[..., None], gaze, 0.0).astype(np.float32),
        gaze_valid=gaze_valid,
        object_names=scene.object_names,
        joint_names=skeleton.joints,
        pair_joints=pair_joints,
    )
