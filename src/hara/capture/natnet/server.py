"""A stand-in OptiTrack Motive: answers the NatNet command port and streams frames from a feed.

It is the thesis's playback node for NatNet consumers, what the tests use, and what
``hara serve natnet`` runs.

Who sends what to which port (as Motive does, learned from the NatNet SDK's PacketClient.cpp
and NatNetClient.py)
------------------------------------------------------------------------------------------------
- The server binds its command socket to ``host:command_port`` (Motive: 1510) and its data socket
  to ``host:data_port`` (1511).
- A client sends ``NAT_CONNECT`` from its own command socket (an ephemeral port) to the command
  port; the server answers there with ``NAT_SERVERINFO``, and answers every later request
  (model definitions, strings such as ``"FrameRate"``, echo) to the address it came from.
- **Unicast** (the default): a connect registers the client under the address it came from. Every
  frame goes from the server's data socket to that address, that is, to the client's *command*
  socket: both official clients read ``NAT_FRAMEOFDATA`` on their command socket in unicast, and
  bind their data socket to port 0, a port the server never learns. Each client gets frames in the
  NatNet version it negotiated. Clients keep their registration alive with ``NAT_KEEPALIVE`` (the
  SDK sends one after each packet or every 2 s); one silent for ``client_timeout_s`` is dropped
  with ``NAT_DISCONNECTBYTIMEOUT``; ``NAT_DISCONNECT`` unregisters at once.
- **Multicast** (only with ``multicast_group`` and ``multicast_interface``): frames go once, in
  ``version``, from the data socket to ``multicast_group:data_port`` on that interface (TTL 1),
  as in the captured Motive traffic (``192.168.0.106:1511 -> 239.255.42.99:1511``); the command
  port works as in unicast, and the bitstream cannot change.

Version negotiation: the version a client asks for is the bitstream version of its connection
options (NatNet 4.x connect), else its NatNet version; the server streams that one when it is one
of :data:`SUPPORTED_VERSIONS`, else ``version`` (default 4.1), and names it in the server info.
A ``"Bitstream,X.Y"`` request switches a unicast client (answer int32 0; 1 when refused) and sets
the bitstream-changed bit (3) of the next frame it gets; ``"Bitstream"`` answers the current one.

Frames go out at ``feed.frame_rate_hz * speed`` on the wall clock (``speed=0``: as fast as the
loop runs; ``"FrameRate"`` still answers the feed's rate, the rate of the frames' timestamps),
``"TimelineStop"`` and ``"TimelinePlay"`` pause and resume the stream, and each frame is stamped with the server's clock (nanoseconds of ``time.monotonic_ns``; the
server info names the frequency). Sockets never block: a frame a client cannot take is dropped
for that client and counted in ``send_failures``.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol

from hara.capture.natnet._wire import NatNetDecodeError, NatNetEncodeError
from hara.capture.natnet.descriptions import ModelDefinitions
from hara.capture.natnet.frames import FrameOfData
from hara.capture.natnet.messages import (
    Connect,
    Disconnect,
    DisconnectByTimeout,
    Discovery,
    EchoRequest,
    EchoResponse,
    KeepAlive,
    Message,
    Request,
    RequestFrameOfData,
    RequestModelDefinitions,
    Response,
    ServerInfo,
    UnrecognizedRequest,
)
from hara.capture.natnet.protocol import decode, encode
from hara.capture.natnet.version import NatNetVersion, as_natnet_version
from hara.errors import HaraInputError

APP_NAME = "hara stand-in Motive"
#: The versions the stand-in streams when a client asks for them.
SUPPORTED_VERSIONS: tuple[NatNetVersion, ...] = tuple(
    NatNetVersion(*v) for v in ((3, 0), (3, 1), (4, 0), (4, 1), (4, 2))
)
DEFAULT_VERSION = NatNetVersion(4, 1)
CLOCK_FREQUENCY_HZ = 1_000_000_000
MAX_CLIENTS = 64
_PACKET_BYTES = 65536
_POLL_S = 0.05  # the longest the loop sleeps, so stop() is quick
_MAX_LAG_S = 1.0  # further behind than this, the schedule restarts instead of bursting


class FrameFeed(Protocol):
    """What a :class:`NatNetServer` streams (e.g. :class:`~hara.capture.natnet.scene_frames.RecordingFeed`)."""

    @property
    def frame_rate_hz(self) -> float: ...

    @property
    def definitions(self) -> ModelDefinitions: ...

    @property
    def frame_count(self) -> int | None:
        """Frames in the feed, None when endless."""
        ...

    def frame_at(self, index: int) -> FrameOfData: ...


@dataclass
class _Client:
    version: NatNetVersion
    last_heard_s: float
    bitstream_changed: bool = False


def _requested_version(message: Connect) -> tuple[int, int]:
    asked = message.bitstream_version
    if asked is None or not any(asked):
        asked = message.natnet_version
    return asked[0], asked[1]


def _is_multicast_group(address: str) -> bool:
    try:
        return ipaddress.IPv4Address(address).is_multicast
    except ValueError:
        return False


def _bind(host: str, port: int, what: str) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as error:
        sock.close()
        raise HaraInputError(f"The stand-in Motive cannot bind its {what} port {host}:{port}: {error}.") from error
    sock.setblocking(False)
    return sock


class NatNetServer:
    """A stand-in Motive streaming ``feed`` over NatNet (see the module docstring for the wire behaviour).

    Parameters
    ----------
    feed : FrameFeed
    host : str
        The address both sockets bind to; 127.0.0.1 unless a user names an interface.
    command_port, data_port : int
        0 picks free ports; :attr:`command_port` and :attr:`data_port` hold the bound ones after :meth:`start`.
    speed : float
        Multiple of real time (``frame_rate_hz * speed`` frames per second); 0 = as fast as possible.
    version : (major, minor)
        What the server streams to a client that asks for no supported version, and to multicast.
    multicast_group, multicast_interface : str, optional
        Stream to this IPv4 group on the interface with this address instead of to each client;
        both or neither.
    wait_for_client : bool
        Stream (unicast) only while a client is connected, so the first client gets the first frame.
    client_timeout_s : float
        A unicast client not heard for this long is dropped.
    on_event : callable(str), optional
        Receives one line per notable event (a client connected, timed out, left); called on the server thread.

    Raises
    ------
    HaraInputError
        For a negative or non-finite speed, a port outside 0-65535, an unsupported version, or a
        multicast group without an interface (or not a multicast address).
    """

    def __init__(
        self,
        feed: FrameFeed,
        *,
        host: str = "127.0.0.1",
        command_port: int = 1510,
        data_port: int = 1511,
        speed: float = 1.0,
        version: tuple[int, ...] = (4, 1),
        multicast_group: str | None = None,
        multicast_interface: str | None = None,
        wait_for_client: bool = False,
        client_timeout_s: float = 10.0,
        on_event: Callable[[str], None] | None = None,
    ) -> None:
        if not (math.isfinite(speed) and speed >= 0):
            raise HaraInputError(f"The stand-in Motive's speed must be a finite number >= 0. Got {speed!r} instead.")
        for name, port in (("command_port", command_port), ("data_port", data_port)):
            if not 0 <= port <= 65535:
                raise HaraInputError(f"The stand-in Motive's {name} must be 0 to 65535. Got {port!r} instead.")
        checked = as_natnet_version(version)
        if checked[:2] not in [v[:2] for v in SUPPORTED_VERSIONS]:
            raise HaraInputError(
                f"The stand-in Motive streams NatNet {', '.join(f'{v.major}.{v.minor}' for v in SUPPORTED_VERSIONS)}. "
                f"Got {version!r} instead."
            )
        if (multicast_group is None) != (multicast_interface is None):
            raise HaraInputError(
                "Multicast needs both a group and the address of the interface to send on. "
                f"Got group {multicast_group!r} and interface {multicast_interface!r} instead."
            )
        if multicast_group is not None and not _is_multicast_group(multicast_group):
            raise HaraInputError(
                f"A multicast group is an IPv4 address 224.0.0.0-239.255.255.255. Got {multicast_group!r}."
            )
        self.feed = feed
        self.host = host
        self.command_port = command_port
        self.data_port = data_port
        self.speed = float(speed)
        self.version = NatNetVersion(checked.major, checked.minor)
        self.multicast_group = multicast_group
        self.multicast_interface = multicast_interface
        self.wait_for_client = wait_for_client
        self.client_timeout_s = client_timeout_s
        self.on_event = on_event
        self.frames_sent = 0
        self.send_failures = 0
        self.packets_bad = 0
        self._clients: dict[tuple[str, int], _Client] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._finished = threading.Event()
        self._thread: threading.Thread | None = None
        self._command: socket.socket | None = None
        self._data: socket.socket | None = None
        self._paused = False
        self._last_frame: FrameOfData | None = None

    # -- life cycle ------------------------------------------------------------------------------

    def start(self) -> NatNetServer:
        """Bind both sockets and start streaming on a background thread.

        Raises
        ------
        HaraInputError
            When a port cannot be bound (e.g. in use), or the server already runs.
        """
        if self._thread is not None:
            raise HaraInputError("This NatNet server is already running; stop it before starting it again.")
        self._command = _bind(self.host, self.command_port, "command")
        try:
            self._data = _bind(self.host, self.data_port, "data")
        except HaraInputError:
            self._command.close()
            raise
        if self.multicast_interface is not None:
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(self.multicast_interface))
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        self.command_port = self._command.getsockname()[1]
        self.data_port = self._data.getsockname()[1]
        self._stop.clear()
        self._finished.clear()
        self._paused = False
        self._thread = threading.Thread(target=self._run, name="natnet-server", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop streaming and close both sockets (their ports are free again at once). Safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for sock in (self._command, self._data):
            if sock is not None:
                sock.close()
        self._command = self._data = None
        with self._lock:
            self._clients.clear()
        self._finished.set()

    def wait(self, duration_s: float | None = None) -> bool:
        """Block until the feed has been sent to its end or the server stopped (True), or ``duration_s`` passed (False)."""
        return self._finished.wait(duration_s)

    def __enter__(self) -> NatNetServer:
        """Start (unless already started); leaving the block stops."""
        return self if self._thread is not None else self.start()

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.stop()

    @property
    def clients(self) -> tuple[tuple[str, int], ...]:
        """The addresses of the connected unicast clients (their command sockets)."""
        with self._lock:
            return tuple(self._clients)

    @property
    def is_multicast(self) -> bool:
        return self.multicast_group is not None

    # -- the loop --------------------------------------------------------------------------------

    def _say(self, text: str) -> None:
        if self.on_event is not None:
            self.on_event(f"NatNet server: {text}")

    def _run(self) -> None:
        assert self._command is not None
        period = 0.0 if self.speed == 0 else 1.0 / (self.feed.frame_rate_hz * self.speed)
        count = self.feed.frame_count
        index, origin, origin_index = 0, -1.0, 0
        next_check = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                with self._lock:
                    has_clients = bool(self._clients)
                streaming = (
                    not self._paused
                    and (count is None or index < count)
                    and (self.is_multicast or has_clients or not self.wait_for_client)
                )
                if not streaming:
                    origin = -1.0
                elif origin < 0:
                    origin, origin_index = now, index
                due = origin + (index - origin_index) * period
                timeout = min(_POLL_S, max(0.0, due - now)) if streaming else _POLL_S
                readable, _, _ = select.select([self._command], [], [], timeout)
                if readable:
                    self._drain_commands()
                now = time.monotonic()
                if streaming and now >= due:
                    self._send_frame(index)
                    index += 1
                    if now - due > _MAX_LAG_S:
                        origin, origin_index = now, index
                    if count is not None and index >= count:
                        self._finished.set()
                if now >= next_check:
                    self._drop_silent_clients(now)
                    next_check = now + 0.5
        except OSError as error:  # a socket closed under the loop: stop() from another thread, or the OS
            if not self._stop.is_set():
                self._say(f"stopped by a socket error: {error}")
        finally:
            self._finished.set()

    def _drain_commands(self) -> None:
        assert self._command is not None
        for _ in range(256):  # bounded, so frames keep flowing under a flood of requests
            try:
                packet, address = self._command.recvfrom(_PACKET_BYTES)
            except BlockingIOError:
                return
            except OSError:  # e.g. Windows reports an earlier unreachable client here; the socket still works
                continue
            try:
                message = decode(packet, DEFAULT_VERSION)  # command messages are the same in every version
            except NatNetDecodeError:
                self.packets_bad += 1
                continue
            self._answer(message, address)

    def _reply(self, message: Message, address: tuple[str, int], version: NatNetVersion = DEFAULT_VERSION) -> None:
        assert self._command is not None
        try:
            packet = encode(message, version)
        except NatNetEncodeError as error:  # e.g. model definitions beyond one datagram
            self._say(f"cannot answer {address[0]}:{address[1]} with its {type(message).__name__}: {error}")
            return
        try:
            self._command.sendto(packet, address)
        except OSError:
            self.send_failures += 1

    def _answer(self, message: Message, address: tuple[str, int]) -> None:
        now = time.monotonic()
        with self._lock:
            client = self._clients.get(address)
        if isinstance(message, Connect):
            version = self._negotiate(message)
            if not isinstance(message, Discovery):
                self._register(address, version, now)
            self._reply(self._server_info(version), address)
        elif isinstance(message, RequestModelDefinitions):
            version = client.version if client is not None else self.version
            self._reply(self.feed.definitions, address, version)
        elif isinstance(message, Request):
            self._reply(self._respond(message.command, client), address)
        elif isinstance(message, EchoRequest):
            self._reply(EchoResponse(message.request_ticks, time.monotonic_ns()), address)
        elif isinstance(message, KeepAlive):
            if client is not None:
                client.last_heard_s = now
        elif isinstance(message, Disconnect):
            with self._lock:
                left = self._clients.pop(address, None)
            if left is not None:
                self._say(f"client {address[0]}:{address[1]} disconnected")
        elif isinstance(message, RequestFrameOfData):
            if self._last_frame is not None:
                self._reply(self._last_frame, address, client.version if client is not None else self.version)
        # Anything else a client has no business sending to a server is ignored, as Motive does.

    def _negotiate(self, message: Connect) -> NatNetVersion:
        if self.is_multicast:
            return self.version
        asked = _requested_version(message)
        return next((v for v in SUPPORTED_VERSIONS if v[:2] == asked), self.version)

    def _register(self, address: tuple[str, int], version: NatNetVersion, now: float) -> None:
        with self._lock:
            known = address in self._clients
            if not known and len(self._clients) >= MAX_CLIENTS:
                self._say(f"refused client {address[0]}:{address[1]}: {MAX_CLIENTS} clients already")
                return
            self._clients[address] = _Client(version, now)
        if not known:
            self._say(f"client {address[0]}:{address[1]} connected (NatNet {version.major}.{version.minor})")

    def _server_info(self, version: NatNetVersion) -> ServerInfo:
        group = (239, 255, 42, 99)
        if self.multicast_group is not None:
            a, b, c, d = (int(part) for part in self.multicast_group.split("."))
            group = (a, b, c, d)
        return ServerInfo(
            APP_NAME,
            app_version=(0, 0, 0, 0),
            natnet_version=(version.major, version.minor, 0, 0),
            clock_frequency_hz=CLOCK_FREQUENCY_HZ,
            data_port=self.data_port,
            is_multicast=self.is_multicast,
            multicast_group=group,
        )

    def _respond(self, command: str, client: _Client | None) -> Message:
        name, _, argument = command.partition(",")
        name = name.strip()
        if name == "FrameRate":
            return Response.from_float32(self.feed.frame_rate_hz)
        if name == "Bitstream":
            current = client.version if client is not None else self.version
            if not argument:
                return Response.from_text(f"Bitstream,{current}")
            try:
                wanted = NatNetVersion.parse(argument)
            except HaraInputError:
                return Response.from_int32(1)
            match = next((v for v in SUPPORTED_VERSIONS if v[:2] == wanted[:2]), None)
            if client is None or match is None or self.is_multicast:
                return Response.from_int32(1)
            if match != client.version:
                client.version, client.bitstream_changed = match, True
            return Response.from_int32(0)
        if name in ("TimelinePlay", "TimelineStop"):
            self._paused = name == "TimelineStop"
            return Response.from_int32(0)
        return UnrecognizedRequest()

    def _drop_silent_clients(self, now: float) -> None:
        with self._lock:
            silent = [a for a, c in self._clients.items() if now - c.last_heard_s > self.client_timeout_s]
            for address in silent:
                del self._clients[address]
        for address in silent:
            self._reply(DisconnectByTimeout(), address)
            self._say(f"client {address[0]}:{address[1]} timed out (no keep-alive for {self.client_timeout_s:g} s)")

    def _send_frame(self, index: int) -> None:
        assert self._data is not None
        ticks = time.monotonic_ns()
        frame = dataclasses.replace(
            self.feed.frame_at(index), mid_exposure_ticks=ticks, data_received_ticks=ticks, transmit_ticks=ticks
        )
        self._last_frame = frame
        self.frames_sent += 1
        if self.multicast_group is not None:
            self._send(frame, self.version, (self.multicast_group, self.data_port), {})
            return
        with self._lock:
            clients = list(self._clients.items())
        packets: dict[NatNetVersion, bytes] = {}
        for address, client in clients:
            if client.bitstream_changed:
                client.bitstream_changed = False
                self._send(dataclasses.replace(frame, params=frame.params | 0x08), client.version, address, {})
            else:
                self._send(frame, client.version, address, packets)

    def _send(
        self, frame: FrameOfData, version: NatNetVersion, address: tuple[str, int], packets: dict[NatNetVersion, bytes]
    ) -> None:
        assert self._data is not None
        packet = packets.get(version)
        if packet is None:
            try:
                packet = packets[version] = encode(frame, version)
            except NatNetEncodeError as error:
                self.send_failures += 1
                self._say(f"frame {frame.frame_number} cannot be sent in NatNet {version}: {error}")
                return
        try:
            self._data.sendto(packet, address)
        except OSError:  # a full send buffer (never wait for a slow client) or an unreachable one
            self.send_failures += 1
