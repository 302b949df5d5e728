"""Publishing live predictions on ZeroMQ, and reading them back.

:class:`Publisher` binds an XPUB socket (a PUB socket that also tells it when a subscriber
subscribes) and sends each message as two frames, the topic and the encoded payload
(:func:`hara.live.messages.encode`). It never blocks: the send high-water mark bounds the
queue of every subscriber, a subscriber that does not keep up loses messages (ZeroMQ drops
them for that subscriber alone), and a send that would block is dropped and counted.
:class:`Subscriber` is the reading side that `hara listen` and the tests use; a robot needs
only pyzmq and msgpack (``examples/robot_subscriber.py``).
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable

import zmq

from hara.errors import HaraInputError
from hara.live.messages import ENCODINGS, Message, decode, encode

#: Where `hara live` publishes by default: this machine only.
DEFAULT_ADDRESS = "tcp://127.0.0.1:5556"
#: Messages queued per subscriber before ZeroMQ drops newer ones for it (about 5 s at 20 messages/s).
DEFAULT_HIGH_WATER_MARK = 100
#: The kernel's send buffer per subscriber connection, bytes (ZMQ_SNDBUF): what a stalled subscriber
#: can hold beyond the high-water mark (Linux doubles it; left to itself it grows to megabytes on loopback).
DEFAULT_SEND_BUFFER_BYTES = 65536

_TCP = re.compile(r"^tcp://(?P<host>[^:/\s]+|\*):(?P<port>\d+|\*)$")


def check_address(address: str) -> str:
    """A ZeroMQ endpoint to bind or connect: ``tcp://HOST:PORT`` (``*`` for any port), ``ipc://PATH``, ``inproc://NAME``.

    Raises
    ------
    HaraInputError
        When it is none of those, or the port is not 1-65535.
    """
    match = _TCP.match(address)
    if match is not None:
        port = match.group("port")
        if port == "*" or 0 < int(port) < 65536:
            return address
    elif re.match(r"^(ipc|inproc)://\S+$", address):
        return address
    raise HaraInputError(f"A publish address is tcp://HOST:PORT (e.g. tcp://127.0.0.1:5556), ipc://PATH or "
                         f"inproc://NAME. Got {address!r} instead.")


class Publisher:
    """Sends live messages on a bound ZeroMQ XPUB socket; callable with a message.

    Parameters
    ----------
    address : str
        Where to bind (default ``tcp://127.0.0.1:5556``; ``tcp://127.0.0.1:*`` picks a free port,
        see :attr:`address`).
    encoding : {"msgpack", "json"}
    high_water_mark : int
        Messages queued per subscriber at most (ZMQ_SNDHWM).
    send_buffer_bytes : int
        The kernel's send buffer per subscriber (ZMQ_SNDBUF); 0: the system's default.
    context : zmq.Context, optional

    Raises
    ------
    HaraInputError
        For a bad address or encoding, or an address that cannot be bound (in use).
    """

    def __init__(self, address: str = DEFAULT_ADDRESS, *, encoding: str = "msgpack",
                 high_water_mark: int = DEFAULT_HIGH_WATER_MARK, send_buffer_bytes: int = DEFAULT_SEND_BUFFER_BYTES,
                 context: zmq.Context | None = None) -> None:
        check_address(address)
        if encoding not in ENCODINGS:
            raise HaraInputError(f"Unknown message encoding {encoding!r}; the encodings are {', '.join(ENCODINGS)}.")
        if high_water_mark < 1:
            raise HaraInputError(f"The high-water mark must be at least 1 message. Got {high_water_mark!r} instead.")
        self.encoding = encoding
        self.sent = 0
        #: Sends dropped because they would have blocked.
        self.unsent = 0
        self.subscriptions = 0
        context = context or zmq.Context.instance()
        self._socket = context.socket(zmq.XPUB)
        self._socket.setsockopt(zmq.SNDHWM, high_water_mark)
        if send_buffer_bytes > 0:
            self._socket.setsockopt(zmq.SNDBUF, send_buffer_bytes)
        self._socket.setsockopt(zmq.LINGER, 0)
        try:
            self._socket.bind(address)
        except zmq.ZMQError as exc:
            self._socket.close(0)
            raise HaraInputError(f"{address}: cannot publish there ({exc.strerror}; is another hara live "
                                 "running? give another --publish).") from None
        endpoint = self._socket.getsockopt(zmq.LAST_ENDPOINT)
        self.address = endpoint.decode() if isinstance(endpoint, bytes) else str(endpoint)

    def __call__(self, message: Message) -> bool:
        """Send a message; False when it was dropped (it would have blocked)."""
        return self.send(message.topic, encode(message.payload(), self.encoding))

    def send(self, topic: str, payload: bytes) -> bool:
        """Send a topic and an encoded payload without blocking; False when dropped."""
        self._take_subscriptions()
        try:
            self._socket.send_multipart([topic.encode("utf-8"), payload], flags=zmq.NOBLOCK)
        except zmq.Again:
            self.unsent += 1
            return False
        self.sent += 1
        return True

    def _take_subscriptions(self) -> None:
        while self._socket.poll(0, zmq.POLLIN):
            event = self._socket.recv()
            if event[:1] == b"\x01":
                self.subscriptions += 1
            elif event[:1] == b"\x00":
                self.subscriptions = max(0, self.subscriptions - 1)

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a subscription (so that the first messages reach it); whether one came."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._take_subscriptions()
            if self.subscriptions:
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._socket.poll(int(min(left, 0.05) * 1000) + 1, zmq.POLLIN)

    def close(self) -> None:
        self._socket.close(0)

    def __enter__(self) -> Publisher:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class Fanout:
    """A publish callable that hands each message to the publisher, then to the others; the publisher's answer."""

    def __init__(self, publish: Callable[[Message], bool | None], *others: Callable[[Message], object]) -> None:
        self.publish, self.others = publish, others

    def __call__(self, message: Message) -> bool | None:
        sent = self.publish(message)
        for other in self.others:
            other(message)
        return sent

    def close(self) -> None:
        """Close the others that can be closed (a :class:`LiveViewer` logs its last frames and flushes)."""
        for other in self.others:
            close = getattr(other, "close", None)
            if close is not None:
                close()


class Subscriber:
    """Receives live messages: connects a SUB socket and decodes what arrives.

    Parameters
    ----------
    address : str
        The publisher's address, e.g. ``tcp://127.0.0.1:5556``.
    topics : sequence of str
        Topic prefixes to receive (default: all of hara's).
    receive_high_water_mark : int
        Messages queued here at most before ZeroMQ drops newer ones.
    context : zmq.Context, optional

    Raises
    ------
    HaraInputError
        For a bad address.
    """

    def __init__(self, address: str, *, topics: tuple[str, ...] = ("hara.",), receive_high_water_mark: int = 1000,
                 context: zmq.Context | None = None) -> None:
        check_address(address)
        context = context or zmq.Context.instance()
        self._socket = context.socket(zmq.SUB)
        self._socket.setsockopt(zmq.RCVHWM, receive_high_water_mark)
        self._socket.setsockopt(zmq.LINGER, 0)
        for topic in topics:
            self._socket.setsockopt(zmq.SUBSCRIBE, topic.encode("utf-8"))
        self._socket.connect(address)
        #: Messages that were not two frames, or whose payload did not decode.
        self.bad = 0

    def receive(self, timeout_s: float) -> tuple[str, dict[str, object]] | None:
        """The next message as (topic, payload), or None when none came within ``timeout_s``.

        A message that does not decode is counted in :attr:`bad` and skipped.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if not self._socket.poll(max(0, int(left * 1000)), zmq.POLLIN):
                return None
            frames = self._socket.recv_multipart()
            if len(frames) == 2:
                try:
                    return frames[0].decode("utf-8"), decode(frames[1])
                except (HaraInputError, UnicodeDecodeError):
                    pass
            self.bad += 1
            if left <= 0:
                return None

    def close(self) -> None:
        self._socket.close(0)

    def __enter__(self) -> Subscriber:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


__all__ = ["DEFAULT_ADDRESS", "DEFAULT_HIGH_WATER_MARK", "DEFAULT_SEND_BUFFER_BYTES", "Fanout", "Publisher", "Subscriber", "check_address"]
