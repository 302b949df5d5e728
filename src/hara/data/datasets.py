"""Datasets of labeled samples from session files, and their splits (DESIGN.md 8, thesis 6).

A :class:`Dataset` is a struct of arrays over S samples: which session, the time, the true
label; and the model inputs of every input kind on request (``dataset.inputs(kind)``,
see :mod:`hara.data.inputs`): the SVM vectors come from the per-session feature cache
(:func:`hara.features.session_features`), other kinds are made from those when they can be
(the 432 vector is a column selection) or computed from the session files at the sample
times the first time they are asked for, and kept.

The protocol of the thesis is :func:`load_sessions` then :func:`split_by_time`: per session
the leading and trailing background segments are dropped, samples are taken at 10 Hz, the
first 80 % of each session trains and the last 20 % validates. :func:`split_by_session`
and :func:`split_by_actor` hold out whole sessions or actors instead; :func:`build_split`
does all of it from a folder of session files, or trains on some files and tests on others
(``train=`` / ``test=``, the ``files`` split). Trimming the background is an option
(``trim=``); the split's ``how`` says whether it was done.
"""

from __future__ import annotations

import glob
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.data.inputs import SVM684, InputKind, ModelInputs, input_kind
from hara.errors import HaraInputError
from hara.features.store import DEFAULT_RATE_HZ, session_features
from hara.features.svm import SvmFeatures
from hara.labels import LabelVocabulary
from hara.recording import Recording
from hara.recording_file import is_recording_file, read_recording, read_recording_metadata

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

#: ``progress(done, total)``: called as long work advances (sessions, epochs, fits); ``total`` may change.
ProgressCallback = Callable[[int, int], None]

DEFAULT_TRAIN_FRACTION = 0.8
#: The ways to split: the thesis's per-session time split, whole sessions, whole actors.
SPLITS: tuple[str, ...] = ("time", "session", "actor")
#: The split of :func:`build_split`'s ``train=`` / ``test=``: named files train, others test.
FILES_SPLIT = "files"


@dataclass(frozen=True)
class SessionInfo:
    """One session a dataset draws from.

    Attributes
    ----------
    name : str
        Unique within the dataset (the file stem, made unique).
    path : str
        The session (recording) file; empty for a dataset made in memory.
    actor : str
        The ``actor`` entry of the recording's metadata, empty when it has none.
    """

    name: str
    path: str = ""
    actor: str = ""


@dataclass(frozen=True, eq=False)
class Dataset:
    """Labeled samples of one or more sessions.

    Attributes
    ----------
    vocabulary : LabelVocabulary
        Shared by all sessions; label ids refer to it.
    sessions : tuple of SessionInfo
    session_ids : ndarray of int64, shape (S,)
        Index into ``sessions`` of each sample.
    times_s : ndarray, shape (S,)
        Sample times, seconds from the start of the sample's session.
    label_ids : ndarray of int64, shape (S,)
        The true label of each sample.
    computed : mapping of str to ModelInputs
        Inputs already at hand, by kind name (the SVM vectors of the feature cache, say),
        one row per sample; other kinds are computed when asked for.

    Samples of one session are kept in time order and sessions follow each other, so that
    :meth:`runs` finds each session's stretches of consecutive samples.
    """

    vocabulary: LabelVocabulary
    sessions: tuple[SessionInfo, ...]
    session_ids: IntArray
    times_s: FloatArray
    label_ids: IntArray
    computed: Mapping[str, ModelInputs] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        ids = np.asarray(self.session_ids, dtype=np.int64)
        times = np.asarray(self.times_s, dtype=np.float64)
        labels = np.asarray(self.label_ids, dtype=np.int64)
        if not (ids.ndim == times.ndim == labels.ndim == 1) or not (ids.size == times.size == labels.size):
            raise HaraInputError(f"A dataset needs session_ids, times_s and label_ids of one shape (S,). "
                                 f"Got {ids.shape}, {times.shape} and {labels.shape} instead.")
        if ids.size and (ids.min() < 0 or ids.max() >= len(self.sessions)):
            raise HaraInputError(f"Dataset session_ids must lie in 0..{len(self.sessions) - 1}.")
        if labels.size and (labels.min() < 0 or labels.max() >= len(self.vocabulary)):
            raise HaraInputError(f"Dataset label ids must lie in 0..{len(self.vocabulary) - 1} "
                                 f"(the labels {list(self.vocabulary.names)}).")
        computed: dict[str, ModelInputs] = {}
        for name, inputs in self.computed.items():
            kind = input_kind(name)
            if not kind.accepts(inputs):
                raise HaraInputError(f"The dataset's {name!r} inputs are not of that kind.")
            if len(inputs) != ids.size:
                raise HaraInputError(f"The dataset's {name!r} inputs have {len(inputs)} rows for {ids.size} samples.")
            computed[kind.name] = inputs
        object.__setattr__(self, "computed", computed)
        object.__setattr__(self, "session_ids", ids)
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "label_ids", labels)

    def __len__(self) -> int:
        return int(self.times_s.size)

    # ----------------------------------------------------------------------------------
    # Views

    @property
    def session_names(self) -> NDArray[np.str_]:
        """The session name of each sample, shape (S,)."""
        names = np.array([s.name for s in self.sessions] or [""])
        return names[self.session_ids]

    def label_counts(self) -> IntArray:
        """Samples per label, shape (L,), in vocabulary order."""
        return np.bincount(self.label_ids, minlength=len(self.vocabulary)).astype(np.int64)

    def runs(self, *, max_gap_s: float | None = None) -> list[IntArray]:
        """Stretches of consecutive samples of one session, as index arrays in time order.

        A new stretch starts at a new session or, when ``max_gap_s`` is given, after a gap
        between sample times larger than it (default: 1.5 sample periods of the session).
        Temporal smoothing and segment metrics work per stretch.
        """
        if len(self) == 0:
            return []
        order = np.lexsort((self.times_s, self.session_ids))
        ids, times = self.session_ids[order], self.times_s[order]
        steps = np.diff(times)
        if max_gap_s is None:
            positive = steps[(steps > 0) & (ids[1:] == ids[:-1])]
            max_gap_s = 1.5 * float(np.median(positive)) if positive.size else np.inf
        breaks = np.flatnonzero((ids[1:] != ids[:-1]) | (steps > max_gap_s)) + 1
        return [order[part] for part in np.split(np.arange(order.size), breaks)]

    def describe(self) -> dict[str, Any]:
        """Plain JSON summary: sample and session counts, samples per label."""
        counts = self.label_counts()
        return {
            "samples": len(self),
            "sessions": [s.name for s in self.sessions if np.any(self.session_ids == self.sessions.index(s))],
            "label_counts": {name: int(c) for name, c in zip(self.vocabulary.names, counts, strict=True)},
        }

    # ----------------------------------------------------------------------------------
    # Model inputs

    def inputs(self, kind: InputKind | str) -> ModelInputs:
        """The model inputs of ``kind`` for every sample, in sample order (made once, then kept).

        ``svm684`` and ``svm432`` are :class:`~hara.features.SvmFeatures` of 684 and 432
        columns; ``sequence`` is :class:`~hara.features.SequenceInputs` (about 3.5 kB per
        sample for the thesis scene).

        Raises
        ------
        HaraInputError
            For an unknown kind, or when the inputs must be computed and a session has no file.
        """
        chosen = input_kind(kind)
        computed = self.computed
        assert isinstance(computed, dict)  # made a dict of our own in __post_init__
        if chosen.name not in computed:
            if chosen.derived_from is not None:  # e.g. the 432 vector: columns of the 684 vector
                computed[chosen.name] = chosen.derive(self.inputs(chosen.derived_from))
            else:
                computed[chosen.name] = self._from_recordings(chosen)
        return computed[chosen.name]

    def _from_recordings(self, kind: InputKind) -> ModelInputs:
        """Inputs computed from the session files, one session at a time."""
        order = np.argsort(self.session_ids, kind="stable")
        parts: list[ModelInputs] = []
        for index in np.unique(self.session_ids):
            rows = order[self.session_ids[order] == index]
            recording = self.recording(int(index), purpose=f"to compute {kind.name!r} inputs from")
            parts.append(kind.compute(recording, self.times_s[rows]))
        if not parts:
            return kind.empty()
        inverse = np.empty_like(order)
        inverse[order] = np.arange(order.size)
        return kind.take(kind.concat(parts), inverse)

    def recording(self, session: int, *, purpose: str = "to read") -> Recording:
        """The recording of ``sessions[session]``, read from its file.

        Raises
        ------
        HaraInputError
            When the session was made in memory and has no file (the message ends with
            ``purpose``), or as :func:`~hara.recording_file.read_recording`.
        """
        info = self.sessions[session]
        if not info.path:
            raise HaraInputError(f"The session {info.name!r} has no file {purpose}.")
        return read_recording(info.path)

    def subset(self, index: npt.ArrayLike) -> Dataset:
        """The samples ``index`` (integer indices or a boolean mask), with their inputs at hand."""
        rows = np.asarray(index)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        rows = rows.astype(np.int64)
        return Dataset(
            vocabulary=self.vocabulary,
            sessions=self.sessions,
            session_ids=self.session_ids[rows],
            times_s=self.times_s[rows],
            label_ids=self.label_ids[rows],
            computed={name: input_kind(name).take(inputs, rows) for name, inputs in self.computed.items()},
        )

    def relabeled(self, label_ids: npt.ArrayLike) -> Dataset:
        """The same samples and inputs with other labels (e.g. the label some time later)."""
        return Dataset(vocabulary=self.vocabulary, sessions=self.sessions, session_ids=self.session_ids,
                       times_s=self.times_s, label_ids=np.asarray(label_ids), computed=dict(self.computed))


@dataclass(frozen=True)
class DatasetSplit:
    """Training and validation samples, and how they were split.

    Attributes
    ----------
    train, validation : Dataset
    how : dict
        Plain JSON: ``{"split": "time", "train_fraction": 0.8, ...}``.
    """

    train: Dataset
    validation: Dataset
    how: dict[str, Any]


# --------------------------------------------------------------------------------------
# Loading


def find_sessions(data: str | Path | Sequence[str | Path]) -> list[Path]:
    """The session files of folders (every ``*.h5`` that is a hara recording, sorted), files, or globs.

    A path that does not exist and holds ``*``, ``?`` or ``[`` is a glob pattern (``**``
    descends folders); the folders it matches are searched as folders are. A file is
    given once even when several items name it.

    Raises
    ------
    HaraInputError
        When a path does not exist, a pattern matches nothing, or no session file is found.
    """
    items = [data] if isinstance(data, (str, Path)) else list(data)
    paths: list[Path] = []
    for item in items:
        path = Path(item)
        if not path.exists() and glob.has_magic(str(item)):
            matches = [Path(match) for match in sorted(glob.glob(str(item), recursive=True))]
            if not matches:
                raise HaraInputError(f"{item}: no files match this pattern.")
            paths += [p for match in matches for p in _sessions_at(match)]
        elif path.exists():
            paths += _sessions_at(path)
        else:
            raise HaraInputError(f"{path}: no such file or folder.")
    if not paths:
        where = ", ".join(str(i) for i in items)
        raise HaraInputError(f"{where}: no session files (hara recordings, *.h5) found.")
    unique: dict[Path, Path] = {}
    for path in paths:
        unique.setdefault(path.resolve(), path)
    return list(unique.values())


def _sessions_at(path: Path) -> list[Path]:
    """A folder's session files, or the file itself (a matched file must be a recording)."""
    if path.is_dir():
        return [p for p in sorted(path.glob("*.h5")) if is_recording_file(p)]
    return [path]


def _unique_name(stem: str, taken: set[str]) -> str:
    name, suffix = stem, 2
    while name in taken:
        name, suffix = f"{stem}-{suffix}", suffix + 1
    taken.add(name)
    return name


def trimmed_range(label_ids: npt.ArrayLike, background_id: int) -> slice:
    """The samples from the first to the last non-background label (leading and trailing background dropped).

    An all-background sequence gives an empty slice.
    """
    labels = np.asarray(label_ids)
    active = np.flatnonzero(labels != background_id)
    if active.size == 0:
        return slice(0, 0)
    return slice(int(active[0]), int(active[-1]) + 1)


def load_sessions(
    paths: Sequence[str | Path],
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    cache_dir: str | Path | None = None,
    trim: bool = True,
    progress: ProgressCallback | None = None,
) -> Dataset:
    """All samples of labeled session files at ``rate_hz``, with their SVM vectors.

    Parameters
    ----------
    paths : sequence of path
        Session (recording) files.
    rate_hz : float
        Samples per second (default 10, the thesis's).
    cache_dir : path, optional
        The feature cache (see :func:`hara.features.session_features`); None caches nothing.
    trim : bool
        Drop each session's leading and trailing background segments (default True).
    progress : callable, optional
        ``progress(done, total)`` after each session.

    Raises
    ------
    HaraInputError
        When a file is not a recording, a session is unlabeled or holds only the
        background label, or the sessions' label vocabularies differ.
    """
    if not paths:
        raise HaraInputError("No session files given.")
    vocabulary: LabelVocabulary | None = None
    first_source = ""
    taken: set[str] = set()
    sessions: list[SessionInfo] = []
    ids, times, labels, vectors = [], [], [], []
    for done, item in enumerate(paths, start=1):
        path = Path(item)
        features, _ = session_features(path, rate_hz=rate_hz, cache_dir=cache_dir)
        if not features.labeled:
            raise HaraInputError(f"{path}: the session has no labels; label it (hara label) before training on it.")
        if vocabulary is None:
            vocabulary, first_source = features.vocabulary, str(path)
        elif features.vocabulary != vocabulary:
            raise HaraInputError(
                f"{path}: the session's labels {list(features.vocabulary.names)} (background "
                f"{features.vocabulary.background!r}) differ from those of {first_source}: "
                f"{list(vocabulary.names)} (background {vocabulary.background!r})."
            )
        keep = trimmed_range(features.label_ids, vocabulary.background_id) if trim else slice(None)
        count = features.times_s[keep].size
        if count == 0:
            raise HaraInputError(f"{path}: the session holds only the background label {vocabulary.background!r}.")
        ids.append(np.full(count, len(sessions), dtype=np.int64))
        sessions.append(SessionInfo(name=_unique_name(path.stem, taken), path=str(path),
                                    actor=read_recording_metadata(path).get("actor", "")))
        times.append(features.times_s[keep])
        labels.append(features.label_ids[keep])
        vectors.append(features.features.take(np.arange(features.times_s.size)[keep]))
        if progress is not None:
            progress(done, len(paths))
    assert vocabulary is not None
    return Dataset(vocabulary=vocabulary, sessions=tuple(sessions), session_ids=np.concatenate(ids),
                   times_s=np.concatenate(times), label_ids=np.concatenate(labels),
                   computed={SVM684.name: SvmFeatures.concat(vectors)})


# --------------------------------------------------------------------------------------
# Splits


def _check_fraction(train_fraction: float) -> float:
    if not 0.0 < float(train_fraction) < 1.0:
        raise HaraInputError(f"The training fraction must lie between 0 and 1. Got {train_fraction!r} instead.")
    return float(train_fraction)


def split_by_time(dataset: Dataset, *, train_fraction: float = DEFAULT_TRAIN_FRACTION) -> DatasetSplit:
    """Per session, the first ``train_fraction`` of its samples train, the rest validate (the thesis's split).

    Raises
    ------
    HaraInputError
        When the fraction is not between 0 and 1.
    """
    fraction = _check_fraction(train_fraction)
    train = np.zeros(len(dataset), dtype=bool)
    for index in np.unique(dataset.session_ids):
        rows = np.flatnonzero(dataset.session_ids == index)
        rows = rows[np.argsort(dataset.times_s[rows], kind="stable")]
        train[rows[: int(round(fraction * rows.size))]] = True
    return DatasetSplit(dataset.subset(train), dataset.subset(~train),
                        {"split": "time", "train_fraction": fraction})


def split_by_session(
    dataset: Dataset, *, validation_sessions: Sequence[str] = (), train_fraction: float = DEFAULT_TRAIN_FRACTION
) -> DatasetSplit:
    """Whole sessions validate: those named, or else the last ``1 - train_fraction`` of them (at least one).

    Raises
    ------
    HaraInputError
        When a named session is not in the dataset, or there are too few sessions to hold
        one out.
    """
    names = [s.name for s in dataset.sessions]
    if validation_sessions:
        for name in validation_sessions:
            if name not in names:
                raise HaraInputError(f"Unknown session {name!r}; the sessions are {', '.join(names)}.")
        held = list(validation_sessions)
    else:
        if len(names) < 2:
            raise HaraInputError(f"A split by session needs at least 2 sessions; the data has {len(names)}.")
        count = min(len(names) - 1, max(1, int(round((1.0 - _check_fraction(train_fraction)) * len(names)))))
        held = names[-count:]
    held_ids = [names.index(n) for n in held]
    validation = np.isin(dataset.session_ids, held_ids)
    if validation.all():
        raise HaraInputError("A split by session must leave at least one session for training.")
    return DatasetSplit(dataset.subset(~validation), dataset.subset(validation),
                        {"split": "session", "validation_sessions": held})


def split_by_actor(dataset: Dataset, *, validation_actors: Sequence[str] = ()) -> DatasetSplit:
    """The sessions of some actors validate: those named, or else the last actor in name order.

    Raises
    ------
    HaraInputError
        When a session has no actor in its metadata, a named actor has no session, or
        there is only one actor.
    """
    unnamed = [s.name for s in dataset.sessions if not s.actor]
    if unnamed:
        raise HaraInputError(f"A split by actor needs the actor of every session; {unnamed[0]!r} has no "
                             "'actor' in its metadata.")
    actors = sorted({s.actor for s in dataset.sessions})
    if validation_actors:
        for actor in validation_actors:
            if actor not in actors:
                raise HaraInputError(f"Unknown actor {actor!r}; the actors are {', '.join(actors)}.")
        held = list(validation_actors)
    else:
        if len(actors) < 2:
            raise HaraInputError(f"A split by actor needs at least 2 actors; every session is by {actors[0]!r}.")
        held = actors[-1:]
    held_ids = [i for i, s in enumerate(dataset.sessions) if s.actor in held]
    validation = np.isin(dataset.session_ids, held_ids)
    if validation.all():
        raise HaraInputError("A split by actor must leave at least one actor for training.")
    return DatasetSplit(dataset.subset(~validation), dataset.subset(validation),
                        {"split": "actor", "validation_actors": held})


def split_dataset(
    dataset: Dataset,
    *,
    split: str = "time",
    train_fraction: float = DEFAULT_TRAIN_FRACTION,
    validation: Sequence[str] = (),
) -> DatasetSplit:
    """One of :data:`SPLITS`; ``validation`` names the held-out sessions or actors.

    Raises
    ------
    HaraInputError
        For an unknown split, or as the split functions.
    """
    if split == "time":
        if validation:
            raise HaraInputError("The time split holds out the end of every session; it takes no validation names.")
        return split_by_time(dataset, train_fraction=train_fraction)
    if split == "session":
        return split_by_session(dataset, validation_sessions=validation, train_fraction=train_fraction)
    if split == "actor":
        return split_by_actor(dataset, validation_actors=validation)
    raise HaraInputError(f"Unknown split {split!r}; the splits are {', '.join(SPLITS)}.")


def build_split(
    data: str | Path | Sequence[str | Path] = (),
    *,
    split: str = "time",
    train_fraction: float = DEFAULT_TRAIN_FRACTION,
    validation: Sequence[str] = (),
    rate_hz: float = DEFAULT_RATE_HZ,
    cache_dir: str | Path | None = None,
    progress: ProgressCallback | None = None,
    train: Sequence[str | Path] = (),
    test: Sequence[str | Path] = (),
    trim: bool = True,
) -> DatasetSplit:
    """The protocol from files: :func:`find_sessions`, :func:`load_sessions`, :func:`split_dataset`.

    With ``train`` or ``test`` (files, folders or globs, as :func:`find_sessions` takes) the
    split is by files: the ``train`` sessions train and the ``test`` sessions validate; when
    only one of them is given, the other is the rest of ``data``. ``trim`` drops each
    session's leading and trailing background (default True, the thesis's protocol).
    ``how`` records the split, ``rate_hz`` and ``trim_background``.

    Raises
    ------
    HaraInputError
        As those functions; for ``train`` / ``test`` with another split or validation
        names, a session both in ``train`` and ``test``, or no session left on one side.
    """
    if train or test:
        if split not in ("time", FILES_SPLIT) or validation:
            raise HaraInputError("--train / --test choose the training and test sessions themselves; "
                                 "leave out --split and --validation.")
        train_paths, test_paths = _files_split(data, train, test)
        dataset = load_sessions([*train_paths, *test_paths], rate_hz=rate_hz, cache_dir=cache_dir, trim=trim,
                                progress=progress)
        held = dataset.session_ids >= len(train_paths)
        how: dict[str, Any] = {"split": FILES_SPLIT, "train_paths": [str(p) for p in train_paths],
                               "test_paths": [str(p) for p in test_paths]}
        result = DatasetSplit(dataset.subset(~held), dataset.subset(held), how)
    else:
        dataset = load_sessions(find_sessions(data), rate_hz=rate_hz, cache_dir=cache_dir, trim=trim,
                                progress=progress)
        result = split_dataset(dataset, split=split, train_fraction=train_fraction, validation=validation)
    return DatasetSplit(result.train, result.validation,
                        {**result.how, "rate_hz": rate_hz, "trim_background": bool(trim)})


def _files_split(data: str | Path | Sequence[str | Path], train: Sequence[str | Path],
                 test: Sequence[str | Path]) -> tuple[list[Path], list[Path]]:
    """The training and test files of ``train`` / ``test``, the missing side being the rest of ``data``."""
    pool = find_sessions(data) if (data if isinstance(data, (str, Path)) else list(data)) else []
    if train and test and pool:
        raise HaraInputError("Give --data or both --train and --test, not all three: with both, --train and "
                             "--test name every session.")
    if not pool and not (train and test):
        given, other = ("--train", "--test") if train else ("--test", "--train")
        raise HaraInputError(f"{given} needs {other} or --data (the sessions {given} leaves to the other side).")
    def rest(named: list[Path]) -> list[Path]:
        taken = {p.resolve() for p in named}
        return [p for p in pool if p.resolve() not in taken]

    if train and test:
        train_paths, test_paths = find_sessions(list(train)), find_sessions(list(test))
    elif train:
        train_paths = find_sessions(list(train))
        test_paths = rest(train_paths)
    else:
        test_paths = find_sessions(list(test))
        train_paths = rest(test_paths)
    both = {p.resolve() for p in train_paths} & {p.resolve() for p in test_paths}
    if both:
        raise HaraInputError(f"{sorted(both)[0]}: is in both --train and --test; a session trains or tests.")
    if not train_paths or not test_paths:
        side = "--train" if not train_paths else "--test"
        raise HaraInputError(f"No session is left for {side}: --data holds only the sessions of the other side.")
    return train_paths, test_paths


__all__ = [
    "DEFAULT_RATE_HZ", "DEFAULT_TRAIN_FRACTION", "FILES_SPLIT", "SPLITS", "Dataset", "DatasetSplit", "SessionInfo",
    "build_split",
    "find_sessions", "load_sessions", "split_by_actor", "split_by_session", "split_by_time", "split_dataset",
    "trimmed_range",
]
