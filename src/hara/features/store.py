"""Features of whole sessions: a per-session cache, and the file that `hara features` writes.

:func:`session_features` computes the 684 vector of one session file at a fixed rate and
caches it: a cache entry is keyed by the session file's resolved path, size and
modification time, the sample rate and :data:`FEATURE_VERSION`, and is recomputed when any
of them changes (relabeling a session rewrites the file, so it recomputes too).

The feature file (HDF5), format ``hara-features`` version 1::

    /                     attrs: format, format_version, feature_version, rate_hz, created_by
    /columns/svm684       (684,) column names (utf-8), see hara.features.schema
    /columns/svm432       (432,) column names of the vector without gaze
    /columns/svm432_index (432,) int64: where each of those columns sits in svm684
    /sessions/<name>      attrs: source (the session path), label_names (JSON), background, labeled
        times_s           (S,) float64     sample times, seconds from the session start
        svm684            (S, 684) float32 0 where missing
        svm684_valid      (S, 684) bool
        label_ids         (S,) int32       label at each sample time (the background where unlabeled)
        primaries         (S, 9) int16     scene index of each primary slot's object, -1 empty
        references        (S, 9, 3) int16

The 432 vector is ``svm684[:, svm432_index]`` (and likewise its mask), a column selection,
so it is not stored twice. The matrices use h5py's LZF filter (fast; HDF5 tools other than
h5py need the LZF plugin to read them).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from hara import __version__
from hara.errors import HaraInputError
from hara.features.frames import check_rate, uniform_sample_count, uniform_sample_times
from hara.features.schema import FEATURE_VERSION, svm_schema
from hara.features.svm import SvmFeatures, svm_features
from hara.hdf5_files import HDF5_SIGNATURE, damage_message, open_hdf5
from hara.json_text import parse_json
from hara.labels import LabelVocabulary
from hara.recording_checks import LIBRARY_ERRORS, other_hara_file
from hara.recording_file import read_recording
from hara.resources import check_memory

FILE_FORMAT = "hara-features"
FILE_FORMAT_VERSION = 1
#: Bump when the layout of a cache entry changes.
CACHE_FORMAT_VERSION = 1
DEFAULT_RATE_HZ = 10.0
#: Peak memory of computing one sample's features, bytes: the 684 values (float64) and their
#: validity mask are 6.2 kB; tracemalloc measured a peak of 8.1 kB per sample for 16,000
#: samples of a simulated session.
PEAK_BYTES_PER_SAMPLE = 8 * 1024


@dataclass(frozen=True)
class SessionFeatures:
    """The 684 vector of one session at fixed-rate sample times, with the labels there.

    Attributes
    ----------
    name : str
        The session's name in a feature file (its file stem, made unique).
    source : str
        The session file's path as given.
    features : SvmFeatures
        The vectors (684 columns) at the sample times, with their masks and slots.
    label_ids : ndarray of int64, shape (S,)
    vocabulary : LabelVocabulary
    labeled : bool
        False when the session has no labels (every id is then the background).
    """

    name: str
    source: str
    features: SvmFeatures
    label_ids: NDArray[np.int64]
    vocabulary: LabelVocabulary
    labeled: bool

    @property
    def times_s(self) -> NDArray[np.float64]:
        """The sample times, seconds from the session start, shape (S,)."""
        return self.features.times_s


def _stored_slots(features: SvmFeatures) -> tuple[NDArray[np.int16], NDArray[np.int16]]:
    """The primaries (S, 9) and references (S, 9, 3) as stored (int16, -1 empty)."""
    samples = len(features)
    primaries = features.primaries if features.primaries is not None else np.full((samples, 9), -1)
    references = features.references if features.references is not None else np.full((samples, 9, 3), -1)
    return primaries.astype(np.int16), references.astype(np.int16)


def _features(times_s: NDArray[Any], values: NDArray[Any], valid: NDArray[Any], primaries: NDArray[Any],
              references: NDArray[Any]) -> SvmFeatures:
    return SvmFeatures(times_s=times_s, values=values, valid=valid, schema=svm_schema(gaze=True),
                       primaries=primaries, references=references)


def compute_session_features(path: str | Path, *, rate_hz: float = DEFAULT_RATE_HZ) -> SessionFeatures:
    """Read a session file and compute its features at ``rate_hz`` (no cache).

    Raises
    ------
    HaraInputError
        When the file cannot be read as a recording, or the rate is not positive.
    """
    path = Path(path)
    rate_hz = check_rate(rate_hz)
    recording = read_recording(path)
    count = uniform_sample_count(recording, rate_hz)
    check_memory(count * PEAK_BYTES_PER_SAMPLE, what=f"{path}: {count} feature samples at {rate_hz:g} Hz over "
                 f"{recording.duration_s:.1f} s", advice="choose a lower --rate")
    times = uniform_sample_times(recording, rate_hz)
    features = svm_features(recording, times)
    labels = recording.labels
    vocabulary = labels.vocabulary if labels is not None else LabelVocabulary()
    label_ids = labels.label_ids_at(times) if labels is not None else np.full(times.size, vocabulary.background_id)
    return SessionFeatures(
        name=path.stem,
        source=str(path),
        features=features,
        label_ids=np.asarray(label_ids, dtype=np.int64),
        vocabulary=vocabulary,
        labeled=labels is not None,
    )


def _cache_key(path: Path, rate_hz: float) -> dict[str, object]:
    stat = path.stat()
    return {
        "session": str(path.resolve()),
        "size": stat.st_size,
        "mtime_ns": stat.st_mtime_ns,
        "rate_hz": rate_hz,
        "feature_version": FEATURE_VERSION,
        "cache_format": CACHE_FORMAT_VERSION,
    }


def cache_path(cache_dir: str | Path, session: str | Path, rate_hz: float) -> Path:
    """Where the cache entry of ``session`` at ``rate_hz`` lives."""
    session = Path(session)
    digest = hashlib.sha256(f"{session.resolve()}\n{rate_hz!r}".encode()).hexdigest()[:16]
    return Path(cache_dir) / f"{session.stem}-{digest}.npz"


def _read_cache(entry: Path, key: dict[str, object], path: Path) -> SessionFeatures | None:
    if not entry.is_file():
        return None
    try:
        with np.load(entry, allow_pickle=False) as data:
            if json.loads(str(data["key"])) != key:
                return None
            meta = json.loads(str(data["meta"]))
            return SessionFeatures(
                name=path.stem,
                source=str(path),
                features=_features(data["times_s"], data["values"], data["valid"], data["primaries"],
                                   data["references"]),
                label_ids=data["label_ids"],
                vocabulary=LabelVocabulary(tuple(meta["label_names"]), meta["background"]),
                labeled=bool(meta["labeled"]),
            )
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None  # a damaged or foreign entry is rebuilt, like a missing one


def _write_cache(entry: Path, key: dict[str, object], features: SessionFeatures) -> None:
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HaraInputError(f"{entry.parent}: cannot hold the feature cache ({exc.strerror or exc}).") from exc
    meta = {"label_names": list(features.vocabulary.names), "background": features.vocabulary.background,
            "labeled": features.labeled}
    temporary = entry.with_name(f".{entry.name}.{os.getpid()}.tmp")
    vectors = features.features
    primaries, references = _stored_slots(vectors)
    try:
        with temporary.open("wb") as file:
            np.savez(file, key=np.array(json.dumps(key)), meta=np.array(json.dumps(meta)),
                     times_s=vectors.times_s, values=vectors.values, valid=vectors.valid,
                     primaries=primaries, references=references, label_ids=features.label_ids)
        os.replace(temporary, entry)
    finally:
        if temporary.exists():
            temporary.unlink()


def session_features(
    path: str | Path, *, rate_hz: float = DEFAULT_RATE_HZ, cache_dir: str | Path | None = None
) -> tuple[SessionFeatures, bool]:
    """The features of a session file, from the cache when it is current.

    Parameters
    ----------
    path : path
        The session (recording) file.
    rate_hz : float
        Samples per second of session time, from its first frame (default 10).
    cache_dir : path, optional
        The cache folder (created when needed); None neither reads nor writes a cache.

    Returns
    -------
    features : SessionFeatures
    from_cache : bool

    Raises
    ------
    HaraInputError
        When the session cannot be read as a recording, or the rate is not positive.
    """
    path = Path(path)
    rate_hz = check_rate(rate_hz)
    if cache_dir is None:
        return compute_session_features(path, rate_hz=rate_hz), False
    if not path.is_file():
        read_recording(path)  # raises the reader's message for a missing file or a folder
    key = _cache_key(path, rate_hz)
    entry = cache_path(cache_dir, path, rate_hz)
    cached = _read_cache(entry, key, path)
    if cached is not None:
        return cached, True
    features = compute_session_features(path, rate_hz=rate_hz)
    _write_cache(entry, key, features)
    return features, False


# --------------------------------------------------------------------------------------
# The feature file


def _unique_names(sessions: Sequence[SessionFeatures]) -> list[str]:
    names: list[str] = []
    for session in sessions:
        name, suffix = session.name, 2
        while name in names:
            name, suffix = f"{session.name}-{suffix}", suffix + 1
        names.append(name)
    return names


def write_feature_file(
    path: str | Path, sessions: Sequence[SessionFeatures], *, rate_hz: float, force: bool = False
) -> None:
    """Write sessions' features to a new HDF5 feature file (layout in the module docstring).

    The file appears only when complete (written beside it, then renamed).

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, or its folder does not exist.
    """
    path = Path(path)
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")
    full, no_gaze = svm_schema(gaze=True), svm_schema(gaze=False)
    # A name of our own beside the target (not mkstemp, whose files are private to the user).
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(temporary, "w", track_order=True) as root:
            root.attrs.update({"format": FILE_FORMAT, "format_version": FILE_FORMAT_VERSION,
                               "feature_version": FEATURE_VERSION, "rate_hz": rate_hz,
                               "created_by": f"hara {__version__}"})
            strings = h5py.string_dtype("utf-8")
            root.create_dataset("columns/svm684", data=np.array(full.columns, dtype=object), dtype=strings)
            root.create_dataset("columns/svm432", data=np.array(no_gaze.columns, dtype=object), dtype=strings)
            root.create_dataset("columns/svm432_index", data=full.indices(no_gaze.columns))
            session_groups = root.create_group("sessions", track_order=True)
            for name, session in zip(_unique_names(sessions), sessions, strict=True):
                group = session_groups.create_group(name)
                group.attrs.update({"source": session.source, "label_names": json.dumps(list(session.vocabulary.names)),
                                    "background": session.vocabulary.background, "labeled": session.labeled})
                # Compression needs chunks, and HDF5 cannot chunk an empty dataset.
                packed = {"compression": "lzf"} if session.times_s.size else {}
                primaries, references = _stored_slots(session.features)
                group.create_dataset("times_s", data=session.times_s)
                group.create_dataset("label_ids", data=session.label_ids.astype(np.int32))
                group.create_dataset("primaries", data=primaries)
                group.create_dataset("references", data=references)
                group.create_dataset("svm684", data=session.features.values, **packed)
                group.create_dataset("svm684_valid", data=session.features.valid, **packed)
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()


def read_feature_file(path: str | Path) -> list[SessionFeatures]:
    """The sessions of a feature file written by :func:`write_feature_file`.

    Raises
    ------
    HaraInputError
        When the file is missing, not a feature file, of another format version, made with
        another :data:`FEATURE_VERSION`, damaged, or holds datasets of the wrong kind or length.
    """
    path = Path(path)
    if not path.is_file():
        raise HaraInputError(f"{path}: no such file.")
    with path.open("rb") as handle:
        if handle.read(8) != HDF5_SIGNATURE:
            raise HaraInputError(f"{path}: not an HDF5 file (a hara feature file is HDF5).")
    root = None
    try:
        with open_hdf5(path, "r") as root, np.errstate(invalid="ignore"):  # signalling NaNs read as NaN
            return _read_open_feature_file(root, path)
    except HaraInputError as exc:
        message = str(exc)
        raise HaraInputError(message if message.startswith(str(path)) else f"{path}: {message}") from exc
    except LIBRARY_ERRORS as exc:
        raise HaraInputError(f"{path}: the feature file is damaged ({damage_message(root, exc)}).") from exc


def _read_open_feature_file(root: h5py.File, path: Path) -> list[SessionFeatures]:
    if _attribute_text(root, "format", path) != FILE_FORMAT:
        other = other_hara_file(path, root.attrs.get("format"), FILE_FORMAT)
        raise HaraInputError(other or f"{path}: an HDF5 file, but not a hara feature file.")
    version = root.attrs.get("format_version", -1)
    if not isinstance(version, (int, np.integer)) or int(version) != FILE_FORMAT_VERSION:
        raise HaraInputError(f"{path}: feature file format version {version!r} "
                             f"is not supported; this hara reads version {FILE_FORMAT_VERSION}.")
    if _attribute_text(root, "feature_version", path) != FEATURE_VERSION:
        raise HaraInputError(f"{path}: made with features {root.attrs.get('feature_version')!r}; this hara "
                             f"computes {FEATURE_VERSION!r}. Run `hara features` again.")
    sessions_group = root.get("sessions")
    if not isinstance(sessions_group, h5py.Group):
        raise HaraInputError(f"{path}: holds no /sessions group.")
    sessions = []
    for name, group in sessions_group.items():
        if not isinstance(group, h5py.Group):
            raise HaraInputError(f"{path}: /sessions/{name} is not a group.")
        sessions.append(_read_session(group, path))
    return sessions


def _read_session(group: h5py.Group, path: Path) -> SessionFeatures:
    where = f"{path}: {group.name}"
    data = {}
    for name, kinds, ndim in _STORED:
        item = group.get(name)
        if not isinstance(item, h5py.Dataset):
            raise HaraInputError(f"{where}/{name} is missing.")
        if item.dtype.kind not in kinds or item.ndim != ndim:
            raise HaraInputError(f"{where}/{name} is {item.ndim}-D of dtype {item.dtype}; a feature file stores "
                                 f"it {ndim}-D of kind {kinds!r}.")
        check_memory(item.size * item.dtype.itemsize, what=f"{where}/{name} of shape {item.shape}",
                     advice="check that the file is whole")
        data[name] = item[()]
    times = data["times_s"].astype(np.float64)
    if not np.isfinite(times).all() or (times.size > 1 and not (np.diff(times) > 0).all()):
        raise HaraInputError(f"{where}/times_s is not finite and strictly increasing.")
    if not np.isfinite(data["svm684"]).all():
        raise HaraInputError(f"{where}/svm684 holds NaN or infinite values (features are finite, 0 where missing).")
    names = parse_json(_attribute_text(group, "label_names", path), source=f"{where}: its label_names attribute")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise HaraInputError(f"{where}: its label_names attribute is not a list of label names.")
    vocabulary = LabelVocabulary(tuple(names), _attribute_text(group, "background", path))
    label_ids = data["label_ids"].astype(np.int64)
    if label_ids.shape != times.shape or ((label_ids < 0) | (label_ids >= len(vocabulary))).any():
        raise HaraInputError(f"{where}/label_ids needs one id per sample (of {times.size}), each below "
                             f"{len(vocabulary)}.")
    return SessionFeatures(
        name=group.name.rsplit("/", 1)[-1],
        source=_attribute_text(group, "source", path),
        features=_features(times, data["svm684"], data["svm684_valid"].astype(bool), data["primaries"],
                           data["references"]),
        label_ids=label_ids,
        vocabulary=vocabulary,
        labeled=bool(group.attrs.get("labeled", True)),
    )


#: The datasets of a session in a feature file: name, dtype kinds, dimensions.
_STORED = (("times_s", "f", 1), ("label_ids", "iu", 1), ("primaries", "iu", 2), ("references", "iu", 3),
           ("svm684", "f", 2), ("svm684_valid", "b", 2))


def _attribute_text(node: h5py.Group, name: str, path: Path) -> str:
    value = node.attrs.get(name, "")
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if not isinstance(value, str):
        raise HaraInputError(f"{path}: {node.name}: its {name!r} attribute is not text.")
    return value

