"""Opening a recording file, and the checks its content must pass when read (``docs/file-format.md``).

An HDF5 file can be valid HDF5 and still hold anything: strings where times belong, a group
where a dataset belongs, times that run backwards, a clock that says 1e12 s. The reader of
:mod:`hara.recording_file` passes every dataset and attribute through these functions, which
refuse what does not fit in one line naming the file and the dataset. The checks are
vectorized: a 60-minute session costs a few tenths of a second on top of reading it.

Two kinds of leftovers a crashed writer leaves are accepted (the writer resizes the data
first and the times last, see :meth:`hara.recording_file.RecordingWriter._extend`):

- a trailing run of NaN times (rows resized but never written), dropped with their rows;
- data rows beyond the last time (written, the times not yet), at most
  :data:`CRASH_TAIL_S` seconds of the stream's rows, dropped.

:func:`reading` opens a file and turns every error the HDF5 library raises for a damaged
one (opening, reading or closing it) into the same one-line refusal.
"""

from __future__ import annotations

import ctypes
import functools
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError, library_message
from hara.hdf5_files import HDF5_SIGNATURE, damage_message, open_hdf5, open_with_access
from hara.json_text import parse_json

FORMAT_NAME = "hara-recording"
FORMAT_VERSION = 1
#: hara's other files, by their ``format`` attribute: what each is and which command reads it.
OTHER_FILES: dict[str, str] = {
    "hara-predictions": "a hara predictions file (hara view SESSION --predictions FILE or hara snapshot "
                        "--predictions FILE show it with its session)",
    "hara-features": "a hara features file (hara features writes it; the models read sessions, not this file)",
    "hara-model": "a hara model file (hara evaluate --model, hara predict --model and hara live --model read it)",
    FORMAT_NAME: "a hara session recording (hara info, view, features, train, predict and label read it)",
}


def other_hara_file(path: Path, name: object, expected: str) -> str | None:
    """The one-line refusal of a hara file of another kind than ``expected`` (None for a file of no known kind)."""
    text = name.decode(errors="replace") if isinstance(name, bytes) else name
    if isinstance(text, str) and text != expected and text in OTHER_FILES:
        return f"{path}: is {OTHER_FILES[text]}, not {OTHER_FILES.get(expected, expected)}."
    return None


_REQUIRED_DATASETS = (
    "mocap/times_s",
    "mocap/object_poses",
    "mocap/joint_poses",
    "gaze/times_s",
    "gaze/origins",
    "gaze/far_points",
    "gaze/confidence",
)

#: The longest span of times a recording may have (a longer one is a damaged clock), seconds.
MAX_SPAN_S = 7 * 24 * 3600.0
#: How much recording time a crashed writer may leave as data rows without times, seconds
#: (the writer flushes at least once a second).
CRASH_TAIL_S = 2.0
#: The crash tail allowed when a stream has fewer than two times to measure its rate, rows.
CRASH_TAIL_ROWS = 2400


def text_attribute(node: h5py.Group, name: str, path: Path, *, default: str | None = None) -> str:
    """A string attribute of ``node``.

    Raises
    ------
    HaraInputError
        When it is missing (and has no default), not a string, or not UTF-8.
    """
    where = f"the attribute '{name}' of {node.name}" if node.name != "/" else f"its '{name}' attribute"
    if name not in node.attrs:
        if default is None:
            raise HaraInputError(f"{path}: the recording is damaged; {where} is missing.")
        return default
    value = node.attrs[name]
    if isinstance(value, bytes):
        try:
            return value.decode("utf-8")
        except UnicodeDecodeError:
            raise HaraInputError(f"{path}: the recording is damaged; {where} is not UTF-8 text.") from None
    if not isinstance(value, str):
        raise HaraInputError(f"{path}: the recording is damaged; {where} must be a string. Got {_describe(value)}.")
    return value


def integer_attribute(node: h5py.Group, name: str, path: Path) -> int | None:
    """An integer attribute of ``node``, None when missing.

    Raises
    ------
    HaraInputError
        When it is present but not one integer (a string "1" or a float 1.0 included).
    """
    if name not in node.attrs:
        return None
    value = node.attrs[name]
    if isinstance(value, np.ndarray) and value.shape in ((), (1,)):
        value = value.reshape(()).item() if value.dtype.kind in "iu" else value
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise HaraInputError(f"{path}: its '{name}' attribute must be an integer. Got {_describe(value)}.")
    return int(value)


def finite_number_attribute(node: h5py.Group, name: str, path: Path, *, default: float) -> float:
    """A finite real number attribute of ``node`` (``default`` when missing).

    Raises
    ------
    HaraInputError
        When it is not one finite real number.
    """
    if name not in node.attrs:
        return default
    value = node.attrs[name]
    if isinstance(value, np.ndarray) and value.shape in ((), (1,)) and value.dtype.kind in "iuf":
        value = value.reshape(()).item()
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating) \
            or not math.isfinite(float(value)):
        raise HaraInputError(f"{path}: its '{name}' attribute must be a finite number. Got {_describe(value)}.")
    return float(value)


def json_attribute(node: h5py.Group, name: str, path: Path, *, kind: type, default: str) -> Any:
    """A JSON attribute of ``node`` that must parse to ``kind`` (dict or list).

    Raises
    ------
    HaraInputError
        When it is not a string, not JSON, nests too deep or is not of ``kind``.
    """
    text = text_attribute(node, name, path, default=default)
    where = f"{path}: the attribute '{name}' of {node.name}" if node.name != "/" else f"{path}: its '{name}' attribute"
    value = parse_json(text, source=where)
    if not isinstance(value, kind):
        expected = "a JSON object (a mapping)" if kind is dict else "a JSON list"
        raise HaraInputError(f"{where} must be {expected}. Got {type(value).__name__}.")
    return value


def dataset(root: h5py.Group, name: str, path: Path) -> h5py.Dataset:
    """The dataset ``/name`` of the file.

    Raises
    ------
    HaraInputError
        When it is missing, or a group (or a link to nothing) rather than a dataset.
    """
    parent = name.rpartition("/")[0]
    if parent and not isinstance(root.get(parent), h5py.Group | None):
        raise HaraInputError(f"{path}: /{parent} must be a group of datasets.")
    node = root.get(name)
    if node is None:
        raise HaraInputError(f"{path}: not a complete hara recording; the dataset /{name} is missing.")
    if not isinstance(node, h5py.Dataset):
        raise HaraInputError(f"{path}: /{name} must be a dataset. Got {type(node).__name__.lower()} instead.")
    return node


def check_numeric(node: h5py.Dataset, path: Path, *, tail: tuple[int, ...], what: str,
                  integer: bool = False) -> None:
    """Refuse a dataset that is not of real numbers (integers with ``integer``) of shape ``(n, *tail)``.

    Raises
    ------
    HaraInputError
        Naming the dataset, the expected and the found dtype or shape.
    """
    kinds = "iu" if integer else "fiu"
    if node.dtype.kind not in kinds:
        expected = "integers" if integer else "real numbers"
        raise HaraInputError(f"{path}: {node.name} must hold {expected}. Got dtype {_dtype_name(node.dtype)}.")
    if node.ndim != 1 + len(tail) or tuple(node.shape[1:]) != tail:
        expected = "(n" + "".join(f", {size}" for size in tail) + (",)" if not tail else ")")
        raise HaraInputError(f"{path}: {node.name} must have shape {expected}{what}. Got {node.shape}.")


def stream_rows(root: h5py.Group, group_name: str, tails: dict[str, tuple[int, ...]], path: Path, *,
                strictly_increasing: bool, what: str = "") -> dict[str, NDArray[Any]]:
    """Every row of a stream (``times_s`` and its data, one row per time), checked.

    Parameters
    ----------
    root : h5py.Group
    group_name : str
        "mocap" or "gaze".
    tails : dict of str to tuple of int
        The data datasets and their shapes after the first axis (``times_s`` is implied).
    path : Path
    strictly_increasing : bool
        Times must increase strictly (frames), else only never decrease (gaze).
    what : str
        Words after the shape in a shape message (" for the scene's 9 objects").

    Returns
    -------
    dict of str to ndarray
        ``times_s`` as float64 and each data dataset as read, the crash tails dropped.

    Raises
    ------
    HaraInputError
        For a wrong dtype or shape, lengths that disagree beyond a crash tail, a time that is
        not finite (but for a trailing NaN run), times out of order, or a span beyond
        :data:`MAX_SPAN_S`.
    """
    times, nodes = stream_times(root, group_name, tails, path, strictly_increasing=strictly_increasing, what=what)
    columns: dict[str, NDArray[Any]] = {"times_s": times}
    for name, node in nodes.items():
        columns[name] = node[:times.size]
    return columns


def stream_times(root: h5py.Group, group_name: str, tails: dict[str, tuple[int, ...]], path: Path, *,
                 strictly_increasing: bool, what: str = "") -> tuple[NDArray[np.float64], dict[str, h5py.Dataset]]:
    """The checked times of a stream (crash tails dropped) and its data datasets, checked but not read.

    Parameters and Raises as :func:`stream_rows`.
    """
    group = root.get(group_name)
    if not isinstance(group, h5py.Group):
        raise HaraInputError(f"{path}: /{group_name} must be a group of datasets.")
    times_node = dataset(root, f"{group_name}/times_s", path)
    check_numeric(times_node, path, tail=(), what="")
    nodes = {name: dataset(root, f"{group_name}/{name}", path) for name in tails}
    for name, node in nodes.items():
        check_numeric(node, path, tail=tails[name], what=what if len(tails[name]) > 1 else "")
    times = as_float64(times_node[:])
    stored = times.size
    times = times[:_without_nan_tail(times, times_node.name, path)]
    _check_times(times, times_node.name, path, strictly_increasing=strictly_increasing)
    allowance = _crash_tail_rows(times)
    for node in nodes.values():
        rows = int(node.shape[0])
        if rows < stored or rows > stored + allowance:
            raise HaraInputError(
                f"{path}: {times_node.name} holds {stored} times but {node.name} {rows} rows; they must agree "
                f"(a crashed writer leaves at most {allowance} rows without times)."
            )
    return times, nodes


def as_float64(values: Any) -> NDArray[np.float64]:
    """``values`` as float64; a signalling NaN (damaged float32 bytes can make one) becomes NaN without
    NumPy's "invalid value encountered in cast" warning."""
    with np.errstate(invalid="ignore"):
        return np.asarray(values, dtype=np.float64)


def _without_nan_tail(times: NDArray[np.float64], name: str, path: Path) -> int:
    """How many rows remain once the trailing run of NaN times (a crash's) is dropped."""
    finite = np.isfinite(times)
    if finite.all():
        return int(times.size)
    kept = int(np.flatnonzero(finite)[-1]) + 1 if finite.any() else 0
    bad = np.flatnonzero(~finite[:kept])
    if bad.size:
        row = int(bad[0])
        raise HaraInputError(f"{path}: {name} row {row} is {times[row]}; times must be finite seconds "
                             "(only a crashed writer's trailing NaN rows are dropped).")
    if np.isinf(times[kept:]).any():
        row = kept + int(np.flatnonzero(np.isinf(times[kept:]))[0])
        raise HaraInputError(f"{path}: {name} row {row} is {times[row]}; times must be finite seconds.")
    return kept


def _check_times(times: NDArray[np.float64], name: str, path: Path, *, strictly_increasing: bool) -> None:
    if times.size == 0:
        return
    steps = np.diff(times)
    backwards = np.flatnonzero(steps <= 0 if strictly_increasing else steps < 0)
    if backwards.size:
        row = int(backwards[0]) + 1
        order = "strictly increasing" if strictly_increasing else "in time order (never decreasing)"
        raise HaraInputError(f"{path}: {name} must be {order}; row {row} is {times[row]!r} s after "
                             f"{times[row - 1]!r} s.")
    check_span(float(times[0]), float(times[-1]), f"{path}: {name}")


def check_span(first: float, last: float, what: str) -> None:
    """Refuse times from ``first`` to ``last`` (seconds from a recording's start) that reach past
    :data:`MAX_SPAN_S`; ``what``, the subject of "spans", starts the message ("s.h5: mocap/times_s")."""
    if abs(first) > MAX_SPAN_S or last - first > MAX_SPAN_S:
        days = MAX_SPAN_S / 86400
        raise HaraInputError(f"{what} spans {first:.6g} to {last:.6g} s; a recording spans at most "
                             f"{days:g} days from its start (a longer span is a damaged clock).")


def _crash_tail_rows(times: NDArray[np.float64]) -> int:
    if times.size < 2 or times[-1] <= times[0]:
        return CRASH_TAIL_ROWS
    rate_hz = (times.size - 1) / float(times[-1] - times[0])
    return int(math.ceil(CRASH_TAIL_S * rate_hz)) + 1


def check_finite_or_nan(values: NDArray[Any], name: str, path: Path) -> None:
    """Refuse infinite values (NaN marks an untracked sample and stays).

    Raises
    ------
    HaraInputError
        Naming the dataset and the first row with an infinite value.
    """
    if values.dtype.kind != "f":
        return
    infinite = np.isinf(values)
    if infinite.any():
        row = int(np.flatnonzero(infinite.reshape(values.shape[0], -1).any(axis=1))[0])
        raise HaraInputError(f"{path}: {name} row {row} holds an infinite value; poses and gaze must be finite "
                             "(NaN marks an untracked sample).")


def untracked_zero_quaternions(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses ``(T, N, 7)`` with every pose whose quaternion is all zero set to NaN (untracked).

    A quaternion of zeros is no rotation; motion-capture exports write it for a body they
    lost, so it means "not tracked", like NaN.
    """
    w_zero = poses[..., 6] == 0.0  # rare in tracked data: the other components are compared only then
    if not w_zero.any():
        return poses
    zero = w_zero & (poses[..., 3] == 0.0) & (poses[..., 4] == 0.0) & (poses[..., 5] == 0.0)
    if zero.any():
        poses = poses.copy()
        poses[zero] = np.nan
    return poses


def check_confidence(confidence: NDArray[Any], name: str, path: Path) -> None:
    """Refuse gaze confidences outside 0..1 (NaN stays: an invalid sample).

    Raises
    ------
    HaraInputError
        Naming the dataset and the first row out of range.
    """
    outside = (confidence < 0) | (confidence > 1) | np.isinf(confidence)
    if outside.any():
        row = int(np.flatnonzero(outside)[0])
        raise HaraInputError(f"{path}: {name} row {row} is {confidence[row]}; a confidence lies in 0..1.")


def _dtype_name(dtype: np.dtype[Any]) -> str:
    if dtype.names:
        return f"compound ({', '.join(dtype.names)})"
    if dtype.kind in "SUO":
        return f"string ({dtype})"
    return str(dtype)


def _describe(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {_dtype_name(value.dtype)}"
    return f"{type(value).__name__} {value!r}"[:120]


# --------------------------------------------------------------------------------------
# Opening


def open_file(path: Path, *, mode: str = "r") -> h5py.File:
    if not path.exists():
        raise HaraInputError(f"{path}: no such file.")
    if path.is_dir():
        raise HaraInputError(f"{path}: is a folder, not a recording file.")
    with path.open("rb") as handle:
        signature = handle.read(8)
    if signature != HDF5_SIGNATURE:
        if signature[:4] == b"PK\x03\x04" and path.suffix in (".hara-model", ".hara"):
            raise HaraInputError(f"{path}: is {OTHER_FILES['hara-model']}, not a session recording.")
        raise HaraInputError(f"{path}: not an HDF5 file (a hara recording is HDF5).")
    try:
        return open_hdf5(path, mode)
    except LIBRARY_ERRORS as first:
        text = str(first).lower()
        if "truncated" in text:
            raise HaraInputError(f"{path}: the HDF5 file is truncated (cut off before its end).") from first
        if mode == "r" and "already open for write" in text:
            try:  # a file whose SWMR writer died still carries the "open for writing" flag
                return _open_swmr_reader(path)
            except LIBRARY_ERRORS as second:
                raise HaraInputError(f"{path}: the recording is damaged ({library_message(second)}).") from second
        raise HaraInputError(f"{path}: the HDF5 file cannot be opened ({library_message(first)}).") from first


#: How often a SWMR reader reads a piece of metadata whose checksum fails. HDF5's default of
#: 100, with a growing sleep between attempts, makes one damaged byte of a crashed writer's
#: file hang the reader for minutes; a file no writer is appending to does not heal by waiting.
SWMR_READ_ATTEMPTS = 2


def _open_swmr_reader(path: Path) -> h5py.File:
    access = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    access.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    library = _hdf5_library()
    if library is not None:
        library.H5Pset_metadata_read_attempts(access.id, SWMR_READ_ATTEMPTS)
    return open_with_access(path, access, h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ)


@functools.cache
def _hdf5_library() -> ctypes.CDLL | None:
    """The HDF5 library h5py loaded (from its wheel), for the one setting h5py does not expose;
    None where it cannot be found (then HDF5's default number of attempts applies)."""
    package = Path(h5py.__file__).parent
    for candidate in sorted([*package.parent.glob("h5py.libs/libhdf5-*.so*"), *package.glob(".dylibs/libhdf5*.dylib")]):
        if candidate.name.startswith("libhdf5_hl"):
            continue
        try:
            library = ctypes.CDLL(str(candidate))
            setter = library.H5Pset_metadata_read_attempts
        except (OSError, AttributeError):
            continue
        setter.argtypes = [ctypes.c_int64, ctypes.c_uint]
        setter.restype = ctypes.c_int
        return library
    return None


#: What h5py and the HDF5 library raise for a damaged file: a bad superblock (RuntimeError), a
#: metadata checksum (KeyError), a truncated or garbled B-tree (OSError, ValueError, ...).
LIBRARY_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError, AttributeError,
                   OverflowError, SystemError)


@contextmanager
def reading(path: Path, *, mode: str = "r") -> Iterator[h5py.File]:
    """Open ``path`` and turn every error of the HDF5 library, opening, reading or closing, into
    one line; HaraInputError passes unchanged."""
    root = None
    try:
        with open_file(path, mode=mode) as root:
            yield root
    except HaraInputError:
        raise
    except LIBRARY_ERRORS as exc:
        raise HaraInputError(f"{path}: the recording is damaged ({damage_message(root, exc)}).") from exc



def check_layout(root: h5py.File, path: Path) -> int:
    name = root.attrs.get("format")
    if isinstance(name, bytes):
        name = name.decode(errors="replace")
    if not isinstance(name, str) or name != FORMAT_NAME:
        other = other_hara_file(path, name, FORMAT_NAME)
        if other is not None:
            raise HaraInputError(other)
        raise HaraInputError(f"{path}: an HDF5 file, but not a hara recording (its 'format' attribute is missing).")
    version = integer_attribute(root, "format_version", path)
    if version != FORMAT_VERSION:
        raise HaraInputError(
            f"{path}: recording format version {-1 if version is None else version} is not supported; "
            f"this hara reads version {FORMAT_VERSION}."
        )
    for name in _REQUIRED_DATASETS:
        dataset(root, name, path)
    return version
