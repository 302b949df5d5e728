"""Pupil Remote requests that never hang: the lazy-pirate pattern on a REQ socket.

A request waits at most ``timeout_s`` for its reply. A REQ socket that sent and got no reply
cannot send again, so it is closed (``LINGER`` 0) and the next request opens a fresh one.
The socket belongs to the thread that uses it (ZeroMQ sockets are not thread-safe).
"""

from __future__ import annotations

from collections.abc import Callable

import zmq

from hara.capture.pupil.protocol import parse_port_reply, parse_time_reply
from hara.timing import ClockOffset, offset_from_round_trips


class PupilRemote:
    """Requests to Pupil Remote at ``tcp://host:port``, each bounded by ``timeout_s`` seconds."""

    def __init__(self, context: zmq.Context[zmq.Socket[bytes]], host: str, port: int, *, timeout_s: float) -> None:
        self.context, self.host, self.port, self.timeout_s = context, host, port, timeout_s
        self._req: zmq.Socket[bytes] | None = None

    def request(self, command: bytes) -> bytes | None:
        """The reply to one command, or None when none came within ``timeout_s``."""
        if self._req is None:
            self._req = self.context.socket(zmq.REQ)
            self._req.setsockopt(zmq.LINGER, 0)
            self._req.connect(f"tcp://{self.host}:{self.port}")
        try:
            self._req.send(command, flags=zmq.NOBLOCK)
            if self._req.poll(int(self.timeout_s * 1000), zmq.POLLIN):
                return self._req.recv(flags=zmq.NOBLOCK)
        except zmq.Again:
            pass
        self.close()
        return None

    def sub_port(self) -> int | None:
        """The IPC backbone's SUB port (``SUB_PORT``), or None without a reply.

        Raises
        ------
        PupilDecodeError
            When the reply is not a port number.
        """
        reply = self.request(b"SUB_PORT")
        return None if reply is None else parse_port_reply(reply)

    def clock_offset(self, clock: Callable[[], float], round_trips: int) -> ClockOffset | None:
        """The offset host = Pupil + offset from ``round_trips`` ``t`` requests, the quickest winning.

        Returns None when a request gets no reply.

        Raises
        ------
        PupilDecodeError
            When a reply is not a clock reading.
        """
        sent, device, received = [], [], []
        for _ in range(round_trips):
            before = clock()
            reply = self.request(b"t")
            after = clock()
            if reply is None:
                return None
            device.append(parse_time_reply(reply))
            sent.append(before)
            received.append(after)
        return offset_from_round_trips(sent, device, received)

    def close(self) -> None:
        if self._req is not None:
            self._req.close(linger=0)
        self._req = None


__all__ = ["PupilRemote"]
