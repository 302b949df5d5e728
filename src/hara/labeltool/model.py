"""The labels of one session as the tool edits them: segments, edits, undo and redo (no Qt).

:class:`LabelEditor` holds the segments as the arrays of :class:`hara.labels.Segments`
(``boundaries_s`` (K + 1,), ``label_ids`` (K,)) and a per-segment ``confidence`` (K,): the
model's mean posterior for pre-labeled segments, 1 for a segment a person labeled, NaN where
nothing is known. Every edit is a :class:`Splice`, the replacement of one run of segments by
another, so an edit and its undo are the same O(K) array operation and the undo history holds
only what changed. Edits are addressed by time (seconds from the session start), the way the
tool's keys use them: "split here", "merge the segment here with the previous one".
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments

_Array = TypeVar("_Array", bound=np.ndarray[Any, Any])

#: Boundaries closer than this are refused (a split on a boundary, a boundary dragged onto its neighbour), seconds.
MIN_SEGMENT_S = 1e-3
#: A pre-labeled segment whose confidence is below this is "low confidence".
LOW_CONFIDENCE = 0.6


class EditRefused(HaraInputError):
    """An edit that cannot be made where it was asked for (the tool shows the message and goes on)."""


@dataclass(frozen=True)
class Splice:
    """One reversible edit: segments ``start .. start + m - 1`` replaced by ``n`` others.

    Attributes
    ----------
    start : int
        Index of the first replaced segment.
    old_bounds, new_bounds : ndarray, shape (m + 1,) and (n + 1,)
        Boundaries of the replaced run and of its replacement, outer ones included, seconds.
    old_ids, new_ids : ndarray of int, shape (m,) and (n,)
    old_confidence, new_confidence : ndarray, shape (m,) and (n,)
    old_vocabulary, new_vocabulary : LabelVocabulary
    description : str
        What the edit did, for the status bar.
    """

    start: int
    old_bounds: NDArray[np.float64]
    new_bounds: NDArray[np.float64]
    old_ids: NDArray[np.int64]
    new_ids: NDArray[np.int64]
    old_confidence: NDArray[np.float64]
    new_confidence: NDArray[np.float64]
    old_vocabulary: LabelVocabulary
    new_vocabulary: LabelVocabulary
    description: str


@dataclass(frozen=True)
class LabelStatistics:
    """Counts for the status bar: segments, labeled share of the time, segments and seconds per label."""

    segments: int
    labeled_fraction: float
    counts: tuple[int, ...]
    durations_s: tuple[float, ...]


class LabelEditor:
    """The segments of one session with split, merge, relabel and boundary edits, undo and redo.

    Parameters
    ----------
    segments : Segments
        The starting labels (the file's, or one background segment for a new session).
    confidence : array_like, shape (K,), optional
        Per-segment confidence, 0..1; NaN (unknown) by default.
    """

    def __init__(self, segments: Segments, *, confidence: npt.ArrayLike | None = None) -> None:
        self._bounds = segments.boundaries_s.copy()
        self._ids = segments.label_ids.copy()
        self._confidence = _confidence_for(segments, confidence)
        self._vocabulary = segments.vocabulary
        self._undo: list[tuple[int, Splice]] = []
        self._redo: list[tuple[int, Splice]] = []
        self._serials: Iterator[int] = itertools.count(1)
        self._saved_state = 0
        #: Increases with every change (edit, undo, redo): what the autosaver watches.
        self.revision = 0

    # ----------------------------------------------------------------------------------
    # State

    @property
    def vocabulary(self) -> LabelVocabulary:
        return self._vocabulary

    @property
    def boundaries_s(self) -> NDArray[np.float64]:
        """Segment boundaries, shape (K + 1,), seconds (a read-only view)."""
        return _read_only(self._bounds)

    @property
    def label_ids(self) -> NDArray[np.int64]:
        """Label id per segment, shape (K,) (a read-only view)."""
        return _read_only(self._ids)

    @property
    def confidence(self) -> NDArray[np.float64]:
        """Confidence per segment, shape (K,), NaN where unknown (a read-only view)."""
        return _read_only(self._confidence)

    def __len__(self) -> int:
        return int(self._ids.size)

    def segments(self) -> Segments:
        """The current labels as (validated) :class:`Segments`."""
        return Segments(self._bounds.copy(), self._ids.copy(), self._vocabulary)

    @property
    def state(self) -> int:
        """Which state the labels are in: the same number after undo and redo return to it."""
        return self._undo[-1][0] if self._undo else 0

    @property
    def is_saved(self) -> bool:
        """Whether the labels equal those last marked saved (:meth:`mark_saved`)."""
        return self.state == self._saved_state

    def mark_saved(self) -> None:
        """Note that the current labels are what the session file holds."""
        self._saved_state = self.state

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    @property
    def edit_count(self) -> int:
        """Edits that undo would take back."""
        return len(self._undo)

    # ----------------------------------------------------------------------------------
    # Queries

    def segment_at(self, time_s: float) -> int:
        """Index of the segment at ``time_s``; the first or last one outside the labeled span."""
        index = int(np.searchsorted(self._bounds, time_s, side="right")) - 1
        return min(max(index, 0), len(self) - 1)

    def next_boundary(self, time_s: float) -> float | None:
        """The first boundary after ``time_s`` (the end of the session included), or None."""
        index = int(np.searchsorted(self._bounds, time_s + 0.5 * MIN_SEGMENT_S, side="right"))
        return float(self._bounds[index]) if index < self._bounds.size else None

    def previous_boundary(self, time_s: float) -> float | None:
        """The last boundary before ``time_s`` (the start of the session included), or None."""
        index = int(np.searchsorted(self._bounds, time_s - 0.5 * MIN_SEGMENT_S, side="left")) - 1
        return float(self._bounds[index]) if index >= 0 else None

    def next_unlabeled(self, time_s: float, *, backward: bool = False) -> float | None:
        """Start of the next (or previous) background segment after (before) the one at ``time_s``."""
        return self._next_where(self._ids == self._vocabulary.background_id, time_s, backward)

    def next_low_confidence(self, time_s: float, *, threshold: float = LOW_CONFIDENCE,
                            backward: bool = False) -> float | None:
        """Start of the next (or previous) segment whose confidence is below ``threshold``; NaN is never low."""
        with np.errstate(invalid="ignore"):
            low = self._confidence < threshold
        return self._next_where(low, time_s, backward)

    def _next_where(self, mask: NDArray[np.bool_], time_s: float, backward: bool) -> float | None:
        here = self.segment_at(time_s)
        hits = np.flatnonzero(mask[:here]) if backward else here + 1 + np.flatnonzero(mask[here + 1:])
        if hits.size == 0:
            return None
        return float(self._bounds[hits[-1] if backward else hits[0]])

    def nearest_boundary(self, time_s: float) -> int | None:
        """Index (into ``boundaries_s``) of the inner boundary nearest ``time_s``; None with one segment."""
        if len(self) < 2:
            return None
        inner = self._bounds[1:-1]
        right = int(np.clip(np.searchsorted(inner, time_s), 0, inner.size - 1))
        left = max(right - 1, 0)
        best = left if abs(inner[left] - time_s) <= abs(inner[right] - time_s) else right
        return best + 1

    def statistics(self) -> LabelStatistics:
        """Segments, labeled fraction of the time (not background) and per-label counts and seconds."""
        durations = np.diff(self._bounds)
        labels = len(self._vocabulary)
        counts = np.bincount(self._ids, minlength=labels)
        seconds = np.bincount(self._ids, weights=durations, minlength=labels)
        total = float(durations.sum())
        labeled = total - float(seconds[self._vocabulary.background_id])
        return LabelStatistics(len(self), labeled / total if total > 0 else 0.0,
                               tuple(int(c) for c in counts), tuple(float(s) for s in seconds))

    # ----------------------------------------------------------------------------------
    # Edits (each is one splice on the undo stack; EditRefused when it cannot be made)

    def split(self, time_s: float) -> str:
        """Split the segment at ``time_s`` in two with its label."""
        k = self._inside(time_s)
        start, end = self._bounds[k], self._bounds[k + 1]
        if time_s - start < MIN_SEGMENT_S or end - time_s < MIN_SEGMENT_S:
            raise EditRefused(f"Cannot split at {time_s:.3f} s: a boundary is already there.")
        ids, conf = self._ids[k:k + 1], self._confidence[k:k + 1]
        return self._edit(k, 1, [start, time_s, end], np.repeat(ids, 2), np.repeat(conf, 2),
                          f"split at {time_s:.3f} s")

    def merge_previous(self, time_s: float) -> str:
        """Join the segment at ``time_s`` to the one before it; the joined segment keeps that one's label."""
        k = self.segment_at(time_s)
        if k == 0:
            raise EditRefused("Cannot merge with the previous segment: this is the first one.")
        name = self._vocabulary.names[int(self._ids[k - 1])]
        return self._edit(k - 1, 2, [self._bounds[k - 1], self._bounds[k + 1]], self._ids[k - 1:k],
                          self._confidence[k - 1:k], f"merged segment {k + 1} into the previous one ({name})")

    def merge_next(self, time_s: float) -> str:
        """Join the segment at ``time_s`` to the one after it; the joined segment keeps that one's label."""
        k = self.segment_at(time_s)
        if k == len(self) - 1:
            raise EditRefused("Cannot merge with the next segment: this is the last one.")
        name = self._vocabulary.names[int(self._ids[k + 1])]
        return self._edit(k, 2, [self._bounds[k], self._bounds[k + 2]], self._ids[k + 1:k + 2],
                          self._confidence[k + 1:k + 2], f"merged segment {k + 1} into the next one ({name})")

    def set_label(self, time_s: float, label_id: int) -> str:
        """Give the segment at ``time_s`` the label ``label_id``; its confidence becomes 1 (a person chose it)."""
        if not 0 <= label_id < len(self._vocabulary):
            raise EditRefused(f"There is no label {label_id}; the labels are 0..{len(self._vocabulary) - 1}.")
        k = self.segment_at(time_s)
        unsure = bool(np.isfinite(self._confidence[k]) and self._confidence[k] < 1.0)
        if self._ids[k] == label_id and not unsure:  # the same label accepts a model's unsure segment
            raise EditRefused(f"Segment {k + 1} is already labeled {self._vocabulary.names[label_id]!r}.")
        return self._edit(k, 1, self._bounds[k:k + 2], [label_id], [1.0],
                          f"segment {k + 1} labeled {self._vocabulary.names[label_id]!r}")

    def move_boundary(self, index: int, time_s: float) -> str:
        """Move inner boundary ``index`` (into ``boundaries_s``) to ``time_s``, kept between its neighbours."""
        if not 0 < index < self._bounds.size - 1:
            raise EditRefused(f"There is no inner boundary {index}; the session has {len(self)} segments.")
        low, high = self._bounds[index - 1] + MIN_SEGMENT_S, self._bounds[index + 1] - MIN_SEGMENT_S
        target = float(np.clip(time_s, low, high)) if low <= high else float(self._bounds[index])
        if abs(target - self._bounds[index]) < 1e-9:
            raise EditRefused(f"The boundary at {self._bounds[index]:.3f} s stays where it is.")
        bounds = [self._bounds[index - 1], target, self._bounds[index + 1]]
        return self._edit(index - 1, 2, bounds, self._ids[index - 1:index + 1], self._confidence[index - 1:index + 1],
                          f"boundary moved from {self._bounds[index]:.3f} s to {target:.3f} s")

    def move_nearest_boundary(self, time_s: float) -> str:
        """Move the inner boundary nearest ``time_s`` to ``time_s``."""
        index = self.nearest_boundary(time_s)
        if index is None:
            raise EditRefused("There is no boundary to move: the session is one segment.")
        return self.move_boundary(index, time_s)

    def delete_boundary(self, time_s: float) -> str:
        """Remove the inner boundary nearest ``time_s``; the joined segment keeps the label of the one at ``time_s``."""
        index = self.nearest_boundary(time_s)
        if index is None:
            raise EditRefused("There is no boundary to delete: the session is one segment.")
        keep = min(max(self.segment_at(time_s), index - 1), index)
        return self._edit(index - 1, 2, [self._bounds[index - 1], self._bounds[index + 1]], self._ids[keep:keep + 1],
                          self._confidence[keep:keep + 1], f"boundary at {self._bounds[index]:.3f} s deleted")

    def add_label(self, name: str) -> str:
        """Add a label to the vocabulary (its id is the next free one)."""
        name = name.strip()
        if not name:
            raise EditRefused("A label needs a name.")
        if name in self._vocabulary.names:
            raise EditRefused(f"The label {name!r} exists already.")
        vocabulary = LabelVocabulary((*self._vocabulary.names, name), self._vocabulary.background)
        return self._edit(0, 0, self._bounds[:1], self._ids[:0], self._confidence[:0],
                          f"label {name!r} added as {len(vocabulary) - 1}", vocabulary=vocabulary)

    def replace(self, segments: Segments, *, confidence: npt.ArrayLike | None = None,
                description: str = "labels replaced") -> str:
        """Replace all segments (and the vocabulary) in one undoable edit: pre-labels, a journal, a CSV file."""
        return self._edit(0, len(self), segments.boundaries_s, segments.label_ids,
                          _confidence_for(segments, confidence), description, vocabulary=segments.vocabulary)

    def undo(self) -> str:
        """Take back the latest edit; returns its description."""
        if not self._undo:
            raise EditRefused("Nothing to undo.")
        serial, splice = self._undo.pop()
        self._apply(splice, forward=False)
        self._redo.append((serial, splice))
        return f"undone: {splice.description}"

    def redo(self) -> str:
        """Make the latest undone edit again; returns its description."""
        if not self._redo:
            raise EditRefused("Nothing to redo.")
        serial, splice = self._redo.pop()
        self._apply(splice, forward=True)
        self._undo.append((serial, splice))
        return f"redone: {splice.description}"

    # ----------------------------------------------------------------------------------

    def _inside(self, time_s: float) -> int:
        if not self._bounds[0] < time_s < self._bounds[-1]:
            raise EditRefused(f"{time_s:.3f} s lies outside the labels ({self._bounds[0]:.3f} s to "
                              f"{self._bounds[-1]:.3f} s).")
        return self.segment_at(time_s)

    def _edit(self, start: int, count: int, bounds: npt.ArrayLike, ids: npt.ArrayLike, confidence: npt.ArrayLike,
              description: str, *, vocabulary: LabelVocabulary | None = None) -> str:
        """Replace the ``count`` segments from ``start`` by those of ``bounds`` (outer boundaries included)."""
        new_bounds = np.array(bounds, dtype=np.float64)
        splice = Splice(
            start=start,
            old_bounds=self._bounds[start:start + count + 1].copy(),
            new_bounds=new_bounds,
            old_ids=self._ids[start:start + count].copy(),
            new_ids=np.array(ids, dtype=np.int64),
            old_confidence=self._confidence[start:start + count].copy(),
            new_confidence=np.array(confidence, dtype=np.float64),
            old_vocabulary=self._vocabulary,
            new_vocabulary=vocabulary or self._vocabulary,
            description=description,
        )
        self._apply(splice, forward=True)
        self._undo.append((next(self._serials), splice))
        self._redo.clear()
        return description

    def _apply(self, splice: Splice, *, forward: bool) -> None:
        if forward:
            bounds, ids, conf, replaced = splice.new_bounds, splice.new_ids, splice.new_confidence, splice.old_ids.size
            vocabulary = splice.new_vocabulary
        else:
            bounds, ids, conf, replaced = splice.old_bounds, splice.old_ids, splice.old_confidence, splice.new_ids.size
            vocabulary = splice.old_vocabulary
        s = splice.start
        self._bounds = np.concatenate([self._bounds[:s], bounds, self._bounds[s + replaced + 1:]])
        self._ids = np.concatenate([self._ids[:s], ids, self._ids[s + replaced:]])
        self._confidence = np.concatenate([self._confidence[:s], conf, self._confidence[s + replaced:]])
        self._vocabulary = vocabulary
        self.revision += 1


def _confidence_for(segments: Segments, confidence: npt.ArrayLike | None) -> NDArray[np.float64]:
    if confidence is None:
        return np.full(len(segments), np.nan)
    values = np.array(confidence, dtype=np.float64)
    if values.shape != (len(segments),):
        raise HaraInputError(f"The confidence needs one value per segment ({len(segments)}). "
                             f"Got shape {values.shape} instead.")
    return values


def _read_only(values: _Array) -> _Array:
    view = values.view()
    view.flags.writeable = False
    return view
