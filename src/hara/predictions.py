"""The predictions file: per-frame label scores and anticipated top-k trajectories (HDF5).

What a recognizer and the anticipator produce for a session, in one file next to it, so
that ``hara view --predictions`` and ``hara snapshot --predictions`` can show it against
the true labels. The layout, dataset by dataset, is in ``docs/file-format.md``
("Predictions file").

Both parts are optional: a recognition run writes only :class:`Recognition`, an
anticipation run writes :class:`AnticipationSeries` (and usually the recognition it scored with).
The dataclasses validate themselves on construction, so a live pipeline that builds them
in memory gets the same checks as a file reader.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import __version__
from hara.errors import HaraInputError, library_message
from hara.hdf5_files import HDF5_SIGNATURE, damage_message, open_hdf5
from hara.json_text import parse_json
from hara.labels import LabelVocabulary
from hara.recording import Recording
from hara.recording_checks import LIBRARY_ERRORS, other_hara_file

FORMAT_NAME = "hara-predictions"
FORMAT_VERSION = 1
#: What the scores mean: probabilities (rows sum to 1) or raw decision values.
SCORE_KINDS: tuple[str, ...] = ("probability", "decision")
#: Label id of an empty top-k slot (fewer candidates than k).
EMPTY_SLOT = -1


def _strictly_increasing(times: NDArray[np.float64]) -> bool:
    return bool(np.all(np.isfinite(times))) and (times.size < 2 or bool(np.all(np.diff(times) > 0)))


@dataclass(frozen=True)
class Recognition:
    """Per-frame recognition output.

    Attributes
    ----------
    times_s : ndarray, shape (P,)
        Times of the predictions, seconds from the session start, strictly increasing.
    scores : ndarray, shape (P, L)
        Per-class scores, columns in vocabulary order; higher means more likely.
    label_ids : ndarray of int, shape (P,)
        The predicted label of each time: the arg-max of ``scores``, or of ``posteriors``
        when smoothed online, or the Viterbi path when smoothed offline.
    posteriors : ndarray, shape (P, L), or None
        The online smoother's belief in each label at each time (rows sum to 1), when
        smoothed online; the confidence of the predicted label is its entry.

    Raises
    ------
    HaraInputError
        When the shapes disagree, times are not increasing or scores are not finite.
    """

    times_s: NDArray[np.float64]
    scores: NDArray[np.float64]
    label_ids: NDArray[np.int64]
    posteriors: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=np.float64)
        scores = np.asarray(self.scores, dtype=np.float64)
        ids = np.asarray(self.label_ids)
        if times.ndim != 1:
            raise HaraInputError(f"Recognition times_s must have shape (P,). Got {times.shape} instead.")
        if scores.ndim != 2 or scores.shape[0] != times.size:
            raise HaraInputError(
                f"Recognition scores must have shape ({times.size}, L) for {times.size} times. "
                f"Got {scores.shape} instead."
            )
        if ids.shape != times.shape or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
            raise HaraInputError(
                f"Recognition label_ids must be {times.size} integers. Got shape {ids.shape}, dtype {ids.dtype} instead."
            )
        if not _strictly_increasing(times):
            raise HaraInputError("Recognition times_s must be finite and strictly increasing.")
        if not np.all(np.isfinite(scores)):
            raise HaraInputError("Recognition scores must be finite numbers (found NaN or infinity).")
        if self.posteriors is not None:
            posteriors = np.asarray(self.posteriors, dtype=np.float64)
            if posteriors.shape != scores.shape:
                raise HaraInputError(f"Recognition posteriors must have the scores' shape {scores.shape}. "
                                     f"Got {posteriors.shape} instead.")
            if posteriors.size and (not np.all(np.isfinite(posteriors)) or posteriors.min() < 0
                                    or np.abs(posteriors.sum(axis=1) - 1.0).max() > 1e-6):
                raise HaraInputError("Recognition posteriors must be probabilities whose rows sum to 1.")
            object.__setattr__(self, "posteriors", posteriors)
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "label_ids", ids.astype(np.int64))

    def __len__(self) -> int:
        return int(self.times_s.size)

    def window(self, start_s: float, end_s: float) -> Recognition:
        """The predictions with ``start_s <= t < end_s``."""
        keep = (self.times_s >= start_s) & (self.times_s < end_s)
        return Recognition(self.times_s[keep], self.scores[keep], self.label_ids[keep],
                           None if self.posteriors is None else self.posteriors[keep])

    @property
    def confidence(self) -> NDArray[np.float64] | None:
        """The posterior of each predicted label, shape (P,); None without posteriors."""
        if self.posteriors is None:
            return None
        return self.posteriors[np.arange(len(self)), self.label_ids]

    def label_ids_at(self, times_s: npt.ArrayLike) -> NDArray[np.int64]:
        """The latest prediction at or before each time; -1 before the first one.

        Parameters
        ----------
        times_s : array_like, shape (...,)
            Seconds from the session start.
        """
        index = np.searchsorted(self.times_s, np.asarray(times_s, dtype=np.float64), side="right") - 1
        safe = np.clip(index, 0, None)
        ids = self.label_ids[safe] if self.label_ids.size else np.zeros_like(safe)
        return np.where(index >= 0, ids, -1).astype(np.int64)


@dataclass(frozen=True)
class AnticipationSeries:
    """Anticipated top-k futures: per anticipation time, k labelled, scored trajectories.

    Slot ``k = 0`` is the best. A slot with fewer candidates than k has label id
    :data:`EMPTY_SLOT` (-1), score NaN and a NaN trajectory.

    Attributes
    ----------
    times_s : ndarray, shape (A,)
        When each anticipation was made, seconds from the session start, strictly increasing.
    step_times_s : ndarray, shape (S,)
        Time of each trajectory step after the anticipation time, seconds, increasing
        (typically 0 to 1 s).
    label_ids : ndarray of int, shape (A, K)
        The activity of each trajectory, -1 for an empty slot.
    scores : ndarray, shape (A, K)
        The score of each trajectory's own label at the end of the roll-out; non-increasing
        along K (NaN for an empty slot).
    object_index : ndarray of int, shape (A, K)
        The scene object the trajectory moves (index on the object axis), -1 when it moves
        a joint or nothing.
    joint_index : ndarray of int, shape (A, K)
        The skeleton joint the trajectory moves (reaching moves a hand), -1 when it moves
        an object or nothing (the null trajectory).
    trajectories : ndarray, shape (A, K, S, 3) or (A, K, S, 7)
        Positions (m) or poses (position, quaternion x y z w) of what moves, world frame,
        at ``times_s[a] + step_times_s``.

    Raises
    ------
    HaraInputError
        When shapes disagree or values are out of range.
    """

    times_s: NDArray[np.float64]
    step_times_s: NDArray[np.float64]
    label_ids: NDArray[np.int64]
    scores: NDArray[np.float64]
    object_index: NDArray[np.int64]
    joint_index: NDArray[np.int64]
    trajectories: NDArray[np.float64]

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=np.float64)
        steps = np.asarray(self.step_times_s, dtype=np.float64)
        if times.ndim != 1:
            raise HaraInputError(f"Anticipation times_s must have shape (A,). Got {times.shape} instead.")
        if steps.ndim != 1 or steps.size == 0:
            raise HaraInputError(f"Anticipation step_times_s must have shape (S,) with S >= 1. Got {steps.shape} instead.")
        if not _strictly_increasing(times):
            raise HaraInputError("Anticipation times_s must be finite and strictly increasing.")
        if not _strictly_increasing(steps):
            raise HaraInputError("Anticipation step_times_s must be finite and strictly increasing.")
        label_ids = np.asarray(self.label_ids)
        shape = label_ids.shape
        if label_ids.ndim != 2 or shape[0] != times.size or shape[1] == 0:
            raise HaraInputError(
                f"Anticipation label_ids must have shape ({times.size}, K) with K >= 1. Got {shape} instead."
            )
        integers: dict[str, NDArray[np.int64]] = {}
        for name in ("label_ids", "object_index", "joint_index"):
            values = np.asarray(getattr(self, name))
            if values.shape != shape or (values.size and not np.issubdtype(values.dtype, np.integer)):
                raise HaraInputError(
                    f"Anticipation {name} must be integers of shape {shape}. "
                    f"Got shape {values.shape}, dtype {values.dtype} instead."
                )
            integers[name] = values.astype(np.int64)
        scores = np.asarray(self.scores, dtype=np.float64)
        if scores.shape != shape:
            raise HaraInputError(f"Anticipation scores must have shape {shape}. Got {scores.shape} instead.")
        trajectories = np.asarray(self.trajectories, dtype=np.float64)
        if trajectories.shape[:3] != (*shape, steps.size) or trajectories.ndim != 4 or trajectories.shape[3] not in (3, 7):
            raise HaraInputError(
                f"Anticipation trajectories must have shape ({shape[0]}, {shape[1]}, {steps.size}, 3 or 7) "
                f"for {shape[0]} times, top {shape[1]} and {steps.size} steps. Got {trajectories.shape} instead."
            )
        ids, objects, joints = integers["label_ids"], integers["object_index"], integers["joint_index"]
        if np.any(ids < EMPTY_SLOT):
            raise HaraInputError(f"Anticipation label_ids must be label ids or {EMPTY_SLOT} for an empty slot.")
        filled = ids != EMPTY_SLOT
        if not np.all(np.isfinite(scores[filled])):
            raise HaraInputError("Anticipation scores of filled slots must be finite numbers.")
        ranked = np.where(filled, scores, -np.inf)
        if np.any(np.diff(ranked, axis=1) > 0):
            raise HaraInputError("Anticipation slots must be sorted by score, best first (slot 0).")
        if np.any(objects < -1) or np.any(joints < -1):
            raise HaraInputError("Anticipation object_index and joint_index must be indices or -1.")
        if np.any((objects >= 0) & (joints >= 0)):
            raise HaraInputError("An anticipated trajectory moves an object or a joint, not both; one index must be -1.")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "step_times_s", steps)
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "trajectories", trajectories)
        for name, values in integers.items():
            object.__setattr__(self, name, values)

    def __len__(self) -> int:
        return int(self.times_s.size)

    @property
    def top_k(self) -> int:
        return int(self.label_ids.shape[1])

    @property
    def positions(self) -> NDArray[np.float64]:
        """Trajectory positions, shape (A, K, S, 3), metres."""
        return self.trajectories[..., :3]

    def window(self, start_s: float, end_s: float) -> AnticipationSeries:
        """The anticipations made at ``start_s <= t < end_s``."""
        keep = (self.times_s >= start_s) & (self.times_s < end_s)
        return dataclasses.replace(
            self,
            times_s=self.times_s[keep],
            label_ids=self.label_ids[keep],
            scores=self.scores[keep],
            object_index=self.object_index[keep],
            joint_index=self.joint_index[keep],
            trajectories=self.trajectories[keep],
        )

    def index_at(self, time_s: float, *, max_age_s: float | None = None) -> int | None:
        """Index of the latest anticipation made at or before ``time_s``.

        Parameters
        ----------
        time_s : float
            Seconds from the session start.
        max_age_s : float, optional
            Anticipations older than this are ignored; default: the trajectory length.

        Returns
        -------
        int or None
            None when there is no such anticipation.
        """
        index = int(np.searchsorted(self.times_s, time_s, side="right")) - 1
        if index < 0:
            return None
        limit = float(self.step_times_s[-1]) if max_age_s is None else max_age_s
        if time_s - self.times_s[index] > limit:
            return None
        return index


@dataclass(frozen=True)
class Predictions:
    """Everything a model predicted for one session.

    Attributes
    ----------
    vocabulary : LabelVocabulary
        The labels that ids and score columns refer to.
    model : str
        Which model made the predictions ("svm", "lstm-structural", ...).
    recognition : Recognition or None
    anticipation : AnticipationSeries or None
    object_names : tuple of str
        The scene's object names in axis order (what ``object_index`` refers to); empty
        when there is no anticipation.
    joint_names : tuple of str
        The skeleton's joint names in axis order (what ``joint_index`` refers to).
    score_kind : {"probability", "decision"}
        Probabilities (rows sum to 1) or raw decision values.
    session : str
        Name or path of the recording the predictions are for (informational).
    metadata : Mapping of str to str

    Raises
    ------
    HaraInputError
        When a label id or score column does not fit the vocabulary, or an index does not
        fit the object or joint names.
    """

    vocabulary: LabelVocabulary
    model: str
    recognition: Recognition | None = None
    anticipation: AnticipationSeries | None = None
    object_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    score_kind: str = "probability"
    session: str = ""
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        labels = len(self.vocabulary)
        if self.score_kind not in SCORE_KINDS:
            raise HaraInputError(
                f"The score kind must be one of {', '.join(SCORE_KINDS)}. Got {self.score_kind!r} instead."
            )
        if self.recognition is not None:
            if self.recognition.scores.shape[1] != labels:
                raise HaraInputError(
                    f"Recognition scores need one column per label ({labels} for {list(self.vocabulary.names)}). "
                    f"Got {self.recognition.scores.shape[1]} instead."
                )
            ids = self.recognition.label_ids
            if np.any((ids < 0) | (ids >= labels)):
                raise HaraInputError(f"Recognition label_ids must lie in 0..{labels - 1}.")
        if self.anticipation is not None:
            antic = self.anticipation
            if np.any(antic.label_ids >= labels):
                raise HaraInputError(f"Anticipation label_ids must lie in 0..{labels - 1} (or -1 for an empty slot).")
            for what, index, names in (
                ("object", antic.object_index, self.object_names),
                ("joint", antic.joint_index, self.joint_names),
            ):
                if np.any(index >= len(names)):
                    allowed = f"lie in 0..{len(names) - 1} (the {what}s {list(names)}) or be -1" if names else (
                        f"be -1: the predictions name no {what}s")
                    raise HaraInputError(f"Anticipation {what}_index must {allowed}.")
        object.__setattr__(self, "object_names", tuple(self.object_names))
        object.__setattr__(self, "joint_names", tuple(self.joint_names))

    def window(self, start_s: float, end_s: float) -> Predictions:
        """The predictions and anticipations with ``start_s <= t < end_s`` (a live chunk)."""
        return dataclasses.replace(
            self,
            recognition=None if self.recognition is None else self.recognition.window(start_s, end_s),
            anticipation=None if self.anticipation is None else self.anticipation.window(start_s, end_s),
        )

    def check_session(self, recording: Recording, *, source: str) -> None:
        """Refuse predictions made for another session: another scene, or (for files that carry one,
        as ``hara predict`` writes them) another session fingerprint.

        Raises
        ------
        HaraInputError
            Naming ``source`` and what differs.
        """
        self.check_scene(recording.scene.object_names, recording.scene.skeleton.joints, source=source)
        made_for = self.metadata.get("session_fingerprint")
        if made_for is not None and made_for != session_fingerprint(recording):
            raise HaraInputError(f"{source}: the predictions were made for another session ({self.session or '?'}: "
                                 f"{made_for}); this one is {session_fingerprint(recording)}.")

    def check_scene(self, object_names: tuple[str, ...], joint_names: tuple[str, ...], *, source: str) -> None:
        """Refuse predictions whose anticipation refers to other objects or joints than the session's.

        Raises
        ------
        HaraInputError
            Naming ``source`` and the first name that differs.
        """
        if self.anticipation is None:
            return
        for what, ours, theirs in (("objects", self.object_names, object_names), ("joints", self.joint_names, joint_names)):
            if ours and tuple(ours) != tuple(theirs):
                raise HaraInputError(
                    f"{source}: the predictions were made for the {what} {list(ours)}, "
                    f"but the session has {list(theirs)}."
                )


def session_fingerprint(recording: Recording) -> str:
    """What tells one session from another: its frame count, time span, and a digest of a few frames'
    poses (as a file stores them, float32), so two simulated sessions of one length differ too."""
    times = recording.times_s
    first, last = (float(times[0]), float(times[-1])) if times.size else (0.0, 0.0)
    rows = np.unique(np.linspace(0, max(times.size - 1, 0), 16).astype(np.int64)) if times.size else np.zeros(0, int)
    digest = hashlib.sha256()
    for poses in (recording.object_poses[rows], recording.joint_poses[rows]):
        digest.update(np.ascontiguousarray(poses, dtype=np.float32).tobytes())
    return f"{times.size} frames, {first:.4f}-{last:.4f} s, poses {digest.hexdigest()[:12]}"


# --------------------------------------------------------------------------------------
# Files


def write_predictions(path: str | Path, predictions: Predictions, *, force: bool = False) -> None:
    """Write predictions to a new HDF5 file (layout in ``docs/file-format.md``).

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, or its folder is missing.
    """
    path = Path(path)
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")
    compress: dict[str, Any] = {"compression": "gzip", "compression_opts": 1, "shuffle": True}
    with h5py.File(path, "w") as root:
        root.attrs["format"] = FORMAT_NAME
        root.attrs["format_version"] = FORMAT_VERSION
        root.attrs["model"] = predictions.model
        root.attrs["vocabulary"] = json.dumps(list(predictions.vocabulary.names))
        root.attrs["background"] = predictions.vocabulary.background
        root.attrs["score_kind"] = predictions.score_kind
        root.attrs["session"] = predictions.session
        root.attrs["created_by"] = f"hara {__version__}"
        root.attrs["metadata_json"] = json.dumps(dict(predictions.metadata), sort_keys=True)
        if predictions.recognition is not None:
            rec = predictions.recognition
            group = root.create_group("recognition")
            group.create_dataset("times_s", data=rec.times_s, dtype=np.float64)
            # float64: batch and live predictions are compared to 1e-9 (docs/live.md)
            group.create_dataset("scores", data=rec.scores, dtype=np.float64, **_chunked(rec.scores.shape, compress))
            group.create_dataset("label_ids", data=rec.label_ids.astype(np.int32))
            if rec.posteriors is not None:
                group.create_dataset("posteriors", data=rec.posteriors, dtype=np.float64,
                                     **_chunked(rec.posteriors.shape, compress))
        if predictions.anticipation is not None:
            antic = predictions.anticipation
            group = root.create_group("anticipation")
            group.attrs["object_names"] = json.dumps(list(predictions.object_names))
            group.attrs["joint_names"] = json.dumps(list(predictions.joint_names))
            group.create_dataset("times_s", data=antic.times_s, dtype=np.float64)
            group.create_dataset("step_times_s", data=antic.step_times_s, dtype=np.float64)
            group.create_dataset("label_ids", data=antic.label_ids.astype(np.int32))
            group.create_dataset("scores", data=antic.scores.astype(np.float32))
            group.create_dataset("object_index", data=antic.object_index.astype(np.int32))
            group.create_dataset("joint_index", data=antic.joint_index.astype(np.int32))
            group.create_dataset(
                "trajectories",
                data=antic.trajectories.astype(np.float32),
                **_chunked(antic.trajectories.shape, compress),
            )


def _chunked(shape: tuple[int, ...], options: dict[str, Any]) -> dict[str, Any]:
    # h5py refuses compression for empty datasets.
    return options if all(shape) else {}


_RECOGNITION_DATASETS = ("times_s", "scores", "label_ids")
_ANTICIPATION_DATASETS = (
    "times_s", "step_times_s", "label_ids", "scores", "object_index", "joint_index", "trajectories",
)


def read_predictions(path: str | Path) -> Predictions:
    """Read and validate a predictions file.

    Raises
    ------
    HaraInputError
        When the file is missing, not HDF5, not a predictions file, of another format
        version, or a dataset is missing or inconsistent; the message names the file.
    """
    path = Path(path)
    if not path.exists():
        raise HaraInputError(f"{path}: no such predictions file.")
    if path.is_dir():
        raise HaraInputError(f"{path}: is a folder, not a predictions file.")
    with path.open("rb") as handle:
        if handle.read(8) != HDF5_SIGNATURE:
            raise HaraInputError(f"{path}: not an HDF5 file (a hara predictions file is HDF5).")
    try:
        root = open_hdf5(path, "r")
    except LIBRARY_ERRORS as exc:
        raise HaraInputError(f"{path}: the HDF5 file cannot be opened ({library_message(exc)}).") from exc
    with root, np.errstate(invalid="ignore"):  # a damaged float32 may be a signalling NaN: NaN all the same
        return _read_open_predictions(root, path)


def _read_open_predictions(root: h5py.File, path: Path) -> Predictions:
    """The body of :func:`read_predictions`; every error of h5py or of the values becomes a HaraInputError."""
    try:
        if _text(root.attrs.get("format", "")) != FORMAT_NAME:
            other = other_hara_file(path, root.attrs.get("format"), FORMAT_NAME)
            if other is not None:
                raise HaraInputError(other)
            raise HaraInputError(
                f"{path}: an HDF5 file, but not a hara predictions file (its 'format' attribute is not {FORMAT_NAME!r})."
            )
        version = int(root.attrs.get("format_version", -1))
        if version != FORMAT_VERSION:
            raise HaraInputError(
                f"{path}: predictions format version {version} is not supported; this hara reads version {FORMAT_VERSION}."
            )
        names = _json_attribute(root, "vocabulary", None, list, path)
        vocabulary = LabelVocabulary(tuple(str(n) for n in names), _text(root.attrs["background"]))
        recognition = _read_recognition(root, path)
        anticipation, object_names, joint_names = _read_anticipation(root, path)
        if recognition is None and anticipation is None:
            raise HaraInputError(f"{path}: holds neither /recognition nor /anticipation.")
        return Predictions(
            vocabulary=vocabulary,
            model=_text(root.attrs.get("model", "")),
            recognition=recognition,
            anticipation=anticipation,
            object_names=object_names,
            joint_names=joint_names,
            score_kind=_text(root.attrs.get("score_kind", "probability")),
            session=_text(root.attrs.get("session", "")),
            metadata={str(k): str(v) for k, v in _json_attribute(root, "metadata_json", "{}", dict, path).items()},
        )
    except HaraInputError as exc:
        message = str(exc)
        raise HaraInputError(message if message.startswith(str(path)) else f"{path}: {message}") from exc
    except LIBRARY_ERRORS as exc:  # h5py: damaged metadata or heaps
        raise HaraInputError(f"{path}: the predictions file is damaged ({damage_message(root, exc)}).") from exc


def _json_attribute(node: h5py.Group, name: str, default: str | None, kind: type, path: Path) -> Any:
    """The JSON list or object in a text attribute (``default`` where it is absent; None: required)."""
    where = f"{path}: the attribute {name!r} of {node.name}"
    if default is None and name not in node.attrs:
        raise HaraInputError(f"{where} is missing.")
    value = parse_json(_text(node.attrs.get(name, default)), source=where)
    if not isinstance(value, kind):
        raise HaraInputError(f"{where} is not a JSON {'object' if kind is dict else 'list'}.")
    return value


def _require(group: h5py.Group, names: tuple[str, ...], path: Path) -> dict[str, NDArray[Any]]:
    for name in names:
        if name not in group:
            raise HaraInputError(f"{path}: the dataset {group.name}/{name} is missing.")
    return {name: _real(group, name, path) for name in names}


def _real(group: h5py.Group, name: str, path: Path) -> NDArray[Any]:
    """The dataset ``group/name``, refused unless it holds real numbers (not text, compound or complex)."""
    item = group[name]
    if not isinstance(item, h5py.Dataset) or item.dtype.kind not in "fiub":
        what = "a group" if not isinstance(item, h5py.Dataset) else f"{item.dtype} values"
        raise HaraInputError(f"{path}: the dataset {group.name}/{name} holds {what}; a predictions file stores real "
                             "numbers there.")
    return np.asarray(item[()])


def _read_recognition(root: h5py.File, path: Path) -> Recognition | None:
    if "recognition" not in root:
        return None
    group = root["recognition"]
    data = _require(group, _RECOGNITION_DATASETS, path)
    posteriors = _real(group, "posteriors", path).astype(np.float64) if "posteriors" in group else None
    return Recognition(data["times_s"], data["scores"].astype(np.float64), data["label_ids"], posteriors)


def _read_anticipation(root: h5py.File, path: Path) -> tuple[AnticipationSeries | None, tuple[str, ...], tuple[str, ...]]:
    if "anticipation" not in root:
        return None, (), ()
    group = root["anticipation"]
    data = _require(group, _ANTICIPATION_DATASETS, path)
    object_names = tuple(str(n) for n in _json_attribute(group, "object_names", "[]", list, path))
    joint_names = tuple(str(n) for n in _json_attribute(group, "joint_names", "[]", list, path))
    anticipation = AnticipationSeries(
        times_s=data["times_s"],
        step_times_s=data["step_times_s"],
        label_ids=data["label_ids"],
        scores=data["scores"].astype(np.float64),
        object_index=data["object_index"],
        joint_index=data["joint_index"],
        trajectories=data["trajectories"].astype(np.float64),
    )
    return anticipation, object_names, joint_names


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)
