"""Record live streams into a session file: motion capture and gaze on one host clock.

The recorder polls its sources in one loop (no thread of its own beside theirs): every
motion-capture frame and gaze sample carries the host time of its arrival (the sources stamp
it with the recorder's clock), the session time is that minus the time recording started,
and each stream keeps its own timestamps besides (Motive's frame numbers and timestamps are
written beside the session's times when the writer keeps device clocks, and Pupil's
timestamps too). The loop asks
the writer to flush at least every ``flush_interval_s`` of wall-clock time, also when no
data arrives, so a stalled stream loses at most that much when the recorder is killed.

Gaze arrives in the eye tracker's camera frame (Pupil) and reaches the world through the
headset's rigid body: :class:`HeadsetTrack` keeps the headset's recent poses from the
motion-capture stream, and a gaze sample newer than the newest frame waits for it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hara.recording_file import RecordingWriter
from hara.scene import Scene
from hara.timing import poses_at_times

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Seconds between the recorder's polls of its sources (a recording needs no low latency: what arrives
#: between polls is taken at once, as arrays, and each poll's cost is paid 20 times a second, not per frame).
POLL_S = 0.05


@dataclass(frozen=True)
class MocapFrames:
    """Motion-capture frames as a source hands them out, mapped to the scene.

    Attributes
    ----------
    host_times_s : ndarray, shape (n,)
        Arrival times on the recorder's clock, seconds.
    frame_numbers : ndarray of int64, shape (n,)
        The device's frame numbers.
    device_times_s : ndarray, shape (n,)
        The device's own timestamps, seconds.
    object_poses : ndarray, shape (n, N, 7)
    joint_poses : ndarray, shape (n, J, 7)
    headset_poses : ndarray, shape (n, 7), or None
        The gaze headset's rigid body (``scene.headset_id``), when the stream carries it: what
        places camera-frame gaze in the world.
    """

    host_times_s: FloatArray
    frame_numbers: IntArray
    device_times_s: FloatArray
    object_poses: FloatArray
    joint_poses: FloatArray
    headset_poses: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.host_times_s.size)


@dataclass(frozen=True)
class GazeSamples:
    """Gaze samples in the world frame on the recorder's clock.

    Attributes
    ----------
    host_times_s : ndarray, shape (g,)
    origins, far_points : ndarray, shape (g, 3)
    confidence : ndarray, shape (g,)
    device_times_s : ndarray, shape (g,), or None
        The eye tracker's own timestamps (Pupil's clock).
    """

    host_times_s: FloatArray
    origins: FloatArray
    far_points: FloatArray
    confidence: FloatArray
    device_times_s: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.host_times_s.size)


class HeadsetTrack:
    """The headset's poses of the last ``keep_s`` seconds on the host clock (the one the sources stamp
    arrivals with), to place gaze in the world.

    Parameters
    ----------
    keep_s : float
        How much history to keep, seconds.
    max_gap_s : float
        Poses are interpolated across gaps of at most this much.
    """

    def __init__(self, *, keep_s: float = 2.0, max_gap_s: float = 0.05) -> None:
        self.keep_s = keep_s
        self.max_gap_s = max_gap_s
        self._times = np.zeros(0)
        self._poses = np.zeros((0, 7))

    @property
    def newest_s(self) -> float:
        """The newest pose's time, -inf before the first."""
        return float(self._times[-1]) if self._times.size else -np.inf

    def add(self, times_s: FloatArray, poses: FloatArray) -> None:
        """Append poses (n, 7) at increasing times (n,)."""
        if not times_s.size:
            return
        times = np.concatenate([self._times, times_s])
        keep = times >= times[-1] - self.keep_s
        self._times = times[keep]
        self._poses = np.concatenate([self._poses, poses])[keep]

    def at(self, times_s: FloatArray) -> FloatArray:
        """Poses (g, 7) at the times, NaN where none is known within ``max_gap_s``."""
        if not self._times.size:
            return np.full((times_s.size, 7), np.nan)
        return poses_at_times(self._times, self._poses[:, None], times_s, max_gap_s=self.max_gap_s)[:, 0]


class MocapSource(Protocol):
    """A live motion-capture stream (NatNet, LSL, a test's list of frames)."""

    @property
    def alive(self) -> bool: ...

    def poll(self) -> MocapFrames:
        """Frames that arrived since the last call (possibly none)."""
        ...

    def counters(self) -> dict[str, int]:
        """Frames received and dropped, bad packets, reconnects."""
        ...


class GazeSource(Protocol):
    """A live gaze stream (Pupil Capture, LSL)."""

    @property
    def alive(self) -> bool: ...

    def poll(self, headset: HeadsetTrack) -> GazeSamples:
        """Samples that arrived since the last call and that the headset track can place in the world;
        those newer than its newest pose stay for a later call."""
        ...

    def counters(self) -> dict[str, int]: ...


@dataclass
class RecorderStatus:
    """What the recorder has done so far (the live status line, and the summary at the end).

    Attributes
    ----------
    elapsed_s : float
    frames, gaze_samples : int
        Written (or buffered for writing).
    mocap, gaze : dict of str to int
        The sources' counters.
    tracked : dict of str to float
        Per scene object, the fraction of the last second's frames where it was tracked.
    gaze_rate_hz : float
        Gaze samples per second over the last second.
    mocap_alive, gaze_alive : bool
    gaze_out_of_order : int
        Gaze samples not written because they were stamped before one already written.
    """

    elapsed_s: float = 0.0
    frames: int = 0
    gaze_samples: int = 0
    mocap: dict[str, int] = field(default_factory=dict)
    gaze: dict[str, int] | None = None
    tracked: dict[str, float] = field(default_factory=dict)
    gaze_rate_hz: float = 0.0
    mocap_alive: bool = True
    gaze_alive: bool | None = None
    gaze_out_of_order: int = 0

    def line(self) -> str:
        """One line for a terminal."""
        parts = [f"{self.elapsed_s:7.1f} s", f"{self.frames} frames", f"{self.mocap.get('dropped', 0)} dropped"]
        if not self.mocap_alive:
            parts.append("MOCAP SILENT")
        if self.gaze is not None:
            parts.append(f"gaze {self.gaze_rate_hz:.0f} Hz" if self.gaze_alive else "GAZE SILENT")
        if self.tracked:
            worst = sorted(self.tracked.items(), key=lambda kv: kv[1])[:3]
            parts.append("tracked " + ", ".join(f"{name} {100 * share:.0f} %" for name, share in worst))
        return " | ".join(parts)


def _gaze_rows(samples: GazeSamples, rows: NDArray[np.bool_]) -> GazeSamples:
    device = None if samples.device_times_s is None else samples.device_times_s[rows]
    return GazeSamples(samples.host_times_s[rows], samples.origins[rows], samples.far_points[rows],
                       samples.confidence[rows], device)


class Recorder:
    """Polls a motion-capture source (and a gaze source) and writes what arrives.

    Parameters
    ----------
    writer : RecordingWriter
        A new recording file of the scene that the sources map to.
    mocap : MocapSource
    gaze : GazeSource, optional
    clock : callable
        The host clock the sources stamp arrivals with (seconds, monotonic).
    poll_interval_s : float
        Seconds between polls in :meth:`run` (default :data:`POLL_S`); the writer's flush is
        checked at every poll, so a crash loses at most its ``flush_interval_s`` plus this.
    """

    def __init__(self, writer: RecordingWriter, mocap: MocapSource, gaze: GazeSource | None = None, *,
                 clock: Callable[[], float] = time.monotonic, poll_interval_s: float = POLL_S) -> None:
        self.writer = writer
        self.poll_interval_s = poll_interval_s
        self.mocap = mocap
        self.gaze = gaze
        self.clock = clock
        self.start_s = clock()
        self.track = HeadsetTrack()
        self.status = RecorderStatus(gaze={} if gaze is not None else None)
        self._recent_times = np.zeros(0)
        self._recent_tracked = np.zeros((0, len(writer.scene.objects)), dtype=bool)
        self._recent_gaze = np.zeros(0)
        self._last_time_s = -np.inf
        self._last_gaze_s = -np.inf

    @property
    def scene(self) -> Scene:
        return self.writer.scene

    def step(self) -> int:
        """Poll once and write what arrived; the number of frames and samples taken."""
        frames = self.mocap.poll()
        taken = 0
        if len(frames):
            times = frames.host_times_s - self.start_s
            # Frame times must increase from the start: a frame stamped before the start or no later than
            # one before it is dropped.
            before = np.maximum.accumulate(np.concatenate([[self._last_time_s], times]))[:-1]
            keep = (times > before) & (times >= 0.0)  # no backlog from before the start
            if keep.any():
                times = times[keep]
                self.writer.append_frames(times, frames.object_poses[keep], frames.joint_poses[keep],
                                          device_times_s=frames.device_times_s[keep],
                                          frame_numbers=frames.frame_numbers[keep])
                self._last_time_s = float(times[-1])
                self.status.frames += int(times.size)
                self._note_tracked(times, np.asarray(np.isfinite(frames.object_poses[keep]).all(axis=2)))
                if frames.headset_poses is not None:
                    self.track.add(frames.host_times_s[keep], frames.headset_poses[keep])  # the sources' clock
                taken += int(times.size)
        if self.gaze is not None:
            samples = self.gaze.poll(self.track)
            if len(samples):
                times = samples.host_times_s - self.start_s
                # Gaze times never decrease in the file: a sample stamped before one already written (the clock
                # offset was measured again, a little earlier) is dropped and counted; so is the backlog from
                # before the start, uncounted.
                before = np.maximum.accumulate(np.concatenate([[self._last_gaze_s], times]))[:-1]
                self.status.gaze_out_of_order += int(np.count_nonzero((times < before) & (times >= 0.0)))
                keep = (times >= before) & (times >= 0.0)
                samples, times = _gaze_rows(samples, keep), times[keep]
            if len(samples):
                self.writer.append_gaze(times, samples.origins, samples.far_points, samples.confidence,
                                        device_times_s=samples.device_times_s)
                self._last_gaze_s = float(times[-1])
                self.status.gaze_samples += len(samples)
                self._recent_gaze = np.concatenate([self._recent_gaze, times])
                taken += len(samples)
        self.writer.flush_if_due()
        return taken

    def _note_tracked(self, times: FloatArray, tracked: NDArray[np.bool_]) -> None:
        self._recent_times = np.concatenate([self._recent_times, times])
        self._recent_tracked = np.concatenate([self._recent_tracked, tracked])
        keep = self._recent_times >= self._recent_times[-1] - 1.0
        self._recent_times, self._recent_tracked = self._recent_times[keep], self._recent_tracked[keep]

    def update_status(self) -> RecorderStatus:
        """The status as of now."""
        now = self.clock() - self.start_s
        status = self.status
        status.elapsed_s = now
        status.mocap = self.mocap.counters()
        status.mocap_alive = self.mocap.alive
        if self._recent_tracked.shape[0]:
            shares = self._recent_tracked.mean(axis=0)
            status.tracked = dict(zip(self.scene.object_names, (float(s) for s in shares), strict=True))
        if self.gaze is not None:
            self._recent_gaze = self._recent_gaze[self._recent_gaze >= now - 1.0]
            status.gaze_rate_hz = float(self._recent_gaze.size)
            status.gaze = self.gaze.counters()
            status.gaze_alive = self.gaze.alive
        return status

    def run(self, *, duration_s: float | None = None, stop: threading.Event | None = None,
            on_status: Callable[[RecorderStatus], None] | None = None, status_every_s: float = 1.0) -> RecorderStatus:
        """Record until ``duration_s`` has passed or ``stop`` is set; the final status.

        The writer is flushed but not closed (the caller closes it, with labels or without).
        """
        next_status = self.clock() + status_every_s
        next_poll = self.clock()
        end_s = np.inf if duration_s is None else self.start_s + duration_s
        while True:
            now = self.clock()
            if now >= end_s or (stop is not None and stop.is_set()):
                break
            self.step()
            if on_status is not None and now >= next_status:
                on_status(self.update_status())
                next_status = now + status_every_s
            # A fixed cadence, not a poll right after one that found data: between polls the sources' threads
            # gather what arrives, and this thread sleeps (woken early by ``stop``).
            next_poll = max(next_poll + self.poll_interval_s, self.clock())
            wait = min(next_poll, end_s) - self.clock()
            if wait > 0:
                if stop is not None:
                    stop.wait(wait)
                else:
                    time.sleep(wait)
        self.step()
        self.writer.flush()
        return self.update_status()


__all__ = ["GazeSamples", "GazeSource", "HeadsetTrack", "MocapFrames", "MocapSource", "Recorder", "RecorderStatus"]
