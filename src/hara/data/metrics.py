"""Frame-wise metrics of recognition (thesis 6.1): what training stops on and evaluation reports.

Over samples: per-class precision, recall and F1, their macro mean, accuracy and the
confusion matrix (rows: true labels, columns: predicted), row-normalized for the figures.
The segment-wise metrics of evaluation are in :mod:`hara.evaluation.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _check_pair(true_ids: npt.ArrayLike, predicted_ids: npt.ArrayLike, labels: int) -> tuple[IntArray, IntArray]:
    true = np.asarray(true_ids, dtype=np.int64).reshape(-1)
    pred = np.asarray(predicted_ids, dtype=np.int64).reshape(-1)
    if true.shape != pred.shape:
        raise HaraInputError(f"True and predicted labels must have one length. Got {true.size} and {pred.size}.")
    for what, ids in (("true", true), ("predicted", pred)):
        if ids.size and (ids.min() < 0 or ids.max() >= labels):
            raise HaraInputError(f"The {what} label ids must lie in 0..{labels - 1}.")
    return true, pred


def confusion_matrix(true_ids: npt.ArrayLike, predicted_ids: npt.ArrayLike, labels: int) -> IntArray:
    """Counts, shape (L, L): row = true label, column = predicted label."""
    true, pred = _check_pair(true_ids, predicted_ids, labels)
    return np.bincount(true * labels + pred, minlength=labels * labels).reshape(labels, labels).astype(np.int64)


def row_normalized(confusion: npt.ArrayLike) -> FloatArray:
    """Each row divided by its sum (the true label's samples), 0 for an empty row; the diagonal is the recall."""
    counts = np.asarray(confusion, dtype=np.float64)
    totals = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)


@dataclass(frozen=True)
class FrameMetrics:
    """Frame-wise metrics over S samples and L labels.

    Attributes
    ----------
    precision, recall, f1 : ndarray, shape (L,)
        Per label; 0 where undefined (no predictions, or no true samples).
    support : ndarray of int64, shape (L,)
        True samples per label.
    macro_f1 : float
        Mean F1 over the labels that occur in the true or the predicted labels
        (as scikit-learn's ``f1_score(average="macro")``).
    accuracy : float
    confusion : ndarray of int64, shape (L, L)
    """

    precision: FloatArray
    recall: FloatArray
    f1: FloatArray
    support: IntArray
    macro_f1: float
    accuracy: float
    confusion: IntArray

    @property
    def present(self) -> NDArray[np.bool_]:
        """Labels that occur in the true or the predicted labels, shape (L,): those the macro F1 averages."""
        return (self.support > 0) | (self.confusion.sum(axis=0) > 0)

    def to_dict(self, vocabulary: LabelVocabulary) -> dict[str, Any]:
        """Plain JSON with labels by name; a label that occurs nowhere has None as its scores."""
        names = vocabulary.names
        present = self.present

        def per_label(values: npt.ArrayLike) -> dict[str, float | None]:
            # None: the label is neither true nor predicted anywhere, so it has no score.
            return {name: float(v) if here else None
                    for name, v, here in zip(names, np.asarray(values), present, strict=True)}

        return {
            "macro_f1": self.macro_f1,
            "accuracy": self.accuracy,
            "per_class_f1": per_label(self.f1),
            "per_class_precision": per_label(self.precision),
            "per_class_recall": per_label(self.recall),
            "support": {name: int(v) for name, v in zip(names, self.support, strict=True)},
            "confusion": self.confusion.tolist(),
        }


def frame_metrics(true_ids: npt.ArrayLike, predicted_ids: npt.ArrayLike, labels: int) -> FrameMetrics:
    """Per-class precision, recall, F1, macro F1, accuracy and the confusion matrix.

    Raises
    ------
    HaraInputError
        When the label arrays differ in length or hold ids outside 0..L-1.
    """
    confusion = confusion_matrix(true_ids, predicted_ids, labels)
    hits = np.diag(confusion).astype(np.float64)
    predicted = confusion.sum(axis=0).astype(np.float64)
    support = confusion.sum(axis=1)
    precision = np.divide(hits, predicted, out=np.zeros(labels), where=predicted > 0)
    recall = np.divide(hits, support, out=np.zeros(labels), where=support > 0)
    both = precision + recall
    f1 = np.divide(2 * precision * recall, both, out=np.zeros(labels), where=both > 0)
    present = (support > 0) | (predicted > 0)
    total = int(support.sum())
    return FrameMetrics(
        precision=precision,
        recall=recall,
        f1=f1,
        support=support.astype(np.int64),
        macro_f1=float(f1[present].mean()) if present.any() else 0.0,
        accuracy=float(hits.sum() / total) if total else 0.0,
        confusion=confusion,
    )


__all__ = ["FrameMetrics", "confusion_matrix", "frame_metrics", "row_normalized"]
