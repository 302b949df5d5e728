"""A Pupil Capture client: Pupil Remote for the ports and the clock, a SUB socket for the gaze.

One background thread owns both sockets (ZeroMQ sockets are not thread-safe). Pupil Remote is
asked with the lazy-pirate pattern: a request that gets no reply within ``request_timeout_s``
closes its REQ socket (``LINGER`` 0) and the next request makes a new one, so nothing hangs
when Pupil Capture is gone. The clock offset (host = Pupil + offset) comes from several ``t``
round trips, the quickest one winning (:func:`hara.timing.offset_from_round_trips`), at
connection, every ``resync_interval_s``, on :meth:`PupilClient.resync`, and when gaze comes
back after a stall. When no gaze arrives for ``stale_after_s`` the client asks Pupil Remote
again for its SUB port: no answer means Pupil Capture went away (the client reconnects when it
answers again), a new port means it restarted (the client subscribes there).

No datum is queued with an offset that may belong to another clock: after a stall the first
datum waits for a new estimate; when that fails, or when Pupil's timestamps go back or run ahead
of the host clock by more than ``clock_jump_s`` between two datums (someone set Pupil's clock,
Pupil Remote's ``T``, or Pupil Capture restarted with another time base), the datums are held until the offset is measured again and
then queued with it (counted in :attr:`PupilClientStats.held`).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType

import zmq

from hara.capture.pupil.protocol import (
    DEFAULT_REMOTE_PORT,
    GazeDatum,
    PupilDecodeError,
    decode_message,
)
from hara.capture.pupil.remote import PupilRemote
from hara.errors import HaraInputError
from hara.timing import ClockOffset

#: Longest wait of the receiving loop for gaze before it looks at its clocks, seconds.
_POLL_S = 0.05
#: Most messages taken from the SUB socket in one pass.
_BATCH = 1000


@dataclass(frozen=True)
class PupilEvent:
    """Something the client wants a person to know (at most one ``bad_messages`` per second).

    Attributes
    ----------
    kind : str
        ``connected``, ``disconnected``, ``restarted``, ``stalled``, ``resumed``, ``clock``,
        ``bad_messages`` or ``error``.
    message : str
        One line.
    time_s : float
        The client's clock.
    """

    kind: str
    message: str
    time_s: float


@dataclass(frozen=True)
class PupilClientStats:
    """Counts since :meth:`PupilClient.start`.

    Attributes
    ----------
    received : int
        3D gaze datums decoded (of every confidence).
    below_confidence : int
        Of those, below the threshold (not queued).
    bad_messages : int
        Messages that did not decode.
    other_messages : int
        Well-formed messages of other topics.
    dropped : int
        Datums dropped from the full queue (the oldest go first).
    reconnects : int
        Times the client subscribed anew after Pupil Capture went away or restarted.
    held : int
        Datums held back until the clock offset was measured again (Pupil's clock had jumped
        or could not be measured after a stall), then queued with the new offset.
    """

    received: int
    below_confidence: int
    bad_messages: int
    other_messages: int
    dropped: int
    reconnects: int
    held: int = 0


class PupilClient:
    """Receives Pupil Capture's 3D gaze on a background thread, on the host clock.

    Parameters
    ----------
    host : str
        Pupil Capture's address.
    port : int
        Pupil Remote's port.
    clock : callable
        The host clock, seconds; :attr:`GazeDatum.host_time_s` is on it.
    min_confidence : float
        Datums below this confidence are counted and not queued (Pupil Player's default 0.6).
    topics : sequence of str
        Topic prefixes subscribed to.
    on_event : callable, optional
        Called with a :class:`PupilEvent` from the client's thread; what it raises is kept in
        :attr:`last_error`, never passed on.
    queue_size : int
        Datums kept until :meth:`poll`.
    request_timeout_s : float
        Longest wait for a Pupil Remote reply.
    round_trips : int
        ``t`` round trips per clock-offset estimate.
    resync_interval_s : float
        Time between clock-offset estimates while connected.
    stale_after_s : float
        The stream counts as stopped after this long without a datum.
    retry_interval_s : float
        Time between connection attempts while Pupil Capture does not answer.
    clock_jump_s : float
        Pupil's timestamps going back between two datums, or ahead of the host clock by more
        than this (seconds), means Pupil's clock changed: the offset is measured again before
        gaze is queued.
    gather_s : float
        When gaze arrives, wait this long for more before taking it (0: take each datum as it
        comes). A recorder that polls every 50 ms loses nothing by 20 ms here and wakes a tenth
        as often; the datums' host times come from Pupil's timestamps, not from their arrival.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DEFAULT_REMOTE_PORT,
        *,
        clock: Callable[[], float] = time.monotonic,
        min_confidence: float = 0.6,
        topics: Sequence[str] = ("gaze.3d.",),
        on_event: Callable[[PupilEvent], object] | None = None,
        queue_size: int = 10_000,
        request_timeout_s: float = 0.5,
        round_trips: int = 8,
        resync_interval_s: float = 10.0,
        stale_after_s: float = 1.0,
        retry_interval_s: float = 0.5,
        gather_s: float = 0.0,
        clock_jump_s: float = 0.5,
    ) -> None:
        if not 0 < port < 65536:
            raise HaraInputError(f"The Pupil Remote port must lie in 1..65535. Got {port} instead.")
        if not 0.0 <= min_confidence <= 1.0:
            raise HaraInputError(f"The confidence threshold must lie in 0..1. Got {min_confidence} instead.")
        if isinstance(topics, str) or not topics:
            raise HaraInputError(f"The topics must be a non-empty list of topic prefixes. Got {topics!r} instead.")
        if queue_size < 1 or round_trips < 1:
            raise HaraInputError(f"The queue size and the round trips must be at least 1. Got {queue_size} and "
                                 f"{round_trips} instead.")
        if min(request_timeout_s, resync_interval_s, stale_after_s, retry_interval_s, clock_jump_s) <= 0:
            raise HaraInputError("The client's timeouts and intervals must be positive seconds.")
        if not 0.0 <= gather_s < stale_after_s:
            raise HaraInputError(f"The client's gather_s must lie in 0 s up to stale_after_s ({stale_after_s:g} s). "
                                 f"Got {gather_s!r} instead.")
        self.host, self.port, self.clock = host, port, clock
        self.min_confidence = float(min_confidence)
        self.topics = tuple(topics)
        self.on_event = on_event
        self.request_timeout_s, self.round_trips = float(request_timeout_s), int(round_trips)
        self.resync_interval_s, self.stale_after_s = float(resync_interval_s), float(stale_after_s)
        self.retry_interval_s = float(retry_interval_s)
        self.gather_s = float(gather_s)
        self.clock_jump_s = float(clock_jump_s)
        self.last_error: BaseException | None = None
        self._queue: deque[GazeDatum] = deque(maxlen=int(queue_size))
        self._held_limit = int(queue_size)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._attempted = threading.Event()
        self._synced = threading.Condition()
        self._thread: threading.Thread | None = None
        self._reset()

    def _reset(self) -> None:
        self.offset: ClockOffset | None = None
        self.sub_port = 0
        self.connected = False
        self._counts = dict.fromkeys(("received", "below_confidence", "bad_messages", "other_messages", "dropped",
                                      "reconnects", "held"), 0)
        self._held: list[GazeDatum] = []  # waiting for a new clock offset
        self._previous_datum: tuple[float, float] | None = None  # (Pupil timestamp, host clock) of the last datum
        self._syncs = 0
        self._resync_wanted = False
        self._last_datum_s = -float("inf")
        self._last_sync_s = self._last_check_s = -float("inf")
        self._stalled = False
        self._bad_pending = 0
        self._bad_last_s = -float("inf")
        self._bad_reason = ""
        self._remote: PupilRemote | None = None
        self._sub: zmq.Socket[bytes] | None = None

    # ---- the public side ----------------------------------------------------------------

    @property
    def alive(self) -> bool:
        """Whether a datum arrived within the last ``stale_after_s``."""
        return self.connected and self.clock() - self._last_datum_s <= self.stale_after_s

    def stats(self) -> PupilClientStats:
        """The counts so far."""
        return PupilClientStats(**self._counts)

    @property
    def received(self) -> int:
        return self._counts["received"]

    @property
    def below_confidence(self) -> int:
        return self._counts["below_confidence"]

    @property
    def bad_messages(self) -> int:
        return self._counts["bad_messages"]

    @property
    def dropped(self) -> int:
        return self._counts["dropped"]

    @property
    def reconnects(self) -> int:
        return self._counts["reconnects"]

    @property
    def held(self) -> int:
        return self._counts["held"]

    def poll(self) -> list[GazeDatum]:
        """The datums received since the last call, oldest first, with ``host_time_s`` set."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def resync(self, timeout_s: float = 2.0) -> ClockOffset | None:
        """Estimate the clock offset again now; the new offset, or None when Pupil Capture did not answer in time."""
        with self._synced:
            before = self._syncs
            self._resync_wanted = True
            self._synced.wait_for(lambda: self._syncs > before or self._stop.is_set(), timeout_s)
            return self.offset if self._syncs > before else None

    def start(self, timeout_s: float | None = None) -> PupilClient:
        """Start the thread and wait for its first connection attempt (at most ``timeout_s``).

        It returns whether or not Pupil Capture answered (see :attr:`connected`); the thread
        keeps trying. The default timeout covers one attempt: ``request_timeout_s`` times
        (``round_trips`` + 1), plus a second.
        """
        if self._thread is not None and self._thread.is_alive():
            raise HaraInputError("The Pupil client is already running.")
        self._reset()
        with self._lock:
            self._queue.clear()
        self._stop.clear()
        self._attempted.clear()
        self._thread = threading.Thread(target=self._run, name=f"pupil-client:{self.host}:{self.port}", daemon=True)
        self._thread.start()
        wait = self.request_timeout_s * (self.round_trips + 1) + 1.0 if timeout_s is None else timeout_s
        self._attempted.wait(wait)
        return self

    def stop(self, timeout_s: float | None = None) -> None:
        """Stop the thread and close the sockets."""
        self._stop.set()
        with self._synced:
            self._synced.notify_all()
        if self._thread is not None:
            self._thread.join(self.request_timeout_s + 2.0 if timeout_s is None else timeout_s)
        self._thread = None
        self.connected = False

    def __enter__(self) -> PupilClient:
        return self.start()

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.stop()

    # ---- the thread ---------------------------------------------------------------------

    def _run(self) -> None:
        context = zmq.Context()
        try:
            while not self._stop.is_set():
                try:
                    self._step(context)
                # The thread must outlive any fault: keep the cause, say it, start over.
                except Exception as error:
                    self.last_error = error
                    self._emit("error", f"Pupil client fault, reconnecting: {type(error).__name__}: {error}")
                    self._disconnect()
                    self._attempted.set()
                    self._stop.wait(self.retry_interval_s)
        finally:
            self._disconnect()
            context.term()

    def _step(self, context: zmq.Context[zmq.Socket[bytes]]) -> None:
        if self._remote is None:
            self._remote = PupilRemote(context, self.host, self.port, timeout_s=self.request_timeout_s)
        if not self.connected:
            connected = self._connect(context)
            self._attempted.set()
            if not connected:
                self._stop.wait(self.retry_interval_s)
            return
        self._receive(context)
        now = self.clock()
        if self._resync_wanted or now - self._last_sync_s >= self.resync_interval_s:
            if not self._sync():
                self._lost("Pupil Capture stopped answering its clock requests")
                return
        self._flush_bad_warning(now)
        if now - self._last_datum_s > self.stale_after_s and now - self._last_check_s >= self.stale_after_s:
            self._check_remote(context, now)

    def _ask_sub_port(self) -> int | None:
        assert self._remote is not None
        try:
            return self._remote.sub_port()
        except PupilDecodeError as error:
            self.last_error = error
            self._emit("error", f"Pupil Remote at {self.host}:{self.port}: {error}")
            return None

    def _connect(self, context: zmq.Context[zmq.Socket[bytes]]) -> bool:
        port = self._ask_sub_port()
        if port is None or not self._sync():
            return False
        self._subscribe(context, port)
        self.connected = True
        self._last_check_s = self.clock()
        assert self.offset is not None
        self._emit("connected", f"Pupil Capture at {self.host}:{self.port}: gaze on port {port}, clock offset "
                   f"{self.offset.offset_s:+.6f} s (round trip {1000 * self.offset.round_trip_s:.2f} ms)")
        return True

    def _subscribe(self, context: zmq.Context[zmq.Socket[bytes]], port: int) -> None:
        if self._sub is not None:
            self._sub.close(linger=0)
        self._sub = context.socket(zmq.SUB)
        self._sub.setsockopt(zmq.LINGER, 0)
        for topic in self.topics:
            self._sub.setsockopt(zmq.SUBSCRIBE, topic.encode("utf-8"))
        self._sub.connect(f"tcp://{self.host}:{port}")
        self.sub_port = port
        self._previous_datum = None

    def _sync(self) -> bool:
        assert self._remote is not None
        try:
            offset = self._remote.clock_offset(self.clock, self.round_trips)
        except PupilDecodeError as error:
            self.last_error = error
            self._emit("error", f"Pupil Remote at {self.host}:{self.port}: {error}")
            return False
        if offset is None:
            return False
        with self._synced:
            previous, self.offset = self.offset, offset
            self._syncs += 1
            self._resync_wanted = False
            self._last_sync_s = self.clock()
            self._synced.notify_all()
        if self._held:  # what waited for this estimate takes it
            held, self._held = self._held, []
            for datum in held:
                self._queue_datum(dataclasses.replace(datum, host_time_s=datum.timestamp_s + offset.offset_s))
        if previous is not None and abs(offset.offset_s - previous.offset_s) > max(offset.round_trip_s, 1e-3):
            self._emit("clock", f"Pupil clock offset moved by {1000 * (offset.offset_s - previous.offset_s):+.3f} ms")
        return True

    def _receive(self, context: zmq.Context[zmq.Socket[bytes]]) -> None:
        assert self._sub is not None
        if not self._sub.poll(int(_POLL_S * 1000), zmq.POLLIN):
            return
        if self.gather_s:
            self._stop.wait(self.gather_s)
        for _ in range(_BATCH):
            try:
                frames = self._sub.recv_multipart(flags=zmq.NOBLOCK)
            except zmq.Again:
                break
            self._handle(context, frames)

    def _handle(self, context: zmq.Context[zmq.Socket[bytes]], frames: list[bytes]) -> None:
        counts = self._counts
        offset = self.offset
        try:
            datum = decode_message(frames, host_offset_s=None if offset is None else offset.offset_s)
        except PupilDecodeError as error:
            counts["bad_messages"] += 1
            self._bad_pending += 1
            self._bad_reason = str(error)
            return
        if datum is None:
            counts["other_messages"] += 1
            return
        counts["received"] += 1
        now = self._last_datum_s = self.clock()
        previous, self._previous_datum = self._previous_datum, (datum.timestamp_s, now)
        if self._stalled:  # Pupil Capture may have restarted with another clock: measure before using it
            self._stalled = False
            if not self._sync():
                self._resync_wanted = True
            self._emit("resumed", f"Pupil gaze from {self.host}:{self.port} is back")
        elif previous is not None and self._clock_jumped(datum.timestamp_s - previous[0], now - previous[1]):
            self._resync_wanted = True  # Pupil's clock jumped: measured in this pass of the thread
            self._emit("clock", f"Pupil's timestamps moved {datum.timestamp_s - previous[0]:+.3f} s while the host "
                       f"clock moved {now - previous[1]:.3f} s: measuring its clock again before gaze is queued")
        if datum.confidence < self.min_confidence:
            counts["below_confidence"] += 1
            return
        if self._resync_wanted:
            if len(self._held) >= self._held_limit:
                counts["dropped"] += 1
                del self._held[0]
            self._held.append(datum)
            counts["held"] += 1
            return
        if self.offset is not offset:  # measured again just now: the datum takes the new offset
            assert self.offset is not None
            datum = dataclasses.replace(datum, host_time_s=datum.timestamp_s + self.offset.offset_s)
        self._queue_datum(datum)

    def _clock_jumped(self, pupil_step_s: float, host_step_s: float) -> bool:
        """Whether Pupil's clock went back, or ahead of the host's by more than ``clock_jump_s``, between two
        datums. Pupil's moving less than the host's is this thread's own stall (the datums waited in the
        socket), not a new clock."""
        return pupil_step_s < 0.0 or pupil_step_s - host_step_s > self.clock_jump_s

    def _queue_datum(self, datum: GazeDatum) -> None:
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self._counts["dropped"] += 1
            self._queue.append(datum)

    def _flush_bad_warning(self, now: float) -> None:
        if self._bad_pending and now - self._bad_last_s >= 1.0:
            self._emit("bad_messages", f"{self._bad_pending} bad Pupil message(s) skipped; the last: {self._bad_reason}")
            self._bad_pending = 0
            self._bad_last_s = now

    def _check_remote(self, context: zmq.Context[zmq.Socket[bytes]], now: float) -> None:
        self._last_check_s = now
        if not self._stalled:
            self._stalled = True
            self._emit("stalled", f"No Pupil gaze from {self.host}:{self.port} for {self.stale_after_s:g} s")
        port = self._ask_sub_port()
        if port is None:
            self._lost("Pupil Capture does not answer")
            return
        if port != self.sub_port:
            self._subscribe(context, port)
            self._counts["reconnects"] += 1
            self._resync_wanted = True
            self._emit("restarted", f"Pupil Capture at {self.host}:{self.port} restarted: gaze now on port {port}")

    def _lost(self, why: str) -> None:
        self._emit("disconnected", f"{why} at {self.host}:{self.port}; retrying every {self.retry_interval_s:g} s")
        self._disconnect()
        self._counts["reconnects"] += 1

    def _disconnect(self) -> None:
        if self._remote is not None:
            self._remote.close()
        if self._sub is not None:
            self._sub.close(linger=0)
        self._remote, self._sub = None, None
        self.connected = False
        self._stalled = False
        self._previous_datum = None

    def _emit(self, kind: str, message: str) -> None:
        if self.on_event is None:
            return
        try:
            self.on_event(PupilEvent(kind, message, self.clock()))
        # A faulty callback must not stop the stream; its error is kept for the caller to see.
        except Exception as error:
            self.last_error = error


__all__ = ["PupilClient", "PupilClientStats", "PupilEvent"]
