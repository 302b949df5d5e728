"""The in-memory recording: motion-capture frames, the raw gaze stream, the scene and labels.

A :class:`Recording` is what a session file holds and what a live source's ring buffer
shows, so features, models and the anticipator never know where frames came from.
Arrays are time-first; NaN marks a sample that was not tracked.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import Segments
from hara.scene import Scene

#: Gaze samples farther apart than this are not interpolated across (seconds).
GAZE_MAX_GAP_S = 0.025


@dataclass(frozen=True)
class GazeStream:
    """The raw gaze stream with its own clock (about 200 Hz, irregular).

    Attributes
    ----------
    times_s : ndarray, shape (G,)
        Seconds from the session start, non-decreasing.
    origins : ndarray, shape (G, 3)
        Gaze ray origins (between the eyes), world frame, metres.
    far_points : ndarray, shape (G, 3)
        A far point along each gaze ray, world frame, metres.
    confidence : ndarray, shape (G,)
        The tracker's confidence, 0..1; 0 for a dropout (blink).
    """

    times_s: NDArray[np.float64]
    origins: NDArray[np.float64]
    far_points: NDArray[np.float64]
    confidence: NDArray[np.float64]

    @classmethod
    def empty(cls) -> GazeStream:
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    def __len__(self) -> int:
        return int(self.times_s.size)

    def valid(self, min_confidence: float = 0.0) -> NDArray[np.bool_]:
        """Samples with finite values and confidence above ``min_confidence``, shape (G,)."""
        finite = np.isfinite(self.origins).all(axis=1) & np.isfinite(self.far_points).all(axis=1)
        return finite & np.isfinite(self.times_s) & (self.confidence > min_confidence)


@dataclass(frozen=True)
class AlignedGaze:
    """Gaze resampled onto motion-capture frame times.

    Attributes
    ----------
    origins, far_points : ndarray, shape (T, 3)
        NaN where ``valid`` is False.
    valid : ndarray of bool, shape (T,)
    """

    origins: NDArray[np.float64]
    far_points: NDArray[np.float64]
    valid: NDArray[np.bool_]


def align_gaze(
    gaze: GazeStream,
    frame_times_s: npt.ArrayLike,
    *,
    max_gap_s: float = GAZE_MAX_GAP_S,
    min_confidence: float = 0.0,
) -> AlignedGaze:
    """Linearly interpolate valid gaze samples at the frame times.

    A frame gets gaze when valid samples lie on both sides of it no more than ``max_gap_s``
    apart (or one lies exactly on it); a frame after the newest sample holds that sample for
    up to ``max_gap_s`` (the newest frames of a live stream); otherwise it is marked invalid.

    Parameters
    ----------
    gaze : GazeStream
    frame_times_s : array_like, shape (T,)
        Seconds from the session start.
    max_gap_s : float
        Largest gap between two samples that is interpolated across, seconds.
    min_confidence : float
        Samples with confidence at or below this are dropped first.

    Returns
    -------
    AlignedGaze
    """
    times = np.asarray(frame_times_s, dtype=np.float64)
    count = times.size
    keep = gaze.valid(min_confidence)
    sample_times = gaze.times_s[keep]
    if sample_times.size == 0:
        nan = np.full((count, 3), np.nan)
        return AlignedGaze(nan, nan.copy(), np.zeros(count, dtype=bool))
    order = np.argsort(sample_times, kind="stable")
    sample_times = sample_times[order]
    samples = np.concatenate([gaze.origins[keep][order], gaze.far_points[keep][order]], axis=1)
    after = np.searchsorted(sample_times, times, side="left")
    after_c = np.clip(after, 0, sample_times.size - 1)
    before_c = np.clip(after - 1, 0, sample_times.size - 1)
    exact = (after < sample_times.size) & (sample_times[after_c] == times)
    bracketed = (after > 0) & (after < sample_times.size)
    gap = sample_times[after_c] - sample_times[before_c]
    # After the newest sample (a live stream's newest frames) the last sample is held for
    # up to max_gap_s, so a live window's newest frame has gaze as a recorded one would.
    held = (after == sample_times.size) & (times - sample_times[-1] <= max_gap_s)
    valid = exact | (bracketed & (gap <= max_gap_s)) | held
    safe_gap = np.where(gap > 0, gap, 1.0)
    weight = np.where(exact, 1.0, np.clip((times - sample_times[before_c]) / safe_gap, 0.0, 1.0))[:, None]
    weight = np.where(held[:, None], 0.0, weight)
    values = (1.0 - weight) * samples[before_c] + weight * samples[after_c]
    values[~valid] = np.nan
    return AlignedGaze(values[:, :3], values[:, 3:], valid)


@dataclass(frozen=True)
class Recording:
    """One session: frames, raw gaze, scene, labels and where it came from.

    Attributes
    ----------
    scene : Scene
    times_s : ndarray, shape (T,)
        Motion-capture frame times, seconds from the session start, increasing.
    object_poses : ndarray, shape (T, N, 7)
        Per frame and scene object: position (m) and quaternion (x, y, z, w), world frame.
    joint_poses : ndarray, shape (T, J, 7)
        Per frame and skeleton joint, as ``object_poses``.
    gaze : GazeStream
    labels : Segments or None
    start_time_unix : float
        Wall-clock time of ``times_s == 0``, seconds since the Unix epoch.
    source : str
        Where the frames came from: "natnet", "simulator", "import", ...
    metadata : Mapping of str to str
    """

    scene: Scene
    times_s: NDArray[np.float64]
    object_poses: NDArray[np.float64]
    joint_poses: NDArray[np.float64]
    gaze: GazeStream = field(default_factory=GazeStream.empty)
    labels: Segments | None = None
    start_time_unix: float = 0.0
    source: str = "unknown"
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=np.float64)
        objects = np.asarray(self.object_poses, dtype=np.float64)
        joints = np.asarray(self.joint_poses, dtype=np.float64)
        count = times.size
        n_objects, n_joints = len(self.scene.objects), len(self.scene.skeleton.joints)
        if times.ndim != 1:
            raise HaraInputError(f"times_s must have shape (T,). Got {times.shape} instead.")
        if objects.shape != (count, n_objects, 7):
            raise HaraInputError(
                f"object_poses must have shape ({count}, {n_objects}, 7) for {count} frames and "
                f"the scene's {n_objects} objects. Got {objects.shape} instead."
            )
        if joints.shape != (count, n_joints, 7):
            raise HaraInputError(
                f"joint_poses must have shape ({count}, {n_joints}, 7) for {count} frames and "
                f"the skeleton's {n_joints} joints. Got {joints.shape} instead."
            )
        if count > 1 and np.any(np.diff(times) <= 0):
            raise HaraInputError("Frame times must be strictly increasing.")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "object_poses", objects)
        object.__setattr__(self, "joint_poses", joints)

    # ----------------------------------------------------------------------------------
    # Views

    def __len__(self) -> int:
        return int(self.times_s.size)

    @property
    def duration_s(self) -> float:
        """Time from the first frame to the end of the last one, seconds."""
        if len(self) == 0:
            return 0.0
        return float(self.times_s[-1] - self.times_s[0] + self.frame_period_s)

    @property
    def frame_period_s(self) -> float:
        """Median time between frames, seconds (1/120 when there are fewer than 2 frames)."""
        if len(self) < 2:
            return 1.0 / 120.0
        return float(np.median(np.diff(self.times_s)))

    @property
    def frame_rate_hz(self) -> float:
        return 1.0 / self.frame_period_s

    @cached_property
    def aligned_gaze(self) -> AlignedGaze:
        """The gaze stream interpolated at the frame times (see :func:`align_gaze`)."""
        return align_gaze(self.gaze, self.times_s)

    def object_tracked_fraction(self) -> NDArray[np.float64]:
        """Per object, the fraction of frames where its pose is finite, shape (N,)."""
        if len(self) == 0:
            return np.zeros(self.object_poses.shape[1])
        return np.asarray(np.isfinite(self.object_poses).all(axis=2).mean(axis=0), dtype=np.float64)

    def joint_tracked_fraction(self) -> NDArray[np.float64]:
        """Per joint, the fraction of frames where its pose is finite, shape (J,)."""
        if len(self) == 0:
            return np.zeros(self.joint_poses.shape[1])
        return np.asarray(np.isfinite(self.joint_poses).all(axis=2).mean(axis=0), dtype=np.float64)

    def frame_label_ids(self) -> NDArray[np.int64]:
        """The label id of every frame, shape (T,); the background id where unlabeled."""
        if self.labels is None:
            return np.zeros(len(self), dtype=np.int64)
        return self.labels.label_ids_at(self.times_s)

    # ----------------------------------------------------------------------------------
    # Slicing: the same object for a whole file and a live window

    def window(self, start_s: float, end_s: float) -> Recording:
        """Frames with ``start_s <= t < end_s`` and gaze samples in the same span (times unchanged).

        Found by binary search (frame and gaze times are sorted), so a short window of a long
        session costs what the window holds; the arrays are copies.
        """
        frames = slice(*np.searchsorted(self.times_s, [start_s, end_s], side="left"))
        samples = slice(*np.searchsorted(self.gaze.times_s, [start_s, end_s], side="left"))
        gaze = GazeStream(
            self.gaze.times_s[samples].copy(),
            self.gaze.origins[samples].copy(),
            self.gaze.far_points[samples].copy(),
            self.gaze.confidence[samples].copy(),
        )
        return dataclasses.replace(
            self,
            times_s=self.times_s[frames].copy(),
            object_poses=self.object_poses[frames].copy(),
            joint_poses=self.joint_poses[frames].copy(),
            gaze=gaze,
        )

    def with_labels(self, labels: Segments | None) -> Recording:
        return dataclasses.replace(self, labels=labels)
