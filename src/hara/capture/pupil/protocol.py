"""Pupil Capture's network messages as pure functions: gaze datums in, frames out, and back.

Pupil Capture's IPC backbone carries multipart ZeroMQ messages: frame 0 is the topic (UTF-8),
frame 1 a msgpack map (the datum, whose ``topic`` repeats frame 0), and optional further frames
of raw data (images), which this module ignores. Pupil Remote (a REQ/REP socket, port 50020 by
default) answers one-frame string commands; see :mod:`hara.capture.pupil.server`.

A 3D gaze datum (Pupil Capture 2.x / 3.x, ``gaze_mapping/gazer_3d``), all in the world camera's
frame of the headset (x right, y down, z forward), millimetres, on Pupil's clock (seconds):

``gaze.3d.01.`` (binocular)
    ``topic``, ``timestamp``, ``confidence``, ``norm_pos`` [x, y] (image, origin bottom-left),
    ``gaze_point_3d`` [x, y, z], ``eye_centers_3d`` {"0": [x, y, z], "1": [...]},
    ``gaze_normals_3d`` {"0": [...], "1": [...]}, ``base_data`` [pupil datum of eye 0, of eye 1].
``gaze.3d.0.`` / ``gaze.3d.1.`` (monocular, eye 0 or eye 1)
    The same with ``eye_center_3d`` and ``gaze_normal_3d`` (one vector each) instead of the maps.

Older versions key the binocular maps by the integers 0 and 1 (hence ``strict_map_key=False``);
both are read, and strings are written. A pupil datum in ``base_data`` is a map with at least
``id`` (the eye), ``timestamp`` and ``confidence``; ``base_data`` may be absent.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import msgpack

from hara.errors import HaraInputError

#: Pupil Remote's default port.
DEFAULT_REMOTE_PORT = 50020
#: Topic prefix of all 3D gaze datums.
GAZE_3D_PREFIX = "gaze.3d."
#: The 3D gaze topics: binocular, eye 0, eye 1.
BINOCULAR_TOPIC, EYE0_TOPIC, EYE1_TOPIC = "gaze.3d.01.", "gaze.3d.0.", "gaze.3d.1."
_EYES_OF_TOPIC = {BINOCULAR_TOPIC: (0, 1), EYE0_TOPIC: (0,), EYE1_TOPIC: (1,)}
#: What the stand-in writes as a pupil datum's detector method.
PUPIL_METHOD = "pye3d 0.3.0 real-time"

Vector3 = tuple[float, float, float]


class PupilDecodeError(HaraInputError):
    """A Pupil message that is malformed: wrong frame count, bad msgpack, or missing, odd or wrongly typed fields."""


@dataclass(frozen=True)
class BaseDatum:
    """The pupil datum a gaze datum was mapped from (its ``base_data`` entry), as far as hara reads it.

    Attributes
    ----------
    eye_id : int
        0 or 1.
    timestamp_s : float
        Pupil's clock, seconds.
    confidence : float
        0..1.
    """

    eye_id: int
    timestamp_s: float
    confidence: float


@dataclass(frozen=True)
class GazeDatum:
    """One 3D gaze datum as Pupil Capture publishes it.

    Attributes
    ----------
    topic : str
        ``gaze.3d.01.``, ``gaze.3d.0.`` or ``gaze.3d.1.``.
    timestamp_s : float
        Pupil's clock, seconds.
    confidence : float
        0..1.
    norm_pos : tuple of 2 float
        Gaze in the world camera image, normalized, origin bottom-left.
    gaze_point_3d_mm : tuple of 3 float
        Where the gaze rays meet (binocular) or a point along the ray, camera frame, mm.
    eye_centers_3d_mm : tuple of (tuple of 3 float or None), length 2
        Centres of eye 0 and eye 1, camera frame, mm; None for an eye the datum does not use.
    gaze_normals_3d : tuple of (tuple of 3 float or None), length 2
        Unit gaze directions of eye 0 and eye 1, camera frame; None likewise.
    base_data : tuple of BaseDatum
    host_time_s : float or None
        ``timestamp_s`` on the host's clock (set by :class:`~hara.capture.pupil.PupilClient`);
        None when not yet known.
    """

    topic: str
    timestamp_s: float
    confidence: float
    norm_pos: tuple[float, float]
    gaze_point_3d_mm: Vector3
    eye_centers_3d_mm: tuple[Vector3 | None, Vector3 | None]
    gaze_normals_3d: tuple[Vector3 | None, Vector3 | None]
    base_data: tuple[BaseDatum, ...] = ()
    host_time_s: float | None = None

    @property
    def eyes(self) -> tuple[int, ...]:
        """The eyes the datum uses: (0, 1), (0,) or (1,)."""
        return _EYES_OF_TOPIC[self.topic]


def topic_for_eyes(eyes: Sequence[int]) -> str:
    """The 3D gaze topic of a datum that uses ``eyes`` ((0, 1), (0,) or (1,)).

    Raises
    ------
    ValueError
        For any other set of eyes.
    """
    for topic, used in _EYES_OF_TOPIC.items():
        if tuple(sorted(eyes)) == used:
            return topic
    raise ValueError(f"A 3D gaze datum uses eye 0, eye 1 or both. Got {tuple(eyes)} instead.")


def gaze_payload(datum: GazeDatum) -> dict[str, Any]:
    """The msgpack map of a datum, as Pupil Capture writes it (binocular maps keyed "0" and "1")."""
    payload: dict[str, Any] = {
        "topic": datum.topic,
        "timestamp": float(datum.timestamp_s),
        "confidence": float(datum.confidence),
        "norm_pos": [float(v) for v in datum.norm_pos],
        "gaze_point_3d": [float(v) for v in datum.gaze_point_3d_mm],
    }
    if datum.topic == BINOCULAR_TOPIC:
        payload["eye_centers_3d"] = {str(eye): _floats(datum.eye_centers_3d_mm[eye]) for eye in (0, 1)}
        payload["gaze_normals_3d"] = {str(eye): _floats(datum.gaze_normals_3d[eye]) for eye in (0, 1)}
    else:
        eye = datum.eyes[0]
        payload["eye_center_3d"] = _floats(datum.eye_centers_3d_mm[eye])
        payload["gaze_normal_3d"] = _floats(datum.gaze_normals_3d[eye])
    payload["base_data"] = [
        {"topic": f"pupil.{base.eye_id}.3d", "id": base.eye_id, "timestamp": float(base.timestamp_s),
         "confidence": float(base.confidence), "method": PUPIL_METHOD, "norm_pos": [0.5, 0.5]}
        for base in datum.base_data
    ]
    return payload


def _floats(vector: Vector3 | None) -> list[float]:
    if vector is None:  # the encoder is given datums that use the eyes their topic names
        raise ValueError("A gaze datum lacks the 3D data of an eye its topic names.")
    return [float(v) for v in vector]


def encode_gaze(datum: GazeDatum) -> list[bytes]:
    """The multipart message of a gaze datum: [topic (UTF-8), msgpack payload].

    Raises
    ------
    ValueError
        When the datum lacks the eye centre or normal of an eye its topic names.
    """
    return [datum.topic.encode("utf-8"), msgpack.packb(gaze_payload(datum), use_bin_type=True)]


def decode_payload(payload: bytes) -> Any:
    """The msgpack object of a payload frame (maps with any hashable keys, strings as ``str``).

    Raises
    ------
    PupilDecodeError
        For bytes that are not exactly one msgpack object.
    """
    try:
        return msgpack.unpackb(payload, raw=False, strict_map_key=False)
    # msgpack raises a zoo of types for bad input (ValueError and its ExtraData/FormatError/StackError,
    # TypeError for unhashable keys, UnicodeDecodeError); every one means "not a Pupil payload".
    except Exception as error:
        raise PupilDecodeError(f"A Pupil message's payload is not msgpack: {type(error).__name__}: {error}") from error


def decode_message(frames: Sequence[bytes], *, host_offset_s: float | None = None) -> GazeDatum | None:
    """Decode one multipart message of Pupil's IPC backbone.

    Parameters
    ----------
    frames : sequence of bytes
        [topic, msgpack payload, optional raw-data frames...].
    host_offset_s : float, optional
        When given, the datum's ``host_time_s`` is its timestamp plus this (Pupil's clock to the host's).

    Returns
    -------
    GazeDatum or None
        The datum for a 3D gaze topic; None for a well-formed message of any other topic
        (2D gaze, pupil data, notifications), whose payload is not read.

    Raises
    ------
    PupilDecodeError
        Fewer than 2 frames, a topic that is not UTF-8, a payload that is not a msgpack map,
        or a 3D gaze datum with a missing, odd or wrongly typed field.
    """
    if len(frames) < 2:
        raise PupilDecodeError(f"A Pupil message has a topic frame and a payload frame; got {len(frames)} frame(s).")
    try:
        topic = bytes(frames[0]).decode("utf-8")
    except UnicodeDecodeError:
        raise PupilDecodeError(f"A Pupil message's topic is not UTF-8: {bytes(frames[0])[:40]!r}.") from None
    if not topic.startswith(GAZE_3D_PREFIX):
        return None
    if topic not in _EYES_OF_TOPIC:
        raise PupilDecodeError(f"Unknown 3D gaze topic {topic!r}; expected one of {', '.join(_EYES_OF_TOPIC)}.")
    payload = decode_payload(bytes(frames[1]))
    if not isinstance(payload, Mapping):
        raise PupilDecodeError(f"The payload of {topic!r} must be a msgpack map. Got {type(payload).__name__} instead.")
    datum = _well_formed_gaze_datum(topic, payload, host_offset_s)
    if datum is not None:
        return datum
    datum = _gaze_datum(topic, payload)  # says what is wrong, or reads what the fast way does not (ints, int keys)
    if host_offset_s is None:
        return datum
    return dataclasses.replace(datum, host_time_s=datum.timestamp_s + host_offset_s)


def _finite_floats(value: Any, size: int) -> bool:
    """Whether ``value`` is a list of ``size`` finite floats, as msgpack hands out what Pupil Capture writes."""
    if type(value) is not list or len(value) != size:
        return False
    for item in value:
        if type(item) is not float or item - item != 0.0:  # NaN and infinities give NaN
            return False
    return True


def _finite_vector3(value: Any) -> Vector3 | None:
    """``value`` as a vector when it is a list of 3 finite floats; None otherwise."""
    return (value[0], value[1], value[2]) if _finite_floats(value, 3) else None


def _well_formed_gaze_datum(topic: str, payload: Mapping[Any, Any], host_offset_s: float | None) -> GazeDatum | None:
    """The datum of a payload exactly as Pupil Capture writes it (floats, string eye keys), read the quick way;
    None for anything else, which :func:`_gaze_datum` then reads or refuses with the reason.

    A live stream is 200 datums a second: this checks the same things with a few type tests
    instead of a call per field.
    """
    get = payload.get
    timestamp, confidence = get("timestamp"), get("confidence")
    if (get("topic") != topic or type(timestamp) is not float or type(confidence) is not float
            or timestamp - timestamp != 0.0 or not 0.0 <= confidence <= 1.0):
        return None
    norm_pos: Any = get("norm_pos")
    point = _finite_vector3(get("gaze_point_3d"))
    if point is None or not _finite_floats(norm_pos, 2):
        return None
    centers: list[Vector3 | None] = [None, None]
    normals: list[Vector3 | None] = [None, None]
    if topic == BINOCULAR_TOPIC:
        center_map, normal_map = get("eye_centers_3d"), get("gaze_normals_3d")
        if type(center_map) is not dict or type(normal_map) is not dict:
            return None
        for eye, key in ((0, "0"), (1, "1")):
            centers[eye], normals[eye] = _finite_vector3(center_map.get(key)), _finite_vector3(normal_map.get(key))
            if centers[eye] is None or normals[eye] is None:
                return None
    else:
        eye = 0 if topic == EYE0_TOPIC else 1
        centers[eye], normals[eye] = _finite_vector3(get("eye_center_3d")), _finite_vector3(get("gaze_normal_3d"))
        if centers[eye] is None or normals[eye] is None:
            return None
    base = get("base_data")
    bases: list[BaseDatum] = []
    if base is not None:
        if type(base) is not list:
            return None
        for entry in base:
            if type(entry) is not dict:
                return None
            eye_id, stamp, share = entry.get("id"), entry.get("timestamp"), entry.get("confidence")
            if (type(eye_id) is not int or eye_id not in (0, 1) or type(stamp) is not float or stamp - stamp != 0.0
                    or type(share) is not float or share - share != 0.0):
                return None
            bases.append(BaseDatum(eye_id, stamp, share))
    return GazeDatum(topic, timestamp, confidence, (norm_pos[0], norm_pos[1]), point,
                     (centers[0], centers[1]), (normals[0], normals[1]), tuple(bases),
                     None if host_offset_s is None else timestamp + host_offset_s)


def _gaze_datum(topic: str, payload: Mapping[Any, Any]) -> GazeDatum:
    if payload.get("topic") != topic:
        raise PupilDecodeError(f"The payload's topic {payload.get('topic')!r} differs from the frame's {topic!r}.")
    eyes = _EYES_OF_TOPIC[topic]
    centers: list[Vector3 | None] = [None, None]
    normals: list[Vector3 | None] = [None, None]
    if topic == BINOCULAR_TOPIC:
        center_map = _field(payload, "eye_centers_3d", topic)
        normal_map = _field(payload, "gaze_normals_3d", topic)
        for eye in eyes:
            centers[eye] = _vector3(_eye_entry(center_map, eye, "eye_centers_3d", topic), "eye_centers_3d", topic)
            normals[eye] = _vector3(_eye_entry(normal_map, eye, "gaze_normals_3d", topic), "gaze_normals_3d", topic)
    else:
        eye = eyes[0]
        centers[eye] = _vector3(_field(payload, "eye_center_3d", topic), "eye_center_3d", topic)
        normals[eye] = _vector3(_field(payload, "gaze_normal_3d", topic), "gaze_normal_3d", topic)
    confidence = _number(_field(payload, "confidence", topic), "confidence", topic)
    if not 0.0 <= confidence <= 1.0:
        raise PupilDecodeError(f"The confidence of {topic!r} must lie in 0..1. Got {confidence} instead.")
    norm_pos = _vector(_field(payload, "norm_pos", topic), 2, "norm_pos", topic)
    return GazeDatum(
        topic=topic,
        timestamp_s=_number(_field(payload, "timestamp", topic), "timestamp", topic),
        confidence=confidence,
        norm_pos=(norm_pos[0], norm_pos[1]),
        gaze_point_3d_mm=_vector3(_field(payload, "gaze_point_3d", topic), "gaze_point_3d", topic),
        eye_centers_3d_mm=(centers[0], centers[1]),
        gaze_normals_3d=(normals[0], normals[1]),
        base_data=_base_data(payload.get("base_data"), topic),
    )


def _field(payload: Mapping[Any, Any], name: str, topic: str) -> Any:
    if name not in payload:
        raise PupilDecodeError(f"A {topic!r} datum lacks the field {name!r}.")
    return payload[name]


def _eye_entry(value: Any, eye: int, name: str, topic: str) -> Any:
    if not isinstance(value, Mapping):
        raise PupilDecodeError(f"The {name!r} of {topic!r} must map eye ids to vectors. Got {type(value).__name__}.")
    for key in (str(eye), eye):  # "0" since Pupil 2.0, 0 before
        if key in value:
            return value[key]
    raise PupilDecodeError(f"The {name!r} of {topic!r} lacks eye {eye}.")


def _number(value: Any, name: str, topic: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PupilDecodeError(f"The {name!r} of {topic!r} must be a number. Got {type(value).__name__} instead.")
    number = float(value)
    if not math.isfinite(number):
        raise PupilDecodeError(f"The {name!r} of {topic!r} must be a finite number. Got {number} instead.")
    return number


def _vector(value: Any, size: int, name: str, topic: str) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != size:
        raise PupilDecodeError(f"The {name!r} of {topic!r} must be {size} numbers. Got {_short(value)} instead.")
    return tuple(_number(v, name, topic) for v in value)


def _vector3(value: Any, name: str, topic: str) -> Vector3:
    x, y, z = _vector(value, 3, name, topic)
    return (x, y, z)


def _base_data(value: Any, topic: str) -> tuple[BaseDatum, ...]:
    if value is None:
        return ()
    if not isinstance(value, list | tuple):
        raise PupilDecodeError(f"The 'base_data' of {topic!r} must be a list of pupil datums. Got {_short(value)}.")
    out = []
    for entry in value:
        if not isinstance(entry, Mapping):
            raise PupilDecodeError(f"A 'base_data' entry of {topic!r} must be a map. Got {_short(entry)} instead.")
        eye = _field(entry, "id", f"{topic} base_data")
        if isinstance(eye, bool) or not isinstance(eye, int) or eye not in (0, 1):
            raise PupilDecodeError(f"A 'base_data' entry of {topic!r} must have the 'id' 0 or 1. Got {_short(eye)}.")
        out.append(BaseDatum(
            eye_id=int(eye),
            timestamp_s=_number(_field(entry, "timestamp", f"{topic} base_data"), "base_data timestamp", topic),
            confidence=_number(_field(entry, "confidence", f"{topic} base_data"), "base_data confidence", topic),
        ))
    return tuple(out)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# --------------------------------------------------------------------------------------
# Pupil Remote replies


def parse_port_reply(reply: bytes) -> int:
    """The port of a ``SUB_PORT`` / ``PUB_PORT`` reply (a decimal string).

    Raises
    ------
    PupilDecodeError
        For anything but a port number 1..65535.
    """
    try:
        port = int(reply.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        raise PupilDecodeError(f"Pupil Remote answered {reply[:40]!r} where a port number was expected.") from None
    if not 0 < port < 65536:
        raise PupilDecodeError(f"Pupil Remote answered the port {port}, outside 1..65535.")
    return port


def parse_time_reply(reply: bytes) -> float:
    """Pupil's clock from a ``t`` reply (a float as a string), seconds.

    Raises
    ------
    PupilDecodeError
        For anything but a finite number.
    """
    try:
        value = float(reply.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        raise PupilDecodeError(f"Pupil Remote answered {reply[:40]!r} where its clock was expected.") from None
    if not math.isfinite(value):
        raise PupilDecodeError(f"Pupil Remote answered the clock {value}, not a finite number.")
    return value


__all__ = [
    "BINOCULAR_TOPIC",
    "DEFAULT_REMOTE_PORT",
    "EYE0_TOPIC",
    "EYE1_TOPIC",
    "GAZE_3D_PREFIX",
    "BaseDatum",
    "GazeDatum",
    "PupilDecodeError",
    "decode_message",
    "decode_payload",
    "encode_gaze",
    "gaze_payload",
    "parse_port_reply",
    "parse_time_reply",
    "topic_for_eyes",
]
