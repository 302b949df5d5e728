"""Shared steps of the importers: resampling poses in time and writing session files safely."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import slerp_quaternions
from hara.recording import Recording
from hara.recording_file import write_recording


def poses_at_times(
    times_s: npt.ArrayLike,
    poses: npt.ArrayLike,
    query_times_s: npt.ArrayLike,
    *,
    max_gap_s: float,
    snap_s: float = 1e-6,
) -> NDArray[np.float64]:
    """Interpolate pose tracks at other times (linear positions, slerp rotations).

    A query time gets a pose when tracked samples lie on both sides of it no more than
    ``max_gap_s`` apart, or one lies within ``snap_s`` of it (clock rounding); otherwise NaN.

    Parameters
    ----------
    times_s : array_like, shape (T,)
        Sample times, seconds, increasing.
    poses : array_like, shape (T, B, 7)
        Position and quaternion (x, y, z, w); NaN where not tracked.
    query_times_s : array_like, shape (Q,)
    max_gap_s : float
        Largest gap between two samples that is interpolated across, seconds.
    snap_s : float
        A sample this close to a query time is taken as lying on it, seconds.

    Returns
    -------
    ndarray, shape (Q, B, 7)
    """
    times = np.asarray(times_s, dtype=np.float64)
    values = np.asarray(poses, dtype=np.float64)
    query = np.asarray(query_times_s, dtype=np.float64)
    out = np.full((query.size, values.shape[1], 7), np.nan)
    for body in range(values.shape[1]):  # a handful of bodies; the frames are vectorized
        tracked = np.isfinite(values[:, body]).all(axis=1)
        sample_times, samples = times[tracked], values[tracked, body]
        if sample_times.size == 0:
            continue
        after = np.searchsorted(sample_times, query, side="left")
        after_c = np.clip(after, 0, sample_times.size - 1)
        before_c = np.clip(after - 1, 0, sample_times.size - 1)
        near_after = np.abs(sample_times[after_c] - query) <= snap_s
        near_before = np.abs(sample_times[before_c] - query) <= snap_s
        gap = sample_times[after_c] - sample_times[before_c]
        valid = near_after | near_before | ((after > 0) & (after < sample_times.size) & (gap <= max_gap_s))
        weight = np.clip((query - sample_times[before_c]) / np.where(gap > 0, gap, 1.0), 0, 1)
        position = (1 - weight[:, None]) * samples[before_c, :3] + weight[:, None] * samples[after_c, :3]
        rotation = slerp_quaternions(samples[before_c, 3:], samples[after_c, 3:], weight)
        on_after = (near_after & ~near_before)[:, None]  # a sample on the query time is taken as it is
        position = np.where(near_before[:, None], samples[before_c, :3],
                            np.where(on_after, samples[after_c, :3], position))
        rotation = np.where(near_before[:, None], samples[before_c, 3:],
                            np.where(on_after, samples[after_c, 3:], rotation))
        out[valid, body, :3] = position[valid]
        out[valid, body, 3:] = rotation[valid]
    return out


def check_frame_times(times_s: npt.ArrayLike, *, source: str, first_line: int = 0) -> NDArray[np.float64]:
    """Frame times as float64 after checking they are finite and strictly increasing.

    Raises
    ------
    HaraInputError
        Naming the first offending line (``first_line`` + index) when ``first_line`` is given.
    """
    times = np.asarray(times_s, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        where = f", line {first_line + int(bad[0])}" if first_line else ""
        raise HaraInputError(f"{source}{where}: the frame time is missing or not a number.")
    steps = np.flatnonzero(np.diff(times) <= 0)
    if steps.size:
        index = int(steps[0]) + 1
        where = f", line {first_line + index}" if first_line else f", frame {index}"
        raise HaraInputError(
            f"{source}{where}: frame times must increase; {times[index]:.6f} s follows {times[index - 1]:.6f} s."
        )
    return times


def save_session(recording: Recording, out: str | Path, *, force: bool = False) -> Path:
    """Write a session to a new file, or with ``force`` replace one atomically.

    The file is written next to its destination under a temporary name and renamed over
    it only when complete, so an interrupted import never leaves a half-written session and
    never loses the one it replaces.

    Raises
    ------
    HaraInputError
        When ``out`` exists and ``force`` is False, or its folder is missing.
    """
    path = Path(out)
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to replace it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")
    # A fresh name (not mkstemp's file) so the session gets the usual permissions, not 0600.
    temporary = str(path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.partial"))
    try:
        write_recording(temporary, recording, force=True)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return path
