"""Generic pose tables, CSV or Parquet, in long or wide layout (see ``docs/importers.md``).

Long: one row per body and frame::

    time_s,body,x,y,z,qx,qy,qz,qw,valid
    0.000,cup,0.41,0.10,0.80,0,0,0,1,1

Wide: one row per frame, seven columns per body named ``BODY.x ... BODY.qw`` (optional
``BODY.valid``); the separator may also be ``_``, ``:`` or ``/``::

    time_s,cup.x,cup.y,cup.z,cup.qx,cup.qy,cup.qz,cup.qw
    0.000,0.41,0.10,0.80,0,0,0,1

Positions in metres and a z-up world unless told otherwise; quaternions scalar last.
A blank cell, NaN, or ``valid`` 0/false marks a pose that was not tracked.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.importers.bodies import (
    UNIT_SCALES_M,
    UNIT_WORDS,
    BodyMapping,
    PoseTracks,
    SourceBody,
    check_positions,
    convert_up_axis,
    guess_length_unit,
    map_bodies,
    normalize_quaternions,
    scene_for_bodies,
)
from hara.importers.csv_text import csv_rows
from hara.importers.report import Assumption, ImportReport, ImportResult
from hara.importers.session import check_frame_times
from hara.recording import Recording
from hara.scene import Scene

TIME_COLUMNS = ("time_s", "time", "t", "timestamp", "seconds")
BODY_COLUMNS = ("body", "name", "object", "rigid_body")
POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")
_WIDE_COLUMN = re.compile(r"^(?P<body>.+?)[._:/](?P<field>x|y|z|qx|qy|qz|qw|valid)$", re.IGNORECASE)
_TRUE = {"1", "true", "yes", "t", "y", "1.0"}
_FALSE = {"0", "false", "no", "f", "n", "0.0"}


@dataclass(frozen=True)
class Table:
    """Columns of a CSV or Parquet file as text or numbers, and where each row came from."""

    source: str
    columns: dict[str, list[str]]
    names: tuple[str, ...]
    row_lines: NDArray[np.int64]  # 1-based line (CSV) or row number (Parquet) of each row
    row_word: str  # "line" or "row"
    header_line: int = 1  # 1-based line of the header (CSV)


#: The first bytes of .xlsx/.ods (zip) and .xls (OLE2) files.
_SPREADSHEET_SIGNATURES = (b"PK\x03\x04", b"\xd0\xcf\x11\xe0")


def read_table(path: str | Path) -> Table:
    """Columns of a ``.csv`` or ``.parquet`` file (text for CSV).

    Raises
    ------
    HaraInputError
        For a missing or unreadable file, a missing header, or a row with a different
        number of cells than the header (a truncated file); with the line.
    """
    path = Path(path)
    if not path.is_file():
        raise HaraInputError(f"{path}: no such file.")
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowException) as exc:
            raise HaraInputError(f"{path}: not a readable Parquet file ({exc}).") from exc
        columns: dict[str, list[str]] = {}
        for name in table.column_names:
            values = table.column(name).to_pylist()
            columns[name.strip()] = ["" if v is None else str(v) for v in values]
        return Table(str(path), columns, tuple(columns), np.arange(1, table.num_rows + 1), "row")
    with path.open("rb") as handle:
        if handle.read(4) in _SPREADSHEET_SIGNATURES:
            raise HaraInputError(f"{path}: a spreadsheet workbook (Excel or OpenDocument), not a CSV file; "
                                 "save the sheet as CSV (or Parquet).")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise HaraInputError(f"{path}: not a text CSV file.") from None
    rows = csv_rows(text, source=str(path))
    first = 0
    while first < len(rows) and (not any(c.strip() for c in rows[first]) or rows[first][0].startswith("#")):
        first += 1
    if first == len(rows):
        raise HaraInputError(f"{path}: the file is empty.")
    header = [c.strip() for c in rows[first]]
    while header and not header[-1]:
        header.pop()
    body = [(i + 1, r) for i, r in enumerate(rows) if i > first and any(c.strip() for c in r)]
    columns = {name: [] for name in header}
    for position, (line, row) in enumerate(body):
        cells = [c.strip() for c in row]
        while len(cells) > len(header) and not cells[-1]:
            cells.pop()
        if len(cells) != len(header):
            cut = position == len(body) - 1 and not text.endswith(("\n", "\r"))
            tail = "; the file is truncated" if cut or len(cells) < len(header) else ""
            raise HaraInputError(f"{path}, line {line}: {len(cells)} cells where the header has {len(header)}{tail}.")
        for name, cell in zip(header, cells, strict=True):
            columns[name].append(cell)
    return Table(str(path), columns, tuple(header), np.array([line for line, _ in body], dtype=np.int64), "line",
                 header_line=first + 1)


def _numbers(table: Table, name: str) -> NDArray[np.float64]:
    cells = table.columns[name]
    out = np.full(len(cells), np.nan)
    for i, cell in enumerate(cells):
        if cell == "" or cell.lower() == "nan":
            continue
        try:
            out[i] = float(cell)
        except (TypeError, ValueError):
            raise HaraInputError(
                f"{table.source}, {table.row_word} {table.row_lines[i]}, column {name!r}: {cell!r} is not a number."
            ) from None
    return out


def _flags(table: Table, name: str) -> NDArray[np.bool_]:
    out = np.ones(len(table.columns[name]), dtype=bool)
    for i, cell in enumerate(table.columns[name]):
        word = str(cell).strip().lower()
        if word in _FALSE:
            out[i] = False
        elif word not in _TRUE:
            raise HaraInputError(
                f"{table.source}, {table.row_word} {table.row_lines[i]}, column {name!r}: {cell!r} is not 0/1 or "
                "true/false."
            )
    return out


def _find(names: Sequence[str], candidates: Sequence[str]) -> str | None:
    lowered = {n.lower(): n for n in names}
    return next((lowered[c] for c in candidates if c in lowered), None)


def _long_tracks(table: Table, time_name: str, body_name: str) -> tuple[NDArray[np.float64], list[SourceBody],
                                                                       NDArray[np.float64]]:
    missing = [f for f in POSE_FIELDS if _find(table.names, (f,)) is None]
    if missing:
        raise HaraInputError(
            f"{table.source}, {table.row_word} 1: a long table needs the columns time_s, body, "
            f"{', '.join(POSE_FIELDS)}; {missing[0]!r} is missing."
        )
    times = _numbers(table, time_name)
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise HaraInputError(f"{table.source}, {table.row_word} {table.row_lines[bad[0]]}: the time is blank.")
    body_names = [str(b).strip() for b in table.columns[body_name]]
    for i, label in enumerate(body_names):
        if not label:
            raise HaraInputError(f"{table.source}, {table.row_word} {table.row_lines[i]}: the body name is blank.")
    kind_name = _find(table.names, ("kind",))
    kinds = [str(k).strip().lower() for k in table.columns[kind_name]] if kind_name else ["body"] * len(body_names)
    for i, kind in enumerate(kinds):
        if kind not in ("body", "object", "joint"):
            raise HaraInputError(f"{table.source}, {table.row_word} {table.row_lines[i]}: the kind must be object or "
                                 f"joint. Got {kind!r} instead.")
    labels = [f"{kind}:{name}" for kind, name in zip(kinds, body_names, strict=True)]
    names = list(dict.fromkeys(labels))
    first_row = {name: labels.index(name) for name in names}
    values = np.stack([_numbers(table, _find(table.names, (f,)) or f) for f in POSE_FIELDS], axis=1)
    valid_name = _find(table.names, ("valid",))
    if valid_name is not None:
        values[~_flags(table, valid_name)] = np.nan
    frame_times, frame_index = np.unique(times, return_inverse=True)
    body_index = np.array([names.index(label) for label in labels])
    slots = frame_index * len(names) + body_index
    unique_slots, first = np.unique(slots, return_index=True)
    if unique_slots.size != slots.size:
        seen = np.zeros(slots.size, dtype=bool)
        seen[first] = True
        row = int(np.flatnonzero(~seen)[0])
        raise HaraInputError(
            f"{table.source}, {table.row_word} {table.row_lines[row]}: a second row for {body_names[row]!r} at "
            f"{times[row]} s."
        )
    label_of = dict(zip(labels, zip(body_names, kinds, strict=True), strict=True))
    poses = np.full((frame_times.size, len(names), 7), np.nan)
    poses[frame_index, body_index] = values
    bodies = [
        SourceBody(label_of[key][0], "", label_of[key][1], f"{table.row_word} {table.row_lines[first_row[key]]}")
        for key in names
    ]
    return frame_times, bodies, poses


def _wide_tracks(table: Table, time_name: str) -> tuple[NDArray[np.float64], list[SourceBody], NDArray[np.float64]]:
    fields: dict[str, dict[str, str]] = {}
    for name in table.names:
        match = _WIDE_COLUMN.match(name)
        if match is not None:
            fields.setdefault(match["body"], {})[match["field"].lower()] = name
    bodies = [b for b, f in fields.items() if all(p in f for p in POSE_FIELDS)]
    if not bodies:
        raise HaraInputError(
            f"{table.source}, {table.row_word} 1: neither a long table (no 'body' column) nor a wide one "
            "(no columns BODY.x, BODY.y, BODY.z, BODY.qx, BODY.qy, BODY.qz, BODY.qw)."
        )
    times = _numbers(table, time_name)
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise HaraInputError(f"{table.source}, {table.row_word} {table.row_lines[bad[0]]}: the time is blank.")
    poses = np.stack([np.stack([_numbers(table, fields[b][p]) for p in POSE_FIELDS], axis=1) for b in bodies], axis=1)
    for slot, body in enumerate(bodies):
        if "valid" in fields[body]:
            poses[~_flags(table, fields[body]["valid"]), slot] = np.nan
    order = np.argsort(times, kind="stable")
    sources = [SourceBody(b, "", "body", f"{table.row_word} 1, column {fields[b]['x']!r}") for b in bodies]
    return times[order], sources, poses[order]


def import_pose_table(
    path: str | Path,
    *,
    scene: Scene | None = None,
    mapping: BodyMapping | None = None,
    layout: str | None = None,
    units: str | None = None,
    up: str = "z",
    drop_unmapped: bool = False,
) -> ImportResult:
    """A recording from a long or wide pose table (CSV or Parquet).

    Parameters
    ----------
    path : path
        ``.csv`` or ``.parquet``.
    scene, mapping, drop_unmapped
        As for :func:`~hara.importers.motive_csv.import_motive_csv`.
    layout : {"long", "wide"}, optional
        By default long when there is a ``body`` column, else wide.
    units : {"mm", "cm", "m"}, optional
        By default guessed from the magnitudes (metres unless they are implausibly large).
    up : {"z", "y"}
        The table's up axis; y-up tables are rotated to hara's z-up.

    Raises
    ------
    HaraInputError
        For a missing column, a value that is not a number, a repeated (time, body) row,
        a truncated row, or a body that cannot be mapped; each names the file and line.
    """
    table = read_table(path)
    if table.row_lines.size == 0:
        where = f"{table.source}, line {table.header_line}" if table.row_word == "line" else table.source
        raise HaraInputError(f"{where}: the table has a header but no rows.")
    source = table.source
    time_name = _find(table.names, TIME_COLUMNS)
    if time_name is None:
        raise HaraInputError(
            f"{source}, {table.row_word} 1: no time column; name it one of {', '.join(TIME_COLUMNS)} (seconds)."
        )
    body_name = _find(table.names, BODY_COLUMNS)
    chosen = layout or ("long" if body_name is not None else "wide")
    if chosen not in ("long", "wide"):
        raise HaraInputError(f"The table layout must be 'long' or 'wide'. Got {layout!r} instead.")
    if chosen == "long":
        if body_name is None:
            raise HaraInputError(f"{source}, {table.row_word} 1: a long table needs a body column "
                                 f"({', '.join(BODY_COLUMNS)}).")
        times, bodies, poses = _long_tracks(table, time_name, body_name)
    else:
        times, bodies, poses = _wide_tracks(table, time_name)
    times = check_frame_times(times, source=source)
    check_positions(poses[..., :3], [body.name for body in bodies], source=source)
    assumptions = [Assumption("layout", chosen, "given" if layout else "the columns", "--layout")]
    if units is None:
        unit = guess_length_unit(poses[..., :3])
        assumptions.append(Assumption("length units", UNIT_WORDS[unit], "guessed from the magnitudes", "--units",
                                      guessed=True))
    elif units in UNIT_SCALES_M:
        unit = units
        assumptions.append(Assumption("length units", UNIT_WORDS[unit], "given", "--units"))
    else:
        raise HaraInputError(f"Length units must be one of mm, cm, m. Got {units!r} instead.")
    quaternions, deviation = normalize_quaternions(poses[..., 3:])
    poses = np.concatenate([poses[..., :3] * UNIT_SCALES_M[unit], quaternions], axis=2)
    poses[~np.isfinite(poses).all(axis=2)] = np.nan
    assumptions.append(Assumption("up axis", "z up, as hara" if up == "z" else "y up, rotated to z up",
                                  "hara's convention" if up == "z" else "given", "--up"))
    poses = convert_up_axis(poses, up)
    rate = 1.0 / float(np.median(np.diff(times))) if times.size > 1 else 0.0
    assumptions.append(Assumption("frame rate", f"{rate:.6g} Hz", "the median step of the time column", "",
                                  guessed=True))
    tracks = PoseTracks(times, tuple(bodies), poses)
    notes: list[str] = []
    if scene is None:
        scene = scene_for_bodies(bodies, name=Path(source).stem, source=source)
        notes.append(f"no scene given: made one of the table's {len(scene.objects)} bodies (5 cm boxes without "
                     "properties); save it with --save-scene and edit it")
    mapped = map_bodies(tracks, scene, mapping, drop_unmapped=drop_unmapped, source=source)
    if deviation > 1e-3:
        notes.append(f"quaternion norms deviated from 1 by up to {deviation:.3g}; normalized")
    gaps = (~np.isfinite(poses).all(axis=2)).sum(axis=0)
    notes += [f"{b.name}: {int(n)} of {times.size} frames without a pose (NaN)" for b, n in zip(bodies, gaps,
                                                                                               strict=True) if n]
    report = ImportReport("table", source, int(times.size), rate, tuple(assumptions), mapped.mapped,
                          mapped.untracked, mapped.dropped, tuple(notes))
    recording = Recording(scene=scene, times_s=times, object_poses=mapped.object_poses,
                          joint_poses=mapped.joint_poses, source="import",
                          metadata={"import.table": report.summary()})
    return ImportResult(recording, report)
