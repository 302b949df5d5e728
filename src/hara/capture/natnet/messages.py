"""The NatNet command-channel messages: connecting, server info, requests and responses, echo, strings.

The two data messages, :class:`~hara.capture.natnet.frames.FrameOfData` and
:class:`~hara.capture.natnet.descriptions.ModelDefinitions`, live in their own modules.
"""

from __future__ import annotations

import struct
from dataclasses import KW_ONLY, dataclass

from hara.capture.natnet._wire import NatNetDecodeError, cstring
from hara.capture.natnet.descriptions import ModelDefinitions
from hara.capture.natnet.frames import FrameOfData

Version4 = tuple[int, int, int, int]


@dataclass(frozen=True, slots=True)
class Connect:
    """``NAT_CONNECT``, client to server: who is asking, and in 4.x which bitstream it wants.

    Attributes
    ----------
    app_name : str
        At most 255 UTF-8 bytes.
    app_version, natnet_version : tuple of 4 int
        ``major, minor, build, revision`` of the client application and of its NatNet library.
    bitstream_version : tuple of 4 int or None
        NatNet 4.x connection options: the bitstream version the client asks the server to stream;
        ``None`` for the 3.x form of the message, which has no connection options.
    subscribed_data_only : bool
        4.x connection option: stream only the data the client subscribed to.
    """

    app_name: str
    _: KW_ONLY
    app_version: Version4 = (0, 0, 0, 0)
    natnet_version: Version4 = (0, 0, 0, 0)
    bitstream_version: Version4 | None = None
    subscribed_data_only: bool = False


@dataclass(frozen=True, slots=True)
class Discovery(Connect):
    """``NAT_DISCOVERY``, broadcast by a client looking for servers; the same fields as :class:`Connect`."""


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """``NAT_SERVERINFO``, the server's answer to :class:`Connect` or :class:`Discovery` (NatNet 3.0+ form).

    Attributes
    ----------
    app_name : str
        The server application, e.g. ``"Motive"``.
    app_version, natnet_version : tuple of 4 int
        The server application's version and the NatNet version it streams.
    clock_frequency_hz : int
        Ticks per second of the host clock that stamps frames (``HighResClockFrequency``).
    data_port : int
        The UDP port frames are sent to.
    is_multicast : bool
        Frames go to :attr:`multicast_group`; else unicast to each connected client.
    multicast_group : tuple of 4 int
        The IPv4 group address, one int per byte.
    """

    app_name: str
    _: KW_ONLY
    app_version: Version4
    natnet_version: Version4
    clock_frequency_hz: int = 0
    data_port: int = 1511
    is_multicast: bool = True
    multicast_group: Version4 = (239, 255, 42, 99)

    @property
    def multicast_address(self) -> str:
        """:attr:`multicast_group` in dotted form, e.g. ``"239.255.42.99"``."""
        return ".".join(str(part) for part in self.multicast_group)

    def ticks_to_s(self, ticks: int) -> float:
        """Host clock ticks (a frame's ``*_ticks`` or a difference of two) in seconds."""
        if self.clock_frequency_hz <= 0:
            raise ValueError(f"The server sent no clock frequency ({self.clock_frequency_hz}); ticks have no unit.")
        return ticks / self.clock_frequency_hz


@dataclass(frozen=True, slots=True)
class Request:
    """``NAT_REQUEST``: a command string, e.g. ``"FrameRate"`` or ``"Bitstream,4.1"``."""

    command: str


_INT32 = struct.Struct("<i")
_FLOAT32 = struct.Struct("<f")


@dataclass(frozen=True, slots=True)
class Response:
    """``NAT_RESPONSE`` to a :class:`Request`: the raw payload, whose meaning depends on the request.

    Motive answers with a NUL-terminated string (:attr:`text`), an int32 status or a float32 value
    (``"FrameRate"``); only the request tells which, so the payload stays bytes.
    """

    payload: bytes = b""

    @classmethod
    def from_text(cls, text: str) -> Response:
        raw = cstring(text, "response text")
        # A 4-byte payload reads as a number; pad a 3-character answer so it stays text.
        return cls(raw + b"\0" if len(raw) == 4 else raw)

    @classmethod
    def from_int32(cls, value: int) -> Response:
        return cls(_INT32.pack(value))

    @classmethod
    def from_float32(cls, value: float) -> Response:
        return cls(_FLOAT32.pack(value))

    @property
    def text(self) -> str:
        """The payload up to its first NUL, as text."""
        return self.payload.split(b"\0", 1)[0].decode("utf-8", "surrogateescape")

    def as_int32(self) -> int:
        """The payload as a little-endian int32 (status codes: 0 is success)."""
        value: int = _INT32.unpack(self._four_bytes("an int32"))[0]
        return value

    def as_float32(self) -> float:
        """The payload as a little-endian float32 (e.g. the answer to ``"FrameRate"``)."""
        value: float = _FLOAT32.unpack(self._four_bytes("a float32"))[0]
        return value

    def _four_bytes(self, kind: str) -> bytes:
        if len(self.payload) != 4:
            raise NatNetDecodeError(
                f"A NatNet response holds {kind} in 4 bytes. Got {len(self.payload)} bytes instead."
            )
        return self.payload


@dataclass(frozen=True, slots=True)
class RequestModelDefinitions:
    """``NAT_REQUEST_MODELDEF``: ask for :class:`~hara.capture.natnet.descriptions.ModelDefinitions`."""


@dataclass(frozen=True, slots=True)
class RequestFrameOfData:
    """``NAT_REQUEST_FRAMEOFDATA``: ask for the current frame."""


@dataclass(frozen=True, slots=True)
class MessageString:
    """``NAT_MESSAGESTRING``: a text message from the server."""

    text: str


@dataclass(frozen=True, slots=True)
class Disconnect:
    """``NAT_DISCONNECT``: the client leaves."""


@dataclass(frozen=True, slots=True)
class KeepAlive:
    """``NAT_KEEPALIVE``: a unicast client is still there."""


@dataclass(frozen=True, slots=True)
class DisconnectByTimeout:
    """``NAT_DISCONNECTBYTIMEOUT``: the server dropped a client that stopped sending keep-alives."""


@dataclass(frozen=True, slots=True)
class EchoRequest:
    """``NAT_ECHOREQUEST``: a clock probe carrying the client's own timestamp (uint64 ticks of its clock)."""

    request_ticks: int


@dataclass(frozen=True, slots=True)
class EchoResponse:
    """``NAT_ECHORESPONSE``: the echoed client timestamp and the server clock (uint64 ticks) when it arrived."""

    request_ticks: int
    server_received_ticks: int


@dataclass(frozen=True, slots=True)
class UnrecognizedRequest:
    """``NAT_UNRECOGNIZED_REQUEST``: the server did not know a request (its payload is scratch and is ignored)."""


Message = (
    Connect
    | Discovery
    | ServerInfo
    | Request
    | Response
    | RequestModelDefinitions
    | ModelDefinitions
    | RequestFrameOfData
    | FrameOfData
    | MessageString
    | Disconnect
    | KeepAlive
    | DisconnectByTimeout
    | EchoRequest
    | EchoResponse
    | UnrecognizedRequest
)
