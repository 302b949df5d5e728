"""OptiTrack Motive CSV exports: rigid bodies and skeleton bones.

A Motive export starts with a key/value row (``Format Version,1.23,...,Export Frame
Rate,120,...,Rotation Type,Quaternion,Length Units,Millimeters,...``), then header rows
named in their second cell: ``Type``, ``Name``, ``ID``, a row of column kinds
(``Rotation``/``Position``) and the column titles ``Frame,Time (Seconds),X,Y,Z,W,...``.
Each data row is one frame; a blank cell is a sample the cameras did not see.

:func:`read_motive_csv` decodes the file as it is (file units, file axes);
:func:`import_motive_csv` turns it into a :class:`~hara.recording.Recording` and states
every assumption it made. Files re-saved by a spreadsheet (numbers reformatted, trailing
commas, a blank row lost) read the same.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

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

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_POSE_TYPES = {"Rigid Body": "rigid body", "Bone": "bone"}
_MARKER_TYPES = ("Marker", "Rigid Body Marker", "Bone Marker")
_UNIT_NAMES = {"millimeters": "mm", "millimetres": "mm", "centimeters": "cm", "centimetres": "cm",
               "meters": "m", "metres": "m"}


@dataclass(frozen=True)
class MotiveBody:
    """One rigid body, bone or marker of an export, and where its columns are.

    Attributes
    ----------
    type : str
        Motive's type: "Rigid Body", "Bone", "Marker", "Rigid Body Marker", "Bone Marker".
    name, body_id : str
        As in the Name and ID rows.
    column : int
        Its first column, 1-based as a spreadsheet counts.
    position_columns : tuple of int
        0-based columns of X, Y, Z position.
    rotation_columns : tuple of int
        0-based columns of X, Y, Z, W (quaternion) or X, Y, Z (Euler); empty for a marker.
    """

    type: str
    name: str
    body_id: str
    column: int
    position_columns: tuple[int, ...]
    rotation_columns: tuple[int, ...]


@dataclass(frozen=True)
class MotiveTake:
    """A Motive CSV export decoded as written: file units, file axes.

    Attributes
    ----------
    path : Path
    header : dict of str to str
        The key/value pairs of the first row ("Export Frame Rate": "120.000000", ...).
    frame_numbers : ndarray of int, shape (T,)
    times_s : ndarray, shape (T,)
        The Time (Seconds) column.
    bodies : tuple of MotiveBody
        Rigid bodies and bones, in file order.
    positions : ndarray, shape (T, B, 3)
        In the file's length unit; NaN for blank cells.
    rotations : ndarray, shape (T, B, 4) or (T, B, 3)
        Quaternions (x, y, z, w), or Euler angles in degrees (X, Y, Z columns) when
        ``rotation_type`` is an order such as "XYZ".
    markers : tuple of MotiveBody
        Position-only columns (markers), in file order.
    marker_positions : ndarray, shape (T, M, 3)
    rotation_type : str
        "Quaternion" or one of :data:`EULER_ORDERS`.
    first_data_line : int
        The 1-based line of the first frame.
    name_line : int
        The 1-based line of the Name row.
    short_rows : int
        Rows with fewer cells than the header (their missing trailing cells read as blank).
    """

    path: Path
    header: dict[str, str]
    frame_numbers: NDArray[np.int64]
    times_s: NDArray[np.float64]
    bodies: tuple[MotiveBody, ...]
    positions: NDArray[np.float64]
    rotations: NDArray[np.float64]
    markers: tuple[MotiveBody, ...]
    marker_positions: NDArray[np.float64]
    rotation_type: str
    first_data_line: int
    name_line: int = 4
    short_rows: int = 0

    def __len__(self) -> int:
        return int(self.times_s.size)

    def header_float(self, key: str) -> float | None:
        value = self.header.get(key, "").strip()
        try:
            return float(value)
        except ValueError:
            return None

    @property
    def export_frame_rate_hz(self) -> float | None:
        return self.header_float("Export Frame Rate") or self.header_float("Capture Frame Rate")

    @property
    def length_unit(self) -> str | None:
        """"mm", "cm" or "m" from the header's Length Units, None when it has none."""
        return _UNIT_NAMES.get(self.header.get("Length Units", "").strip().lower())

    def body(self, name: str) -> int:
        """Index of the rigid body or bone called ``name`` on the body axis."""
        for index, body in enumerate(self.bodies):
            if body.name == name:
                return index
        raise KeyError(f"{self.path}: no rigid body or bone {name!r}; it has {[b.name for b in self.bodies]}.")


# --------------------------------------------------------------------------------------
# Reading


def _cells_text(path: Path) -> str:
    if not path.is_file():
        raise HaraInputError(f"{path}: no such file.")
    raw = path.read_bytes()
    for encoding in ("utf-8-sig", "cp1252"):
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            continue
    raise HaraInputError(f"{path}: not a text CSV file.")


def _trimmed(row: list[str]) -> list[str]:
    end = len(row)
    while end and not row[end - 1].strip():
        end -= 1
    return [cell.strip() for cell in row[:end]]


def _header_pairs(row: list[str]) -> dict[str, str]:
    cells = [c.strip() for c in row]
    return {cells[i]: cells[i + 1] if i + 1 < len(cells) else "" for i in range(0, len(cells), 2) if cells[i]}


#: Frame numbers beyond this are damage: a week at 10,000 Hz is 6e9 frames.
MAX_FRAME_NUMBER = 1e12


#: Frame rates a header may state, Hz: below or above is damage (Motive exports 1 to 1,000 Hz or so).
HEADER_RATES_HZ = (1e-3, 1e6)


def _plausible_rate(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return False
    return math.isfinite(value) and HEADER_RATES_HZ[0] <= value <= HEADER_RATES_HZ[1]


def read_motive_csv(path: str | Path) -> MotiveTake:
    """Decode a Motive CSV export as written (file units and axes; see :class:`MotiveTake`).

    Raises
    ------
    HaraInputError
        Naming the file and line: no Motive header row, a missing Type, Name or column-title
        row, a cell that is not a number, a truncated last row, fewer frames than the header's
        "Total Exported Frames", or frame times that do not increase.
    """
    path = Path(path)
    text = _cells_text(path)
    rows = csv_rows(text, source=str(path))
    if not rows or not rows[0] or rows[0][0].strip() != "Format Version":
        raise HaraInputError(
            f"{path}, line 1: not a Motive CSV export; its first row must start with 'Format Version'."
        )
    header = _header_pairs(rows[0])
    line = 1
    while line < len(rows) and not _trimmed(rows[line]):
        line += 1
    named: dict[str, tuple[int, list[str]]] = {}
    for expected in ("Type", "Name", "ID"):
        cells = rows[line] if line < len(rows) else []
        label = cells[1].strip() if len(cells) > 1 else ""
        if label == expected:
            named[expected] = (line, cells)
            line += 1
        elif expected != "ID":
            got = ",".join(_trimmed(cells))[:40] or "an empty row"
            raise HaraInputError(
                f"{path}, line {line + 1}: expected Motive's '{expected}' header row (',{expected},...'); "
                f"got {got!r}. Is a header row missing?"
            )
    kinds = rows[line] if line < len(rows) else []
    if kinds and kinds[0].strip() == "Frame":  # an export without a kinds row
        kinds = []
    else:
        line += 1
    titles = rows[line] if line < len(rows) else []
    if not titles or titles[0].strip() != "Frame":
        raise HaraInputError(
            f"{path}, line {line + 1}: expected the column titles 'Frame,Time (Seconds),X,Y,Z,...'. "
            "Is a header row missing?"
        )
    width = len(_trimmed(titles))
    types, names = named["Type"][1], named["Name"][1]
    ids = named["ID"][1] if "ID" in named else []

    def cell(row: list[str], column: int) -> str:
        return row[column].strip() if column < len(row) else ""

    groups: dict[tuple[str, str, str], list[int]] = {}
    for column in range(2, width):
        key = (cell(types, column), cell(names, column), cell(ids, column))
        groups.setdefault(key, []).append(column)
    bodies: list[MotiveBody] = []
    markers: list[MotiveBody] = []
    dropped_types: set[str] = set()
    for (body_type, name, body_id), columns in groups.items():
        position = _axis_columns(columns, kinds, titles, "Position", "XYZ")
        rotation = _axis_columns(columns, kinds, titles, "Rotation", "XYZW") or _axis_columns(
            columns, kinds, titles, "Rotation", "XYZ"
        )
        if not kinds:  # no kinds row: a marker-only export with X,Y,Z titles
            position = _axis_columns(columns, [], titles, "", "XYZ")
        where_column = columns[0] + 1
        if body_type in _POSE_TYPES and position and rotation:
            bodies.append(MotiveBody(body_type, name, body_id, where_column, position, rotation))
        elif body_type in _MARKER_TYPES and position:
            markers.append(MotiveBody(body_type, name, body_id, where_column, position, ()))
        else:
            dropped_types.add(body_type or "untyped")
    first_data = line + 1
    data_rows, short_rows = _data_rows(path, rows, first_data, width, text.endswith(("\n", "\r")))
    values = _numbers(path, data_rows, first_data, width, titles)
    count = values.shape[0]
    if count == 0:
        raise HaraInputError(f"{path}, line {first_data + 1}: the export has no frames.")
    total = header.get("Total Exported Frames", "").strip()
    if total.isdigit() and count < int(total):
        raise HaraInputError(
            f"{path}, line {first_data + count}: the file ends after {count} frames but its header says "
            f"'Total Exported Frames' {total}; it is truncated."
        )
    frames = values[:, 0]
    if not np.isfinite(frames).all():
        bad = int(np.flatnonzero(~np.isfinite(frames))[0])
        raise HaraInputError(f"{path}, line {first_data + bad + 1}: the Frame cell is blank.")
    odd = (frames != np.round(frames)) | (np.abs(frames) > MAX_FRAME_NUMBER)
    if odd.any():
        bad = int(np.flatnonzero(odd)[0])
        raise HaraInputError(f"{path}, line {first_data + bad + 1}: the Frame cell {float(frames[bad])!r} is not a frame "
                             f"number (a whole number below {MAX_FRAME_NUMBER:.0e}).")
    times = check_frame_times(values[:, 1], source=str(path), first_line=first_data + 1)
    rotation_type = header.get("Rotation Type", "Quaternion").strip() or "Quaternion"
    if rotation_type != "Quaternion" and rotation_type.upper() not in EULER_ORDERS:
        raise HaraInputError(
            f"{path}, line 1: unknown 'Rotation Type' {rotation_type!r}; Motive writes Quaternion or one of "
            f"{', '.join(EULER_ORDERS)}."
        )
    rotation_width = 4 if rotation_type == "Quaternion" else 3
    for body in bodies:
        if len(body.rotation_columns) != rotation_width:
            raise HaraInputError(
                f"{path}, line {named['Name'][0] + 1}, column {body.column}: the {body.type} {body.name!r} has "
                f"{len(body.rotation_columns)} rotation columns, but the header's Rotation Type "
                f"{rotation_type!r} needs {rotation_width}."
            )
    return MotiveTake(
        path=path,
        header=header,
        frame_numbers=frames.astype(np.int64),
        times_s=times,
        bodies=tuple(bodies),
        positions=_gather(values, [b.position_columns for b in bodies], 3),
        rotations=_gather(values, [b.rotation_columns for b in bodies], rotation_width),
        markers=tuple(markers),
        marker_positions=_gather(values, [m.position_columns for m in markers], 3),
        rotation_type=rotation_type.upper() if rotation_type != "Quaternion" else rotation_type,
        first_data_line=first_data + 1,
        name_line=named["Name"][0] + 1,
        short_rows=short_rows,
    )


def _axis_columns(
    columns: list[int], kinds: list[str], titles: list[str], kind: str, axes: str
) -> tuple[int, ...]:
    found: dict[str, int] = {}
    for column in columns:
        column_kind = kinds[column].strip() if column < len(kinds) else ""
        title = titles[column].strip() if column < len(titles) else ""
        if column_kind == kind and title in axes and title not in found:
            found[title] = column
    if set(found) != set(axes):
        return ()
    return tuple(found[a] for a in axes)


def _data_rows(
    path: Path, rows: list[list[str]], first: int, width: int, ends_with_newline: bool
) -> tuple[list[list[str]], int]:
    body = rows[first:]
    while body and not _trimmed(body[-1]):
        body.pop()
    short = 0
    for offset, row in enumerate(body):
        if len(row) >= width:
            continue
        is_last = offset == len(body) - 1
        if is_last and not ends_with_newline:
            raise HaraInputError(
                f"{path}, line {first + offset + 1}: the last row has {len(row)} of {width} cells and the file "
                "ends without a line break; it is truncated."
            )
        short += 1
    return body, short


def _numbers(path: Path, rows: list[list[str]], first: int, width: int, titles: list[str]) -> NDArray[np.float64]:
    values = np.full((len(rows), width), np.nan)
    for offset, row in enumerate(rows):
        for column in range(min(width, len(row))):
            text = row[column].strip()
            if not text:
                continue
            try:
                values[offset, column] = float(text)
            except ValueError:
                title = titles[column].strip() if column < len(titles) else ""
                raise HaraInputError(
                    f"{path}, line {first + offset + 1}, column {column + 1} ({title}): {text!r} is not a number."
                ) from None
    return values


def _gather(values: NDArray[np.float64], columns: list[tuple[int, ...]], width: int) -> NDArray[np.float64]:
    if not columns:
        return np.zeros((values.shape[0], 0, width))
    return np.stack([values[:, list(c)] for c in columns], axis=1)


# --------------------------------------------------------------------------------------
# Importing


def _start_time_unix(text: str) -> float | None:
    """Motive's "2019-12-02 03.00.20.782 PM" as Unix seconds (the file names no zone: read as UTC)."""
    match = re.fullmatch(r"(\d{4})-(\d{2})-(\d{2}) (\d{1,2})\.(\d{2})\.(\d{2})(?:\.(\d{1,6}))?\s*(AM|PM)?", text.strip())
    if match is None:
        return None
    year, month, day, hour, minute, second = (int(g) for g in match.groups()[:6])
    fraction = float(f"0.{match.group(7)}") if match.group(7) else 0.0
    if match.group(8) == "PM" and hour < 12:
        hour += 12
    elif match.group(8) == "AM" and hour == 12:
        hour = 0
    stamp = datetime(year, month, day, hour, minute, second, tzinfo=UTC)
    return stamp.timestamp() + fraction


def import_motive_csv(
    path: str | Path,
    *,
    scene: Scene | None = None,
    mapping: BodyMapping | None = None,
    units: str | None = None,
    up: str = "y",
    euler: str = "intrinsic",
    rate_hz: float | None = None,
    drop_unmapped: bool = False,
) -> ImportResult:
    """A recording from a Motive CSV export, and a report of what was assumed.

    Parameters
    ----------
    path : path
    scene : Scene, optional
        Rigid bodies and bones map onto its objects and joints (see
        :func:`~hara.importers.bodies.map_bodies`); without one, a scene of the file's
        bodies is made (5 cm boxes without properties) and the report says so.
    mapping : BodyMapping, optional
        Body name or id -> object or joint, where the names differ.
    units : {"mm", "cm", "m"}, optional
        Length unit of the file; by default the header's "Length Units", else guessed from
        the magnitudes (and reported as guessed).
    up : {"y", "z"}
        The file's up axis. Motive's world is y-up by default; it is rotated to hara's z-up.
    euler : {"intrinsic", "extrinsic"}
        How an Euler rotation order such as "XYZ" composes (only for Euler exports).
    rate_hz : float, optional
        The export's frame rate; by default the header's (Export, else Capture Frame Rate).
        Frame times are then frame number / rate.
    drop_unmapped : bool
        Leave out bodies that match nothing in ``scene`` instead of refusing the file.

    Raises
    ------
    HaraInputError
        For a malformed file (see :func:`read_motive_csv`), a file without rigid bodies or
        bones, or a body that cannot be mapped; each names the file and line.
    """
    take = read_motive_csv(path)
    source = str(take.path)
    if up not in ("y", "z"):
        raise HaraInputError(f"The up axis must be 'y' or 'z'. Got {up!r} instead.")
    if not take.bodies:
        found = f"{len(take.markers)} markers, positions only" if take.markers else "only Frame and Time columns"
        raise HaraInputError(
            f"{source}, line {take.first_data_line - 1}: the export has no rigid bodies or skeleton bones, "
            f"it holds {found}; export it from Motive with Rigid Bodies or Bones enabled."
        )
    assumptions: list[Assumption] = []
    check_positions(take.positions, [body.name for body in take.bodies], source=str(take.path))
    unit = _length_unit(take, units, assumptions)
    times, rate = _frame_times(take, assumptions, rate_hz)
    quaternions = _quaternions(take, euler, assumptions)
    quaternions, deviation = normalize_quaternions(quaternions)
    positions = take.positions * UNIT_SCALES_M[unit]
    untracked = ~(np.isfinite(positions).all(axis=2) & np.isfinite(quaternions).all(axis=2))
    poses = np.concatenate([positions, quaternions], axis=2)
    poses[untracked] = np.nan
    assumptions.append(
        Assumption(
            "up axis",
            "y up, rotated to hara's z up: (x, y, z) -> (x, -z, y), body frames too" if up == "y" else "z up, as hara",
            "Motive's default world" if up == "y" else "given",
            "--up",
        )
    )
    poses = convert_up_axis(poses, up)
    sources = tuple(
        SourceBody(b.name, b.body_id, _POSE_TYPES[b.type], f"line {take.name_line}, column {b.column}")
        for b in take.bodies
    )
    tracks = PoseTracks(times, sources, poses)
    notes: list[str] = []
    if scene is None:
        scene = scene_for_bodies(sources, name=take.path.stem, source=source)
        notes.append(
            f"no scene given: made one of the file's {len(scene.objects)} rigid bodies "
            f"(5 cm boxes without properties); save it with --save-scene and edit it"
        )
    mapped = map_bodies(tracks, scene, mapping, drop_unmapped=drop_unmapped, source=source)
    dropped = list(mapped.dropped)
    if take.markers:
        dropped.append(f"{len(take.markers)} markers (hara imports rigid bodies and bones, not single markers)")
    gaps = untracked.sum(axis=0)
    for body, missing in zip(take.bodies, gaps, strict=True):
        if missing:
            notes.append(f"{body.name}: {int(missing)} of {len(take)} frames blank (NaN)")
    if take.short_rows:
        notes.append(f"{take.short_rows} rows had fewer cells than the header; their missing cells read as blank")
    if deviation > 1e-3:
        notes.append(f"quaternion norms deviated from 1 by up to {deviation:.3g}; normalized")
    start = _start_time_unix(take.header.get("Capture Start Time", ""))
    if start is not None:
        assumptions.append(
            Assumption("start time", take.header["Capture Start Time"], "the header's Capture Start Time, read as "
                       "UTC (Motive writes no time zone)", "")
        )
    else:
        notes.append("the start time is unknown (no Capture Start Time that hara can read); set to 0")
    report = ImportReport(
        importer="motive-csv",
        source=source,
        frames=len(take),
        frame_rate_hz=rate,
        assumptions=tuple(assumptions),
        mapped=mapped.mapped,
        untracked=mapped.untracked,
        dropped=tuple(dropped),
        notes=tuple(notes),
    )
    recording = Recording(
        scene=scene,
        times_s=times,
        object_poses=mapped.object_poses,
        joint_poses=mapped.joint_poses,
        start_time_unix=start or 0.0,
        source="import",
        metadata={"import.motive_csv": report.summary(), "take": take.header.get("Take Name", "")},
    )
    return ImportResult(recording, report)


def _length_unit(take: MotiveTake, units: str | None, assumptions: list[Assumption]) -> str:
    if units is not None:
        if units not in UNIT_SCALES_M:
            raise HaraInputError(f"Length units must be one of mm, cm, m. Got {units!r} instead.")
        header = take.length_unit
        basis = "given" + (f" (the header says {take.header['Length Units']})" if header and header != units else "")
        assumptions.append(Assumption("length units", UNIT_WORDS[units], basis, "--units"))
        return units
    if take.length_unit is not None:
        assumptions.append(
            Assumption("length units", UNIT_WORDS[take.length_unit], "the header's 'Length Units'", "--units")
        )
        return take.length_unit
    guess = guess_length_unit(take.positions)
    assumptions.append(
        Assumption("length units", UNIT_WORDS[guess], "guessed from the magnitudes; the header names none",
                   "--units", guessed=True)
    )
    return guess


#: The Time column is taken as Motive's rounding of frame / rate when they agree this well, seconds.
TIME_COLUMN_ROUNDING_S = 0.0011


def _frame_times(take: MotiveTake, assumptions: list[Assumption], rate_hz: float | None) -> tuple[
    NDArray[np.float64], float
]:
    """Frame times and rate: frame number / header rate when the Time column agrees (it is rounded)."""
    if rate_hz is not None:
        if not rate_hz > 0:
            raise HaraInputError(f"The frame rate must be positive. Got {rate_hz} instead.")
        header = take.export_frame_rate_hz
        basis = "given" + (f" (the header says {header:g} Hz)" if header and header != rate_hz else "")
        assumptions.append(Assumption("frame rate", f"{rate_hz:g} Hz", basis, "--rate"))
        assumptions.append(Assumption("frame times", f"frame number / {rate_hz:g} Hz from the first Time "
                                      f"({take.times_s[0]:g} s)", "the given rate", "--rate"))
        return take.times_s[0] + (take.frame_numbers - take.frame_numbers[0]) / rate_hz, rate_hz
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        written = take.header.get(key, "").strip()
        if written and not _plausible_rate(written):
            raise HaraInputError(f"{take.path}, line 1: the header's '{key}' must be a positive number of Hz "
                                 f"({HEADER_RATES_HZ[0]:g} to {HEADER_RATES_HZ[1]:g}). Got {written!r} instead; pass "
                                 f"--rate to give the rate.")
        rate = take.header_float(key)
        if not rate:
            continue
        exact = take.times_s[0] + (take.frame_numbers - take.frame_numbers[0]) / rate
        deviation = float(np.max(np.abs(take.times_s - exact)))
        assumptions.append(Assumption("frame rate", f"{rate:g} Hz", f"the header's '{key}'", "--rate"))
        if deviation <= TIME_COLUMN_ROUNDING_S:
            assumptions.append(Assumption(
                "frame times", f"frame number / {rate:g} Hz from the first Time ({take.times_s[0]:g} s)",
                f"the Time column agrees within {1000 * deviation:.2g} ms (Motive rounds it)"))
            return exact, rate
        assumptions.append(Assumption(
            "frame times", "the Time (Seconds) column as written",
            f"it departs from frame number / rate by up to {1000 * deviation:.3g} ms (dropped or re-timed frames)"))
        return take.times_s, rate
    median = float(np.median(np.diff(take.times_s))) if len(take) > 1 else 0.0
    rate = 1.0 / median if median > 0 else 0.0
    assumptions.append(Assumption("frame rate", f"{rate:.6g} Hz", "the median step of the Time column; the "
                                  "header names none", "--rate", guessed=True))
    assumptions.append(Assumption("frame times", "the Time (Seconds) column as written", "the file"))
    return take.times_s, rate


def _quaternions(take: MotiveTake, euler: str, assumptions: list[Assumption]) -> NDArray[np.float64]:
    if take.rotation_type == "Quaternion":
        assumptions.append(Assumption("rotations", "quaternions (x, y, z, w)", "the header's 'Rotation Type'", ""))
        return take.rotations
    if euler not in ("intrinsic", "extrinsic"):
        raise HaraInputError(f"The Euler convention must be 'intrinsic' or 'extrinsic'. Got {euler!r} instead.")
    order = take.rotation_type
    sequence = order.upper() if euler == "intrinsic" else order.lower()
    angles = take.rotations  # columns X, Y, Z; the order says which turn comes first
    columns = ["XYZ".index(axis) for axis in order]
    flat = angles[..., columns].reshape(-1, 3)
    finite = np.isfinite(flat).all(axis=1)
    out = np.full((flat.shape[0], 4), np.nan)
    if finite.any():
        out[finite] = Rotation.from_euler(sequence, flat[finite], degrees=True).as_quat()
    assumptions.append(
        Assumption("rotations", f"Euler angles in degrees, order {order}, {euler} (turns about the "
                   f"{'body' if euler == 'intrinsic' else 'world'} axes)", "the header's 'Rotation Type'", "--euler")
    )
    return out.reshape(angles.shape[:-1] + (4,))
