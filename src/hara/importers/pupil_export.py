"""Pupil Player exports: ``gaze_positions.csv``, monocular and binocular 3D gaze.

The 3D fields are in the world (scene) camera's frame of the headset, in millimetres:
x right, y down, z forward. A row carries ``gaze_point_3d_*`` (where the gaze rays meet, or
a point along the one ray), and per eye ``eye_center{0,1}_3d_*`` and ``gaze_normal{0,1}_*``;
a monocular row fills the columns of its one eye (older exports: ``eye_center_3d_*`` and
``gaze_normal_3d_*``). :func:`read_pupil_gaze_csv` decodes the file as written;
:func:`gaze_rays_in_camera` makes hara's rays (origin and far point, metres) from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.importers.csv_text import csv_rows

#: Pupil Player's default minimum confidence for gaze.
DEFAULT_MIN_CONFIDENCE = 0.6
#: Distance of hara's far point along a gaze ray, metres.
DEFAULT_FAR_DISTANCE_M = 10.0

_REQUIRED = ("gaze_timestamp", "confidence")


@dataclass(frozen=True)
class PupilGaze:
    """Pupil gaze samples as the file gives them: Pupil's clock, camera frame, millimetres.

    Attributes
    ----------
    source : str
        The file or folder read.
    timestamps_s : ndarray, shape (G,)
        Pupil's clock, seconds, sorted.
    confidence : ndarray, shape (G,)
    gaze_points_mm : ndarray, shape (G, 3)
        ``gaze_point_3d``; NaN where the row has none (2D gaze).
    eye_centers_mm : ndarray, shape (G, 2, 3)
        Eye 0 and eye 1 centres; NaN for an eye the row does not use.
    gaze_normals : ndarray, shape (G, 2, 3)
        Unit gaze directions of eye 0 and eye 1; NaN likewise.
    norm_pos : ndarray, shape (G, 2)
        Normalized position in the world camera image.
    world_index : ndarray of int, shape (G,)
        World camera frame of each sample (-1 when unknown).
    reordered : int
        Samples that were out of time order in the file (now sorted).
    """

    source: str
    timestamps_s: NDArray[np.float64]
    confidence: NDArray[np.float64]
    gaze_points_mm: NDArray[np.float64]
    eye_centers_mm: NDArray[np.float64]
    gaze_normals: NDArray[np.float64]
    norm_pos: NDArray[np.float64]
    world_index: NDArray[np.int64]
    reordered: int = 0

    def __len__(self) -> int:
        return int(self.timestamps_s.size)

    @property
    def eyes_used(self) -> NDArray[np.int64]:
        """Per sample: 0 no 3D eye, 1 eye 0 only, 2 eye 1 only, 3 both, shape (G,)."""
        has = np.asarray(np.isfinite(self.eye_centers_mm).all(axis=2) & np.isfinite(self.gaze_normals).all(axis=2))
        return (has[:, 0].astype(np.int64) + 2 * has[:, 1].astype(np.int64)).astype(np.int64)

    @property
    def sample_rate_hz(self) -> float:
        """Samples per second over the file's span (0 for fewer than 2 samples)."""
        if len(self) < 2:
            return 0.0
        span = float(self.timestamps_s[-1] - self.timestamps_s[0])
        return (len(self) - 1) / span if span > 0 else 0.0


def find_gaze_csv(path: str | Path) -> Path:
    """The ``gaze_positions.csv`` of an export folder, or ``path`` itself when it is a CSV file.

    Raises
    ------
    HaraInputError
        When there is no such file.
    """
    path = Path(path)
    if path.is_file():
        return path
    candidate = path / "gaze_positions.csv"
    if candidate.is_file():
        return candidate
    if not path.exists():
        raise HaraInputError(f"{path}: no such file or folder.")
    raise HaraInputError(f"{path}: no gaze_positions.csv in this folder; is it a Pupil Player export?")


def read_pupil_gaze_csv(path: str | Path) -> PupilGaze:
    """Decode a Pupil Player ``gaze_positions.csv``.

    Blank lines before the header are skipped; blank cells are NaN.

    Raises
    ------
    HaraInputError
        Naming the file and line: a missing column, a cell that is not a number, a row
        with the wrong number of cells (a truncated file), or no samples.
    """
    path = find_gaze_csv(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise HaraInputError(f"{path}: not a text CSV file.") from None
    rows = csv_rows(text, source=str(path))
    header_index = 0
    while header_index < len(rows) and not any(c.strip() for c in rows[header_index]):
        header_index += 1
    if header_index == len(rows):
        raise HaraInputError(f"{path}: the file is empty.")
    header = [c.strip() for c in rows[header_index]]
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        raise HaraInputError(
            f"{path}, line {header_index + 1}: not a Pupil gaze export; the header lacks the column {missing[0]!r}."
        )
    columns = {name: i for i, name in enumerate(header)}
    first = header_index + 1
    data = rows[first:]
    while data and not any(c.strip() for c in data[-1]):
        data.pop()
    if not data:
        raise HaraInputError(f"{path}, line {first + 1}: the export has no gaze samples.")
    wanted = [name for name in header if name != "base_data" and name != "method" and name != "topic"]
    values = np.full((len(data), len(wanted)), np.nan)
    index = [columns[name] for name in wanted]
    for offset, row in enumerate(data):
        line = first + offset + 1
        if len(row) != len(header):
            cut = offset == len(data) - 1 and not text.endswith(("\n", "\r"))
            reason = "; the file is truncated" if cut or len(row) < len(header) else ""
            raise HaraInputError(f"{path}, line {line}: {len(row)} cells where the header has {len(header)}{reason}.")
        for slot, column in enumerate(index):
            cell = row[column].strip()
            if cell:
                try:
                    values[offset, slot] = float(cell)
                except ValueError:
                    raise HaraInputError(
                        f"{path}, line {line}, column {column + 1} ({header[column]}): {cell!r} is not a number."
                    ) from None
    table = {name: values[:, slot] for slot, name in enumerate(wanted)}
    count = len(data)

    def vector(prefix: str, suffixes: str = "xyz") -> NDArray[np.float64]:
        names = [f"{prefix}_{axis}" for axis in suffixes]
        if not all(name in table for name in names):
            return np.full((count, len(suffixes)), np.nan)
        return np.stack([table[name] for name in names], axis=1)

    times = table["gaze_timestamp"]
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise HaraInputError(f"{path}, line {first + int(bad[0]) + 1}: the gaze_timestamp is blank.")
    centers = np.stack([vector("eye_center0_3d"), vector("eye_center1_3d")], axis=1)
    normals = np.stack([vector("gaze_normal0"), vector("gaze_normal1")], axis=1)
    mono_center, mono_normal = vector("eye_center_3d"), vector("gaze_normal_3d")
    mono = np.isfinite(mono_center).all(axis=1) & ~np.isfinite(centers[:, 0]).all(axis=1)
    centers[mono, 0], normals[mono, 0] = mono_center[mono], mono_normal[mono]
    world = table.get("world_index", np.full(count, -1.0))
    order = np.argsort(times, kind="stable")
    reordered = int(np.count_nonzero(order != np.arange(count)))
    return PupilGaze(
        source=str(path),
        timestamps_s=times[order],
        confidence=np.nan_to_num(table["confidence"], nan=0.0)[order],
        gaze_points_mm=vector("gaze_point_3d")[order],
        eye_centers_mm=centers[order],
        gaze_normals=normals[order],
        norm_pos=vector("norm_pos", "xy")[order],
        world_index=np.where(np.isfinite(world) & (np.abs(world) < 2**62), world, -1).astype(np.int64)[order],
        reordered=reordered,
    )


def _unit_rows(vectors: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each row divided by its length, and the lengths; NaN rows where a length is 0 or not finite
    (a norm that overflows would otherwise make a zero direction)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        lengths = np.linalg.norm(vectors, axis=1)
        unit = vectors / lengths[:, None]
    unit[~np.isfinite(lengths) | (lengths == 0)] = np.nan
    return unit, lengths


def gaze_rays_in_camera(
    gaze: PupilGaze,
    *,
    direction: str = "gaze_point",
    far_distance_m: float = DEFAULT_FAR_DISTANCE_M,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gaze rays in the headset camera's frame, metres.

    The origin is the eye centre (the mean of both for a binocular sample). The ray points
    towards ``gaze_point_3d`` (``direction="gaze_point"``, falling back to the normals where
    a row has no gaze point) or along the mean gaze normal (``direction="normals"``); the
    far point lies ``far_distance_m`` along it.

    Returns
    -------
    origins_m, far_points_m : ndarray, shape (G, 3)
        NaN for samples without 3D eye data.
    """
    if direction not in ("gaze_point", "normals"):
        raise HaraInputError(f"The gaze direction must be 'gaze_point' or 'normals'. Got {direction!r} instead.")
    eye_ok = np.asarray(np.isfinite(gaze.eye_centers_mm).all(axis=2) & np.isfinite(gaze.gaze_normals).all(axis=2))
    eyes = eye_ok.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # damaged values may overflow
        origins_mm = np.where(eye_ok[..., None], gaze.eye_centers_mm, 0.0).sum(axis=1) / eyes
        normal_sum = np.where(eye_ok[..., None], gaze.gaze_normals, 0.0).sum(axis=1)
        along_normals, _ = _unit_rows(normal_sum)
        towards = gaze.gaze_points_mm - origins_mm
        along_point, towards_mm = _unit_rows(towards)
    has_eye = gaze.eyes_used > 0
    if direction == "gaze_point":
        use_point = np.isfinite(along_point).all(axis=1) & (towards_mm > 1.0)
        directions = np.where(use_point[:, None], along_point, along_normals)
    else:
        directions = along_normals
    origins = origins_mm / 1000.0
    with np.errstate(invalid="ignore"):
        far = origins + far_distance_m * directions
    origins[~has_eye] = np.nan
    far[~has_eye] = np.nan
    return origins, far
