"""Pupil Capture's raw recording folders (format 2.x): ``.pldata`` msgpack files.

A ``NAME.pldata`` file is a msgpack stream of ``(topic, payload)`` pairs, each payload a
msgpack-encoded datum (a dict with ``timestamp``, ``confidence``, ...), and
``NAME_timestamps.npy`` holds the same timestamps as a float64 array. Nested data
(``base_data``) is msgpack extension type 13 holding another datum.

Gaze comes from ``gaze.pldata`` or an offline 3D gaze mapping in
``offline_data/gaze-mappings/``. When a recording has neither (only 2D gaze), 3D pupil
data (``pupil.pldata``) is mapped through the recording's 3D calibration (``.plcal``),
one eye, the way Pupil's monocular 3D mapper does; the report says so.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError, library_message
from hara.importers.pupil_export import PupilGaze

_NESTED_DATUM = 13


@dataclass(frozen=True)
class PupilRecordingInfo:
    """``info.player.json`` of a recording: how Pupil's clock relates to the wall clock.

    Attributes
    ----------
    start_time_synced_s : float
        Pupil's clock at the recording's start.
    start_time_system_s : float
        Unix time at the same moment.
    duration_s : float
    recording_name, software_version : str
    """

    start_time_synced_s: float
    start_time_system_s: float
    duration_s: float
    recording_name: str
    software_version: str

    @property
    def pupil_to_unix_s(self) -> float:
        """Add to a Pupil timestamp to get Unix time."""
        return self.start_time_system_s - self.start_time_synced_s


def _ext_hook(code: int, data: bytes) -> Any:
    if code == _NESTED_DATUM:
        return msgpack.unpackb(data, raw=False, use_list=True, ext_hook=_ext_hook, strict_map_key=False)
    return msgpack.ExtType(code, data)


def read_pldata(path: str | Path) -> tuple[list[str], list[dict[str, Any]], NDArray[np.float64]]:
    """Topics, decoded data and timestamps of a ``.pldata`` file and its ``_timestamps.npy``.

    Returns
    -------
    topics : list of str
    data : list of dict
    timestamps_s : ndarray, shape (n,)
        From the ``.npy`` file when present (else from the data), Pupil's clock.

    Raises
    ------
    HaraInputError
        When the file is missing, is not a msgpack stream of (topic, payload) pairs, or
        its timestamp file counts a different number of data.
    """
    path = Path(path)
    if not path.is_file():
        raise HaraInputError(f"{path}: no such file.")
    topics: list[str] = []
    data: list[dict[str, Any]] = []
    try:
        with path.open("rb") as handle:
            unpacker = msgpack.Unpacker(handle, raw=False, use_list=False, strict_map_key=False)
            for item in unpacker:
                topic, payload = item
                datum = msgpack.unpackb(payload, raw=False, use_list=True, ext_hook=_ext_hook, strict_map_key=False)
                topics.append(str(topic))
                data.append(datum)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise HaraInputError(
            f"{path}, datum {len(data) + 1}: not a Pupil .pldata stream of (topic, payload) pairs ({exc})."
        ) from exc
    stamps_path = path.with_name(path.stem + "_timestamps.npy")
    if stamps_path.is_file():
        timestamps = np.load(stamps_path).astype(np.float64)
        if timestamps.size != len(data):
            raise HaraInputError(
                f"{stamps_path}: {timestamps.size} timestamps for the {len(data)} data of {path.name}."
            )
    else:
        timestamps = np.array([float(d.get("timestamp", np.nan)) for d in data])
    return topics, data, timestamps


def read_recording_info(folder: str | Path) -> PupilRecordingInfo:
    """Read ``info.player.json`` of a recording folder.

    Raises
    ------
    HaraInputError
        When it is missing or lacks the start times.
    """
    path = Path(folder) / "info.player.json"
    if not path.is_file():
        raise HaraInputError(f"{path}: no such file; is {folder} a Pupil Capture recording?")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        return PupilRecordingInfo(
            start_time_synced_s=float(info["start_time_synced_s"]),
            start_time_system_s=float(info["start_time_system_s"]),
            duration_s=float(info.get("duration_s", 0.0)),
            recording_name=str(info.get("recording_name", "")),
            software_version=str(info.get("recording_software_version", "")),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise HaraInputError(f"{path}: not a Pupil recording info file ({exc}).") from exc


def is_pupil_recording(folder: str | Path) -> bool:
    """Whether ``folder`` is a raw Pupil Capture recording (it has ``info.player.json``)."""
    return (Path(folder) / "info.player.json").is_file()


def _vec(value: Any, size: int = 3) -> list[float]:
    if isinstance(value, (list, tuple)) and len(value) == size:
        return [float(v) for v in value]
    return [float("nan")] * size


def _per_eye(value: Any, eye: int) -> Any:
    if isinstance(value, Mapping):
        return value.get(eye, value.get(str(eye)))
    return None


def gaze_from_data(source: str, data: list[dict[str, Any]], timestamps: NDArray[np.float64]) -> PupilGaze:
    """Gaze data (3D mapper output, binocular or monocular) as :class:`PupilGaze`."""
    count = len(data)
    centers = np.full((count, 2, 3), np.nan)
    normals = np.full((count, 2, 3), np.nan)
    points = np.full((count, 3), np.nan)
    norm_pos = np.full((count, 2), np.nan)
    confidence = np.zeros(count)
    for i, datum in enumerate(data):
        try:
            confidence[i] = float(datum.get("confidence", 0.0))
            points[i] = _vec(datum.get("gaze_point_3d"))
            norm_pos[i] = _vec(datum.get("norm_pos"), 2)
            if "eye_centers_3d" in datum:
                for eye in (0, 1):
                    centers[i, eye] = _vec(_per_eye(datum["eye_centers_3d"], eye))
                    normals[i, eye] = _vec(_per_eye(datum.get("gaze_normals_3d"), eye))
            elif "eye_center_3d" in datum:
                eye = _eye_of(datum)
                centers[i, eye] = _vec(datum["eye_center_3d"])
                normals[i, eye] = _vec(datum.get("gaze_normal_3d"))
        except (AttributeError, TypeError, ValueError, OverflowError) as exc:  # a damaged datum
            raise HaraInputError(f"{source}: gaze datum {i} is not gaze data as Pupil Capture writes it "
                                 f"({library_message(exc)}).") from exc
    order = np.argsort(timestamps, kind="stable")
    return PupilGaze(
        source=source,
        timestamps_s=np.asarray(timestamps, dtype=np.float64)[order],
        confidence=confidence[order],
        gaze_points_mm=points[order],
        eye_centers_mm=centers[order],
        gaze_normals=normals[order],
        norm_pos=norm_pos[order],
        world_index=np.full(count, -1, dtype=np.int64),
        reordered=int(np.count_nonzero(order != np.arange(count))),
    )


def _eye_of(datum: Mapping[str, Any]) -> int:
    """Which eye (0 or 1) a monocular datum is of: its base datum's id, else its topic."""
    topic = str(datum.get("topic", ""))
    eye = 1 if topic.endswith(".1.") or topic.endswith(".1") else 0
    base = datum.get("base_data")
    if isinstance(base, list) and base and isinstance(base[0], Mapping) and "id" in base[0]:
        eye = int(base[0]["id"])
    if eye not in (0, 1):
        raise ValueError(f"its base datum names eye {eye}; Pupil's eyes are 0 and 1")
    return eye


def _has_3d(data: list[dict[str, Any]]) -> bool:
    return any("gaze_point_3d" in d for d in data[:50])


@dataclass(frozen=True)
class RawGaze:
    """Gaze read from a raw recording, and how it was obtained."""

    gaze: PupilGaze
    info: PupilRecordingInfo
    how: str
    skipped: tuple[str, ...]


def read_recording_gaze(folder: str | Path, *, eye: int = 0) -> RawGaze:
    """3D gaze of a raw Pupil Capture recording folder.

    Looks for ``gaze.pldata``, then a 3D gaze mapping in ``offline_data/gaze-mappings``;
    without either, maps 3D pupil data of ``eye`` through the 3D calibration (monocular).

    Raises
    ------
    HaraInputError
        When the folder holds no 3D gaze and nothing it could be mapped from.
    """
    folder = Path(folder)
    info = read_recording_info(folder)
    skipped: list[str] = []
    candidates = [folder / "gaze.pldata"]
    mappings = folder / "offline_data" / "gaze-mappings"
    if mappings.is_dir():
        candidates += sorted(mappings.glob("*.pldata"))
    for path in candidates:
        if not path.is_file():
            continue
        topics, data, stamps = read_pldata(path)
        if data and _has_3d(data):
            return RawGaze(gaze_from_data(str(path), data, stamps), info, f"3D gaze of {path.name}", tuple(skipped))
        skipped.append(f"{path.name}: {len(data)} gaze data without 3D fields (2D gaze cannot become rays)")
    calibration = _calibration_3d(folder)
    pupil_path = folder / "pupil.pldata"
    if calibration is None or not pupil_path.is_file():
        why = "; ".join(skipped) or "no gaze.pldata and no 3D gaze mapping"
        raise HaraInputError(f"{folder}: the recording has no 3D gaze ({why}), and no 3D calibration to map "
                             "pupil data with; run a 3D gaze mapper in Pupil Player and export it.")
    cal_path, models = calibration
    topics, data, stamps = read_pldata(pupil_path)
    gaze = _map_monocular(str(pupil_path), data, stamps, models, eye)
    how = (f"pupil.pldata eye {eye} mapped through {cal_path.name} (monocular, as Pupil's 3D mapper; "
           f"eye 0 is the right eye)")
    return RawGaze(gaze, info, how, tuple(skipped))


def _calibration_3d(folder: Path) -> tuple[Path, Mapping[str, Any]] | None:
    for path in sorted((folder / "calibrations").glob("*.plcal")):
        try:
            content = msgpack.unpackb(path.read_bytes(), raw=False, strict_map_key=False)
        except (ValueError, msgpack.UnpackException):
            continue
        data = content.get("data", {}) if isinstance(content, Mapping) else {}
        if data.get("gazer_class_name") == "Gazer3D" and isinstance(data.get("calib_params"), Mapping):
            return path, data["calib_params"]
    return None


def _map_monocular(
    source: str,
    data: list[dict[str, Any]],
    stamps: NDArray[np.float64],
    models: Mapping[str, Any],
    eye: int,
) -> PupilGaze:
    model = models.get("right_model" if eye == 0 else "left_model")
    if not isinstance(model, Mapping) or "eye_camera_to_world_matrix" not in model:
        raise HaraInputError(f"{source}: the 3D calibration has no model for eye {eye}.")
    matrix = np.asarray(model["eye_camera_to_world_matrix"], dtype=np.float64)
    distance = float(model.get("gaze_distance", 500.0))
    mine = [i for i, d in enumerate(data) if int(d.get("id", -1)) == eye and "sphere" in d and "circle_3d" in d]
    if not mine:
        raise HaraInputError(f"{source}: no 3D pupil data of eye {eye} (was the 3D detector running?).")
    sphere = np.array([_vec(data[i]["sphere"].get("center")) for i in mine])
    circle_normal = np.array([_vec(data[i]["circle_3d"].get("normal")) for i in mine])
    confidence = np.array([float(data[i].get("confidence", 0.0)) for i in mine])
    centers_world = sphere @ matrix[:3, :3].T + matrix[:3, 3]
    normals_world = circle_normal @ matrix[:3, :3].T
    count = len(mine)
    centers = np.full((count, 2, 3), np.nan)
    normals = np.full((count, 2, 3), np.nan)
    centers[:, eye], normals[:, eye] = centers_world, normals_world
    times = stamps[mine]
    order = np.argsort(times, kind="stable")
    return PupilGaze(
        source=source,
        timestamps_s=times[order],
        confidence=confidence[order],
        gaze_points_mm=(centers_world + distance * normals_world)[order],
        eye_centers_mm=centers[order],
        gaze_normals=normals[order],
        norm_pos=np.full((count, 2), np.nan),
        world_index=np.full(count, -1, dtype=np.int64),
        reordered=int(np.count_nonzero(order != np.arange(count))),
    )
