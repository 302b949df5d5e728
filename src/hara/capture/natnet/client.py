"""A NatNet client: connects to Motive (or the stand-in), receives frames on a background thread.

Unicast (the default) as the official clients do it (NatNet SDK PacketClient.cpp and
NatNetClient.py): the client binds a command socket and a data socket to ephemeral ports on
``local_ip``, sends ``NAT_CONNECT`` from the command socket to ``server:command_port``, and keeps
the registration alive with a ``NAT_KEEPALIVE`` about every second. Motive answers requests and
streams the frames to the command socket; the client reads both sockets, so frames count
wherever they land. Multicast needs a group and the local interface's address (``local_ip``):
the data socket then binds ``data_port`` and joins the group there, and the command channel
still fetches the server info and model definitions.

At start, and again after a reconnection, the client asks for the server info, the model
definitions and the frame rate; it asks for the model definitions again when a frame says the
tracked models changed (params bit 1). It decodes frames in the version the server info names;
a unicast NatNet 4.x server that names another version than the one asked for is asked to switch
(``"Bitstream,X.Y"``), and its stream is read in the asked version once it agrees.

Counting: a gap in frame numbers counts the missing frames in :attr:`NatNetClient.frames_dropped`;
a lower frame number than the last starts a new count (Motive restarted or looped its take);
the same number twice is dropped as a duplicate. A packet that does not decode is counted in
:attr:`~NatNetClient.packets_bad` and skipped, with at most one ``on_event`` line per second.

Surviving a restart: when no frame came for ``reconnect_after_s`` after frames had flowed, the
client says so once through ``on_event``, sends ``NAT_CONNECT`` every second until a server
answers, then counts a reconnection, says so, and asks for the model definitions again.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

from hara.capture.natnet._wire import NatNetDecodeError
from hara.capture.natnet.descriptions import ModelDefinitions
from hara.capture.natnet.frames import FrameOfData
from hara.capture.natnet.messages import (
    Connect,
    Disconnect,
    KeepAlive,
    Message,
    MessageString,
    Request,
    RequestModelDefinitions,
    Response,
    ServerInfo,
    UnrecognizedRequest,
)
from hara.capture.natnet.protocol import bitstream_request, decode, encode, parse_bitstream_response
from hara.capture.natnet.version import NatNetVersion, as_natnet_version
from hara.errors import HaraInputError

_PACKET_BYTES = 65536
_RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
_POLL_S = 0.05
_RETRY_S = 1.0  # connect and model-definition requests are re-sent this often until answered
_REPORT_S = 1.0  # at most one line about malformed packets this often


@dataclass(frozen=True, slots=True)
class ReceivedFrame:
    """A frame and when it arrived: ``host_time_s`` is the client's ``clock()`` at arrival, seconds."""

    host_time_s: float
    frame: FrameOfData


class NatNetClient:
    """Receive NatNet frames from Motive or the stand-in (see the module docstring for the protocol).

    Parameters
    ----------
    server : str
        The server's address (or host name, resolved once at :meth:`start`).
    command_port, data_port : int
        The server's command port and (multicast) data port.
    local_ip : str
        The local address to bind; with multicast, the interface that joins the group.
    multicast_group : str, optional
        Receive frames from this IPv4 group on ``data_port``; unicast when None.
    version : (major, minor)
        The NatNet version to ask for (3.0 to 4.x).
    clock : callable() -> float
        Stamps each frame's arrival, seconds (the recorder's host clock).
    on_event : callable(str), optional
        Receives one line per notable event (connected, lost, reconnected, malformed packets);
        called on the receive thread.
    queue_size : int
        Frames kept for :meth:`poll`; when full the oldest goes (counted in :attr:`frames_discarded`).
    keep_alive_s : float
        Seconds between unicast keep-alives.
    reconnect_after_s : float
        Seconds without a frame, after frames had come, before the client reconnects.
    app_name : str
        The name the client gives the server.
    gather_s : float
        When a packet arrives, wait this long for more before reading them (0: read each as it
        comes). A recorder that polls every 50 ms loses nothing by 20 ms here and wakes a fraction
        as often; arrival stamps then lag by up to this much (the recorder's host times come from
        Motive's timestamps and the least delay seen, which a batch's newest packet keeps small).

    Attributes
    ----------
    server_info : ServerInfo or None
    definitions : ModelDefinitions or None
        The newest model definitions; :attr:`definitions_received` counts their arrivals.
    stream_version : NatNetVersion
        The version frames are decoded in.
    frame_rate_hz : float or None
        The server's answer to ``"FrameRate"``.
    last_frame_s : float or None
        ``clock()`` at the newest frame's arrival; None before the first.
    frames_received, frames_dropped, frames_discarded, packets_bad, reconnects : int
        Frames decoded; frames missing from gaps in frame numbers; frames pushed out of a full
        queue; packets that did not decode; reconnections after a loss.
    last_error : BaseException or None
        The latest unexpected error on the receive thread (also said through ``on_event``).

    Raises
    ------
    HaraInputError
        For an unsupported version, a queue size below 1, a non-positive interval, or a
        multicast group that is not a multicast address.
    """

    def __init__(
        self,
        server: str = "127.0.0.1",
        *,
        command_port: int = 1510,
        data_port: int = 1511,
        local_ip: str = "127.0.0.1",
        multicast_group: str | None = None,
        version: tuple[int, ...] = (4, 1),
        clock: Callable[[], float] = time.monotonic,
        on_event: Callable[[str], None] | None = None,
        queue_size: int = 4096,
        keep_alive_s: float = 1.0,
        reconnect_after_s: float = 2.0,
        app_name: str = "hara",
        gather_s: float = 0.0,
    ) -> None:
        requested = as_natnet_version(version)
        if queue_size < 1:
            raise HaraInputError(f"The NatNet client's queue_size must be at least 1. Got {queue_size!r} instead.")
        for name, value in (("keep_alive_s", keep_alive_s), ("reconnect_after_s", reconnect_after_s)):
            if not value > 0:
                raise HaraInputError(f"The NatNet client's {name} must be a positive number of seconds. Got {value!r}.")
        if not 0.0 <= gather_s < reconnect_after_s:
            raise HaraInputError(f"The NatNet client's gather_s must lie in 0 s up to reconnect_after_s "
                                 f"({reconnect_after_s:g} s). Got {gather_s!r} instead.")
        if multicast_group is not None:
            try:
                is_group = ipaddress.IPv4Address(multicast_group).is_multicast
            except ValueError:
                is_group = False
            if not is_group:
                raise HaraInputError(
                    f"A multicast group is an IPv4 address 224.0.0.0-239.255.255.255. Got {multicast_group!r} instead."
                )
        self.server = server
        self.command_port = command_port
        self.data_port = data_port
        self.local_ip = local_ip
        self.multicast_group = multicast_group
        self.version = NatNetVersion(requested.major, requested.minor)
        self.clock = clock
        self.on_event = on_event
        self.keep_alive_s = keep_alive_s
        self.reconnect_after_s = reconnect_after_s
        self.app_name = app_name
        self.gather_s = gather_s
        self.server_info: ServerInfo | None = None
        self.definitions: ModelDefinitions | None = None
        self.definitions_received = 0
        self.stream_version = self.version
        self.frame_rate_hz: float | None = None
        self.last_frame_s: float | None = None
        self.frames_received = 0
        self.frames_dropped = 0
        self.frames_discarded = 0
        self.packets_bad = 0
        self.reconnects = 0
        self.last_error: BaseException | None = None
        self._queue: deque[ReceivedFrame] = deque(maxlen=queue_size)
        self._queue_lock = threading.Lock()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._command: socket.socket | None = None
        self._data: socket.socket | None = None
        self._server_address = (server, command_port)
        self._reset_state()

    def _reset_state(self) -> None:
        self._last_frame_number: int | None = None
        self._streaming = False  # frames came within reconnect_after_s
        self._lost = False  # frames stopped; reconnecting
        self._last_frame_s = 0.0
        self._last_connect_s = -1e9
        self._last_keep_alive_s = -1e9
        self._definitions_asked_s: float | None = None
        self._pending: deque[str] = deque(maxlen=16)  # what each awaited NAT_RESPONSE answers
        self._bad_unreported = 0
        self._bad_latest = ""
        self._last_bad_report_s = -1e9

    # -- life cycle ------------------------------------------------------------------------------

    @property
    def is_multicast(self) -> bool:
        return self.multicast_group is not None

    def start(self) -> NatNetClient:
        """Open the sockets, send the connect and receive on a background thread.

        Raises
        ------
        HaraInputError
            When the server name does not resolve, a socket cannot be bound, or the client already runs.
        """
        if self._thread is not None:
            raise HaraInputError("This NatNet client is already running; stop it before starting it again.")
        try:
            self._server_address = (socket.gethostbyname(self.server), self.command_port)
        except OSError as error:
            raise HaraInputError(f"The NatNet server {self.server!r} does not resolve: {error}.") from error
        try:
            self._command = self._socket((self.local_ip, 0))
            if self.multicast_group is None:
                self._data = self._socket((self.local_ip, 0))
            else:
                self._data = self._socket((self.multicast_group, self.data_port), reuse=True)
                membership = socket.inet_aton(self.multicast_group) + socket.inet_aton(self.local_ip)
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        except OSError as error:
            self._close()
            raise HaraInputError(f"The NatNet client cannot open its sockets on {self.local_ip}: {error}.") from error
        self._reset_state()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="natnet-client", daemon=True)
        self._thread.start()
        return self

    @staticmethod
    def _socket(address: tuple[str, int], *, reuse: bool = False) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if reuse:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RECEIVE_BUFFER_BYTES)  # the OS may grant less
            sock.bind(address)
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        return sock

    def stop(self) -> None:
        """Stop receiving, tell a unicast server goodbye and close the sockets. Safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
            if not self.is_multicast and self.server_info is not None:
                self._send(Disconnect())
        self._close()

    def _close(self) -> None:
        for sock in (self._command, self._data):
            if sock is not None:
                sock.close()
        self._command = self._data = None

    def __enter__(self) -> NatNetClient:
        """Start (unless already started); leaving the block stops."""
        return self if self._thread is not None else self.start()

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.stop()

    def wait_ready(self, timeout_s: float | None = None) -> bool:
        """Block until the server info and model definitions have arrived (True) or ``timeout_s`` passed (False)."""
        return self._ready.wait(timeout_s)

    def poll(self) -> list[ReceivedFrame]:
        """The frames that arrived since the last call, oldest first (possibly none)."""
        with self._queue_lock:
            frames = list(self._queue)
            self._queue.clear()
        return frames

    @property
    def command_address(self) -> tuple[str, int] | None:
        """The local address of the command socket (where unicast frames arrive), None before :meth:`start`."""
        return None if self._command is None else self._command.getsockname()

    @property
    def data_address(self) -> tuple[str, int] | None:
        """The local address of the data socket, None before :meth:`start`."""
        return None if self._data is None else self._data.getsockname()

    # -- the receive thread ----------------------------------------------------------------------

    def _say(self, text: str) -> None:
        if self.on_event is None:
            return
        try:
            self.on_event(f"NatNet client: {text}")
        except Exception as error:  # the caller's callback must not end reception; keep its error
            self.last_error = error

    def _send(self, message: Message) -> None:
        if self._command is None:
            return
        try:
            self._command.sendto(encode(message, self.stream_version), self._server_address)
        except OSError:  # unreachable for now (a network down); the retries carry on
            pass

    def _run(self) -> None:
        assert self._command is not None and self._data is not None
        sockets = [self._command, self._data]
        self._send_connect(time.monotonic())
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select(sockets, [], [], _POLL_S)
                if readable and self.gather_s:
                    self._stop.wait(self.gather_s)
                    readable, _, _ = select.select(sockets, [], [], 0.0)
                for sock in readable:
                    self._drain(sock)
                self._tick(time.monotonic())
            except Exception as error:  # never end the thread: keep the error, say it, go on
                if self._stop.is_set():
                    break
                if type(error) is not type(self.last_error):
                    self._say(f"receive error {error!r}; still receiving")
                self.last_error = error
                self._stop.wait(_POLL_S)

    def _drain(self, sock: socket.socket) -> None:
        for _ in range(256):  # bounded, so timers run under a flood
            try:
                packet = sock.recv(_PACKET_BYTES)
            except BlockingIOError:
                return
            except OSError:  # e.g. Windows reports an earlier unreachable send here; the socket still works
                continue
            arrival = self.clock()
            try:
                message = decode(packet, self.stream_version)
            except NatNetDecodeError as error:
                self.packets_bad += 1
                self._bad_unreported += 1
                self._bad_latest = str(error)
                self._report_bad(time.monotonic())
                continue
            self._handle(message, arrival)

    def _report_bad(self, now: float) -> None:
        if self._bad_unreported and now - self._last_bad_report_s >= _REPORT_S:
            self._say(f"skipped {self._bad_unreported} malformed packet(s); the latest: {self._bad_latest}")
            self._bad_unreported = 0
            self._last_bad_report_s = now

    def _handle(self, message: Message, arrival: float) -> None:
        now = time.monotonic()
        if isinstance(message, FrameOfData):
            self._on_frame(message, arrival, now)
        elif isinstance(message, ServerInfo):
            self._on_server_info(message, now)
        elif isinstance(message, ModelDefinitions):
            self.definitions = message
            self.definitions_received += 1
            self._definitions_asked_s = None
            if self.server_info is not None:
                self._ready.set()
        elif isinstance(message, Response):
            self._on_response(message)
        elif isinstance(message, UnrecognizedRequest):
            if self._pending:
                self._pending.popleft()
        elif isinstance(message, MessageString):
            self._say(f"the server says {message.text!r}")

    def _on_frame(self, frame: FrameOfData, arrival: float, now: float) -> None:
        number, last = frame.frame_number, self._last_frame_number
        if number == last:
            return
        if last is not None and number > last + 1:
            self.frames_dropped += number - last - 1
        self._last_frame_number = number
        self.frames_received += 1
        self.last_frame_s = arrival
        self._last_frame_s = now
        self._streaming = True
        if self._lost:  # frames came back before a server info (multicast, or a server that kept us)
            self._recovered("frames arrive again")
        with self._queue_lock:
            if len(self._queue) == self._queue.maxlen:
                self.frames_discarded += 1
            self._queue.append(ReceivedFrame(arrival, frame))
        if frame.tracked_models_changed:
            self._ask_definitions(now, again=True)

    def _on_server_info(self, info: ServerInfo, now: float) -> None:
        first = self.server_info is None
        self.server_info = info
        try:
            served = as_natnet_version(info.natnet_version[:2])
        except HaraInputError:
            self._say(f"the server streams NatNet {info.natnet_version}, which hara cannot read")
            served = self.stream_version
        self.stream_version = served
        self._pending.clear()
        if not self.is_multicast and served >= (4, 0) and served[:2] != self.version[:2]:
            self._send(bitstream_request(self.version))
            self._pending.append("bitstream")
        if self._lost:
            self._recovered(f"{info.app_name} answers again (NatNet {served.major}.{served.minor})")
        elif first:
            self._say(
                f"connected to {info.app_name} at {self.server}:{self.command_port} (NatNet {served.major}.{served.minor})"
            )
        if first or self.definitions is None or self._definitions_asked_s is not None:
            self._ask_definitions(now, again=True)
        self._send(Request("FrameRate"))
        self._pending.append("framerate")

    def _recovered(self, how: str) -> None:
        self._lost = False
        self.reconnects += 1
        self._ask_definitions(time.monotonic(), again=True)
        self._say(f"reconnected: {how}")

    def _on_response(self, response: Response) -> None:
        kind = self._pending.popleft() if self._pending else ""
        if kind == "bitstream":
            agreed = len(response.payload) == 4 and response.as_int32() == 0
            if agreed or parse_bitstream_response(response) == self.version:
                self.stream_version = self.version
            else:
                self._say(f"the server refused NatNet {self.version.major}.{self.version.minor}; reading its own")
        elif kind == "framerate" and len(response.payload) == 4:
            self.frame_rate_hz = response.as_float32()

    def _ask_definitions(self, now: float, *, again: bool) -> None:
        asked = self._definitions_asked_s
        if again or asked is None or now - asked >= _RETRY_S:
            self._send(RequestModelDefinitions())
            self._definitions_asked_s = now

    def _send_connect(self, now: float) -> None:
        natnet = (self.version.major, self.version.minor, 0, 0)
        self._send(Connect(self.app_name, natnet_version=natnet, bitstream_version=natnet))
        self._last_connect_s = now

    def _tick(self, now: float) -> None:
        self._report_bad(now)
        if (
            not self.is_multicast
            and self.server_info is not None
            and now - self._last_keep_alive_s >= self.keep_alive_s
        ):
            self._send(KeepAlive())
            self._last_keep_alive_s = now
        if self._streaming and now - self._last_frame_s > self.reconnect_after_s:
            self._streaming = False
            self._lost = True
            self._say(
                f"no frames from {self.server}:{self.command_port} for {self.reconnect_after_s:g} s; reconnecting"
            )
            self._send_connect(now)
        elif self.server_info is None or self._lost:
            if now - self._last_connect_s >= _RETRY_S:
                self._send_connect(now)
        elif not self._streaming and now - max(self._last_frame_s, self._last_connect_s) > self.reconnect_after_s:
            self._send_connect(now)  # quietly: a server that restarted while idle learns of us again
        if self._definitions_asked_s is not None:
            self._ask_definitions(now, again=False)
