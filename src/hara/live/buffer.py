"""The newest motion-capture frames and gaze samples of a live stream, in preallocated rings.

A :class:`LiveBuffer` keeps the last ``capacity_s`` seconds of frames and of gaze samples in
arrays allocated once (no growth however long the stream runs), and cuts from them the
window that a model's inputs at a time read (:meth:`LiveBuffer.window`): a
:class:`~hara.recording.Recording` whose inputs at that time equal those of the whole
stream, so features, models and the anticipator run the offline code on it.

The window is :func:`hara.recognition.live_window`'s span (:func:`window_span`) and one
gaze sample more where that span ends before the first valid sample after the time: the
gaze at a frame is interpolated between the valid samples either side of it, and whether
the sample after it lies within ``GAZE_MAX_GAP_S`` decides whether the frame has gaze at
all (a blink), so that sample belongs to the window wherever it lies. When none has
arrived but the stream is known to have gone on without one (``gaze_went_on``), a marker
sample at the window's end stands for it, so the last sample before a blink is not held
into the blink (as it is after the newest sample of a stream that has not gone on).

Each ring stores every item twice, at ``i % C`` and ``i % C + C``, so that the newest ``C``
items always lie in one contiguous slice: a window is found by binary search and copied
without reassembling the ring.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.data.inputs import WINDOW_MARGIN_S
from hara.errors import HaraInputError
from hara.features.frames import FRAME_TIME_TOLERANCE_S
from hara.recording import GAZE_MAX_GAP_S, GazeStream, Recording
from hara.scene import Scene

FloatArray = NDArray[np.float64]

#: The default number of seconds a buffer keeps.
DEFAULT_CAPACITY_S = 5.0
#: Frame and gaze rates the default rings are sized for (Motive streams up to 240 Hz, Pupil about 200 Hz).
DEFAULT_FRAME_RATE_HZ = 240.0
DEFAULT_GAZE_RATE_HZ = 500.0
#: How far past a time the window of that time reaches: the gaze samples its interpolation uses.
WINDOW_AFTER_S = 2.0 * GAZE_MAX_GAP_S


def window_span(time_s: float, reach_s: float) -> tuple[float, float]:
    """The span ``[start, end)`` of session time that inputs at ``time_s`` reading ``reach_s`` back use.

    The span of :func:`hara.data.inputs.input_window`: ``reach_s`` plus
    :data:`~hara.data.inputs.WINDOW_MARGIN_S` before, and ``2 * GAZE_MAX_GAP_S`` after.
    """
    return time_s - reach_s - WINDOW_MARGIN_S, time_s + WINDOW_AFTER_S


class _Ring:
    """Rows of several arrays in one ring of ``capacity`` rows, stored twice (see the module)."""

    def __init__(self, capacity: int, shapes: dict[str, tuple[int, ...]]) -> None:
        self.capacity = capacity
        self.arrays = {name: np.full((2 * capacity, *shape), np.nan) for name, shape in shapes.items()}
        self.count = 0  # rows ever written

    def __len__(self) -> int:
        return min(self.count, self.capacity)

    @property
    def evicted(self) -> bool:
        return self.count > self.capacity

    def write(self, rows: dict[str, FloatArray]) -> None:
        size = next(iter(rows.values())).shape[0]
        skip = max(0, size - self.capacity)  # more rows than the ring holds: only the newest count
        positions = (self.count + skip + np.arange(size - skip)) % self.capacity
        for name, values in rows.items():
            target = self.arrays[name]
            target[positions] = values[skip:]
            target[positions + self.capacity] = values[skip:]
        self.count += size

    def view(self, name: str) -> FloatArray:
        """The kept rows of one array, oldest first (a view, not a copy)."""
        size = len(self)
        start = (self.count - size) % self.capacity
        return self.arrays[name][start:start + size]


class LiveBuffer:
    """The newest frames and gaze samples of a live stream, fixed in size.

    Parameters
    ----------
    scene : Scene
        What the frames' object and joint axes are.
    capacity_s : float
        Seconds of frames (at ``frame_rate_hz``) and of gaze samples (at ``gaze_rate_hz``) kept.
    frame_rate_hz, gaze_rate_hz : float
        The highest rates the rings are sized for; a faster stream keeps fewer seconds
        (:attr:`kept_s` says how many).
    start_time_unix : float
        Wall-clock time of session time 0, seconds since the Unix epoch (for the windows).

    Raises
    ------
    HaraInputError
        When a capacity or rate is not a positive number.
    """

    def __init__(self, scene: Scene, *, capacity_s: float = DEFAULT_CAPACITY_S,
                 frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ, gaze_rate_hz: float = DEFAULT_GAZE_RATE_HZ,
                 start_time_unix: float = 0.0) -> None:
        for name, value in (("capacity_s", capacity_s), ("frame_rate_hz", frame_rate_hz),
                            ("gaze_rate_hz", gaze_rate_hz)):
            if not math.isfinite(value) or value <= 0:
                raise HaraInputError(f"The live buffer's {name} must be a positive number. Got {value!r} instead.")
        self.scene = scene
        self.capacity_s = float(capacity_s)
        self.start_time_unix = float(start_time_unix)
        objects, joints = len(scene.objects), len(scene.skeleton.joints)
        self._frames = _Ring(math.ceil(capacity_s * frame_rate_hz), {
            "times": (), "arrivals": (), "objects": (objects, 7), "joints": (joints, 7)})
        self._gaze = _Ring(math.ceil(capacity_s * gaze_rate_hz), {
            "times": (), "arrivals": (), "origins": (3,), "far_points": (3,), "confidence": ()})
        self._newest_valid_gaze_s = -math.inf
        #: Frames and gaze samples refused for arriving out of order (not after the newest one).
        self.frames_out_of_order = 0
        self.gaze_out_of_order = 0

    # ----------------------------------------------------------------------------------
    # Filling

    @property
    def frames_received(self) -> int:
        return self._frames.count

    @property
    def gaze_received(self) -> int:
        return self._gaze.count

    @property
    def newest_frame_s(self) -> float:
        """The newest frame's session time; -inf before the first."""
        return float(self._frames.view("times")[-1]) if len(self._frames) else -math.inf

    @property
    def oldest_frame_s(self) -> float:
        """The oldest kept frame's session time; -inf before the first."""
        return float(self._frames.view("times")[0]) if len(self._frames) else -math.inf

    @property
    def newest_gaze_s(self) -> float:
        """The newest gaze sample's session time; -inf before the first."""
        return float(self._gaze.view("times")[-1]) if len(self._gaze) else -math.inf

    @property
    def newest_valid_gaze_s(self) -> float:
        """The newest valid gaze sample's session time (finite, confidence above 0); -inf before the first."""
        return self._newest_valid_gaze_s

    @property
    def newest_frame_arrival_s(self) -> float:
        return float(self._frames.view("arrivals")[-1]) if len(self._frames) else -math.inf

    @property
    def newest_gaze_arrival_s(self) -> float:
        return float(self._gaze.view("arrivals")[-1]) if len(self._gaze) else -math.inf

    @property
    def nbytes(self) -> int:
        """Bytes the rings hold: fixed when the buffer is made."""
        return sum(a.nbytes for ring in (self._frames, self._gaze) for a in ring.arrays.values())

    @property
    def kept_s(self) -> float:
        """Session time between the oldest kept frame and the newest one (inf until the ring is full)."""
        if not self._frames.evicted:
            return math.inf
        times = self._frames.view("times")
        return float(times[-1] - times[0])

    def add_frames(self, times_s: npt.ArrayLike, object_poses: npt.ArrayLike, joint_poses: npt.ArrayLike, *,
                   arrival_s: npt.ArrayLike | float = math.nan) -> int:
        """Append frames; those not later than the newest kept one are refused and counted.

        Parameters
        ----------
        times_s : array_like, shape (n,)
            Session times, seconds, increasing.
        object_poses : array_like, shape (n, N, 7)
        joint_poses : array_like, shape (n, J, 7)
        arrival_s : float or array_like, shape (n,)
            When each frame arrived, on the caller's clock (seconds): what latency is measured from.

        Returns
        -------
        int
            How many frames were kept.
        """
        rows, refused = _rows_in_order(times_s, arrival_s, self.newest_frame_s, strict=True,
                                       objects=(object_poses, None), joints=(joint_poses, None))
        self.frames_out_of_order += refused
        if rows is None:
            return 0
        self._frames.write(rows)
        return int(rows["times"].size)

    def add_gaze(self, times_s: npt.ArrayLike, origins: npt.ArrayLike, far_points: npt.ArrayLike,
                 confidence: npt.ArrayLike, *, arrival_s: npt.ArrayLike | float = math.nan) -> int:
        """Append gaze samples (world frame); those older than the newest kept one are refused and counted.

        Parameters
        ----------
        times_s : array_like, shape (g,)
            Session times, seconds, non-decreasing.
        origins, far_points : array_like, shape (g, 3)
            Gaze ray origins and far points, world frame, metres.
        confidence : array_like, shape (g,)
        arrival_s : float or array_like, shape (g,)

        Returns
        -------
        int
            How many samples were kept.
        """
        rows, refused = _rows_in_order(times_s, arrival_s, self.newest_gaze_s, strict=False,
                                       origins=(origins, (-1, 3)), far_points=(far_points, (-1, 3)),
                                       confidence=(confidence, (-1,)))
        self.gaze_out_of_order += refused
        if rows is None:
            return 0
        self._gaze.write(rows)
        valid = _valid_gaze(rows["origins"], rows["far_points"], rows["confidence"])
        if valid.any():
            self._newest_valid_gaze_s = max(self._newest_valid_gaze_s, float(rows["times"][valid][-1]))
        return int(rows["times"].size)

    # ----------------------------------------------------------------------------------
    # Reading

    def covers(self, start_s: float) -> bool:
        """Whether every frame from ``start_s`` on is still kept (nothing from then has been overwritten)."""
        if not self._frames.evicted:
            return True
        return bool(self._frames.view("times")[0] <= start_s)

    def window(self, time_s: float, reach_s: float, *, gaze_went_on: bool = False) -> Recording:
        """The frames and gaze samples that inputs at ``time_s`` reading ``reach_s`` back use (copies).

        The frames and samples in :func:`window_span`, and the first valid gaze sample after
        ``time_s`` where it lies beyond (see the module). With every item up to that sample
        arrived, the inputs at ``time_s`` equal those of the whole stream.

        Parameters
        ----------
        time_s : float
            Session time of the inputs, seconds.
        reach_s : float
            How far back they read (``model.input_kind.reach_s``), seconds.
        gaze_went_on : bool
            The stream has gone on for longer than ``GAZE_MAX_GAP_S`` past ``time_s`` (in every
            source) without a valid gaze sample: a marker sample at the window's end stands
            for the next one, so the last valid sample is not held past ``time_s``.
        """
        start, end = window_span(time_s, reach_s)
        frame_times = self._frames.view("times")
        frames = slice(*np.searchsorted(frame_times, [start, end], side="left"))
        gaze_times = self._gaze.view("times")
        first, last = (int(i) for i in np.searchsorted(gaze_times, [start, end], side="left"))
        origins, far_points = self._gaze.view("origins"), self._gaze.view("far_points")
        confidence = self._gaze.view("confidence")
        after = int(np.searchsorted(gaze_times, time_s + FRAME_TIME_TOLERANCE_S, side="right"))
        partner = after + np.flatnonzero(_valid_gaze(origins[after:], far_points[after:], confidence[after:]))[:1]
        gaze_parts = [slice(first, max(last, int(partner[0]) + 1) if partner.size else last)]
        marker = None
        if not partner.size and gaze_went_on:
            valid_before = first + np.flatnonzero(_valid_gaze(origins[first:after], far_points[first:after],
                                                              confidence[first:after]))[-1:]
            if valid_before.size:  # only a sample that could be held needs the marker
                marker = int(valid_before[0])
        times = gaze_times[gaze_parts[0]]
        parts = {"origins": origins[gaze_parts[0]], "far_points": far_points[gaze_parts[0]],
                 "confidence": confidence[gaze_parts[0]]}
        if marker is not None:
            marker_time = max(end, float(times[-1]) if times.size else end)
            times = np.append(times, marker_time)
            parts = {name: np.concatenate([values, self._gaze.view(name)[marker:marker + 1]])
                     for name, values in parts.items()}
        gaze = GazeStream(times.copy(), parts["origins"].copy(), parts["far_points"].copy(),
                          parts["confidence"].copy())
        return Recording(self.scene, frame_times[frames].copy(), self._frames.view("objects")[frames].copy(),
                         self._frames.view("joints")[frames].copy(), gaze, start_time_unix=self.start_time_unix,
                         source="live")

    def after(self, frames_after_s: float, gaze_after_s: float) -> Recording:
        """The kept frames later than ``frames_after_s`` and gaze samples later than ``gaze_after_s`` (copies):
        what arrived since a reader last looked (the live viewer)."""
        frame_times, gaze_times = self._frames.view("times"), self._gaze.view("times")
        frames = slice(int(np.searchsorted(frame_times, frames_after_s, side="right")), None)
        gaze = slice(int(np.searchsorted(gaze_times, gaze_after_s, side="right")), None)
        stream = GazeStream(gaze_times[gaze].copy(), self._gaze.view("origins")[gaze].copy(),
                            self._gaze.view("far_points")[gaze].copy(), self._gaze.view("confidence")[gaze].copy())
        return Recording(self.scene, frame_times[frames].copy(), self._frames.view("objects")[frames].copy(),
                         self._frames.view("joints")[frames].copy(), stream, start_time_unix=self.start_time_unix,
                         source="live")

    def frame_arrival_from(self, time_s: float) -> float:
        """When the first kept frame at or after ``time_s`` arrived; NaN when none has."""
        return _arrival_from(self._frames, time_s)

    def valid_gaze_arrival_after(self, time_s: float) -> float:
        """When the first kept valid gaze sample after ``time_s`` arrived; NaN when none has."""
        times = self._gaze.view("times")
        after = int(np.searchsorted(times, time_s, side="right"))
        valid = np.flatnonzero(_valid_gaze(self._gaze.view("origins")[after:], self._gaze.view("far_points")[after:],
                                           self._gaze.view("confidence")[after:]))
        return float(self._gaze.view("arrivals")[after + valid[0]]) if valid.size else math.nan


def _valid_gaze(origins: FloatArray, far_points: FloatArray, confidence: FloatArray) -> NDArray[np.bool_]:
    """Samples the gaze alignment uses (:meth:`hara.recording.GazeStream.valid`)."""
    out: NDArray[np.bool_] = np.isfinite(origins).all(axis=1) & np.isfinite(far_points).all(axis=1) \
        & (confidence > 0)
    return out


def _rows_in_order(times_s: npt.ArrayLike, arrival_s: npt.ArrayLike | float, newest_s: float, *, strict: bool,
                   **columns: tuple[npt.ArrayLike, tuple[int, ...] | None]) -> tuple[dict[str, FloatArray] | None, int]:
    """The rows of a batch that come in order after ``newest_s`` (times, arrivals and each column, float64),
    or None when none does, and how many were refused. A column is (values, shape to reshape to, or None)."""
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    keep = _in_order(times, newest_s, strict=strict)
    refused = int(times.size - np.count_nonzero(keep))
    if not keep.any():
        return None, refused
    arrivals = np.broadcast_to(np.asarray(arrival_s, dtype=np.float64), times.shape)
    rows = {"times": times[keep], "arrivals": arrivals[keep]}
    for name, (values, shape) in columns.items():
        array = np.asarray(values, dtype=np.float64)
        rows[name] = (array if shape is None else array.reshape(shape))[keep]
    return rows, refused


def _in_order(times: FloatArray, newest_s: float, *, strict: bool) -> NDArray[np.bool_]:
    """Items that are finite and later (or, not strict, no earlier) than everything before them."""
    before = np.maximum.accumulate(np.concatenate([[newest_s], np.where(np.isfinite(times), times, -np.inf)]))[:-1]
    later = times > before if strict else times >= before
    out: NDArray[np.bool_] = np.isfinite(times) & later
    return out


def _arrival_from(ring: _Ring, time_s: float) -> float:
    times = ring.view("times")
    index = int(np.searchsorted(times, time_s, side="left"))
    return float(ring.view("arrivals")[index]) if index < times.size else math.nan


__all__ = ["DEFAULT_CAPACITY_S", "DEFAULT_FRAME_RATE_HZ", "DEFAULT_GAZE_RATE_HZ", "WINDOW_AFTER_S", "LiveBuffer",
           "window_span"]
