"""Activity labels: a vocabulary, and contiguous segments that cover a session.

Segments are stored as boundaries: ``boundaries_s`` (K + 1,) increasing, and ``label_ids`` (K,),
so segment ``k`` spans ``[boundaries_s[k], boundaries_s[k + 1])`` and the segments are
contiguous by construction. Editing is split, merge and relabel (thesis A.3).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError

#: The thesis's labels, in their index order.
DEFAULT_LABELS: tuple[str, ...] = (
    "null",
    "reaching",
    "placing",
    "pouring",
    "drinking",
    "opening",
    "closing",
    "scrubbing",
)

# One colour per label, used by every plot, the 3D view and the labeling tool (RGB, 0..1).
_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.62, 0.62, 0.62),  # grey: the background label
    (0.12, 0.47, 0.71),  # blue
    (1.00, 0.50, 0.05),  # orange
    (0.17, 0.63, 0.17),  # green
    (0.84, 0.15, 0.16),  # red
    (0.58, 0.40, 0.74),  # purple
    (0.55, 0.34, 0.29),  # brown
    (0.89, 0.47, 0.76),  # pink
    (0.74, 0.74, 0.13),  # olive
    (0.09, 0.75, 0.81),  # cyan
    (0.00, 0.00, 0.50),  # navy
    (0.50, 0.00, 0.00),  # maroon
)


@dataclass(frozen=True)
class LabelVocabulary:
    """The labels of a dataset, in index order, and which one is the background.

    Attributes
    ----------
    names : tuple of str
        Unique label names; a label's id is its index here.
    background : str
        The label of "no activity" (the thesis's null).
    """

    names: tuple[str, ...] = DEFAULT_LABELS
    background: str = "null"

    def __post_init__(self) -> None:
        if not self.names:
            raise HaraInputError("A label vocabulary needs at least one label.")
        if len(set(self.names)) != len(self.names):
            raise HaraInputError(f"Label names must be unique. Got {list(self.names)} instead.")
        if self.background not in self.names:
            raise HaraInputError(
                f"The background label {self.background!r} is not one of the labels {list(self.names)}."
            )

    def __len__(self) -> int:
        return len(self.names)

    @property
    def background_id(self) -> int:
        return self.names.index(self.background)

    def id(self, name: str) -> int:
        """The id of label ``name``.

        Raises
        ------
        HaraInputError
            When ``name`` is not a label of the vocabulary.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise HaraInputError(f"Unknown label {name!r}; the labels are {', '.join(self.names)}.") from None

    def color(self, label: str | int) -> tuple[float, float, float]:
        """The label's RGB colour (0..1); the background label is always grey."""
        index = label if isinstance(label, int) else self.id(label)
        if index == self.background_id:
            return _PALETTE[0]
        rank = index if index < self.background_id else index - 1
        return _PALETTE[1 + rank % (len(_PALETTE) - 1)]

    @property
    def colors(self) -> NDArray[np.float64]:
        """RGB colours of all labels in id order, shape (L, 3)."""
        return np.array([self.color(i) for i in range(len(self.names))])


@dataclass(frozen=True)
class Segments:
    """Contiguous labeled segments covering ``[boundaries_s[0], boundaries_s[-1]]``.

    Attributes
    ----------
    boundaries_s : ndarray, shape (K + 1,)
        Strictly increasing segment boundaries, seconds from the session start.
    label_ids : ndarray of int, shape (K,)
        Label id of each segment.
    vocabulary : LabelVocabulary
    """

    boundaries_s: NDArray[np.float64]
    label_ids: NDArray[np.int64]
    vocabulary: LabelVocabulary

    def __post_init__(self) -> None:
        bounds = np.asarray(self.boundaries_s, dtype=np.float64)
        ids = np.asarray(self.label_ids, dtype=np.int64)
        if bounds.ndim != 1 or ids.ndim != 1 or bounds.size != ids.size + 1 or ids.size == 0:
            raise HaraInputError("Segments need K + 1 boundaries for K >= 1 label ids.")
        if not np.all(np.isfinite(bounds)) or np.any(np.diff(bounds) <= 0):
            raise HaraInputError("Segment boundaries must be finite and strictly increasing.")
        if np.any(ids < 0) or np.any(ids >= len(self.vocabulary)):
            raise HaraInputError(f"Segment label ids must lie in 0..{len(self.vocabulary) - 1}.")
        object.__setattr__(self, "boundaries_s", bounds)
        object.__setattr__(self, "label_ids", ids)

    # ----------------------------------------------------------------------------------
    # Construction

    @classmethod
    def single(cls, start_s: float, end_s: float, vocabulary: LabelVocabulary | None = None) -> Segments:
        """One background segment over ``[start_s, end_s]``: what a new session starts with."""
        vocab = vocabulary or LabelVocabulary()
        return cls(np.array([start_s, end_s]), np.array([vocab.background_id]), vocab)

    @classmethod
    def from_labels(
        cls,
        boundaries_s: npt.ArrayLike,
        labels: Sequence[str],
        vocabulary: LabelVocabulary | None = None,
    ) -> Segments:
        """Segments from boundaries and label names; neighbours with the same label are kept apart."""
        vocab = vocabulary or LabelVocabulary()
        ids = np.array([vocab.id(name) for name in labels], dtype=np.int64)
        return cls(np.asarray(boundaries_s, dtype=np.float64), ids, vocab)

    # ----------------------------------------------------------------------------------
    # Views

    def __len__(self) -> int:
        return int(self.label_ids.size)

    @property
    def starts_s(self) -> NDArray[np.float64]:
        return self.boundaries_s[:-1]

    @property
    def ends_s(self) -> NDArray[np.float64]:
        return self.boundaries_s[1:]

    @property
    def durations_s(self) -> NDArray[np.float64]:
        return np.diff(self.boundaries_s)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self.vocabulary.names[i] for i in self.label_ids)

    def segment_at(self, times_s: npt.ArrayLike) -> NDArray[np.int64]:
        """Index of the segment that contains each time; -1 outside the labeled span.

        Parameters
        ----------
        times_s : array_like, shape (...,)
            Seconds from the session start.
        """
        times = np.asarray(times_s, dtype=np.float64)
        index = np.searchsorted(self.boundaries_s, times, side="right") - 1
        # The last boundary belongs to the last segment, so a session's final frame is labeled.
        index = np.where(times == self.boundaries_s[-1], len(self) - 1, index)
        inside = (times >= self.boundaries_s[0]) & (times <= self.boundaries_s[-1])
        return np.where(inside, index, -1).astype(np.int64)

    def label_ids_at(self, times_s: npt.ArrayLike) -> NDArray[np.int64]:
        """Label id at each time (vectorized); the background id outside the labeled span.

        Parameters
        ----------
        times_s : array_like, shape (...,)
            Seconds from the session start.

        Returns
        -------
        ndarray of int, shape (...,)
        """
        index = self.segment_at(times_s)
        return np.where(index >= 0, self.label_ids[np.clip(index, 0, None)], self.vocabulary.background_id)

    # ----------------------------------------------------------------------------------
    # Editing (each returns new segments; the object itself never changes)

    def split(self, time_s: float) -> Segments:
        """Split the segment containing ``time_s`` in two with the same label.

        Raises
        ------
        HaraInputError
            When ``time_s`` is outside the segments or on an existing boundary.
        """
        if not self.boundaries_s[0] < time_s < self.boundaries_s[-1]:
            raise HaraInputError(
                f"Cannot split at {time_s:.3f} s: it lies outside the segments "
                f"({self.boundaries_s[0]:.3f} s to {self.boundaries_s[-1]:.3f} s)."
            )
        if np.any(np.isclose(self.boundaries_s, time_s, rtol=0.0, atol=1e-9)):
            raise HaraInputError(f"Cannot split at {time_s:.3f} s: a segment boundary is already there.")
        k = int(self.segment_at(time_s))
        bounds = np.insert(self.boundaries_s, k + 1, time_s)
        ids = np.insert(self.label_ids, k, self.label_ids[k])
        return Segments(bounds, ids, self.vocabulary)

    def merge_with_next(self, index: int) -> Segments:
        """Merge segment ``index`` with the one after it; the merged segment keeps ``index``'s label.

        Raises
        ------
        HaraInputError
            When ``index`` is the last segment or out of range.
        """
        if not 0 <= index < len(self) - 1:
            raise HaraInputError(f"Cannot merge segment {index} with the next: there are {len(self)} segments.")
        bounds = np.delete(self.boundaries_s, index + 1)
        ids = np.delete(self.label_ids, index + 1)
        return Segments(bounds, ids, self.vocabulary)

    def relabel(self, index: int, label: str) -> Segments:
        """Give segment ``index`` the label ``label``.

        Raises
        ------
        HaraInputError
            When ``index`` is out of range or ``label`` is unknown.
        """
        if not 0 <= index < len(self):
            raise HaraInputError(f"Cannot relabel segment {index}: there are {len(self)} segments.")
        ids = self.label_ids.copy()
        ids[index] = self.vocabulary.id(label)
        return Segments(self.boundaries_s, ids, self.vocabulary)

    def merged_runs(self) -> Segments:
        """The same labeling with neighbouring segments of equal label joined."""
        keep = np.concatenate([[True], self.label_ids[1:] != self.label_ids[:-1]])
        bounds = np.concatenate([self.boundaries_s[:-1][keep], self.boundaries_s[-1:]])
        return Segments(bounds, self.label_ids[keep], self.vocabulary)

    def clipped(self, start_s: float, end_s: float) -> Segments:
        """The segments restricted to ``[start_s, end_s]``."""
        start = max(start_s, float(self.boundaries_s[0]))
        end = min(end_s, float(self.boundaries_s[-1]))
        if end <= start:
            raise HaraInputError(f"No segment lies within {start_s:.3f} s to {end_s:.3f} s.")
        inner = self.boundaries_s[(self.boundaries_s > start) & (self.boundaries_s < end)]
        bounds = np.concatenate([[start], inner, [end]])
        ids = self.label_ids_at(0.5 * (bounds[:-1] + bounds[1:]))
        return Segments(bounds, ids, self.vocabulary)


# --------------------------------------------------------------------------------------
# CSV: start_s,end_s,label


def segments_to_csv(segments: Segments) -> str:
    """The segments as CSV text with the header ``start_s,end_s,label``."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["start_s", "end_s", "label"])
    for start, end, label in zip(segments.starts_s, segments.ends_s, segments.labels, strict=True):
        writer.writerow([f"{start:.6f}", f"{end:.6f}", label])
    return out.getvalue()


def write_labels_csv(path: str | Path, segments: Segments, *, force: bool = False) -> None:
    """Write segments as CSV; refuses to overwrite an existing file unless ``force``."""
    path = Path(path)
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    path.write_text(segments_to_csv(segments), encoding="utf-8")


def read_labels_csv(
    path: str | Path,
    *,
    vocabulary: LabelVocabulary | None = None,
    duration_s: float | None = None,
    tolerance_s: float = 1e-3,
) -> Segments:
    """Read segments from a CSV file with the columns ``start_s,end_s,label``.

    Gaps between rows, and before the first or after the last row up to ``duration_s``, are
    filled with the background label. With ``vocabulary=None`` the thesis's labels are used.

    Parameters
    ----------
    path : path
    vocabulary : LabelVocabulary, optional
    duration_s : float, optional
        The recording's duration; segments beyond it are refused.
    tolerance_s : float
        Overlaps and overshoots up to this size are taken as rounding, seconds.

    Raises
    ------
    HaraInputError
        For a missing file, a missing column, a value that is not a number, an unknown label,
        overlapping or unordered rows or a row outside the recording; the message names the row.
    """
    path = Path(path)
    vocab = vocabulary or LabelVocabulary()
    if not path.is_file():
        raise HaraInputError(f"{path}: no such labels file.")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise HaraInputError(f"{path}: not a text CSV file.") from None
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in ("start_s", "end_s", "label") if c not in (reader.fieldnames or [])]
    if missing:
        raise HaraInputError(f"{path}: the header must have the columns start_s,end_s,label; {missing[0]} is missing.")
    rows: list[tuple[int, float, float, int]] = []
    for row_number, row in enumerate(reader, start=2):
        where = f"{path}, row {row_number}"
        try:
            start, end = float(row["start_s"]), float(row["end_s"])
        except (TypeError, ValueError):
            raise HaraInputError(
                f"{where}: start_s and end_s must be numbers. Got {row['start_s']!r}, {row['end_s']!r} instead."
            ) from None
        label = (row["label"] or "").strip()
        if label not in vocab.names:
            raise HaraInputError(f"{where}: unknown label {label!r}; the labels are {', '.join(vocab.names)}.")
        if not (np.isfinite(start) and np.isfinite(end)) or end <= start:
            raise HaraInputError(f"{where}: the segment must end after it starts. Got {start} to {end} instead.")
        if start < -tolerance_s or (duration_s is not None and end > duration_s + tolerance_s):
            span = f"0 to {duration_s:.3f} s" if duration_s is not None else "times from 0 s"
            raise HaraInputError(f"{where}: the segment {start} to {end} s lies outside the recording ({span}).")
        rows.append((row_number, start, end, vocab.id(label)))
    if not rows:
        raise HaraInputError(f"{path}: no segments in the file.")
    bounds: list[float] = []
    ids: list[int] = []
    cursor = 0.0
    for row_number, start, end, label_id in rows:
        if start < cursor - tolerance_s:
            raise HaraInputError(
                f"{path}, row {row_number}: the segment starting at {start} s overlaps the one before it "
                f"(which ends at {cursor} s), or the rows are not in time order."
            )
        if start > cursor + tolerance_s:  # a gap between rows is background
            bounds.append(cursor)
            ids.append(vocab.background_id)
            cursor = start
        end = min(end, duration_s) if duration_s is not None else end
        if end <= cursor:
            raise HaraInputError(f"{path}, row {row_number}: the segment is empty after the one before it.")
        bounds.append(cursor)
        ids.append(label_id)
        cursor = end
    bounds.append(cursor)
    if duration_s is not None and duration_s > cursor + tolerance_s:
        bounds.append(duration_s)
        ids.append(vocab.background_id)
    return Segments(np.array(bounds), np.array(ids), vocab)
