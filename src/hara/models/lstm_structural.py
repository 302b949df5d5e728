"""The structural LSTM recognizer (thesis 4.2, Figure 4.1b, DESIGN.md 6).

One LSTM per item type, shared by all items of that type: objects and skeleton joints
(8 units each), gaze (8), object-object, object-joint and joint-joint pairs (16 units
each; the joints of pairs are the head and the hands). Every item's sequence goes through
its type's LSTM; the last step's outputs of one type are summed over the items that were
observed at some step of the sequence (an item missing for the whole second adds nothing),
the six sums are concatenated, and a dense softmax gives one score per label. The improved
configuration adds object-gaze pairs and relation features, merges by sum and maximum, and
puts a hidden layer of 64 units before the softmax (see :class:`StructuralLstmNetwork`).

==============================  =========================================================
name                            model
==============================  =========================================================
``lstm_structural``             ``config="thesis"`` (default) or ``"improved"``
``lstm_structural_improved``    the same with ``config="improved"`` as the default
==============================  =========================================================

Parameters, training and files are those of :class:`hara.models.lstm.TorchSequenceRecognizer`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch
from torch import nn

from hara.models.base import register
from hara.models.lstm import TorchSequenceRecognizer
from hara.models.lstm_inputs import (
    ItemEncoder,
    PairIndex,
    gaze_relations,
    keras_dense_init,
    keras_lstm_init,
    pose_relations,
)

#: Optional packages this module needs (read by the model registry without importing it).
REQUIRES = ("torch",)

#: The item types in the order of their concatenation, and their LSTM units (the thesis's).
ITEM_TYPES: tuple[str, ...] = ("objects", "joints", "gaze", "object_object", "object_joint", "joint_joint")
THESIS_UNITS: dict[str, int] = {"objects": 8, "joints": 8, "gaze": 8,
                                "object_object": 16, "object_joint": 16, "joint_joint": 16}
#: The extra item type of ``object_gaze_pairs``: each object with the gaze ray (16 units).
OBJECT_GAZE = "object_gaze"
OBJECT_GAZE_UNITS = 16


class StructuralLstmNetwork(nn.Module):
    """The structural model on pose batches (``forward(batch) -> logits (B, classes)``).

    Parameters
    ----------
    encoder : ItemEncoder
        Builds the object, joint and gaze item vectors.
    pairs : PairIndex
        The item pairs (the order of :meth:`SequenceInputs.structural`).
    classes : int
        Output size (the labels seen in training).
    units : dict of str to int, optional
        LSTM units per item type; default :data:`THESIS_UNITS`.
    object_gaze_pairs : bool
        Add a seventh item type, each object paired with the gaze ray (the thesis's gaze
        stands alone; 6.3.2 names this as a way to improve the model).
    relations : bool
        Append to every pair how its items relate, computed from the raw poses: offset,
        distance and relative rotation (:func:`pose_relations`), and for object-gaze pairs
        the object's position to the ray (:func:`gaze_relations`).
    pair_poses : bool
        Whether a pair carries its items' poses (True, the thesis) or only their constant
        parts and flags (then give ``relations``).
    dropout : float
        Dropout on the concatenated sums, before the dense layer.
    pooling : {"sum", "sum_max"}
        Merge an item type's outputs by their sum (the thesis) or by sum and maximum.
    head_units : int
        A hidden ReLU layer of this size before the softmax layer (0: none).
    """

    def __init__(self, encoder: ItemEncoder, pairs: PairIndex, classes: int, *,
                 units: dict[str, int] | None = None, object_gaze_pairs: bool = False,
                 relations: bool = False, pair_poses: bool = True, dropout: float = 0.0,
                 pooling: str = "sum", head_units: int = 0) -> None:
        super().__init__()
        self.encoder = encoder
        self.relations = relations
        self.pair_poses = pair_poses
        self.dropout = nn.Dropout(dropout)
        self.units = dict(THESIS_UNITS if units is None else units)
        if object_gaze_pairs:
            self.units.setdefault(OBJECT_GAZE, OBJECT_GAZE_UNITS)
        for name, index in (("object_object", pairs.object_object), ("object_joint", pairs.object_joint),
                            ("joint_joint", pairs.joint_joint)):
            self.register_buffer(f"{name}_index", torch.as_tensor(index, dtype=torch.long), persistent=False)
        pose_extra, gaze_extra = (8, 3) if relations else (0, 0)
        # Without poses a pair keeps what follows the 7 pose values (6 for gaze) of each item.
        cut_pose, cut_gaze = (0, 0) if pair_poses else (7, 6)
        pair_object, pair_joint = encoder.object_width - cut_pose, encoder.joint_width - cut_pose
        pair_gaze = encoder.gaze_width - cut_gaze
        widths = {
            "objects": encoder.object_width,
            "joints": encoder.joint_width,
            "gaze": encoder.gaze_width,
            "object_object": 2 * pair_object + pose_extra,
            "object_joint": pair_object + pair_joint + pose_extra,
            "joint_joint": 2 * pair_joint + pose_extra,
            OBJECT_GAZE: pair_object + pair_gaze + gaze_extra,
        }
        self.present = tuple(name for name in ITEM_TYPES if name in ("objects", "joints", "gaze")
                             or getattr(self, f"{name}_index").shape[1] > 0)
        if object_gaze_pairs:
            self.present += (OBJECT_GAZE,)
        self.lstms = nn.ModuleDict({name: nn.LSTM(widths[name], self.units[name]) for name in self.present})
        for lstm in self.lstms.values():
            keras_lstm_init(lstm)  # type: ignore[arg-type]
        self.pooling = pooling
        width = sum(self.units[name] for name in self.present) * (2 if pooling == "sum_max" else 1)
        self.head = nn.Sequential()
        if head_units:
            hidden = nn.Linear(width, head_units)
            keras_dense_init(hidden)
            self.head = nn.Sequential(hidden, nn.ReLU(), nn.Dropout(dropout))
            width = head_units
        self.dense = nn.Linear(width, classes)
        keras_dense_init(self.dense)

    def item_groups(self, batch: dict[str, torch.Tensor], *, time_major: bool = False,
                    ) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Per item type the item vectors (B, T, K, D) and validity (B, T, K);
        (T, B, K, D) and (T, B, K) with ``time_major``."""
        batch = self.encoder.augment(batch)
        items = self.encoder(batch)
        groups = {
            "objects": (items.objects, items.object_valid),
            "joints": (items.joints, items.joint_valid),
            "gaze": (items.gaze, items.gaze_valid),
        }
        raw = {"objects": batch["object_poses"], "joints": batch["joint_poses"], "gaze": batch["gaze"].unsqueeze(-2)}
        if time_major:
            # Swap before pairing, so the large pair tensors come out time-major without a copy.
            groups = {name: (values.transpose(0, 1), valid.transpose(0, 1))
                      for name, (values, valid) in groups.items()}
            raw = {name: values.transpose(0, 1) for name, values in raw.items()}
        for name, (first, second) in (("object_object", ("objects", "objects")),
                                      ("object_joint", ("objects", "joints")),
                                      ("joint_joint", ("joints", "joints"))):
            if name not in self.present:
                continue
            index = getattr(self, f"{name}_index")
            (values_a, valid_a), (values_b, valid_b) = groups[first], groups[second]
            valid = valid_a[:, :, index[0]] & valid_b[:, :, index[1]]
            cut = 0 if self.pair_poses else 7
            parts = [values_a[:, :, index[0], cut:], values_b[:, :, index[1], cut:]]
            if self.relations:
                parts.append(pose_relations(raw[first][:, :, index[0]], raw[second][:, :, index[1]], valid))
            groups[name] = (torch.cat(parts, dim=-1), valid)
        if OBJECT_GAZE in self.present:
            (objects, object_valid), (gaze, gaze_valid) = groups["objects"], groups["gaze"]
            valid = object_valid & gaze_valid
            cut_pose, cut_gaze = (0, 0) if self.pair_poses else (7, 6)
            parts = [objects[..., cut_pose:], gaze[..., cut_gaze:].expand(-1, -1, objects.shape[2], -1)]
            if self.relations:
                parts.append(gaze_relations(raw["objects"][..., :3], raw["gaze"], valid))
            groups[OBJECT_GAZE] = (torch.cat(parts, dim=-1), valid)
        return groups

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        groups = self.item_groups(batch, time_major=True)
        summed = []
        for name in self.present:
            values, valid = groups[name]
            steps, samples, count, width = values.shape
            # (T, B K, D): every item of every sample is one sequence of the type's shared LSTM.
            _, (last, _) = self.lstms[name](values.reshape(steps, samples * count, width))
            outputs = last[-1].reshape(samples, count, -1)
            observed = valid.any(dim=0).unsqueeze(-1)
            summed.append((outputs * observed.to(outputs.dtype)).sum(dim=1))
            if self.pooling == "sum_max":
                # The maximum over observed items; 0 when none was observed.
                masked = outputs.masked_fill(~observed, -torch.inf).amax(dim=1)
                summed.append(torch.where(observed.any(dim=1), masked, 0.0))
        return self.dense(self.head(self.dropout(torch.cat(summed, dim=-1))))


@register("lstm_structural")
class StructuralLstmRecognizer(TorchSequenceRecognizer):
    """The structural LSTM (thesis Figure 4.1b); parameters as :class:`TorchSequenceRecognizer`."""

    def _build_network(self, architecture: dict[str, Any], encoder: ItemEncoder) -> nn.Module:
        pairs = PairIndex.of(int(architecture["objects"]), tuple(architecture["pair_joints"]))
        return StructuralLstmNetwork(encoder, pairs, int(architecture["classes"]), units=architecture.get("units"),
                                     object_gaze_pairs=bool(architecture.get("object_gaze_pairs", False)),
                                     relations=bool(architecture.get("relations", False)),
                                     pair_poses=bool(architecture.get("pair_poses", True)),
                                     dropout=float(architecture.get("dropout", 0.0)),
                                     pooling=str(architecture.get("pooling", "sum")),
                                     head_units=int(architecture.get("head_units", 0)))


@register("lstm_structural_improved")
class StructuralLstmImprovedRecognizer(StructuralLstmRecognizer):
    """``lstm_structural`` with the improved configuration as its default."""

    default_config: ClassVar[str] = "improved"


__all__ = ["ITEM_TYPES", "THESIS_UNITS", "StructuralLstmImprovedRecognizer", "StructuralLstmNetwork",
           "StructuralLstmRecognizer"]
