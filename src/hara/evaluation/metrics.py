"""Segment-wise metrics of recognition (the action-segmentation literature); the frame-wise
ones (thesis 6.1) are :mod:`hara.data.metrics`, which training uses too.

Segment-wise, per stretch of consecutive samples: the *edit score* (one minus
the normalized Levenshtein distance between the sequences of segment labels) and
*F1@k* (a predicted segment is a true positive when its intersection over union with a
not yet matched true segment of the same label is at least k), as reported for action
segmentation (Lea et al. 2017; Farha and Gall 2019, MS-TCN). As there, background
segments are left out of both, and the scores are fractions (0..1) rather than percent.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: IoU thresholds of F1@k.
OVERLAPS: tuple[float, ...] = (0.10, 0.25, 0.50)


# --------------------------------------------------------------------------------------
# Segments


def segments_of(label_ids: npt.ArrayLike, *, background_id: int | None = None) -> tuple[IntArray, IntArray, IntArray]:
    """Runs of equal labels: (labels, starts, ends), ends exclusive, sample indices.

    Runs of ``background_id`` are left out.
    """
    ids = np.asarray(label_ids, dtype=np.int64).reshape(-1)
    if ids.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    starts = np.concatenate([[0], np.flatnonzero(ids[1:] != ids[:-1]) + 1])
    ends = np.concatenate([starts[1:], [ids.size]])
    labels = ids[starts]
    keep = labels != background_id if background_id is not None else np.ones(labels.size, dtype=bool)
    return labels[keep], starts[keep].astype(np.int64), ends[keep].astype(np.int64)


def levenshtein(a: Sequence[int] | IntArray, b: Sequence[int] | IntArray) -> int:
    """Edit distance between two label sequences (insertions, deletions, substitutions)."""
    first, second = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    previous = np.arange(second.size + 1)
    for i in range(1, first.size + 1):
        current = np.empty_like(previous)
        current[0] = i
        substitution = previous[:-1] + (second != first[i - 1])
        deletion = previous[1:] + 1
        best = np.minimum(substitution, deletion)
        # Insertions chain along the row: current[j] = min(best[j-1], current[j-1] + 1).
        for j in range(1, second.size + 1):
            current[j] = min(best[j - 1], current[j - 1] + 1)
        previous = current
    return int(previous[-1])


def edit_score(true_ids: npt.ArrayLike, predicted_ids: npt.ArrayLike, *, background_id: int | None = None) -> float:
    """``1 - levenshtein / max(segments)`` over the non-background segment labels (1 when both have none)."""
    true_labels, _, _ = segments_of(true_ids, background_id=background_id)
    pred_labels, _, _ = segments_of(predicted_ids, background_id=background_id)
    longest = max(true_labels.size, pred_labels.size)
    if longest == 0:
        return 1.0
    return 1.0 - levenshtein(pred_labels, true_labels) / longest


def overlap_counts(
    true_ids: npt.ArrayLike, predicted_ids: npt.ArrayLike, overlap: float, *, background_id: int | None = None
) -> tuple[int, int, int]:
    """True positives, false positives and false negatives of segments at IoU ``overlap``.

    Each predicted segment is matched to the true segment of its label with the largest
    intersection over union; it is a true positive when that IoU is at least ``overlap``
    and the true segment is not matched yet, else a false positive. Unmatched true
    segments are false negatives.
    """
    true_labels, true_starts, true_ends = segments_of(true_ids, background_id=background_id)
    pred_labels, pred_starts, pred_ends = segments_of(predicted_ids, background_id=background_id)
    matched = np.zeros(true_labels.size, dtype=bool)
    hits = 0
    if true_labels.size:
        intersection = (np.minimum(pred_ends[:, None], true_ends[None, :])
                        - np.maximum(pred_starts[:, None], true_starts[None, :]))
        union = np.maximum(pred_ends[:, None], true_ends[None, :]) - np.minimum(pred_starts[:, None], true_starts[None, :])
        iou = np.where(pred_labels[:, None] == true_labels[None, :], intersection / union, 0.0)
        for k in range(pred_labels.size):  # greedy in time order, as MS-TCN's evaluation
            best = int(np.argmax(iou[k]))
            if iou[k, best] >= overlap and not matched[best]:
                matched[best] = True
                hits += 1
    return hits, int(pred_labels.size - hits), int(true_labels.size - matched.sum())


@dataclass(frozen=True)
class SegmentMetrics:
    """Segment-wise metrics over several stretches (sessions).

    Attributes
    ----------
    edit : float
        Mean edit score over the stretches.
    f1_at : dict of float to float
        F1@k for each overlap k, from true and false positives and negatives summed over
        the stretches.
    true_segments, predicted_segments : int
        Non-background segments in all stretches.
    """

    edit: float
    f1_at: dict[float, float]
    true_segments: int
    predicted_segments: int

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"edit": self.edit}
        out.update({f"f1@{round(k * 100)}": v for k, v in self.f1_at.items()})
        out.update(true_segments=self.true_segments, predicted_segments=self.predicted_segments)
        return out


def segment_metrics(
    true_runs: Sequence[npt.ArrayLike],
    predicted_runs: Sequence[npt.ArrayLike],
    *,
    background_id: int | None = None,
    overlaps: Sequence[float] = OVERLAPS,
) -> SegmentMetrics:
    """Edit score and F1@k over stretches of consecutive samples (one array per stretch).

    Raises
    ------
    HaraInputError
        When the numbers of stretches, or a stretch's lengths, differ.
    """
    if len(true_runs) != len(predicted_runs):
        raise HaraInputError(f"Got {len(true_runs)} true and {len(predicted_runs)} predicted stretches.")
    edits: list[float] = []
    counts = np.zeros((len(overlaps), 3), dtype=np.int64)
    true_total = predicted_total = 0
    for true, pred in zip(true_runs, predicted_runs, strict=True):
        true_arr, pred_arr = np.asarray(true), np.asarray(pred)
        if true_arr.shape != pred_arr.shape:
            raise HaraInputError(f"A stretch has {true_arr.size} true and {pred_arr.size} predicted labels.")
        edits.append(edit_score(true_arr, pred_arr, background_id=background_id))
        for row, overlap in enumerate(overlaps):
            counts[row] += overlap_counts(true_arr, pred_arr, overlap, background_id=background_id)
        true_total += segments_of(true_arr, background_id=background_id)[0].size
        predicted_total += segments_of(pred_arr, background_id=background_id)[0].size
    f1_at = {}
    for row, overlap in enumerate(overlaps):
        tp, fp, fn = (float(c) for c in counts[row])
        precision = tp / (tp + fp) if tp + fp else 0.0
        recall = tp / (tp + fn) if tp + fn else 0.0
        f1_at[float(overlap)] = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return SegmentMetrics(edit=float(np.mean(edits)) if edits else 1.0, f1_at=f1_at,
                          true_segments=true_total, predicted_segments=predicted_total)
