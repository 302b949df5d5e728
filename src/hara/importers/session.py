"""Shared steps of the importers: resampling poses in time and writing session files safely."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.recording import Recording
from hara.recording_checks import check_span
from hara.recording_file import write_recording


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
    if times.size:
        check_span(0.0, float(times[-1] - times[0]), f"{source}: the time axis")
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
