"""Feeding the live loop: a replayed session, or live sources (NatNet and Pupil, LSL, a test's).

:func:`replay` plays a :class:`~hara.recording.Recording` into a :class:`~hara.live.loop.LiveLoop`
as it would arrive: frames and gaze samples in session-time order, each gaze sample before
the frames after it. At ``speed`` > 0 it is paced against the clock (1: real time); at
``speed`` 0 it runs as fast as possible, one frame at a time, so that with
``catch_up=True`` every step is computed on exactly the data a live stream would have had.

:func:`run_sources` polls the recorder's sources (:class:`~hara.capture.recorder.MocapSource`,
:class:`~hara.capture.recorder.GazeSource`) as the recorder does: session time is host time
minus the start, gaze reaches the world through the headset's poses from the motion-capture
stream (:class:`~hara.capture.recorder.HeadsetTrack`). Given a writer, it records while it
predicts: the recorder (:class:`~hara.capture.recorder.Recorder`) reads the sources through
:class:`Tap`, which hands it what the loop polled, so the file holds the frames the loop saw
(those at session time 0 and after), with the devices' own clocks beside them. Both publish the
status about once a second and once at the end.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from typing import Any, Generic, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from hara.capture.natnet.client import NatNetClient, ReceivedFrame
from hara.capture.recorder import GazeSamples, GazeSource, HeadsetTrack, MocapFrames, MocapSource, Recorder
from hara.live.loop import LiveLoop
from hara.live.messages import StatusMessage
from hara.recording import Recording
from hara.recording_file import RecordingWriter

FloatArray = NDArray[np.float64]

#: The longest sleep between polls, seconds.
POLL_S = 0.002
#: Gaze is polled at least this often when no frames arrive, seconds.
GAZE_POLL_S = 0.02
#: Seconds between status messages.
STATUS_EVERY_S = 1.0

OnStatus = Callable[[StatusMessage], None]


def replay(loop: LiveLoop, recording: Recording, *, speed: float = 1.0, duration_s: float | None = None,
           stop: threading.Event | None = None, on_status: OnStatus | None = None,
           status_every_s: float = STATUS_EVERY_S) -> StatusMessage:
    """Play ``recording`` into ``loop`` at ``speed`` times real time (0: as fast as possible); the final status.

    Stops at the end of the recording (then runs the last steps, :meth:`LiveLoop.finish`), after
    ``duration_s`` of wall-clock time, or when ``stop`` is set.
    """
    times, gaze = recording.times_s, recording.gaze
    clock = loop.clock
    started = clock()
    next_status = started + status_every_s
    frame, sample = 0, 0
    first = float(times[0]) if len(recording) else 0.0

    def feed(until_s: float, frames_until: int) -> None:
        nonlocal frame, sample
        due = int(np.searchsorted(gaze.times_s, until_s, side="right"))
        now = clock()
        if due > sample:
            part = slice(sample, due)
            loop.add_gaze(gaze.times_s[part], gaze.origins[part], gaze.far_points[part], gaze.confidence[part],
                          arrival_s=now)
            sample = due
        if frames_until > frame:
            part = slice(frame, frames_until)
            loop.add_frames(times[part], recording.object_poses[part], recording.joint_poses[part], arrival_s=now)
            frame = frames_until

    while frame < len(recording):
        now = clock()
        if (stop is not None and stop.is_set()) or (duration_s is not None and now - started >= duration_s):
            break
        if speed > 0:
            session_now = first + (now - started) * speed
            feed(session_now, int(np.searchsorted(times, session_now, side="right")))
        else:
            feed(float(times[frame]), frame + 1)
        loop.step()
        if now >= next_status:
            message = loop.publish_status()
            if on_status is not None:
                on_status(message)
            next_status = now + status_every_s
        if speed > 0 and frame < len(recording):
            wait = (float(times[frame]) - first) / speed - (clock() - started)
            time.sleep(min(max(wait, 0.0), POLL_S))
    if frame >= len(recording):
        feed(math.inf, len(recording))
        loop.finish()
    final = loop.publish_status()
    if on_status is not None:
        on_status(final)
    return final


class StampedClient:
    """A :class:`~hara.capture.natnet.client.NatNetClient` that remembers when the frames of its last poll arrived.

    The recorder's NatNet source gives frames host times from Motive's clock; the latency of
    a live message runs from the packet's arrival, which the client stamps (``host_time_s``).
    Everything but :meth:`poll` is the client's.
    """

    def __init__(self, client: NatNetClient) -> None:
        self._client = client
        self.arrivals: FloatArray = np.zeros(0)

    def poll(self) -> list[ReceivedFrame]:
        received = self._client.poll()
        self.arrivals = np.array([r.host_time_s for r in received], dtype=np.float64)
        return received

    def __getattr__(self, name: str) -> Any:
        return getattr(self._client, name)

    def as_client(self) -> NatNetClient:
        """This object typed as the client it stands for (what the NatNet source takes)."""
        return cast(NatNetClient, self)


Batch = TypeVar("Batch", MocapFrames, GazeSamples)


class Tap(Generic[Batch]):
    """A live source (motion capture or gaze) whose polls are kept for a second reader.

    The live loop polls the tap as it would the source; :meth:`take` (what :attr:`recorded`
    polls) hands out, once, everything those polls returned since the last take, in order.
    ``alive`` and ``counters`` are the source's.
    """

    def __init__(self, source: Any) -> None:
        self.source = source
        self._held: list[Batch] = []
        self.recorded = _Taken(self)

    @property
    def alive(self) -> bool:
        return bool(self.source.alive)

    def counters(self) -> dict[str, int]:
        return dict(self.source.counters())

    def poll(self, *args: Any) -> Batch:
        polled: Batch = self.source.poll(*args)
        if len(polled):
            self._held.append(polled)
        return polled

    def take(self) -> Batch | None:
        """What the polls returned since the last take, as one batch; None when nothing."""
        held, self._held = self._held, []
        if len(held) <= 1:
            return held[0] if held else None
        joined: dict[str, Any] = {}
        for field in dataclasses.fields(held[0]):
            parts = [getattr(batch, field.name) for batch in held]
            joined[field.name] = None if any(part is None for part in parts) else np.concatenate(parts)
        return type(held[0])(**joined)


class _Taken:
    """The recorder's side of a :class:`Tap`: a source that polls what the loop polled."""

    def __init__(self, tap: Tap[Any]) -> None:
        self._tap = tap

    @property
    def alive(self) -> bool:
        return self._tap.alive

    def counters(self) -> dict[str, int]:
        return self._tap.counters()

    def poll(self, *_: Any) -> Any:
        taken = self._tap.take()
        return taken if taken is not None else _NOTHING


class _Nothing:
    """An empty poll (the recorder reads nothing more of it than its length)."""

    def __len__(self) -> int:
        return 0


_NOTHING = _Nothing()


def run_sources(loop: LiveLoop, mocap: MocapSource, gaze: GazeSource | None = None, *, start_s: float,
                duration_s: float | None = None, stop: threading.Event | None = None,
                on_status: OnStatus | None = None, status_every_s: float = STATUS_EVERY_S,
                arrivals: Callable[[], FloatArray] | None = None,
                record: RecordingWriter | None = None) -> StatusMessage:
    """Poll live sources into ``loop`` until ``duration_s`` (wall clock) has passed or ``stop`` is set; the final status.

    Parameters
    ----------
    loop : LiveLoop
        Its clock must be the one the sources stamp host times with.
    mocap : MocapSource
    gaze : GazeSource, optional
    start_s : float
        The host time of session time 0.
    arrivals : callable, optional
        The arrival times (n,) of the frames of the last ``mocap.poll()`` (a :class:`StampedClient`'s);
        default: the time of the poll.
    record : RecordingWriter, optional
        Also record what the loop takes (a new file of the loop's scene), on the same session clock;
        flushed at the end, closed by the caller.
    """
    clock = loop.clock
    recorder = None
    if record is not None:
        mocap_tap: Tap[MocapFrames] = Tap(mocap)
        gaze_tap: Tap[GazeSamples] | None = Tap(gaze) if gaze is not None else None
        recorder = Recorder(record, mocap_tap.recorded, None if gaze_tap is None else gaze_tap.recorded, clock=clock)
        recorder.start_s = start_s  # one session clock for the loop and the file
        mocap, gaze = mocap_tap, gaze_tap
    track = HeadsetTrack()
    next_status = clock() + status_every_s
    gaze_polled = -math.inf

    def sources() -> dict[str, object]:
        out: dict[str, object] = {"mocap_counters": mocap.counters(), "mocap_alive": mocap.alive}
        if gaze is not None:
            out |= {"gaze_counters": gaze.counters(), "gaze_alive": gaze.alive}
        return out

    while True:
        now = clock()
        if (stop is not None and stop.is_set()) or (duration_s is not None and now - start_s >= duration_s):
            break
        # Gaze waits for the headset poses at its times, so it is polled when frames came (or now and then).
        frames = _poll_mocap(loop, mocap, track, start_s, arrivals)
        taken = frames
        if gaze is not None and (frames or now - gaze_polled >= GAZE_POLL_S):
            taken += _poll_gaze(loop, gaze, track, start_s)
            gaze_polled = now
        if recorder is not None:
            recorder.step()
        loop.step()
        if now >= next_status:
            message = loop.publish_status(**sources())
            if on_status is not None:
                on_status(message)
            next_status = now + status_every_s
        if not taken:
            time.sleep(POLL_S)
    if recorder is not None:
        recorder.step()
        record.flush()  # type: ignore[union-attr]
    final = loop.publish_status(**sources())
    if on_status is not None:
        on_status(final)
    return final


def _poll_mocap(loop: LiveLoop, mocap: MocapSource, track: HeadsetTrack, start_s: float,
                arrivals: Callable[[], FloatArray] | None) -> int:
    frames = mocap.poll()
    taken = len(frames)
    if taken:
        stamps = arrivals() if arrivals is not None else None
        arrival: FloatArray | float = stamps if stamps is not None and stamps.size == taken else loop.clock()
        after = frames.host_times_s >= start_s  # no backlog from before the start (the recorder takes none either)
        if isinstance(arrival, np.ndarray):
            arrival = arrival[after]
        loop.add_frames(frames.host_times_s[after] - start_s, frames.object_poses[after], frames.joint_poses[after],
                        arrival_s=arrival)
        if frames.headset_poses is not None:
            track.add(frames.host_times_s, frames.headset_poses)  # on the sources' clock, as the recorder keeps it
    return taken


def _poll_gaze(loop: LiveLoop, gaze: GazeSource, track: HeadsetTrack, start_s: float) -> int:
    samples = gaze.poll(track)
    if len(samples):
        after = samples.host_times_s >= start_s
        loop.add_gaze(samples.host_times_s[after] - start_s, samples.origins[after], samples.far_points[after],
                      samples.confidence[after])
    return len(samples)


__all__ = ["POLL_S", "STATUS_EVERY_S", "StampedClient", "Tap", "replay", "run_sources"]
