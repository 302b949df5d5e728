"""Lab Streaming Layer channel layouts, pure (no pylsl): which channel carries which pose component or gaze value.

The layouts and metadata of :mod:`hara.capture.lsl` (see its docstring): hara's motion-capture
channels (7 per object, joint and headset, XDF MoCap metadata), hara's world-frame gaze channels,
and Pupil Capture's LSL relay channels; reading a lab's stream maps its channels onto a scene
(:func:`mocap_channel_map`) and its samples to poses (:func:`mocap_poses`) or Pupil gaze
(:func:`pupil_gaze_from_relay`). They live among the importers because both the live LSL sources
(:mod:`hara.capture.lsl`, which re-exports the public names) and the XDF importer
(:mod:`hara.importers.xdf`) read them, and capture sits above the importers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.importers.pupil_export import PupilGaze
from hara.scene import Scene

FloatArray = NDArray[np.float64]

MOCAP_TYPE, GAZE_TYPE = "MoCap", "Gaze"
MOCAP_RATE_HZ = 120.0
#: The name of the gaze headset's rigid body in a motion-capture stream (as over NatNet).
HEADSET_NAME = "headset"
#: A pose's 7 components in hara's order, as label suffixes, and their XDF MoCap types.
POSE_COMPONENTS: tuple[str, ...] = ("x", "y", "z", "qx", "qy", "qz", "qw")
POSE_TYPES: tuple[str, ...] = ("PositionX", "PositionY", "PositionZ", "OrientationB", "OrientationC",
                               "OrientationD", "OrientationA")
GAZE_CHANNELS: tuple[str, ...] = ("origin_x", "origin_y", "origin_z", "far_point_x", "far_point_y", "far_point_z",
                                  "confidence")
#: The channels of Pupil Capture's LSL relay (``pupil_capture_lsl_relay``, scene-camera gaze).
PUPIL_RELAY_CHANNELS: tuple[str, ...] = (
    "confidence", "norm_pos_x", "norm_pos_y", "gaze_point_3d_x", "gaze_point_3d_y", "gaze_point_3d_z",
    *(f"eye_center{eye}_3d_{axis}" for eye in "01" for axis in "xyz"),
    *(f"gaze_normal{eye}_{axis}" for eye in "01" for axis in "xyz"),
    "diameter0_2d", "diameter1_2d", "diameter0_3d", "diameter1_3d",
)

_METRES = {"": 1.0, "m": 1.0, "cm": 0.01, "mm": 0.001}
_UNIT_WORDS = {"meter": "m", "metre": "m", "centimeter": "cm", "centimetre": "cm", "millimeter": "mm",
               "millimetre": "mm"}
_PUPIL_3D = tuple(label for label in PUPIL_RELAY_CHANNELS[:18] if not label.startswith("norm_pos"))




def _pose_names(scene: Scene) -> tuple[str, ...]:
    names = scene.object_names + scene.skeleton.joints + ((HEADSET_NAME,) if scene.headset_id is not None else ())
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise HaraInputError(f"The objects, joints and headset of scene {scene.name!r} must have distinct names to "
                             f"be streamed over LSL. Got {repeated} more than once.")
    return names


def mocap_channel_labels(scene: Scene) -> tuple[str, ...]:
    """The channel labels of a scene's motion-capture stream, 7 per object, joint and headset.

    Raises
    ------
    HaraInputError
        When two objects, joints or the headset share a name.
    """
    return tuple(f"{name}_{component}" for name in _pose_names(scene) for component in POSE_COMPONENTS)


@dataclass(frozen=True)
class MocapChannelMap:
    """Where the scene's poses sit in the samples of an LSL motion-capture stream.

    Attributes
    ----------
    object_columns, joint_columns : ndarray of intp, shape (N, 7) and (J, 7)
        Per scene object (joint) and pose component (x, y, z, qx, qy, qz, qw), its channel; -1 where
        the stream lacks it.
    headset_columns : ndarray of intp, shape (7,), or None when the scene has no headset
    scale : ndarray, shape (C,)
        Per channel, the factor that makes it metres.
    missing : tuple of str
        What the stream lacks, in the scene's order (objects, joints, headset).
    """

    object_columns: NDArray[np.intp]
    joint_columns: NDArray[np.intp]
    headset_columns: NDArray[np.intp] | None
    scale: FloatArray
    missing: tuple[str, ...]


def _padded(values: Sequence[str | None] | None, count: int) -> list[str]:
    texts = [(v or "").strip() for v in (values or [])][:count]
    return texts + [""] * (count - len(texts))


def _position_scale(unit: str, label: str) -> float:
    word = unit.lower().rstrip("s")
    key = _UNIT_WORDS.get(word, word)
    if key not in _METRES:
        raise HaraInputError(f"The LSL channel {label!r} is a position in {unit!r}; hara reads metres, centimetres "
                             f"and millimetres.")
    return _METRES[key]


def mocap_channel_map(scene: Scene, labels: Sequence[str | None], *, objects: Sequence[str | None] | None = None,
                      types: Sequence[str | None] | None = None,
                      units: Sequence[str | None] | None = None) -> MocapChannelMap:
    """Map the channels of a motion-capture stream to the scene's objects, joints and headset by name.

    ``labels`` and the XDF metadata ``objects``, ``types``, ``units`` have one entry per channel;
    where ``objects`` and ``types`` name a channel's object and component they win over its label.

    Raises
    ------
    HaraInputError
        When a position's unit is not metres, centimetres or millimetres, or two channels carry the
        same component of one object that the scene uses.
    """
    count = len(labels)
    label_texts, names, kinds = _padded(labels, count), _padded(objects, count), _padded(types, count)
    unit_texts = _padded(units, count)
    scale = np.ones(count)
    found: dict[tuple[str, int], int] = {}
    wanted = set(_pose_names(scene))
    for channel, label in enumerate(label_texts):
        owner, _, component = label.rpartition("_")
        if names[channel] and kinds[channel] in POSE_TYPES:
            key = (names[channel], POSE_TYPES.index(kinds[channel]))
        elif owner and component.lower() in POSE_COMPONENTS:
            key = (owner, POSE_COMPONENTS.index(component.lower()))
        else:
            continue
        if key[1] < 3:
            scale[channel] = _position_scale(unit_texts[channel], label)
        if key in found and key[0] in wanted:
            raise HaraInputError(f"The LSL channels {label_texts[found[key]]!r} and {label!r} both carry "
                                 f"{POSE_COMPONENTS[key[1]]!r} of {key[0]!r}.")
        found.setdefault(key, channel)
    owners = {owner for owner, _ in found}

    def columns(name: str, *, joint: bool = False) -> list[int]:
        prefixed = [owner for owner in owners if owner.endswith("_" + name)] if joint and name not in owners else []
        owner = prefixed[0] if len(prefixed) == 1 else name
        cols = [found.get((owner, k), -1) for k in range(7)]
        return cols if min(cols) >= 0 else [-1] * 7

    object_columns = np.array([columns(n) for n in scene.object_names], dtype=np.intp).reshape(-1, 7)
    joint_columns = np.array([columns(j, joint=True) for j in scene.skeleton.joints], dtype=np.intp).reshape(-1, 7)
    headset = None if scene.headset_id is None else np.array(columns(HEADSET_NAME), dtype=np.intp)
    rows = [*object_columns, *joint_columns, *([] if headset is None else [headset])]
    missing = tuple(name for name, cols in zip(_pose_names(scene), rows, strict=True) if cols[0] < 0)
    return MocapChannelMap(object_columns, joint_columns, headset, scale, missing)


def _untracked_to_nan(poses: FloatArray) -> FloatArray:
    untracked = ~np.isfinite(poses).all(axis=-1) | (np.abs(poses[..., 3:]).sum(axis=-1) == 0.0)
    poses[untracked] = np.nan
    return poses


def mocap_poses(samples: npt.ArrayLike,
                channels: MocapChannelMap) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Object, joint and headset poses of motion-capture samples ``(n, C)``.

    Returns
    -------
    object_poses : ndarray, shape (n, N, 7)
    joint_poses : ndarray, shape (n, J, 7)
    headset_poses : ndarray, shape (n, 7), or None when the scene has no headset
        Metres and quaternions (x, y, z, w); NaN where the stream lacks a pose or it is untracked.
    """
    values = np.asarray(samples, dtype=np.float64).reshape(-1, channels.scale.size) * channels.scale
    padded = np.concatenate([values, np.full((values.shape[0], 1), np.nan)], axis=1)  # column -1: missing
    headset = None if channels.headset_columns is None else _untracked_to_nan(padded[:, channels.headset_columns])
    return (_untracked_to_nan(padded[:, channels.object_columns]), _untracked_to_nan(padded[:, channels.joint_columns]),
            headset)


def _label_columns(labels: Sequence[str | None], wanted: Sequence[str]) -> NDArray[np.intp]:
    """Per wanted label, the first channel with it (-1 when none)."""
    index: dict[str, int] = {}
    for channel, label in enumerate(labels):
        index.setdefault((label or "").strip(), channel)
    return np.array([index.get(label, -1) for label in wanted], dtype=np.intp)


def pupil_relay_samples(gaze: PupilGaze) -> FloatArray:
    """Samples in the layout of Pupil's LSL relay (:data:`PUPIL_RELAY_CHANNELS`), shape (G, 22).

    Camera frame and millimetres, as the relay sends them; the pupil diameters are NaN.
    """
    count = len(gaze)
    return np.concatenate([gaze.confidence.reshape(count, 1), gaze.norm_pos, gaze.gaze_points_mm,
                           gaze.eye_centers_mm.reshape(count, 6), gaze.gaze_normals.reshape(count, 6),
                           np.full((count, 4), np.nan)], axis=1)


def pupil_gaze_from_relay(samples: npt.ArrayLike, timestamps_s: npt.ArrayLike, labels: Sequence[str | None], *,
                          source: str = "lsl") -> PupilGaze:
    """Samples ``(G, C)`` of Pupil's LSL relay, with channel labels ``labels``, as a PupilGaze batch.

    ``norm_pos`` may be absent (NaN).

    Raises
    ------
    HaraInputError
        When a 3D gaze channel (confidence, gaze_point_3d, eye_center, gaze_normal) is missing.
    """
    columns = _label_columns(labels, PUPIL_RELAY_CHANNELS[:18])
    absent = [label for label, col in zip(PUPIL_RELAY_CHANNELS, columns, strict=False)
              if col < 0 and label in _PUPIL_3D]
    if absent:
        raise HaraInputError(f"A stream of Pupil's LSL relay needs the channels {', '.join(absent)}.")
    values = np.asarray(samples, dtype=np.float64).reshape(-1, len(labels))
    picked = np.concatenate([values, np.full((values.shape[0], 1), np.nan)], axis=1)[:, columns]
    count = picked.shape[0]
    return PupilGaze(source=source, timestamps_s=np.asarray(timestamps_s, dtype=np.float64).reshape(count),
                     confidence=picked[:, 0].copy(), gaze_points_mm=picked[:, 3:6].copy(),
                     eye_centers_mm=picked[:, 6:12].reshape(count, 2, 3).copy(),
                     gaze_normals=picked[:, 12:18].reshape(count, 2, 3).copy(), norm_pos=picked[:, 1:3].copy(),
                     world_index=np.full(count, -1, dtype=np.int64))
