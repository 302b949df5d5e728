"""``decode`` and ``encode``: one NatNet packet to one message and back, plus bitstream negotiation.

A packet is a 4-byte header (uint16 message id, uint16 payload byte count) and the payload. Only
:class:`FrameOfData` and :class:`ModelDefinitions` depend on the protocol version; the
command-channel messages are the same in NatNet 3.0 to 4.x.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from hara.capture.natnet._wire import (
    HEADER,
    TWO_U64,
    U64,
    NatNetDecodeError,
    NatNetEncodeError,
    Reader,
    cstring,
    fixed_string,
    pack,
    version_bytes,
)
from hara.capture.natnet.description_codec import decode_model_definitions, encode_model_definitions
from hara.capture.natnet.descriptions import ModelDefinitions
from hara.capture.natnet.frame_codec import decode_frame, encode_frame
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
    MessageString,
    Request,
    RequestFrameOfData,
    RequestModelDefinitions,
    Response,
    ServerInfo,
    UnrecognizedRequest,
    Version4,
)
from hara.capture.natnet.version import MessageId, NatNetVersion, as_natnet_version
from hara.errors import HaraInputError

MAX_PAYLOAD_BYTES = 0xFFFF
_NAME_BYTES = 256
_SENDER = struct.Struct("<256s4B4B")  # sSender: name, app version, NatNet version
_OPTIONS = struct.Struct("<B4B")  # sConnectionOptions: bool subscribedDataOnly, uint8 BitstreamVersion[4]
_SERVER_TAIL = struct.Struct("<QHB4B")  # clock frequency, data port, is multicast, group address

# -- decoding the command-channel messages ---------------------------------------------------------


def _sender(buf: bytes, pos: int) -> tuple[str, Version4, Version4]:
    """sSender: a NUL-padded 256-byte name (Motive leaves scratch after the NUL) and two 4-byte versions."""
    raw_name, *versions = _SENDER.unpack_from(buf, pos)
    name = raw_name.split(b"\0", 1)[0].decode("utf-8", "surrogateescape")
    return (
        name,
        (versions[0], versions[1], versions[2], versions[3]),
        (versions[4], versions[5], versions[6], versions[7]),
    )


def _connect_fields(r: Reader) -> tuple[str, Version4, Version4, Version4 | None, bool]:
    """The fields of :class:`Connect` (and :class:`Discovery`): the sender, then the 4.x connection options."""
    size = r.end - r.pos
    if size != _SENDER.size and size < _SENDER.size + _OPTIONS.size:
        raise r.fail(f"has {size} payload bytes; it takes {_SENDER.size} (3.x) or {_SENDER.size + _OPTIONS.size} (4.x)")
    name, app_version, natnet_version = _sender(r.buf, r.pos)
    if size == _SENDER.size:
        return name, app_version, natnet_version, None, False
    options = r.pos + _SENDER.size
    subscribed, *bitstream = _OPTIONS.unpack_from(r.buf, options)
    # The official Python sample pads its connect packet with NULs; anything else is garbage.
    if r.buf[options + _OPTIONS.size : r.end].strip(b"\0"):
        raise r.fail(f"has unexpected bytes after its connection options at offset {options + _OPTIONS.size}")
    return name, app_version, natnet_version, (bitstream[0], bitstream[1], bitstream[2], bitstream[3]), bool(subscribed)


def _connect(r: Reader, version: NatNetVersion) -> Connect:
    name, app_version, natnet_version, bitstream, subscribed = _connect_fields(r)
    return Connect(
        name,
        app_version=app_version,
        natnet_version=natnet_version,
        bitstream_version=bitstream,
        subscribed_data_only=subscribed,
    )


def _discovery(r: Reader, version: NatNetVersion) -> Discovery:
    name, app_version, natnet_version, bitstream, subscribed = _connect_fields(r)
    return Discovery(
        name,
        app_version=app_version,
        natnet_version=natnet_version,
        bitstream_version=bitstream,
        subscribed_data_only=subscribed,
    )


def _server_info(r: Reader, version: NatNetVersion) -> ServerInfo:
    expected = _SENDER.size + _SERVER_TAIL.size
    if r.end - r.pos != expected:
        raise r.fail(f"has {r.end - r.pos} payload bytes; the NatNet 3.0+ server info takes {expected}")
    name, app_version, natnet_version = _sender(r.buf, r.pos)
    frequency, port, multicast, a, b, c, d = _SERVER_TAIL.unpack_from(r.buf, r.pos + _SENDER.size)
    return ServerInfo(
        name,
        app_version=app_version,
        natnet_version=natnet_version,
        clock_frequency_hz=frequency,
        data_port=port,
        is_multicast=bool(multicast),
        multicast_group=(a, b, c, d),
    )


def _text(r: Reader) -> str:
    text = r.cstring("its text")
    if r.buf[r.pos : r.end].strip(b"\0"):
        raise r.fail(f"has unexpected bytes after its text at offset {r.pos}")
    return text


def _request(r: Reader, version: NatNetVersion) -> Request:
    return Request(_text(r))


def _message_string(r: Reader, version: NatNetVersion) -> MessageString:
    return MessageString(_text(r))


def _response(r: Reader, version: NatNetVersion) -> Response:
    return Response(r.buf[r.pos : r.end])


def _echo_request(r: Reader, version: NatNetVersion) -> EchoRequest:
    if r.end - r.pos != U64.size:
        raise r.fail(f"has {r.end - r.pos} payload bytes; it takes {U64.size}")
    return EchoRequest(*r.unpack(U64, "the request timestamp"))


def _echo_response(r: Reader, version: NatNetVersion) -> EchoResponse:
    if r.end - r.pos != TWO_U64.size:
        raise r.fail(f"has {r.end - r.pos} payload bytes; it takes {TWO_U64.size}")
    return EchoResponse(*r.unpack(TWO_U64, "the timestamps"))


def _empty(kind: Callable[[], Message]) -> Callable[[Reader, NatNetVersion], Message]:
    def decode_empty(r: Reader, version: NatNetVersion) -> Message:
        if r.end != r.pos:
            raise r.fail(f"has {r.end - r.pos} payload bytes; it carries none")
        return kind()

    return decode_empty


def _unrecognized(r: Reader, version: NatNetVersion) -> UnrecognizedRequest:
    return UnrecognizedRequest()  # Motive fills the payload with whatever its send buffer held


_DECODERS: dict[int, tuple[str, Callable[[Reader, NatNetVersion], Message]]] = {
    MessageId.CONNECT: ("connect", _connect),
    MessageId.SERVER_INFO: ("server-info", _server_info),
    MessageId.REQUEST: ("request", _request),
    MessageId.RESPONSE: ("response", _response),
    MessageId.REQUEST_MODEL_DEFINITIONS: ("request-model-definitions", _empty(RequestModelDefinitions)),
    MessageId.MODEL_DEFINITIONS: ("model-definitions", decode_model_definitions),
    MessageId.REQUEST_FRAME_OF_DATA: ("request-frame-of-data", _empty(RequestFrameOfData)),
    MessageId.FRAME_OF_DATA: ("frame-of-data", decode_frame),
    MessageId.MESSAGE_STRING: ("message-string", _message_string),
    MessageId.DISCONNECT: ("disconnect", _empty(Disconnect)),
    MessageId.KEEP_ALIVE: ("keep-alive", _empty(KeepAlive)),
    MessageId.DISCONNECT_BY_TIMEOUT: ("disconnect-by-timeout", _empty(DisconnectByTimeout)),
    MessageId.ECHO_REQUEST: ("echo-request", _echo_request),
    MessageId.ECHO_RESPONSE: ("echo-response", _echo_response),
    MessageId.DISCOVERY: ("discovery", _discovery),
    MessageId.UNRECOGNIZED_REQUEST: ("unrecognized-request", _unrecognized),
}


def decode(packet: bytes | bytearray | memoryview, version: tuple[int, ...] | NatNetVersion) -> Message:
    """The message in one NatNet packet (one UDP datagram).

    Parameters
    ----------
    packet : bytes-like
        The whole datagram: the 4-byte header and its payload. NUL bytes after the payload the
        header announces are tolerated (the official Python sample appends one to empty payloads).
    version : (major, minor) or NatNetVersion
        The protocol version the server streams (``ServerInfo.natnet_version``, or the version the
        bitstream negotiation settled on). Only frames and model definitions depend on it.

    Returns
    -------
    Message
        One of the dataclasses of :mod:`hara.capture.natnet`.

    Raises
    ------
    NatNetDecodeError
        A truncated packet, a count or byte count that reaches past the end, an unknown message
        id or description type (before 4.1), or unexpected bytes after the message.
    HaraInputError
        ``version`` is not NatNet 3.0 to 4.x.
    """
    checked = as_natnet_version(version)
    buf = packet if type(packet) is bytes else bytes(packet)
    if len(buf) < HEADER.size:
        raise NatNetDecodeError(f"A NatNet packet starts with a 4-byte header. Got {len(buf)} bytes instead.")
    message_id, size = HEADER.unpack_from(buf, 0)
    entry = _DECODERS.get(message_id)
    if entry is None:
        raise NatNetDecodeError(f"NatNet packet has the unknown message id {message_id}.")
    name, decoder = entry
    end = HEADER.size + size
    if end > len(buf):
        raise NatNetDecodeError(
            f"NatNet {name} packet is truncated: its header announces {size} payload bytes, {len(buf) - 4} arrived."
        )
    if end < len(buf) and buf[end:].strip(b"\0"):
        raise NatNetDecodeError(f"NatNet {name} packet has {len(buf) - end} unexpected bytes after its payload.")
    try:
        return decoder(Reader(buf, HEADER.size, end, name), checked)
    except NatNetDecodeError:
        raise
    except (struct.error, ValueError, IndexError, OverflowError, TypeError) as error:
        # Every read is bounds-checked first; this turns an overlooked case into the documented error.
        raise NatNetDecodeError(f"NatNet {name} packet is malformed (decoder safety net: {error}).") from error


# -- encoding --------------------------------------------------------------------------------------


def _sender_bytes(app_name: str, app_version: tuple[int, ...], natnet_version: tuple[int, ...]) -> bytes:
    return (
        fixed_string(app_name, _NAME_BYTES, "app_name")
        + version_bytes(app_version, "app_version")
        + version_bytes(natnet_version, "natnet_version")
    )


def _connect_bytes(message: Connect) -> bytes:
    payload = _sender_bytes(message.app_name, message.app_version, message.natnet_version)
    if message.bitstream_version is not None:
        payload += bytes([bool(message.subscribed_data_only)]) + version_bytes(
            message.bitstream_version, "bitstream_version"
        )
    return payload


def _payload(message: Message, version: NatNetVersion) -> tuple[MessageId, bytes]:
    if isinstance(message, FrameOfData):
        return MessageId.FRAME_OF_DATA, encode_frame(message, version)
    if isinstance(message, ModelDefinitions):
        return MessageId.MODEL_DEFINITIONS, encode_model_definitions(message, version)
    if isinstance(message, Discovery):
        return MessageId.DISCOVERY, _connect_bytes(message)
    if isinstance(message, Connect):
        return MessageId.CONNECT, _connect_bytes(message)
    if isinstance(message, ServerInfo):
        tail = pack(
            _SERVER_TAIL,
            (message.clock_frequency_hz, message.data_port, bool(message.is_multicast), *message.multicast_group),
            "server connection info",
        )
        return MessageId.SERVER_INFO, _sender_bytes(
            message.app_name, message.app_version, message.natnet_version
        ) + tail
    if isinstance(message, Request):
        return MessageId.REQUEST, cstring(message.command, "request command")
    if isinstance(message, MessageString):
        return MessageId.MESSAGE_STRING, cstring(message.text, "message text")
    if isinstance(message, Response):
        return MessageId.RESPONSE, bytes(message.payload)
    if isinstance(message, EchoRequest):
        return MessageId.ECHO_REQUEST, pack(U64, (message.request_ticks,), "echo request timestamp")
    if isinstance(message, EchoResponse):
        return MessageId.ECHO_RESPONSE, pack(
            TWO_U64, (message.request_ticks, message.server_received_ticks), "echo response timestamps"
        )
    empty = _EMPTY_IDS.get(type(message))
    if empty is None:
        raise NatNetEncodeError(f"encode takes a NatNet message dataclass. Got a {type(message).__name__} instead.")
    return empty, b""


_EMPTY_IDS: dict[type, MessageId] = {
    RequestModelDefinitions: MessageId.REQUEST_MODEL_DEFINITIONS,
    RequestFrameOfData: MessageId.REQUEST_FRAME_OF_DATA,
    Disconnect: MessageId.DISCONNECT,
    KeepAlive: MessageId.KEEP_ALIVE,
    DisconnectByTimeout: MessageId.DISCONNECT_BY_TIMEOUT,
    UnrecognizedRequest: MessageId.UNRECOGNIZED_REQUEST,
}


def encode(message: Message, version: tuple[int, ...] | NatNetVersion) -> bytes:
    """The NatNet packet (header and payload) of ``message`` for protocol ``version``.

    Parts of a frame or of model definitions that ``version`` cannot carry (assets and precision
    timestamps before 4.1, rigid-body marker names before 4.0, orientation offsets before 4.2) are
    left out, as Motive leaves them out when it streams an older bitstream.

    Raises
    ------
    NatNetEncodeError
        A value that does not fit its field, a name with a NUL byte or longer than 255 bytes, or a
        payload over 65535 bytes.
    HaraInputError
        ``version`` is not NatNet 3.0 to 4.x.
    """
    message_id, payload = _payload(message, as_natnet_version(version))
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise NatNetEncodeError(
            f"A NatNet packet carries at most {MAX_PAYLOAD_BYTES} payload bytes. This {type(message).__name__} needs "
            f"{len(payload)}."
        )
    return HEADER.pack(message_id, len(payload)) + payload


# -- bitstream negotiation (NatNet 4.0+ servers, unicast) ------------------------------------------


def bitstream_request(version: tuple[int, ...] | NatNetVersion | None = None) -> Request:
    """The request that asks a 4.x server which bitstream it streams (``None``) or to switch to ``version``."""
    if version is None:
        return Request("Bitstream")
    checked = as_natnet_version(version)
    return Request(f"Bitstream,{checked.major}.{checked.minor}")


def parse_bitstream_response(response: Response) -> NatNetVersion | None:
    """The version in a ``"Bitstream,4.1.0.0"`` response, or ``None`` when the response is not one."""
    head, _, tail = response.text.partition(",")
    if head.strip() != "Bitstream" or not tail:
        return None
    try:
        return NatNetVersion.parse(tail)
    except HaraInputError:
        return None
