"""NatNet protocol versions, the message ids, and which version brought which part of the wire format."""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

from hara.errors import HaraInputError

#: The oldest and newest (major) protocol versions this package decodes and encodes.
OLDEST_SUPPORTED = (3, 0)
NEWEST_SUPPORTED_MAJOR = 4


class MessageId(IntEnum):
    """The uint16 message id that starts every NatNet packet (``NAT_*`` in NatNetTypes.h)."""

    CONNECT = 0
    SERVER_INFO = 1
    REQUEST = 2
    RESPONSE = 3
    REQUEST_MODEL_DEFINITIONS = 4
    MODEL_DEFINITIONS = 5
    REQUEST_FRAME_OF_DATA = 6
    FRAME_OF_DATA = 7
    MESSAGE_STRING = 8
    DISCONNECT = 9
    KEEP_ALIVE = 10
    DISCONNECT_BY_TIMEOUT = 11
    ECHO_REQUEST = 12
    ECHO_RESPONSE = 13
    DISCOVERY = 14
    UNRECOGNIZED_REQUEST = 100


class NatNetVersion(NamedTuple):
    """A NatNet protocol (bitstream) version, ``major.minor.build.revision``.

    It compares like a tuple, so ``version >= (4, 1)`` reads as "4.1 or later". The properties
    name the parts of the wire format that a version added; the codecs ask only these.
    """

    major: int
    minor: int
    build: int = 0
    revision: int = 0

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.build}.{self.revision}"

    @classmethod
    def parse(cls, text: str) -> NatNetVersion:
        """Read ``"4.1"`` or ``"4.1.0.0"`` (2 to 4 dot-separated integers 0-255).

        Raises
        ------
        HaraInputError
            When the text is not such a version.
        """
        parts = text.strip().split(".")
        try:
            numbers = [int(part) for part in parts]
        except ValueError:
            numbers = []
        if not 2 <= len(numbers) <= 4 or any(not 0 <= n <= 255 for n in numbers):
            raise HaraInputError(
                f"A NatNet version must be 2 to 4 integers 0-255 joined by dots. Got {text!r} instead."
            )
        return cls(*numbers)

    @property
    def has_rigid_body_marker_names(self) -> bool:
        """4.0+: a rigid-body description names its markers."""
        return self >= (4, 0)

    @property
    def has_section_byte_counts(self) -> bool:
        """4.1+: every frame section and every model description carries its byte count."""
        return self >= (4, 1)

    @property
    def has_assets(self) -> bool:
        """4.1+: frames carry an asset section (trained markersets)."""
        return self >= (4, 1)

    @property
    def has_precision_timestamp(self) -> bool:
        """4.1+: the frame suffix carries the external (PTP) precision timestamp."""
        return self >= (4, 1)

    @property
    def has_rigid_body_orientation_offset(self) -> bool:
        """4.2+: a rigid-body description carries its orientation offset to the parent."""
        return self >= (4, 2)


_CHECKED: dict[tuple[int, ...], NatNetVersion] = {}


def as_natnet_version(version: tuple[int, ...] | NatNetVersion) -> NatNetVersion:
    """The :class:`NatNetVersion` of ``version`` (``(major, minor)`` or longer), checked once.

    Raises
    ------
    HaraInputError
        When it is not 2 to 4 integers 0-255, or not NatNet 3.0 to 4.x.
    """
    try:
        return _CHECKED[version]
    except (KeyError, TypeError):
        pass
    parts = tuple(version) if isinstance(version, tuple | list) else ()
    if not 2 <= len(parts) <= 4 or any(
        not isinstance(p, int) or isinstance(p, bool) or not 0 <= p <= 255 for p in parts
    ):
        raise HaraInputError(f"A NatNet version must be 2 to 4 integers 0-255, like (4, 1). Got {version!r} instead.")
    checked = NatNetVersion(*parts)
    if checked < OLDEST_SUPPORTED or checked.major > NEWEST_SUPPORTED_MAJOR:
        raise HaraInputError(f"hara speaks NatNet 3.0 to 4.x. Got version {checked} instead.")
    _CHECKED[tuple(version)] = checked
    return checked
