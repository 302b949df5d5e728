"""A minimal XDF 1.0 writer for the tests, chunk by chunk as LabRecorder writes them.

The format (https://github.com/sccn/xdf/wiki/Specifications): the magic ``XDF:``, then chunks of
``[length: varlen int][tag: uint16][content]`` with the length counting tag and content. Tags:
1 FileHeader (XML), 2 StreamHeader (stream id uint32 + XML), 3 Samples (stream id, varlen count,
per sample a timestamp flag byte (8 + float64, or 0 = deduced) and the values), 4 ClockOffset
(stream id, collection time float64, offset float64), 5 Boundary (16 bytes), 6 StreamFooter.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

_BOUNDARY = bytes.fromhex("43a5461dd7ab4cfea4190b2b1045b36b")  # LabRecorder's boundary uuid
_FORMATS = {"float32": "<f4", "double64": "<f8", "int32": "<i4", "int16": "<i2"}


@dataclass
class Stream:
    """One stream to write: samples (n, C), their (unsynchronized) timestamps, channel metadata."""

    name: str
    type: str
    channels: Sequence[Mapping[str, str]]
    samples: np.ndarray
    times_s: np.ndarray
    rate_hz: float = 0.0
    channel_format: str = "float32"
    channel_count: int | None = None
    #: (collection time, offset) pairs: the receiver's clock = the sender's + offset.
    clock_offsets: Sequence[tuple[float, float]] = field(default_factory=list)
    #: The StreamHeader XML as given (LabRecorder writes the inlet's ``info().as_xml()``); None: made here.
    header_xml: str | None = None


def _varlen(number: int) -> bytes:
    if number < 256:
        return bytes([1, number])
    if number < 2**32:
        return bytes([4]) + struct.pack("<I", number)
    return bytes([8]) + struct.pack("<Q", number)


def _chunk(tag: int, content: bytes) -> bytes:
    return _varlen(len(content) + 2) + struct.pack("<H", tag) + content


def _header_xml(stream: Stream) -> str:
    count = stream.channel_count if stream.channel_count is not None else stream.samples.shape[1]
    channels = "".join("<channel>" + "".join(f"<{k}>{escape(v)}</{k}>" for k, v in c.items()) + "</channel>"
                       for c in stream.channels)
    return (f'<?xml version="1.0"?><info><name>{escape(stream.name)}</name><type>{escape(stream.type)}</type>'
            f"<channel_count>{count}</channel_count><nominal_srate>{stream.rate_hz}</nominal_srate>"
            f"<channel_format>{stream.channel_format}</channel_format><source_id>{escape(stream.name)}-1</source_id>"
            f"<version>1.1</version><created_at>1000.0</created_at><uid>0</uid><hostname>lab</hostname>"
            f"<desc><channels>{channels}</channels><acquisition><manufacturer>test</manufacturer></acquisition>"
            f"</desc></info>")


def write_xdf(path: Path, streams: Sequence[Stream], *, chunk_samples: int = 50) -> Path:
    """Write ``streams`` to ``path`` as LabRecorder does: headers, interleaved sample chunks, offsets, footers."""
    out = bytearray(b"XDF:")
    out += _chunk(1, b'<?xml version="1.0"?><info><version>1.0</version>'
                     b"<datetime>2026-12-18T04:00:00+0000</datetime></info>")
    for number, stream in enumerate(streams, start=1):
        header = stream.header_xml if stream.header_xml is not None else _header_xml(stream)
        out += _chunk(2, struct.pack("<I", number) + header.encode())
    for number, stream in enumerate(streams, start=1):
        text = stream.channel_format == "string"
        values = np.asarray(stream.samples, dtype=object if text else np.dtype(_FORMATS[stream.channel_format]))
        for start in range(0, values.shape[0], chunk_samples):
            body = bytearray(struct.pack("<I", number))
            part = values[start:start + chunk_samples]
            body += _varlen(part.shape[0])
            for stamp, row in zip(stream.times_s[start:start + chunk_samples], part, strict=True):
                body += b"\x08" + struct.pack("<d", float(stamp))
                body += b"".join(_varlen(len(v.encode())) + v.encode() for v in row) if text else row.tobytes()
            out += _chunk(3, bytes(body))
        out += _chunk(5, _BOUNDARY)
        for collected, offset in stream.clock_offsets:
            out += _chunk(4, struct.pack("<Idd", number, collected, offset))
    for number, stream in enumerate(streams, start=1):
        footer = (f'<?xml version="1.0"?><info><first_timestamp>{stream.times_s[0] if len(stream.times_s) else 0}'
                  f"</first_timestamp><last_timestamp>{stream.times_s[-1] if len(stream.times_s) else 0}"
                  f"</last_timestamp><sample_count>{len(stream.times_s)}</sample_count></info>")
        out += _chunk(6, struct.pack("<I", number) + footer.encode())
    path.write_bytes(bytes(out))
    return path
