"""A stand-in Pupil Capture: Pupil Remote on a REP socket, gaze in Pupil's own format and clock on a PUB socket.

Pupil Remote commands answered (as Pupil Capture's ``pupil_remote.py`` does): ``SUB_PORT`` and
``PUB_PORT`` (the IPC backbone's ports, new ones at every start like Pupil Capture's), ``t``
(Pupil's clock), ``T <time>`` (set Pupil's clock), ``v`` (version), ``R``/``r``/``C``/``c``
(``OK``, nothing happens), a multipart message (``Message forwarded.``, dropped); anything else
``Unknown command.``. What clients publish to ``PUB_PORT`` is read and dropped.

The clock: the playback maps the host clock to session time, ``session = first sample +
(clock() - start) * speed``, and Pupil's clock runs as a device's does, at the host's rate:
``Pupil time = first sample + (clock() - start) + pupil_clock_offset_s``; a datum of session time
``s`` is stamped with the Pupil time at which it is due (at ``speed=1``: ``s +
pupil_clock_offset_s``; faster, the session's gaze comes closer together in Pupil's time, as the
stand-in Motive's frames come closer together in arrival). At ``speed=0``, as fast as possible,
the session time is that of the newest published sample, and Pupil time is session time +
``pupil_clock_offset_s``.

Pupil Remote answers on a thread of its own (its REP socket is used by that thread alone): making
the next gaze (a simulated chunk, its datums) takes the playing thread a while, and Pupil
Capture's Remote answers meanwhile, so a client's clock round trips stay quick.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from types import TracebackType

import zmq

from hara.capture.pupil.feed import GazeSource
from hara.capture.pupil.protocol import GazeDatum, encode_gaze
from hara.capture.pupil.world import datums_from_pupil_gaze, shift_datum
from hara.errors import HaraInputError

#: The version string the stand-in gives for ``v``.
STANDIN_VERSION = "3.5.8 (hara stand-in)"
#: Longest wait of the server loop between two looks at its sockets and the clock, seconds.
_TICK_S = 0.005
#: Most datums sent in one pass at speed 0 before requests are answered again.
_BURST = 500


class PupilServer:
    """A stand-in Pupil Capture that plays a gaze source in real time (or ``speed`` times faster).

    Parameters
    ----------
    gaze : GazeSource
        Camera-frame gaze in time order (e.g. :class:`~hara.capture.pupil.GazeFeed`).
        Each :meth:`start` plays it from the beginning.
    host : str
        Interface to bind, 127.0.0.1 by default.
    port : int
        Pupil Remote's port; 0 picks a free one, kept for restarts (:attr:`port`).
    pupil_clock_offset_s : float
        Pupil time = session time + this, seconds.
    speed : float
        Playback speed; 0 publishes as fast as possible.
    clock : callable
        The host clock, seconds (``time.monotonic``).

    Attributes
    ----------
    port : int
        Pupil Remote's port (the chosen one once started with ``port=0``).
    sub_port, pub_port : int
        The IPC backbone's ports of the current run (0 when stopped).
    published : int
        Datums sent in the current run.
    skipped : int
        Samples of the source without 3D data (dropouts, untracked headset), not sent.
    finished : bool
        Whether the current run has sent its whole source.
    last_error : Exception or None
        What ended a run early (the gaze source failed); the sockets are closed then.
    """

    def __init__(
        self,
        gaze: GazeSource,
        *,
        host: str = "127.0.0.1",
        port: int = 50020,
        pupil_clock_offset_s: float = 1234.5,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 0 <= port < 65536:
            raise HaraInputError(f"The Pupil Remote port must lie in 0..65535. Got {port} instead.")
        if not speed >= 0:
            raise HaraInputError(f"The playback speed must be 0 (as fast as possible) or positive. Got {speed}.")
        self.gaze = gaze
        self.host = host
        self.port = port
        self.pupil_clock_offset_s = float(pupil_clock_offset_s)
        self.speed = float(speed)
        self.clock = clock
        self.sub_port = 0
        self.pub_port = 0
        self.published = 0
        self.skipped = 0
        self.finished = False
        self._session_start_s = 0.0
        self._host_start_s = 0.0
        self._newest_s = 0.0
        self._thread: threading.Thread | None = None
        self._answering: threading.Thread | None = None  # Pupil Remote's
        self._answering_stop = threading.Event()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.last_error: BaseException | None = None

    # ---- the clock ----------------------------------------------------------------------

    def session_time_s(self, host_s: float | None = None) -> float:
        """The playback's session time at host time ``host_s`` (now by default), seconds."""
        if self.speed == 0:
            return self._newest_s
        host = self.clock() if host_s is None else host_s
        return self._session_start_s + (host - self._host_start_s) * self.speed

    def pupil_time_s(self, host_s: float | None = None) -> float:
        """The stand-in's Pupil clock at host time ``host_s`` (now by default), seconds."""
        return self._pupil_base_s(host_s) + self.pupil_clock_offset_s

    def _pupil_base_s(self, host_s: float | None = None) -> float:
        if self.speed == 0:
            return self._newest_s
        host = self.clock() if host_s is None else host_s
        return self._session_start_s + (host - self._host_start_s)

    def _pupil_stamp_shift_s(self, session_s: float) -> float:
        """What moves a datum of session time ``session_s`` to the Pupil time at which it is due."""
        if self.speed in (0.0, 1.0):
            return self.pupil_clock_offset_s
        return self.pupil_clock_offset_s + (session_s - self._session_start_s) * (1.0 / self.speed - 1.0)

    @property
    def clock_offset_s(self) -> float:
        """The true offset from this Pupil clock to the host clock: host = Pupil + offset (at any speed but 0)."""
        return self._host_start_s - self._session_start_s - self.pupil_clock_offset_s

    @property
    def session_start_s(self) -> float:
        """Session time of the first sample of the current run, seconds."""
        return self._session_start_s

    @property
    def started_at_s(self) -> float:
        """Host time at which the current run's first sample was due, seconds."""
        return self._host_start_s

    # ---- running ------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, timeout_s: float = 5.0) -> PupilServer:
        """Bind the sockets and start playing on a background thread.

        Raises
        ------
        HaraInputError
            When a port cannot be bound (in use) or the server is already running.
        """
        if self.running:
            raise HaraInputError("The stand-in Pupil Capture is already running.")
        self._stop.clear()
        self._ready.clear()
        self._error = self.last_error = None
        self.published = self.skipped = 0
        self.finished = False
        self._thread = threading.Thread(target=self._run, name=f"pupil-server:{self.port}", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise HaraInputError(f"The stand-in Pupil Capture did not start within {timeout_s} s.")
        if self._error is not None:
            self._thread.join(timeout_s)
            raise HaraInputError(
                f"The stand-in Pupil Capture cannot bind tcp://{self.host}:{self.port}: {self._error}") from self._error
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop playing and close the sockets (the ports are free again when this returns)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._thread = None
        self.sub_port = self.pub_port = 0

    def __enter__(self) -> PupilServer:
        return self.start()

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.stop()

    def _run(self) -> None:
        context = zmq.Context()
        sockets: list[zmq.Socket[bytes]] = []
        self._answering = None
        self._answering_stop.clear()
        try:
            remote, pub, sub = context.socket(zmq.REP), context.socket(zmq.PUB), context.socket(zmq.SUB)
            sockets = [remote, pub, sub]
            for socket in sockets:
                socket.setsockopt(zmq.LINGER, 0)
            sub.setsockopt(zmq.SUBSCRIBE, b"")
            try:
                remote.bind(f"tcp://{self.host}:{self.port or '*'}")
                self.port = _bound_port(remote)
                pub.bind(f"tcp://{self.host}:*")
                sub.bind(f"tcp://{self.host}:*")
            except zmq.ZMQError as error:
                self._error = error
                return
            self.sub_port, self.pub_port = _bound_port(pub), _bound_port(sub)
            self._play(remote, pub, sub)
        # A failing gaze source ends the run; its error is kept for the caller (``last_error``).
        except Exception as error:
            self.last_error = error
        finally:
            self._ready.set()
            self._answering_stop.set()
            if self._answering is not None:
                self._answering.join()
            for socket in sockets:
                socket.close(linger=0)
            context.term()

    def _play(self, remote: zmq.Socket[bytes], pub: zmq.Socket[bytes], sub: zmq.Socket[bytes]) -> None:
        pending = self._datums()
        upcoming = next(pending, None)
        self._session_start_s = self._newest_s = upcoming[0] if upcoming else 0.0
        self._host_start_s = self.clock()
        self._answering = threading.Thread(target=self._answer_remote, args=(remote,), name=f"pupil-remote:{self.port}",
                                           daemon=True)
        self._answering.start()
        self._ready.set()
        poller = zmq.Poller()
        poller.register(sub, zmq.POLLIN)
        while not self._stop.is_set():
            now_s = self.session_time_s()
            sent = 0
            while upcoming is not None and (self.speed == 0 or upcoming[0] <= now_s) and sent < _BURST:
                session_s, datum = upcoming
                pub.send_multipart(encode_gaze(shift_datum(datum, self._pupil_stamp_shift_s(session_s))))
                self._newest_s = session_s
                self.published += 1
                sent += 1
                upcoming = next(pending, None)
            self.finished = upcoming is None
            if upcoming is None or self.speed == 0:
                wait_s = 0.0 if upcoming is not None else 0.05
            else:
                wait_s = min(_TICK_S, max(0.0, (upcoming[0] - self.session_time_s()) / self.speed))
            events = dict(poller.poll(int(wait_s * 1000)))
            if sub in events:
                while sub.poll(0):
                    sub.recv_multipart()  # notifications from clients: accepted and dropped

    def _datums(self) -> Iterator[tuple[float, GazeDatum]]:
        for batch in self.gaze.batches():
            datums = datums_from_pupil_gaze(batch)
            self.skipped += len(batch) - len(datums)
            for datum in datums:
                yield datum.timestamp_s, datum

    def _answer_remote(self, remote: zmq.Socket[bytes]) -> None:
        """Pupil Remote's loop (this thread alone uses the REP socket), until the server stops."""
        while not self._answering_stop.is_set():
            if remote.poll(int(_TICK_S * 10 * 1000), zmq.POLLIN):
                self._answer(remote)

    def _answer(self, remote: zmq.Socket[bytes]) -> None:
        frames = remote.recv_multipart()
        if len(frames) > 1:
            reply = "Message forwarded."
        else:
            reply = self.reply_to(frames[0].decode("utf-8", errors="replace"))
        remote.send_string(reply)

    def reply_to(self, command: str) -> str:
        """Pupil Remote's reply to a one-frame command (and its effect on the clock, for ``T``)."""
        if command == "SUB_PORT":
            return str(self.sub_port)
        if command == "PUB_PORT":
            return str(self.pub_port)
        if command.startswith("T"):
            try:
                target = float(command[2:])
            except ValueError:
                return f"'{command[2:]}' cannot be converted to float."
            self.pupil_clock_offset_s = target - self._pupil_base_s()
            return "Timesync successful."
        if command.startswith("t"):
            return repr(self.pupil_time_s())
        if command.startswith("v"):
            return STANDIN_VERSION
        if command[:1] in ("R", "r") or command in ("C", "c"):
            return "OK"
        return "Unknown command."


def _bound_port(socket: zmq.Socket[bytes]) -> int:
    endpoint = socket.getsockopt(zmq.LAST_ENDPOINT)
    text = endpoint.decode() if isinstance(endpoint, bytes) else str(endpoint)
    return int(text.rsplit(":", 1)[1])


__all__ = ["STANDIN_VERSION", "PupilServer"]
