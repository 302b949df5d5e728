"""Which frames a feature reads, temporal changes, and the geometry of those frames.

Every feature is computed at *sample times* (seconds from the session start, any array):
a whole recording sampled at 10 Hz and the newest frame of a live window go through the
same functions. A sample time reads the nearest frame at or before it; its temporal changes
read the frames at or before ``t - 250 ms``, ``t - 500 ms`` and ``t - 1000 ms``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.features import _kernels
from hara.recording import Recording, align_gaze
from hara.scene import Scene

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The lags of the temporal changes, seconds (thesis 3.4).
LAGS_S: tuple[float, ...] = (0.25, 0.5, 1.0)
#: Every temporal change is scaled to this duration: ``change * CHANGE_DURATION_S / lag``.
CHANGE_DURATION_S = 2.5
#: Temporal changes of angles are scaled by this factor on top (thesis 4.1).
ANGLE_CHANGE_SCALE = 0.5
#: A frame this little after a requested time still counts as "at" that time (seconds),
#: so that sample times computed as ``k * 0.1`` find the frame stamped ``12 k / 120``.
FRAME_TIME_TOLERANCE_S = 1e-6


def frame_indices_at(frame_times_s: npt.ArrayLike, times_s: npt.ArrayLike) -> IntArray:
    """Index of the nearest frame at or before each time.

    Parameters
    ----------
    frame_times_s : array_like, shape (T,)
        Increasing frame times, seconds.
    times_s : array_like, shape (...)
        Query times, seconds; a frame up to :data:`FRAME_TIME_TOLERANCE_S` later counts.

    Returns
    -------
    ndarray of int64, shape (...)
        Frame indices; -1 where the time lies before the first frame or is NaN.
    """
    frames = np.asarray(frame_times_s, dtype=np.float64)
    times = np.asarray(times_s, dtype=np.float64)
    index = np.searchsorted(frames, times + FRAME_TIME_TOLERANCE_S, side="right") - 1
    out: IntArray = np.where(np.isfinite(times), index, -1).astype(np.int64)
    return out


def lagged_frame_indices(
    frame_times_s: npt.ArrayLike, sample_times_s: npt.ArrayLike, *, lags_s: tuple[float, ...] = LAGS_S
) -> IntArray:
    """Frames read by each sample: the current one, then one per lag.

    Parameters
    ----------
    frame_times_s : array_like, shape (T,)
    sample_times_s : array_like, shape (S,)
    lags_s : tuple of float
        Lags in seconds (default :data:`LAGS_S`).

    Returns
    -------
    ndarray of int64, shape (S, 1 + len(lags_s))
        Column 0 is the frame at or before ``t``, column ``1 + l`` the frame at or before
        ``t - lags_s[l]``; -1 where there is none.
    """
    samples = np.asarray(sample_times_s, dtype=np.float64)
    offsets = np.concatenate([[0.0], np.asarray(lags_s, dtype=np.float64)])
    return frame_indices_at(frame_times_s, samples[:, None] - offsets[None, :])


def change_scales(*, lags_s: tuple[float, ...] = LAGS_S, is_angle: bool = False) -> FloatArray:
    """Factors that turn ``value(t) - value(t - lag)`` into a temporal change, shape (L,).

    ``CHANGE_DURATION_S / lag``, times :data:`ANGLE_CHANGE_SCALE` for angles.
    """
    scale = CHANGE_DURATION_S / np.asarray(lags_s, dtype=np.float64)
    out: FloatArray = scale * ANGLE_CHANGE_SCALE if is_angle else scale
    return out


def temporal_changes(
    current: npt.ArrayLike,
    lagged: npt.ArrayLike,
    *,
    lags_s: tuple[float, ...] = LAGS_S,
    is_angle: bool = False,
) -> FloatArray:
    """Temporal changes of a feature: ``(value(t) - value(t - lag)) * 2.5 s / lag``.

    Parameters
    ----------
    current : array_like, shape (S, ...)
        The feature at the sample times.
    lagged : array_like, shape (S, L, ...)
        The same feature (of the same object) at ``t - lags_s[l]``.
    lags_s : tuple of float
        The lags, seconds (default :data:`LAGS_S`).
    is_angle : bool
        Angles are scaled by :data:`ANGLE_CHANGE_SCALE` on top.

    Returns
    -------
    ndarray, shape (S, L, ...)
        NaN where either value is NaN.
    """
    now = np.asarray(current, dtype=np.float64)
    past = np.asarray(lagged, dtype=np.float64)
    scale = change_scales(lags_s=lags_s, is_angle=is_angle).reshape((1, -1) + (1,) * (now.ndim - 1))
    out: FloatArray = (now[:, None] - past) * scale
    return out


def feature_changes(
    frame_times_s: npt.ArrayLike,
    frame_values: npt.ArrayLike,
    sample_times_s: npt.ArrayLike,
    *,
    lags_s: tuple[float, ...] = LAGS_S,
    is_angle: bool = False,
) -> FloatArray:
    """Temporal changes at sample times of a feature given for every frame.

    Parameters
    ----------
    frame_times_s : array_like, shape (T,)
    frame_values : array_like, shape (T, ...)
        Any per-frame feature (e.g. :attr:`ObjectFeatures.head_distance`), NaN = missing.
    sample_times_s : array_like, shape (S,)
    lags_s, is_angle
        As in :func:`temporal_changes`.

    Returns
    -------
    ndarray, shape (S, L, ...)
        NaN where a frame is missing (before the start) or a value is NaN.
    """
    values = np.asarray(frame_values, dtype=np.float64)
    frames = lagged_frame_indices(frame_times_s, sample_times_s, lags_s=lags_s)
    padded = np.concatenate([values, np.full((1,) + values.shape[1:], np.nan)])
    gathered = padded[frames]  # index -1 reads the NaN row
    return temporal_changes(gathered[:, 0], gathered[:, 1:], lags_s=lags_s, is_angle=is_angle)


def uniform_sample_times(recording: Recording, rate_hz: float = 10.0) -> FloatArray:
    """Sample times ``t0 + k / rate_hz`` from the first frame ``t0`` to the last one.

    Raises
    ------
    HaraInputError
        When ``rate_hz`` is not a positive finite number.
    """
    rate_hz = check_rate(rate_hz)
    if len(recording) == 0:
        return np.zeros(0)
    out: FloatArray = float(recording.times_s[0]) + np.arange(uniform_sample_count(recording, rate_hz)) / rate_hz
    return out


def uniform_sample_count(recording: Recording, rate_hz: float = 10.0) -> int:
    """How many times :func:`uniform_sample_times` gives, without making them."""
    rate_hz = check_rate(rate_hz)
    if len(recording) == 0:
        return 0
    first, last = float(recording.times_s[0]), float(recording.times_s[-1])
    return int(np.floor((last - first) * rate_hz + 1e-6)) + 1


def check_rate(rate_hz: float) -> float:
    """A sample rate as a float.

    Raises
    ------
    HaraInputError
        When it is not a positive finite number of Hz.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise HaraInputError(f"The sample rate must be a positive number of Hz. Got {rate_hz!r} instead.")
    return float(rate_hz)


def check_sample_times(sample_times_s: npt.ArrayLike) -> FloatArray:
    """Sample times as a 1-D float64 array.

    Raises
    ------
    HaraInputError
        When they are not a 1-D array of finite numbers.
    """
    times = np.asarray(sample_times_s, dtype=np.float64)
    if times.ndim != 1 or not np.all(np.isfinite(times)):
        raise HaraInputError(
            f"Sample times must be a 1-D array of finite seconds. Got an array of shape {times.shape} instead."
        )
    return times


# --------------------------------------------------------------------------------------
# What the features read at a set of frames


@dataclass(frozen=True)
class SceneConstants:
    """Arrays of a scene that every feature call needs.

    Attributes
    ----------
    sizes : ndarray, shape (N, 3)
    half_sizes : ndarray, shape (3, N)
        Half extents, component-first.
    properties : ndarray, shape (N, 8)
    planes : ndarray of bool, shape (N,)
        Objects with the property ``plane``.
    """

    sizes: FloatArray
    half_sizes: FloatArray
    properties: FloatArray
    planes: NDArray[np.bool_]


_SCENE_CACHE: dict[int, tuple[object, SceneConstants]] = {}


def scene_constants(scene: Scene) -> SceneConstants:
    """The scene's arrays, computed once per scene (a live loop asks for them every frame)."""
    cached = _SCENE_CACHE.get(id(scene.objects))
    if cached is not None and cached[0] is scene.objects:
        return cached[1]
    sizes = scene.sizes
    constants = SceneConstants(
        sizes=sizes,
        half_sizes=_kernels.component_first(0.5 * sizes),
        properties=scene.property_matrix,
        planes=np.array([obj.has("plane") for obj in scene.objects], dtype=bool),
    )
    for array in (constants.sizes, constants.half_sizes, constants.properties, constants.planes):
        array.flags.writeable = False
    if len(_SCENE_CACHE) > 64:
        _SCENE_CACHE.clear()
    _SCENE_CACHE[id(scene.objects)] = (scene.objects, constants)
    return constants


@dataclass(frozen=True)
class FrameGeometry:
    """Objects, head, hands and gaze at a set of frames, component-first (see ``_kernels``).

    Attributes
    ----------
    frame_indices : ndarray of int64, shape (F,)
        The frames; -1 marks a missing frame, whose values are all NaN.
    positions : ndarray, shape (3, F, N)
        Object centres (m).
    rotations : ndarray, shape (3, 3, F, N)
        Object rotation matrices.
    half_sizes : ndarray, shape (3, N)
        Half object extents (m).
    joints : ndarray, shape (3, 3, F)
        Positions (m) of the head, the left hand and the right hand (second axis); NaN
        where untracked or not in the skeleton.
    gaze_origins : ndarray, shape (3, F)
        Gaze ray origins (m); NaN where gaze is invalid.
    gaze_directions : ndarray, shape (3, F)
        Unit gaze directions (zero where origin and far point coincide).
    """

    frame_indices: IntArray
    positions: FloatArray
    rotations: FloatArray
    half_sizes: FloatArray
    joints: FloatArray
    gaze_origins: FloatArray
    gaze_directions: FloatArray

    def rows(self, rows: IntArray) -> FrameGeometry:
        """The same for a subset of the frames (``rows`` index the frame axis)."""
        return FrameGeometry(
            frame_indices=self.frame_indices[rows],
            positions=self.positions[:, rows],
            rotations=self.rotations[:, :, rows],
            half_sizes=self.half_sizes,
            joints=self.joints[:, :, rows],
            gaze_origins=self.gaze_origins[:, rows],
            gaze_directions=self.gaze_directions[:, rows],
        )


def gaze_at_frames(recording: Recording, frame_indices: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Gaze origins and far points at frames, as :attr:`Recording.aligned_gaze` gives them.

    Aligns only the requested frames (the alignment of a frame does not depend on other
    frames) unless the recording has already aligned all of them.

    Returns
    -------
    origins, far_points : ndarray, shape (F, 3)
        NaN where gaze is invalid or the frame index is -1.
    """
    frames = np.asarray(frame_indices, dtype=np.int64)
    present = frames >= 0
    origins = np.full((frames.size, 3), np.nan)
    far_points = np.full((frames.size, 3), np.nan)
    if not present.any():
        return origins, far_points
    cached = recording.__dict__.get("aligned_gaze")
    if cached is not None:
        origins[present] = cached.origins[frames[present]]
        far_points[present] = cached.far_points[frames[present]]
    elif present.all():
        aligned = align_gaze(recording.gaze, recording.times_s[frames])
        return aligned.origins, aligned.far_points
    else:
        aligned = align_gaze(recording.gaze, recording.times_s[frames[present]])
        origins[present] = aligned.origins
        far_points[present] = aligned.far_points
    return origins, far_points


def _feature_joints(recording: Recording, frames: IntArray, present: NDArray[np.bool_]) -> FloatArray:
    """Head, left and right hand positions at the frames, shape (3, 3, F); NaN where absent."""
    skeleton = recording.scene.skeleton
    indices = [skeleton.index(name) for name in (skeleton.head, skeleton.left_hand, skeleton.right_hand)]
    known = [i for i in indices if i is not None]
    positions = np.full((frames.size, 3, 3), np.nan)
    if known:
        taken = take_frames(recording.joint_poses, frames, present)[:, known, :3]  # (F, K, 3)
        positions[:, [k for k, i in enumerate(indices) if i is not None]] = taken
    return np.ascontiguousarray(positions.transpose(2, 1, 0))


def take_frames(values: FloatArray, frames: IntArray, present: NDArray[np.bool_]) -> FloatArray:
    """``values[frames]`` with NaN where a frame is -1 (also for an empty recording)."""
    if values.shape[0] == 0:
        return np.full(frames.shape + values.shape[1:], np.nan)
    if frames.size and frames.min() >= 0:
        return values[frames]
    taken = values[np.maximum(frames, 0)]
    mask = present.reshape(present.shape + (1,) * (taken.ndim - 1))
    out: FloatArray = np.where(mask, taken, np.nan)
    return out


def frame_geometry(
    recording: Recording,
    frame_indices: npt.ArrayLike,
    *,
    gaze: tuple[FloatArray, FloatArray] | None = None,
    with_gaze: bool = True,
) -> FrameGeometry:
    """Read the frames that features need.

    Parameters
    ----------
    recording : Recording
    frame_indices : array_like of int, shape (F,)
        Frames to read; -1 gives an all-NaN frame.
    gaze : (origins, far_points), optional
        Gaze at these frames, shape (F, 3) each, when the caller has it already.
    with_gaze : bool
        False leaves gaze NaN (for features without gaze).
    """
    frames = np.asarray(frame_indices, dtype=np.int64).reshape(-1)
    present = frames >= 0
    poses = take_frames(recording.object_poses, frames, present)
    if not with_gaze:
        origins = far_points = np.full((frames.size, 3), np.nan)
    elif gaze is None:
        origins, far_points = gaze_at_frames(recording, frames)
    else:
        origins, far_points = gaze
    origin_c = _kernels.component_first(origins)
    direction = _kernels.component_first(far_points) - origin_c
    length = np.sqrt(np.add.reduce(direction * direction, 0))
    direction /= np.where(length > 0.0, length, 1.0)  # a zero direction stays zero, NaN stays NaN
    return FrameGeometry(
        frame_indices=frames,
        positions=_kernels.component_first(poses[..., :3]),
        rotations=_kernels.rotation_components(poses[..., 3:7]),
        half_sizes=scene_constants(recording.scene).half_sizes,
        joints=_feature_joints(recording, frames, present),
        gaze_origins=origin_c,
        gaze_directions=direction,
    )
