"""Byte-level reading and writing shared by the codecs: the errors, the record layouts and a bounds-checked cursor.

Everything on the wire is little-endian and packed (no alignment padding).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError


class NatNetDecodeError(HaraInputError):
    """A packet that is not a well-formed NatNet message: truncated, inconsistent, unknown or with trailing bytes."""


class NatNetEncodeError(HaraInputError):
    """A message that cannot be written as a NatNet packet: a value out of range, a name with a NUL byte, too large."""


HEADER = struct.Struct("<HH")
U16 = struct.Struct("<H")
I32 = struct.Struct("<i")
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")
F32 = struct.Struct("<f")
TWO_U32 = struct.Struct("<II")
TWO_U64 = struct.Struct("<QQ")
VEC3 = struct.Struct("<3f")
VEC4 = struct.Struct("<4f")

#: One rigid body (or skeleton bone, or asset rigid body) of a frame, NatNet 3.0+: 38 bytes.
RIGID_BODY_RECORD = np.dtype(
    [("id", "<i4"), ("position", "<f4", (3,)), ("orientation", "<f4", (4,)), ("mean_error", "<f4"), ("params", "<u2")]
)
#: One labeled marker (or asset marker) of a frame, NatNet 3.0+: 26 bytes.
MARKER_RECORD = np.dtype(
    [("id", "<i4"), ("position", "<f4", (3,)), ("size", "<f4"), ("params", "<u2"), ("residual", "<f4")]
)
VEC3_RECORD = np.dtype(("<f4", (3,)))
F32_RECORD = np.dtype("<f4")
I32_RECORD = np.dtype("<i4")

# Marker text in names and commands is UTF-8; bytes that are not survive as surrogate escapes, so a
# packet decodes and re-encodes losslessly (NatNetLib itself sends binary bytes in some requests).
TEXT_ERRORS = "surrogateescape"


class Reader:
    """A cursor over ``buf[pos:end]`` whose every read checks the bounds first.

    ``context`` names the message in error messages; offsets in messages count from the packet start.
    """

    __slots__ = ("buf", "pos", "end", "context")

    def __init__(self, buf: bytes, pos: int, end: int, context: str) -> None:
        self.buf = buf
        self.pos = pos
        self.end = end
        self.context = context

    def fail(self, problem: str) -> NatNetDecodeError:
        return NatNetDecodeError(f"NatNet {self.context} packet {problem}.")

    def take(self, size: int, what: str) -> int:
        """Advance over ``size`` bytes and return where they start."""
        pos = self.pos
        if size > self.end - pos:
            raise self.fail(f"is truncated: {what} needs {size} bytes at offset {pos}, {self.end - pos} remain")
        self.pos = pos + size
        return pos

    def unpack(self, layout: struct.Struct, what: str) -> tuple:
        return layout.unpack_from(self.buf, self.take(layout.size, what))

    def u32(self, what: str) -> int:
        value: int = U32.unpack_from(self.buf, self.take(4, what))[0]
        return value

    def i32(self, what: str) -> int:
        value: int = I32.unpack_from(self.buf, self.take(4, what))[0]
        return value

    def count(self, what: str, min_item_size: int) -> int:
        """A uint32 count of items that take at least ``min_item_size`` bytes each, checked against what remains."""
        pos, end = self.pos, self.end
        if end - pos < 4:
            raise self.fail(f"is truncated: the {what} count needs 4 bytes at offset {pos}, {end - pos} remain")
        n: int = U32.unpack_from(self.buf, pos)[0]
        self.pos = pos = pos + 4
        if n * min_item_size > end - pos:
            self.count_overflow(n, what)
        return n

    def cstring(self, what: str) -> str:
        """A NUL-terminated UTF-8 string."""
        pos = self.pos
        nul = self.buf.find(b"\0", pos, self.end)
        if nul < 0:
            raise self.fail(f"is truncated: {what} at offset {pos} has no terminating NUL")
        self.pos = nul + 1
        return self.buf[pos:nul].decode("utf-8", TEXT_ERRORS)

    def records(self, dtype: np.dtype, n: int, what: str) -> NDArray:
        """``n`` fixed-size records as a read-only structured view of the packet (no copy)."""
        return np.frombuffer(self.buf, dtype=dtype, count=n, offset=self.take(n * dtype.itemsize, what))

    def section_head(self, sized: bool, what: str, min_item_size: int) -> tuple[int, int]:
        """A frame section's item count and, 4.1+, where its byte count says it ends (-1 before 4.1).

        The hot path of frame decoding, so it reads both numbers at once and checks them inline.
        """
        pos, end = self.pos, self.end
        if not sized:
            if end - pos < 4:
                raise self.fail(f"is truncated: the {what} count needs 4 bytes at offset {pos}, {end - pos} remain")
            n: int = U32.unpack_from(self.buf, pos)[0]
            self.pos = pos + 4
            if n * min_item_size > end - pos - 4:
                self.count_overflow(n, what)
            return n, -1
        if end - pos < 8:
            raise self.fail(
                f"is truncated: the {what} count and byte count need 8 bytes at offset {pos}, {end - pos} remain"
            )
        n, size = TWO_U32.unpack_from(self.buf, pos)
        pos += 8
        if size > end - pos:
            raise self.fail(
                f"is inconsistent: the {what} byte count says {size} bytes at offset {pos}, only {end - pos} remain"
            )
        if n * min_item_size > size:
            raise self.fail(f"is inconsistent: it counts {n} {what} in a section of {size} bytes at offset {pos}")
        self.pos = pos
        return n, pos + size

    def count_overflow(self, n: int, what: str) -> NoReturn:
        raise self.fail(
            f"is inconsistent: it counts {n} {what} at offset {self.pos - 4}, more than the {self.end - self.pos} "
            "remaining bytes can hold"
        )

    def section_end(self, sized: bool, what: str) -> int:
        """4.1+: read the byte count of ``what`` and return where it must end; -1 when the version has none."""
        if not sized:
            return -1
        size: int = U32.unpack_from(self.buf, self.take(4, f"the {what} byte count"))[0]
        if size > self.end - self.pos:
            raise self.fail(
                f"is inconsistent: the {what} byte count says {size} bytes at offset {self.pos}, "
                f"only {self.end - self.pos} remain"
            )
        return self.pos + size

    def check_section_end(self, expected_end: int, what: str) -> None:
        if expected_end >= 0 and self.pos != expected_end:
            raise self.fail(
                f"is inconsistent: the {what} byte count ends them at offset {expected_end}, "
                f"their contents end at {self.pos}"
            )


# -- writing ---------------------------------------------------------------------------------------


def encode_text(text: str, what: str) -> bytes:
    """UTF-8 bytes of ``text`` (surrogate escapes back to their bytes); no NUL allowed inside."""
    try:
        raw = text.encode("utf-8", TEXT_ERRORS)
    except (UnicodeEncodeError, AttributeError) as error:
        raise NatNetEncodeError(f"The {what} must be text that UTF-8 can encode. Got {text!r} instead.") from error
    if b"\0" in raw:
        raise NatNetEncodeError(f"The {what} must not contain a NUL character. Got {text!r} instead.")
    return raw


def cstring(text: str, what: str) -> bytes:
    return encode_text(text, what) + b"\0"


def fixed_string(text: str, size: int, what: str) -> bytes:
    """``text`` NUL-padded to exactly ``size`` bytes (at least one NUL)."""
    raw = encode_text(text, what)
    if len(raw) >= size:
        raise NatNetEncodeError(f"The {what} must be at most {size - 1} UTF-8 bytes. Got {len(raw)} bytes instead.")
    return raw.ljust(size, b"\0")


def pack(layout: struct.Struct, values: Sequence[object], what: str) -> bytes:
    try:
        return layout.pack(*values)
    except (struct.error, TypeError, OverflowError) as error:
        raise NatNetEncodeError(
            f"The {what} does not fit NatNet's fields ({layout.format}). Got {values!r}."
        ) from error


def version_bytes(version: Sequence[int], what: str) -> bytes:
    """4 unsigned bytes ``major.minor.build.revision``."""
    try:
        values = [int(v) for v in version]
        if len(values) != 4:
            raise ValueError
        return bytes(values)
    except (ValueError, TypeError) as error:
        raise NatNetEncodeError(f"The {what} must be 4 integers 0-255. Got {version!r} instead.") from error
