"""Label segments from any CSV or Parquet table: start and end (or duration), seconds or frames.

The columns are found by name (see ``docs/importers.md``): start ``start_s``, ``start``,
``onset``, ``begin``, ``start_frame``; end ``end_s``, ``end``, ``stop``, ``end_frame`` or a
``duration``; label ``label``, ``activity``, ``class``, ``description``. Frames are the
session's frame indices from 0, and an end frame is the last frame of its segment. The label
vocabulary is the file's own (in order of first appearance) unless one is given.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hara.errors import HaraInputError
from hara.importers.report import Assumption, ImportReport, ImportResult
from hara.importers.tables import Table, _find, _numbers, read_table
from hara.labels import LabelVocabulary, Segments
from hara.recording import Recording

START_COLUMNS = ("start_s", "start", "start_time", "onset", "begin", "start_frame", "begin_frame")
END_COLUMNS = ("end_s", "end", "end_time", "stop", "end_frame", "stop_frame")
DURATION_COLUMNS = ("duration_s", "duration", "duration_frames")
LABEL_COLUMNS = ("label", "activity", "class", "description", "annotation", "name")
BACKGROUND_NAMES = ("null", "none", "background", "idle", "rest", "other", "no_activity")
#: Boundaries closer than this to each other or to the recording's ends are taken as equal, seconds.
TOLERANCE_S = 1e-3


def import_labels(
    path: str | Path,
    recording: Recording,
    *,
    vocabulary: LabelVocabulary | None = None,
    background: str | None = None,
    units: str | None = None,
    replace_labels: bool = False,
) -> ImportResult:
    """Store the segments of a label table in a session.

    Parameters
    ----------
    path : path
        ``.csv`` or ``.parquet``, one row per segment.
    recording : Recording
    vocabulary : LabelVocabulary, optional
        The labels in id order; by default the file's labels in order of first appearance.
    background : str, optional
        The background label (the thesis's null). By default that of ``vocabulary``, else a
        file label named null, none, background, idle, rest or other, else "null" added at id 0.
    units : {"s", "frames"}, optional
        Units of start and end; by default frames when the column names say so, else seconds.
    replace_labels : bool
        Replace labels the session already has instead of refusing.

    Raises
    ------
    HaraInputError
        For a missing column, a non-number, an unknown label, overlapping or unordered rows,
        or a row outside the recording; each names the file and line.
    """
    if recording.labels is not None and not replace_labels:
        raise HaraInputError("The session already has labels; pass --replace-labels (or --force) to replace them.")
    if len(recording) == 0:
        raise HaraInputError("The session has no frames to label.")
    table = read_table(path)
    source = table.source
    start_name = _find(table.names, START_COLUMNS)
    end_name = _find(table.names, END_COLUMNS)
    duration_name = _find(table.names, DURATION_COLUMNS)
    label_name = _find(table.names, LABEL_COLUMNS)
    for role, found, options in (("start", start_name, START_COLUMNS), ("label", label_name, LABEL_COLUMNS)):
        if found is None:
            raise HaraInputError(f"{source}, {table.row_word} 1: no {role} column; name it one of {', '.join(options)}.")
    if end_name is None and duration_name is None:
        raise HaraInputError(
            f"{source}, {table.row_word} 1: no end column; name it one of {', '.join(END_COLUMNS + DURATION_COLUMNS)}."
        )
    assert start_name is not None and label_name is not None
    chosen_units = units or ("frames" if "frame" in start_name.lower() else "s")
    if chosen_units not in ("s", "frames"):
        raise HaraInputError(f"Label units must be 's' or 'frames'. Got {units!r} instead.")
    starts = _numbers(table, start_name)
    ends = _numbers(table, end_name) if end_name is not None else starts + _numbers(table, duration_name or "")
    labels = [str(v).strip() for v in table.columns[label_name]]
    lines = table.row_lines
    assumptions = [Assumption("columns", f"start {start_name!r}, " + (f"end {end_name!r}" if end_name else
                              f"duration {duration_name!r}") + f", label {label_name!r}", "the header", "")]
    times = recording.times_s
    period = recording.frame_period_s
    session_start, session_end = float(times[0]), float(times[-1] + period)
    if chosen_units == "frames":
        starts, ends = _frames_to_seconds(table, starts, ends, times, period)
        assumptions.append(Assumption("units", "frames: session frame indices from 0, end frame inclusive",
                                      "given" if units else "the column names", "--units"))
    else:
        assumptions.append(Assumption("units", "seconds on the session's clock", "given" if units else
                                      "the column names", "--units"))
    vocab, vocab_assumption = _vocabulary(labels, vocabulary, background, table)
    assumptions.append(vocab_assumption)
    bounds: list[float] = []
    ids: list[int] = []
    filled: list[bool] = []  # per segment: a gap the import filled (merged with a background row it touches)
    gaps = 0
    cursor = session_start
    for i, (start, end, label) in enumerate(zip(starts, ends, labels, strict=True)):
        where = f"{source}, {table.row_word} {lines[i]}"
        if not (np.isfinite(start) and np.isfinite(end)) or end <= start:
            raise HaraInputError(f"{where}: the segment must end after it starts. Got {start} to {end} instead.")
        if start < session_start - TOLERANCE_S or end > session_end + TOLERANCE_S:
            raise HaraInputError(
                f"{where}: the segment {start:.6g} to {end:.6g} s lies outside the recording "
                f"({session_start:.6g} to {session_end:.6g} s)."
            )
        if label not in vocab.names:
            raise HaraInputError(f"{where}: unknown label {label!r}; the labels are {', '.join(vocab.names)}.")
        if start < cursor - TOLERANCE_S:
            raise HaraInputError(
                f"{where}: the segment starting at {start:.6g} s overlaps the one before it (which ends at "
                f"{cursor:.6g} s), or the rows are not in time order."
            )
        if start > cursor + TOLERANCE_S:
            _add_background(bounds, ids, filled, cursor, vocab.background_id)
            gaps += 1
            cursor = start
        end = min(end, session_end)
        if end <= cursor:
            raise HaraInputError(f"{where}: the segment is empty after the one before it.")
        if label == vocab.background and ids and ids[-1] == vocab.background_id and filled[-1]:
            filled[-1] = False  # a background row right after a filled gap: one segment
        else:
            bounds.append(cursor)
            ids.append(vocab.id(label))
            filled.append(False)
        cursor = end
    if not ids:
        raise HaraInputError(f"{source}: no segments in the file.")
    if session_end > cursor + TOLERANCE_S:
        _add_background(bounds, ids, filled, cursor, vocab.background_id)
        gaps += 1
        cursor = session_end
    bounds.append(cursor)
    segments = Segments(np.array(bounds), np.array(ids), vocab)
    notes = [f"{len(labels)} rows; {gaps} gaps filled with the background label {vocab.background!r}"]
    report = ImportReport("labels", source, len(segments), 0.0, tuple(assumptions), notes=tuple(notes))
    metadata = dict(recording.metadata)
    metadata["import.labels"] = report.summary()
    return ImportResult(dataclasses.replace(recording, labels=segments, metadata=metadata), report)


def _add_background(bounds: list[float], ids: list[int], filled: list[bool], start: float, background: int) -> None:
    """A filled gap from ``start``: one more background segment, or the background row before it extended."""
    if ids and ids[-1] == background:
        return  # the background segment before it runs on
    bounds.append(start)
    ids.append(background)
    filled.append(True)


def _frames_to_seconds(table: Table, starts: np.ndarray, ends: np.ndarray, times: np.ndarray,
                       period: float) -> tuple[np.ndarray, np.ndarray]:
    for values in (starts, ends):
        bad = np.flatnonzero(np.isfinite(values) & ((values != np.round(values)) | (values < 0)
                                                      | (values >= times.size)))
        if bad.size:
            i = int(bad[0])
            raise HaraInputError(
                f"{table.source}, {table.row_word} {table.row_lines[i]}: frame {values[i]:g} is not a frame of the "
                f"recording (0 to {times.size - 1})."
            )
    start_index = np.nan_to_num(starts, nan=0).astype(np.int64)
    end_index = np.nan_to_num(ends, nan=0).astype(np.int64)
    start_s = np.where(np.isfinite(starts), times[start_index], np.nan)
    end_s = np.where(np.isfinite(ends), times[end_index] + period, np.nan)
    return start_s, end_s


def _vocabulary(labels: list[str], vocabulary: LabelVocabulary | None, background: str | None,
                table: Table) -> tuple[LabelVocabulary, Assumption]:
    if vocabulary is not None:
        if background is not None and background != vocabulary.background:
            vocabulary = LabelVocabulary(vocabulary.names, background)
        return vocabulary, Assumption("vocabulary", ", ".join(vocabulary.names) + f" (background "
                                      f"{vocabulary.background!r})", "given", "--labels, --background")
    names = list(dict.fromkeys(labels))
    for i, label in enumerate(labels):
        if not label:
            raise HaraInputError(f"{table.source}, {table.row_word} {table.row_lines[i]}: the label is blank.")
    if background is None:
        background = next((n for n in names if n.lower() in BACKGROUND_NAMES), None)
        basis = "the file's labels in order of first appearance"
        if background is None:
            names.insert(0, "null")
            background = "null"
            basis += "; no background label among them, so 'null' was added at id 0"
    else:
        basis = "the file's labels; background given"
        if background not in names:
            names.insert(0, background)
    vocab = LabelVocabulary(tuple(names), background)
    return vocab, Assumption("vocabulary", ", ".join(vocab.names) + f" (background {background!r})", basis,
                             "--labels, --background")
