"""The HDF5 recording file, format version 1 (documented in ``docs/file-format.md``).

One file per session. Raw streams keep their own clocks; gaze is aligned to motion-capture
frames when loading. :class:`RecordingWriter` appends in chunks in SWMR mode and flushes at
least once a second, so a crashed writer loses at most the last second; :func:`read_recording`
opens what such a writer left behind.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import __version__
from hara import recording_checks as checks
from hara.atomic_files import fsync_folder, remove_stale_copies
from hara.errors import HaraInputError
from hara.hdf5_files import open_hdf5
from hara.labels import LabelVocabulary, Segments
from hara.recording import GazeStream, Recording
from hara.recording_checks import FORMAT_NAME, FORMAT_VERSION, HDF5_SIGNATURE
from hara.recording_checks import LIBRARY_ERRORS as _LIBRARY_ERRORS
from hara.recording_checks import check_layout as _check_layout
from hara.recording_checks import reading as _reading
from hara.scene import Scene, scene_from_yaml

# Stored as float32 (0.5 µm at 5 m, half the size of float64); times stay float64.
_POSE_DTYPE = np.float32


def _check_new_path(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")


class RecordingWriter:
    """Append frames and gaze samples to a new recording file as they arrive.

    The file is in SWMR mode from the start, so readers may follow it live and a crash
    leaves a readable file. Buffered data is flushed when it spans ``flush_interval_s`` of
    recording time or when that much wall-clock time has passed since the last flush.

    Parameters
    ----------
    path : path
        The new file.
    scene : Scene
    source : str
        "natnet", "simulator", "import", ...
    start_time_unix : float, optional
        Wall-clock time of t = 0; now when omitted.
    metadata : Mapping of str to str, optional
    vocabulary : LabelVocabulary, optional
        The label vocabulary of the session (the thesis's labels by default).
    force : bool
        Overwrite an existing file.
    flush_interval_s : float
        Longest time data stays in memory, seconds.
    device_clocks : bool
        Also keep each stream's own timestamps (``mocap/device_times_s``, ``mocap/frame_numbers``,
        ``gaze/device_times_s``), as a live recorder does; readers of the session ignore them.

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, or its folder is missing.
    """

    def __init__(
        self,
        path: str | Path,
        scene: Scene,
        *,
        source: str,
        start_time_unix: float | None = None,
        metadata: Mapping[str, str] | None = None,
        vocabulary: LabelVocabulary | None = None,
        force: bool = False,
        flush_interval_s: float = 1.0,
        device_clocks: bool = False,
    ) -> None:
        self.path = Path(path)
        self.device_clocks = device_clocks
        _check_new_path(self.path, force)
        self.scene = scene
        self.vocabulary = vocabulary or LabelVocabulary()
        self.flush_interval_s = flush_interval_s
        self.frames_written = 0
        self.gaze_written = 0
        self._frames: list[tuple[NDArray[Any], ...]] = []
        self._gaze: list[tuple[NDArray[np.float64], ...]] = []
        self._last_flush_wall = time.monotonic()
        self._file: h5py.File | None = h5py.File(self.path, "w", libver="latest")
        self._create_layout(source, start_time_unix, metadata or {})
        self._file.swmr_mode = True

    def _create_layout(self, source: str, start_time_unix: float | None, metadata: Mapping[str, str]) -> None:
        assert self._file is not None
        root = self._file
        root.attrs["format"] = FORMAT_NAME
        root.attrs["format_version"] = FORMAT_VERSION
        root.attrs["source"] = source
        root.attrs["start_time_unix"] = float(time.time() if start_time_unix is None else start_time_unix)
        root.attrs["scene_yaml"] = self.scene.to_yaml()
        root.attrs["created_by"] = f"hara {__version__}"
        root.attrs["metadata_json"] = json.dumps(dict(metadata), sort_keys=True)
        n_objects, n_joints = len(self.scene.objects), len(self.scene.skeleton.joints)
        mocap = root.create_group("mocap")
        mocap.attrs["object_names"] = json.dumps(list(self.scene.object_names))
        mocap.attrs["body_ids"] = json.dumps(list(self.scene.body_ids))
        mocap.attrs["joint_names"] = json.dumps(list(self.scene.skeleton.joints))
        nan = float("nan")
        pose_opts: dict[str, Any] = {"dtype": _POSE_DTYPE, "fillvalue": nan, "compression": "gzip",
                                     "compression_opts": 1, "shuffle": True}
        mocap.create_dataset("times_s", shape=(0,), maxshape=(None,), chunks=(1200,), dtype=np.float64,
                             fillvalue=nan)
        for name, count in (("object_poses", n_objects), ("joint_poses", n_joints)):
            # HDF5 chunks need a positive size: a scene without joints (or objects) gets a growable axis.
            mocap.create_dataset(name, shape=(0, count, 7), maxshape=(None, count if count else None, 7),
                                 chunks=(1200, max(count, 1), 7), **pose_opts)
        if self.device_clocks:
            mocap.create_dataset("device_times_s", shape=(0,), maxshape=(None,), chunks=(1200,), dtype=np.float64,
                                 fillvalue=nan)
            mocap.create_dataset("frame_numbers", shape=(0,), maxshape=(None,), chunks=(1200,), dtype=np.int64,
                                 fillvalue=-1)
        gaze = root.create_group("gaze")
        gaze.create_dataset("times_s", shape=(0,), maxshape=(None,), chunks=(2000,), dtype=np.float64,
                            fillvalue=nan)
        for name in ("origins", "far_points"):
            gaze.create_dataset(name, shape=(0, 3), maxshape=(None, 3), chunks=(2000, 3), **pose_opts)
        gaze.create_dataset("confidence", shape=(0,), maxshape=(None,), chunks=(2000,), dtype=_POSE_DTYPE,
                            fillvalue=nan)
        if self.device_clocks:
            gaze.create_dataset("device_times_s", shape=(0,), maxshape=(None,), chunks=(2000,), dtype=np.float64,
                                fillvalue=nan)
        # Created now because SWMR allows no new datasets later; filled when the writer closes.
        labels = root.create_group("labels")
        labels.attrs["vocabulary"] = json.dumps(list(self.vocabulary.names))
        labels.attrs["background"] = self.vocabulary.background
        labels.create_dataset("boundaries_s", shape=(0,), maxshape=(None,), chunks=(256,), dtype=np.float64)
        labels.create_dataset("label_ids", shape=(0,), maxshape=(None,), chunks=(256,), dtype=np.int32)

    # ----------------------------------------------------------------------------------

    def append_frames(
        self, times_s: npt.ArrayLike, object_poses: npt.ArrayLike, joint_poses: npt.ArrayLike, *,
        device_times_s: npt.ArrayLike | None = None, frame_numbers: npt.ArrayLike | None = None,
    ) -> None:
        """Append motion-capture frames.

        Parameters
        ----------
        times_s : array_like, shape (n,) or ()
            Seconds from the session start, increasing.
        object_poses : array_like, shape (n, N, 7) or (N, 7)
        joint_poses : array_like, shape (n, J, 7) or (J, 7)
        device_times_s, frame_numbers : array_like, shape (n,), optional
            The device's own timestamps and frame numbers (kept with ``device_clocks``).
        """
        times = np.atleast_1d(np.asarray(times_s, dtype=np.float64))
        n_objects, n_joints = len(self.scene.objects), len(self.scene.skeleton.joints)
        objects = np.asarray(object_poses, dtype=np.float64).reshape(times.size, n_objects, 7)
        joints = np.asarray(joint_poses, dtype=np.float64).reshape(times.size, n_joints, 7)
        devices = np.full(times.size, np.nan) if device_times_s is None else np.asarray(device_times_s, np.float64)
        numbers = np.full(times.size, -1) if frame_numbers is None else np.asarray(frame_numbers, np.int64)
        self._frames.append((times, objects, joints, devices.reshape(times.size), numbers.reshape(times.size)))
        self.flush_if_due()

    def append_gaze(
        self,
        times_s: npt.ArrayLike,
        origins: npt.ArrayLike,
        far_points: npt.ArrayLike,
        confidence: npt.ArrayLike,
        *,
        device_times_s: npt.ArrayLike | None = None,
    ) -> None:
        """Append raw gaze samples with their own timestamps.

        Parameters
        ----------
        times_s : array_like, shape (g,) or ()
        origins, far_points : array_like, shape (g, 3) or (3,), world frame, metres
        confidence : array_like, shape (g,) or ()
        device_times_s : array_like, shape (g,), optional
            The eye tracker's own timestamps (kept with ``device_clocks``).
        """
        times = np.atleast_1d(np.asarray(times_s, dtype=np.float64))
        devices = np.full(times.size, np.nan) if device_times_s is None else np.asarray(device_times_s, np.float64)
        self._gaze.append(
            (
                times,
                np.asarray(origins, dtype=np.float64).reshape(times.size, 3),
                np.asarray(far_points, dtype=np.float64).reshape(times.size, 3),
                np.atleast_1d(np.asarray(confidence, dtype=np.float64)),
                devices.reshape(times.size),
            )
        )
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush when the buffer spans ``flush_interval_s`` of recording time or that much wall-clock
        time has passed since the last flush. A live recorder calls it on a timer, so that a stream
        that stalls (no more appends) is flushed all the same."""
        buffered_span = 0.0
        batches = [frames[0] for frames in self._frames if frames[0].size]
        if batches:
            buffered_span = float(batches[-1][-1] - batches[0][0])
        waited = time.monotonic() - self._last_flush_wall
        if buffered_span >= self.flush_interval_s or waited >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Write everything buffered to the file and flush it to disk."""
        if self._file is None:
            raise HaraInputError(f"{self.path}: the recording is already closed.")
        if self._frames:
            times = np.concatenate([f[0] for f in self._frames])
            columns = {
                "times_s": times,
                "object_poses": np.concatenate([f[1] for f in self._frames]),
                "joint_poses": np.concatenate([f[2] for f in self._frames]),
            }
            if self.device_clocks:
                columns["device_times_s"] = np.concatenate([f[3] for f in self._frames])
                columns["frame_numbers"] = np.concatenate([f[4] for f in self._frames])
            self._extend(self._file["mocap"], columns)
            self.frames_written += times.size
            self._frames.clear()
        if self._gaze:
            names = ("times_s", "origins", "far_points", "confidence", "device_times_s")
            stacked = [np.concatenate([g[i] for g in self._gaze]) for i in range(len(names))]
            columns = dict(zip(names, stacked, strict=True))
            if not self.device_clocks:
                del columns["device_times_s"]
            self._extend(self._file["gaze"], columns)
            self.gaze_written += stacked[0].size
            self._gaze.clear()
        self._file.flush()
        self._last_flush_wall = time.monotonic()

    @staticmethod
    def _extend(group: h5py.Group, columns: Mapping[str, NDArray[Any]]) -> None:
        # Data first, times last: a crash in between leaves NaN times that the reader drops.
        names = sorted(columns, key=lambda name: name == "times_s")
        for name in names:
            dataset = group[name]
            old = dataset.shape[0]
            dataset.resize(old + columns[name].shape[0], axis=0)
            dataset[old:] = columns[name]
            dataset.flush()

    def close(self, labels: Segments | None = None) -> None:
        """Flush, store the labels (if given) and close the file."""
        if self._file is None:
            return
        self.flush()
        if labels is not None:
            if labels.vocabulary != self.vocabulary:
                raise HaraInputError(
                    f"{self.path}: the labels use the vocabulary {list(labels.vocabulary.names)}, "
                    f"the recording {list(self.vocabulary.names)}."
                )
            group = self._file["labels"]
            group["boundaries_s"].resize(labels.boundaries_s.size, axis=0)
            group["boundaries_s"][:] = labels.boundaries_s
            group["label_ids"].resize(labels.label_ids.size, axis=0)
            group["label_ids"][:] = labels.label_ids
        self._file.close()
        self._file = None

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


# --------------------------------------------------------------------------------------
# Whole files


def write_recording(path: str | Path, recording: Recording, *, force: bool = False) -> None:
    """Write a whole recording to a new file (through :class:`RecordingWriter`).

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False.
    """
    vocabulary = recording.labels.vocabulary if recording.labels is not None else None
    writer = RecordingWriter(
        path,
        recording.scene,
        source=recording.source,
        start_time_unix=recording.start_time_unix,
        metadata=recording.metadata,
        vocabulary=vocabulary,
        force=force,
        flush_interval_s=float("inf"),
    )
    try:
        writer.append_frames(recording.times_s, recording.object_poses, recording.joint_poses)
        gaze = recording.gaze
        writer.append_gaze(gaze.times_s, gaze.origins, gaze.far_points, gaze.confidence)
    finally:
        writer.close(recording.labels)


def write_labels(path: str | Path, labels: Segments) -> None:
    """Replace the labels stored in an existing recording file, atomically.

    The file is copied beside itself, the copy's labels are replaced (the datasets resized and
    overwritten, the vocabulary attributes rewritten), the copy is flushed to disk and renamed
    over the file. A crash (even SIGKILL) at any moment leaves either the old file or the new
    one, never a file without labels or a damaged one.

    Raises
    ------
    HaraInputError
        When the file is missing or not a readable hara recording, or its folder is not writable.
    """
    _replace_atomically(Path(path), lambda root: _store_labels(root, labels), what="labels")


def _replace_atomically(path: Path, edit: Callable[[h5py.File], None], *, what: str) -> None:
    """Apply ``edit`` to a copy of the recording beside ``path``, flush it and rename it over ``path``."""
    with _reading(path) as root:
        _check_layout(root, path)
    remove_stale_copies(path, tag="labels")
    # Same folder, so the rename stays on one file system; the name tells a leftover apart.
    temporary = path.with_name(f".{path.name}.labels-{os.getpid()}.tmp")
    try:
        shutil.copyfile(path, temporary)
        shutil.copymode(path, temporary)
        with open_hdf5(temporary, "r+") as root:
            edit(root)
        with temporary.open("rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except OSError as exc:
        raise HaraInputError(f"{path}: cannot store the {what} ({exc}).") from exc
    finally:
        temporary.unlink(missing_ok=True)
    fsync_folder(path.parent)


def _store_labels(root: h5py.File, labels: Segments) -> None:
    """Overwrite the labels group of an open file in place (resizing its datasets) or create it."""
    group = root.require_group("labels")
    group.attrs["vocabulary"] = json.dumps(list(labels.vocabulary.names))
    group.attrs["background"] = labels.vocabulary.background
    columns: dict[str, NDArray[Any]] = {"boundaries_s": labels.boundaries_s.astype(np.float64),
                                        "label_ids": labels.label_ids.astype(np.int32)}
    for name, values in columns.items():
        dataset = group.get(name)
        resizable = isinstance(dataset, h5py.Dataset) and dataset.maxshape == (None,) and dataset.dtype == values.dtype
        if not resizable:
            if name in group:
                del group[name]
            group.create_dataset(name, shape=(0,), maxshape=(None,), chunks=(256,), dtype=values.dtype)
        group[name].resize(values.size, axis=0)
        group[name][:] = values


def read_recording(path: str | Path) -> Recording:
    """Read a recording file, including one a crashed writer left behind.

    Every dataset and attribute is checked (``docs/file-format.md`` lists the checks): real
    numbers of the scene's shapes, streams whose lengths agree, finite times in order within
    :data:`hara.recording_checks.MAX_SPAN_S`, finite poses and gaze (NaN: untracked; a pose
    whose quaternion is all zero is untracked too), confidences in 0..1. Stored labels that run
    past the recording's end are cut at its end.

    Raises
    ------
    HaraInputError
        When the file is missing, not HDF5, damaged, truncated, of another layout or format
        version, or its content fails a check; the message names the file and the dataset.
    """
    path = Path(path)
    with _reading(path) as root:
        _check_layout(root, path)
        scene = _read_scene(root, path)
        n_objects, n_joints = len(scene.objects), len(scene.skeleton.joints)
        mocap = checks.stream_rows(
            root, "mocap", {"object_poses": (n_objects, 7), "joint_poses": (n_joints, 7)}, path,
            strictly_increasing=True, what=f" for the scene's {n_objects} objects and {n_joints} joints")
        gaze = checks.stream_rows(root, "gaze", {"origins": (3,), "far_points": (3,), "confidence": ()}, path,
                                  strictly_increasing=False)
        labels = _read_labels(root, path)
        metadata = _read_metadata(root, path)
        source = checks.text_attribute(root, "source", path, default="unknown")
        start_time = checks.finite_number_attribute(root, "start_time_unix", path, default=0.0)
    for name in ("object_poses", "joint_poses"):
        checks.check_finite_or_nan(mocap[name], f"/mocap/{name}", path)
    for name in ("origins", "far_points", "confidence"):
        checks.check_finite_or_nan(gaze[name], f"/gaze/{name}", path)
    checks.check_confidence(gaze["confidence"], "/gaze/confidence", path)
    try:
        recording = Recording(
            scene=scene,
            times_s=mocap["times_s"],
            object_poses=checks.untracked_zero_quaternions(checks.as_float64(mocap["object_poses"])),
            joint_poses=checks.untracked_zero_quaternions(checks.as_float64(mocap["joint_poses"])),
            gaze=GazeStream(
                gaze["times_s"],
                checks.as_float64(gaze["origins"]),
                checks.as_float64(gaze["far_points"]),
                checks.as_float64(gaze["confidence"]),
            ),
            start_time_unix=start_time,
            source=source,
            metadata=metadata,
        )
    except HaraInputError as exc:
        raise HaraInputError(f"{path}: {exc}") from exc
    if labels is None:
        return recording
    end_s = float(recording.times_s[0]) + recording.duration_s if len(recording) else 0.0
    return recording.with_labels(_within(labels, end_s, path))


def _within(labels: Segments, end_s: float, path: Path) -> Segments:
    """The stored labels cut at the recording's end (a labeling longer than its recording)."""
    if labels.boundaries_s[-1] <= end_s:
        return labels
    if labels.boundaries_s[0] >= end_s:
        raise HaraInputError(f"{path}: the stored labels start at {labels.boundaries_s[0]:.6g} s, after the "
                             f"recording's end at {end_s:.3f} s.")
    return labels.clipped(float(labels.boundaries_s[0]), end_s)


def _read_scene(root: h5py.File, path: Path) -> Scene:
    return scene_from_yaml(checks.text_attribute(root, "scene_yaml", path), source=f"{path} (scene)")


def _read_metadata(root: h5py.File, path: Path) -> dict[str, str]:
    metadata = checks.json_attribute(root, "metadata_json", path, kind=dict, default="{}")
    return {str(k): str(v) for k, v in metadata.items()}


@dataclass(frozen=True)
class RecordingHeader:
    """What a recording file says about itself, read without its streams (for opening a window fast).

    Attributes
    ----------
    scene : Scene
    labels : Segments or None
    n_frames : int
    first_time_s, last_time_s : float
        The first and last frame times (NaN when there are no frames).
    metadata : dict of str to str
    """

    scene: Scene
    labels: Segments | None
    n_frames: int
    first_time_s: float
    last_time_s: float
    metadata: dict[str, str]


def read_recording_header(path: str | Path) -> RecordingHeader:
    """Read the scene, labels, frame count and span of a recording file, not its frames.

    The frame times are read and checked as :func:`read_recording` checks them; the poses only
    for their dtype and shape.

    Raises
    ------
    HaraInputError
        As :func:`read_recording` for a file that is not a readable recording.
    """
    path = Path(path)
    with _reading(path) as root:
        _check_layout(root, path)
        scene = _read_scene(root, path)
        n_objects, n_joints = len(scene.objects), len(scene.skeleton.joints)
        times, _ = checks.stream_times(
            root, "mocap", {"object_poses": (n_objects, 7), "joint_poses": (n_joints, 7)}, path,
            strictly_increasing=True, what=f" for the scene's {n_objects} objects and {n_joints} joints")
        labels = _read_labels(root, path)
        metadata = _read_metadata(root, path)
    n = int(times.size)
    first = float(times[0]) if n else float("nan")
    last = float(times[-1]) if n else float("nan")
    if labels is not None:
        period = float(np.median(np.diff(times))) if n >= 2 else 1.0 / 120.0
        labels = _within(labels, last + period if n else 0.0, path)
    return RecordingHeader(scene, labels, n, first, last, metadata)


def is_recording_file(path: str | Path) -> bool:
    """Whether ``path`` is an HDF5 file that says it is a hara recording (for finding sessions in a folder).

    Reads only the signature and the root attributes; never raises.
    """
    path = Path(path)
    try:
        with path.open("rb") as handle:
            if handle.read(8) != HDF5_SIGNATURE:
                return False
        with open_hdf5(path, "r") as root:
            name = root.attrs.get("format", "")
            return (name.decode(errors="replace") if isinstance(name, bytes) else name) == FORMAT_NAME
    except _LIBRARY_ERRORS:  # h5py raises all of these for damaged files
        return False


def read_recording_metadata(path: str | Path) -> dict[str, str]:
    """The free metadata of a recording file (actor, take, ...) without reading its streams.

    Raises
    ------
    HaraInputError
        As :func:`read_recording` for a file that is not a readable recording, and when the
        metadata is not a JSON object.
    """
    path = Path(path)
    with _reading(path) as root:
        _check_layout(root, path)
        return _read_metadata(root, path)


def _read_labels(root: h5py.File, path: Path) -> Segments | None:
    group = root.get("labels")
    if group is None:
        return None
    if not isinstance(group, h5py.Group):
        raise HaraInputError(f"{path}: /labels must be a group of datasets.")
    ids_node = checks.dataset(root, "labels/label_ids", path)
    bounds_node = checks.dataset(root, "labels/boundaries_s", path)
    checks.check_numeric(ids_node, path, tail=(), what="", integer=True)
    checks.check_numeric(bounds_node, path, tail=(), what="")
    if ids_node.shape[0] == 0:
        return None
    names = checks.json_attribute(group, "vocabulary", path, kind=list, default="null")
    if not all(isinstance(name, str) for name in names):
        raise HaraInputError(f"{path}: the attribute 'vocabulary' of /labels must be a JSON list of label names.")
    background = checks.text_attribute(group, "background", path)
    try:
        vocabulary = LabelVocabulary(tuple(names), background)
        return Segments(checks.as_float64(bounds_node[:]), ids_node[:].astype(np.int64), vocabulary)
    except HaraInputError as exc:
        raise HaraInputError(f"{path}: the stored labels are invalid ({exc}).") from exc


def write_metadata(path: str | Path, metadata: Mapping[str, str]) -> None:
    """Replace the free metadata (actor, take, ...) of an existing recording file, atomically.

    Done as :func:`write_labels` does: a copy beside the file gets the new ``metadata_json``
    attribute, is flushed to disk and renamed over the file.

    Raises
    ------
    HaraInputError
        When a key or value is not text (or a key is empty), the file is missing or not a
        readable hara recording, or its folder is not writable.
    """
    path = Path(path)
    for key, value in metadata.items():
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise HaraInputError(f"{path}: metadata takes non-empty text keys and text values. "
                                 f"Got {key!r}: {value!r} instead.")
    text = json.dumps(dict(metadata), sort_keys=True)
    _replace_atomically(path, lambda root: root.attrs.__setitem__("metadata_json", text), what="metadata")
