"""Blinks and fixations of a Pupil Player export (``blinks.csv``, ``fixations.csv``).

Pupil Player's blink detector writes one row per blink (``start_timestamp``, ``end_timestamp``
or ``duration`` in seconds, on Pupil's clock); its fixation detector one row per fixation
(``start_timestamp`` in seconds, ``duration`` in **milliseconds**, ``norm_pos_x/y``,
``dispersion`` in degrees, ``confidence``). The Pupil importer makes the gaze invalid during each
blink (confidence 0, no ray) and keeps the fixations in the session's metadata under
:data:`FIXATIONS_KEY` as CSV text in session seconds (:func:`fixations_csv`,
:func:`read_fixations_metadata`), so the recording format does not change.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.importers.csv_text import csv_rows

FloatArray = NDArray[np.float64]

#: The metadata key of a session's fixations.
FIXATIONS_KEY = "pupil.fixations"
_FIXATION_COLUMNS = ("start_s", "duration_s", "norm_pos_x", "norm_pos_y", "dispersion_deg", "confidence")


def _numeric_table(path: Path, required: Sequence[str], optional: Sequence[str] = ()) -> dict[str, FloatArray]:
    """The named numeric columns of a CSV (optional ones NaN when absent); errors name file and line."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise HaraInputError(f"{path}: not a text CSV file.") from None
    rows = csv_rows(text, source=str(path))
    first = next((i for i, row in enumerate(rows) if any(c.strip() for c in row)), None)
    if first is None:
        raise HaraInputError(f"{path}: the file is empty.")
    header = [c.strip() for c in rows[first]]
    missing = [name for name in required if name not in header]
    if missing:
        raise HaraInputError(f"{path}, line {first + 1}: the header lacks the column {missing[0]!r} "
                             f"(it needs {', '.join(required)}).")
    wanted = [name for name in (*required, *optional) if name in header]
    data = [(line, row) for line, row in enumerate(rows[first + 1:], start=first + 2) if any(c.strip() for c in row)]
    table = {name: np.full(len(data), np.nan) for name in (*required, *optional)}
    for slot, (line, row) in enumerate(data):
        if len(row) != len(header):
            raise HaraInputError(f"{path}, line {line}: {len(row)} cells where the header has {len(header)}.")
        for name in wanted:
            cell = row[header.index(name)].strip()
            try:
                table[name][slot] = float(cell) if cell else np.nan  # a blank cell: NaN
            except ValueError:
                raise HaraInputError(f"{path}, line {line}, column {name}: {cell!r} is not a number.") from None
            if name in required and not np.isfinite(table[name][slot]):
                raise HaraInputError(f"{path}, line {line}, column {name}: {cell!r} is not a finite number.")
    table["line"] = np.array([line for line, _ in data], dtype=np.float64)
    return table


def read_blinks(path: str | Path) -> FloatArray:
    """Blink intervals ``(B, 2)`` (start, end), Pupil seconds, from a Pupil Player ``blinks.csv``.

    Raises
    ------
    HaraInputError
        Naming the file and line: a missing column, a cell that is not a number, a blink that
        ends before it starts.
    """
    source = Path(path)
    table = _numeric_table(source, ("start_timestamp",), ("end_timestamp", "duration"))
    ends = np.where(np.isfinite(table["end_timestamp"]), table["end_timestamp"],
                    table["start_timestamp"] + table["duration"])
    if not np.isfinite(ends).all():
        line = int(table["line"][np.flatnonzero(~np.isfinite(ends))[0]])
        raise HaraInputError(f"{source}, line {line}: a blink needs its end_timestamp or duration (seconds).")
    backwards = np.flatnonzero(ends < table["start_timestamp"])
    if backwards.size:
        row = int(backwards[0])
        raise HaraInputError(f"{source}, line {int(table['line'][row])}: the blink ends ({ends[row]:.6f} s) before "
                             f"it starts ({table['start_timestamp'][row]:.6f} s).")
    return np.stack([table["start_timestamp"], ends], axis=1)


def in_intervals(times_s: npt.ArrayLike, intervals: npt.ArrayLike) -> NDArray[np.bool_]:
    """Whether each time lies in one of the closed intervals ``(K, 2)`` (start, end), any order or overlap."""
    times = np.asarray(times_s, dtype=np.float64)
    spans = np.asarray(intervals, dtype=np.float64).reshape(-1, 2)
    if not spans.size:
        return np.zeros(times.shape, dtype=bool)
    spans = spans[np.argsort(spans[:, 0], kind="stable")]
    reach = np.maximum.accumulate(spans[:, 1])  # the latest end among the intervals started so far
    last = np.searchsorted(spans[:, 0], times, side="right") - 1
    return (last >= 0) & (times <= reach[np.maximum(last, 0)])


@dataclass(frozen=True)
class Fixations:
    """Fixations in session seconds.

    Attributes
    ----------
    start_s, duration_s : ndarray, shape (F,)
    norm_pos : ndarray, shape (F, 2)
        Where in the scene camera's image, normalized 0..1 (Pupil's ``norm_pos``).
    dispersion_deg, confidence : ndarray, shape (F,)
    """

    start_s: FloatArray
    duration_s: FloatArray
    norm_pos: FloatArray
    dispersion_deg: FloatArray
    confidence: FloatArray

    def __len__(self) -> int:
        return int(self.start_s.size)

    def shifted(self, offset_s: float) -> Fixations:
        """The same fixations with ``offset_s`` added to their start times."""
        return Fixations(self.start_s + offset_s, self.duration_s, self.norm_pos, self.dispersion_deg, self.confidence)


def read_fixations(path: str | Path) -> Fixations:
    """The fixations of a Pupil Player ``fixations.csv`` (Pupil seconds; ``duration`` in ms becomes seconds).

    Raises
    ------
    HaraInputError
        Naming the file and line: a missing column, a cell that is not a number, a negative duration.
    """
    source = Path(path)
    table = _numeric_table(source, ("start_timestamp", "duration"),
                           ("norm_pos_x", "norm_pos_y", "dispersion", "confidence"))
    negative = np.flatnonzero(table["duration"] < 0)
    if negative.size:
        raise HaraInputError(f"{source}, line {int(table['line'][negative[0]])}: the fixation's duration "
                             f"{table['duration'][negative[0]]} ms is negative.")
    return Fixations(table["start_timestamp"], table["duration"] / 1000.0,
                     np.stack([table["norm_pos_x"], table["norm_pos_y"]], axis=1), table["dispersion"],
                     table["confidence"])


def fixations_csv(fixations: Fixations) -> str:
    """Fixations as the CSV text stored under :data:`FIXATIONS_KEY` (columns ``start_s, duration_s, ...``)."""
    values = np.column_stack([fixations.start_s, fixations.duration_s, fixations.norm_pos, fixations.dispersion_deg,
                              fixations.confidence])
    lines = [",".join(_FIXATION_COLUMNS)] + [",".join(f"{v:.9g}" if np.isfinite(v) else "" for v in row)
                                             for row in values]
    return "\n".join(lines) + "\n"


def read_fixations_metadata(metadata: Mapping[str, str]) -> Fixations | None:
    """The fixations a session's metadata holds (:data:`FIXATIONS_KEY`), or None.

    Raises
    ------
    HaraInputError
        When the stored text is not the table :func:`fixations_csv` writes.
    """
    text = metadata.get(FIXATIONS_KEY)
    if text is None:
        return None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or tuple(rows[0]) != _FIXATION_COLUMNS or any(len(row) != len(_FIXATION_COLUMNS) for row in rows[1:]):
        raise HaraInputError(f"The session's metadata {FIXATIONS_KEY!r} is not a fixation table with the columns "
                             f"{', '.join(_FIXATION_COLUMNS)}.")
    try:
        values = np.array([[float(c) if c else np.nan for c in row] for row in rows[1:]],
                          dtype=np.float64).reshape(-1, len(_FIXATION_COLUMNS))
    except ValueError:
        raise HaraInputError(f"The session's metadata {FIXATIONS_KEY!r} holds a cell that is not a number.") from None
    return Fixations(values[:, 0], values[:, 1], values[:, 2:4], values[:, 4], values[:, 5])
