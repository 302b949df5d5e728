"""From :class:`~hara.features.SequenceInputs` to the tensors and item vectors of the LSTMs.

The sequence inputs repeat each object's properties and each joint's one-hot id at every
sample and step; here only the poses travel per sample (:func:`sequence_tensors`) and the
constant parts live once in :class:`ItemEncoder`, which rebuilds the item vectors per batch,
exactly as :meth:`SequenceInputs.simple` and :meth:`SequenceInputs.structural` lay them out
(the tests check that), optionally with the improvements of the ``improved`` configuration:
normalized poses, quaternions on one hemisphere, a validity flag per item, object sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from hara.errors import HaraInputError
from hara.features.sequences import PAIR_JOINT_ROLES, POSE_COLUMNS, SequenceInputs

POSE = len(POSE_COLUMNS)
#: Per-sample tensors of a batch (first axis: samples).
SEQUENCE_TENSOR_KEYS: tuple[str, ...] = (
    "object_poses", "object_valid", "joint_poses", "joint_valid", "gaze", "gaze_valid",
)
# Items whose standard deviation is below this are not scaled (constant columns).
_MIN_STD = 1e-3


def sequence_tensors(inputs: SequenceInputs) -> dict[str, torch.Tensor]:
    """The per-sample parts of sequence inputs as CPU tensors.

    Returns
    -------
    dict of str to Tensor
        ``object_poses`` (S, T, N, 7), ``object_valid`` (S, T, N), ``joint_poses`` (S, T, J, 7),
        ``joint_valid`` (S, T, J), ``gaze`` (S, T, 6), ``gaze_valid`` (S, T); poses float32
        (position metres, quaternion ``x y z w``), 0 where not valid.
    """
    return {
        "object_poses": torch.from_numpy(np.ascontiguousarray(inputs.objects[..., :POSE], dtype=np.float32)),
        "object_valid": torch.from_numpy(np.ascontiguousarray(inputs.objects_valid)),
        "joint_poses": torch.from_numpy(np.ascontiguousarray(inputs.joints[..., :POSE], dtype=np.float32)),
        "joint_valid": torch.from_numpy(np.ascontiguousarray(inputs.joints_valid)),
        "gaze": torch.from_numpy(np.ascontiguousarray(inputs.gaze, dtype=np.float32)),
        "gaze_valid": torch.from_numpy(np.ascontiguousarray(inputs.gaze_valid)),
    }


def object_properties(inputs: SequenceInputs) -> NDArray[np.float32]:
    """The objects' 0/1 properties, shape (N, 8) (the same at every sample and step)."""
    if inputs.objects.shape[0] == 0:
        raise HaraInputError("Sequence inputs without samples have no object properties to learn from.")
    return np.ascontiguousarray(inputs.objects[0, 0, :, POSE:], dtype=np.float32)


@dataclass(frozen=True)
class PairIndex:
    """Which items form the pairs of the structural model (the order of ``structural()``).

    Attributes
    ----------
    object_object : ndarray of int, shape (2, N (N - 1) / 2)
        Object indices ``i < j``.
    object_joint : ndarray of int, shape (2, N P)
        Object index, joint index (on the joint axis), object-major.
    joint_joint : ndarray of int, shape (2, P (P - 1) / 2)
        Joint indices on the joint axis.
    """

    object_object: NDArray[np.int64]
    object_joint: NDArray[np.int64]
    joint_joint: NDArray[np.int64]

    @classmethod
    def of(cls, objects: int, pair_joints: tuple[int, ...]) -> PairIndex:
        first, second = np.triu_indices(objects, k=1)
        joints = np.asarray(pair_joints, dtype=np.int64)
        a, b = np.triu_indices(joints.size, k=1)
        return cls(
            object_object=np.stack([first, second]).astype(np.int64),
            object_joint=np.stack([np.repeat(np.arange(objects), joints.size), np.tile(joints, objects)]).astype(np.int64),
            joint_joint=np.stack([joints[a], joints[b]]).astype(np.int64),
        )


@dataclass(frozen=True)
class Items:
    """Item vectors of a batch: objects, joints, gaze, each with a validity mask.

    ``objects`` (B, T, N, Do), ``joints`` (B, T, J, Dj), ``gaze`` (B, T, 1, Dg); the masks
    (B, T, K) are bool.
    """

    objects: torch.Tensor
    object_valid: torch.Tensor
    joints: torch.Tensor
    joint_valid: torch.Tensor
    gaze: torch.Tensor
    gaze_valid: torch.Tensor


class ItemEncoder(nn.Module):
    """Turns a batch of poses into item vectors (the constant parts are buffers).

    Per object: pose (7), properties (8), [size (3)], [valid flag]; per joint: pose (7),
    one-hot id (J), [valid flag]; gaze: origin and far point (6), [valid flag]. With
    ``normalize``, poses and gaze are standardized per item type and coordinate with the
    statistics of :meth:`fit_statistics` (so the items of one type stay comparable, which a
    shared LSTM and the pairs need); missing values stay 0.

    Parameters
    ----------
    properties : array, shape (N, 8)
    joints : int
        J, the skeleton's joint count.
    sizes : array, shape (N, 3), optional
        Object sizes in metres; added when given.
    normalize, validity, canonical_quaternions : bool
    """

    object_static: torch.Tensor
    joint_static: torch.Tensor

    def __init__(self, properties: NDArray[np.float32], joints: int, *, sizes: NDArray[np.float64] | None = None,
                 normalize: bool = False, validity: bool = False, canonical_quaternions: bool = False,
                 shift_m: float = 0.0) -> None:
        super().__init__()
        self.shift_m = shift_m
        static = np.asarray(properties, dtype=np.float32)
        if sizes is not None:
            static = np.concatenate([static, np.asarray(sizes, dtype=np.float32)], axis=1)
        self.register_buffer("object_static", torch.from_numpy(np.ascontiguousarray(static)))
        self.register_buffer("joint_static", torch.eye(joints, dtype=torch.float32))
        for name, width in (("object", POSE), ("joint", POSE), ("gaze", 6)):
            self.register_buffer(f"{name}_mean", torch.zeros(width))
            self.register_buffer(f"{name}_std", torch.ones(width))
        self.normalize = normalize
        self.validity = validity
        self.canonical_quaternions = canonical_quaternions

    def augment(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """In training mode with ``shift_m``: every sequence moved by its own random horizontal
        offset (objects, joints and both gaze points alike; missing values stay 0)."""
        if not (self.training and self.shift_m):
            return batch
        poses = batch["object_poses"]
        offset = (torch.rand(poses.shape[0], 1, 1, 2, device=poses.device) * 2 - 1) * self.shift_m
        offset = torch.cat([offset, torch.zeros_like(offset[..., :1])], dim=-1).to(poses.dtype)  # (B, 1, 1, 3)

        def moved(values: torch.Tensor, valid: torch.Tensor, columns: slice) -> torch.Tensor:
            out = values.clone()
            out[..., columns] += offset * valid.unsqueeze(-1).to(values.dtype)
            return out

        gaze = batch["gaze"].unsqueeze(-2)
        gaze_valid = batch["gaze_valid"].unsqueeze(-1)
        gaze = moved(moved(gaze, gaze_valid, slice(0, 3)), gaze_valid, slice(3, 6)).squeeze(-2)
        return {**batch, "object_poses": moved(poses, batch["object_valid"], slice(0, 3)),
                "joint_poses": moved(batch["joint_poses"], batch["joint_valid"], slice(0, 3)), "gaze": gaze}

    @property
    def object_width(self) -> int:
        return POSE + int(self.object_static.shape[1]) + int(self.validity)

    @property
    def joint_width(self) -> int:
        return POSE + int(self.joint_static.shape[0]) + int(self.validity)

    @property
    def gaze_width(self) -> int:
        return 6 + int(self.validity)

    def _poses(self, poses: torch.Tensor) -> torch.Tensor:
        if not self.canonical_quaternions:
            return poses
        sign = torch.where(poses[..., 6:7] < 0, -1.0, 1.0).to(poses.dtype)
        return torch.cat([poses[..., :3], poses[..., 3:] * sign], dim=-1)

    @torch.no_grad()
    def fit_statistics(self, batch: dict[str, torch.Tensor]) -> None:
        """Mean and deviation per coordinate of the valid poses and gaze of a training batch."""
        for name, values, valid in (("object", self._poses(batch["object_poses"]), batch["object_valid"]),
                                    ("joint", self._poses(batch["joint_poses"]), batch["joint_valid"]),
                                    ("gaze", batch["gaze"], batch["gaze_valid"])):
            chosen = values[valid].double()
            if chosen.shape[0] < 2:
                continue
            mean = chosen.mean(dim=0)
            std = chosen.std(dim=0)
            getattr(self, f"{name}_mean").copy_(mean.float())
            getattr(self, f"{name}_std").copy_(torch.where(std < _MIN_STD, 1.0, std).float())

    def _scale(self, values: torch.Tensor, valid: torch.Tensor, name: str) -> torch.Tensor:
        if not self.normalize:
            return values
        scaled = (values - getattr(self, f"{name}_mean")) / getattr(self, f"{name}_std")
        return scaled * valid.unsqueeze(-1).to(scaled.dtype)

    def forward(self, batch: dict[str, torch.Tensor]) -> Items:
        object_valid = batch["object_valid"]
        joint_valid = batch["joint_valid"]
        gaze_valid = batch["gaze_valid"].unsqueeze(-1)
        object_poses = self._scale(self._poses(batch["object_poses"]), object_valid, "object")
        joint_poses = self._scale(self._poses(batch["joint_poses"]), joint_valid, "joint")
        gaze = self._scale(batch["gaze"], batch["gaze_valid"], "gaze").unsqueeze(-2)
        lead = object_poses.shape[:-2]
        objects = [object_poses, self.object_static.expand(*lead, -1, -1)]
        joints = [joint_poses, self.joint_static.expand(*lead, -1, -1)]
        gazes = [gaze]
        if self.validity:
            objects.append(object_valid.unsqueeze(-1).to(object_poses.dtype))
            joints.append(joint_valid.unsqueeze(-1).to(joint_poses.dtype))
            gazes.append(gaze_valid.unsqueeze(-1).to(gaze.dtype))
        return Items(torch.cat(objects, dim=-1), object_valid, torch.cat(joints, dim=-1), joint_valid,
                     torch.cat(gazes, dim=-1), gaze_valid)


def pair_joint_indices(joint_names: tuple[str, ...], pair_joints: tuple[int, ...]) -> tuple[int, ...]:
    """The pair joints as given by the inputs (head and hands, see :data:`PAIR_JOINT_ROLES`)."""
    if any(not 0 <= index < len(joint_names) for index in pair_joints):
        raise HaraInputError(
            f"The pair joints ({', '.join(PAIR_JOINT_ROLES)}) must be indices of the {len(joint_names)} joints. "
            f"Got {list(pair_joints)} instead."
        )
    return tuple(int(i) for i in pair_joints)


def keras_lstm_init(lstm: nn.LSTM) -> None:
    """Initialize an LSTM as Keras does: Glorot-uniform input weights, orthogonal recurrent
    weights, zero biases with the forget gate's bias at 1 (the thesis used Keras)."""
    for name, parameter in lstm.named_parameters():
        if name.startswith("weight_ih"):
            nn.init.xavier_uniform_(parameter)
        elif name.startswith("weight_hh"):
            # Keras draws one orthogonal (units, 4 units) matrix; torch stores its transpose.
            nn.init.orthogonal_(parameter)
        elif name.startswith("bias"):
            nn.init.zeros_(parameter)
            if name.startswith("bias_ih"):
                hidden = parameter.shape[0] // 4
                parameter.data[hidden:2 * hidden] = 1.0  # torch's gate order: input, forget, cell, output


def keras_dense_init(dense: nn.Linear) -> None:
    nn.init.xavier_uniform_(dense.weight)
    nn.init.zeros_(dense.bias)


#: Scale of relative positions and distances in the relation features (metres).
RELATION_SCALE_M = 0.5


def _quaternion_between(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """``conj(first) * second`` for quaternions ``x y z w`` (..., 4), on the ``w >= 0`` hemisphere:
    the rotation of ``second`` in the frame of ``first``."""
    ax, ay, az, aw = (-first[..., 0], -first[..., 1], -first[..., 2], first[..., 3])
    bx, by, bz, bw = second.unbind(-1)
    product = torch.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], dim=-1)
    return product * torch.where(product[..., 3:] < 0, -1.0, 1.0).to(product.dtype)


def pose_relations(first: torch.Tensor, second: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """How two poses relate: offset (3) and distance (1), both over 0.5 m, and the relative
    rotation (4); shape (..., 8), 0 where ``valid`` (...,) is False.

    Parameters
    ----------
    first, second : Tensor, shape (..., 7)
        Poses: position (metres), quaternion ``x y z w``.
    """
    offset = second[..., :3] - first[..., :3]
    distance = torch.linalg.vector_norm(offset, dim=-1, keepdim=True)
    relation = torch.cat([offset / RELATION_SCALE_M, distance / RELATION_SCALE_M,
                          _quaternion_between(first[..., 3:], second[..., 3:])], dim=-1)
    return relation * valid.unsqueeze(-1).to(relation.dtype)


def gaze_relations(position: torch.Tensor, gaze: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """How a point lies to the gaze ray: distance along the ray (metres), distance from the
    ray (over 0.5 m), cosine of the angle between ray and point; shape (..., 3), 0 where not valid.

    Parameters
    ----------
    position : Tensor, shape (..., 3)
    gaze : Tensor, shape (..., 6)
        Ray origin and far point, metres.
    """
    direction = gaze[..., 3:] - gaze[..., :3]
    direction = direction / torch.linalg.vector_norm(direction, dim=-1, keepdim=True).clamp_min(1e-6)
    to_point = position - gaze[..., :3]
    along = (to_point * direction).sum(dim=-1, keepdim=True)
    across = torch.linalg.vector_norm(to_point - along * direction, dim=-1, keepdim=True)
    cosine = along / torch.linalg.vector_norm(to_point, dim=-1, keepdim=True).clamp_min(1e-6)
    relation = torch.cat([along, across / RELATION_SCALE_M, cosine], dim=-1)
    return relation * valid.unsqueeze(-1).to(relation.dtype)
