"""ROS bags (ROS 1 ``.bag``; ROS 2 folders, ``.db3`` and ``.mcap``) through ``rosbags``.

A small YAML file (a *bag map*) says which topics and tf frames are which scene objects and
joints::

    world_frame: world          # the tf parent frame that is hara's world (default: world)
    time: header                # header stamps (default) or log: the bag's receive times
    rate_hz: 120                # frame rate of the session (default: that of the densest track)
    units: m                    # and up: z -- ROS's REP 103 conventions, the defaults
    topics:
      /mocap/cup/pose: cup                       # PoseStamped, PoseWithCovarianceStamped, Pose,
      /mocap/head/pose: {joint: Head}            #   TransformStamped or nav_msgs/Odometry
      /tf: {frames: {bowl_link: bowl, rhand: {joint: RHand}}}   # tf2 messages: child frame -> target
      /lab/tracker:                              # any message whose definition the bag carries
        object: box
        position: body.p        # a field with x, y, z, or a list of three number fields
        orientation: body.q     # a field with x, y, z, w, or a list of four
        stamp: stamp            # optional: a Time field or float seconds
      /natnet/rigid_bodies:                      # an array of rigid bodies per message (NatNet bridges)
        array: bodies           # the field holding the array
        match: name             # the element field the names below are matched on (default: name)
        bodies: {HandRight: {joint: RHand}, Cup: cup, "#2": bowl}   # by that field's value, or "#N": by index
        position: pose.position # per element (default: pose.position, or position)
        orientation: pose.orientation
        valid: tracking_valid   # optional: an element field; false = untracked (that sample is left out)

One topic feeds as many bodies as its ``bodies`` (or tf ``frames``) name. Every track is resampled onto one frame grid (linear positions, slerp rotations, no
interpolation across gaps longer than ``max_gap_s``); a ``/tf_static`` frame holds its pose
for the whole session.
"""

from __future__ import annotations

import math
import struct
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hara.errors import HaraInputError, library_message
from hara.importers.bodies import (
    UNIT_SCALES_M,
    UNIT_WORDS,
    BodyMapping,
    PoseTracks,
    SourceBody,
    Target,
    check_positions,
    convert_up_axis,
    map_bodies,
    normalize_quaternions,
)
from hara.importers.report import Assumption, ImportReport, ImportResult, gap_note
from hara.recording import Recording
from hara.recording_checks import check_span
from hara.resources import check_memory
from hara.scene import Scene
from hara.timing import poses_at_times
from hara.yaml_file import line_of, read_yaml

#: Message types hara reads without being told the fields: (position, orientation, stamp).
KNOWN_TYPES: Mapping[str, tuple[str, str, str | None]] = {
    "geometry_msgs/msg/PoseStamped": ("pose.position", "pose.orientation", "header.stamp"),
    "geometry_msgs/msg/PoseWithCovarianceStamped": ("pose.pose.position", "pose.pose.orientation", "header.stamp"),
    "geometry_msgs/msg/Pose": ("position", "orientation", None),
    "geometry_msgs/msg/TransformStamped": ("transform.translation", "transform.rotation", "header.stamp"),
    "nav_msgs/msg/Odometry": ("pose.pose.position", "pose.pose.orientation", "header.stamp"),
}
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
_MAP_KEYS = ("world_frame", "time", "rate_hz", "units", "up", "max_gap_s", "topics")
_TOPIC_KEYS = ("object", "joint", "position", "orientation", "stamp", "frames", "static")
_ARRAY_KEYS = ("array", "bodies", "match", "position", "orientation", "stamp", "valid", "static")


@dataclass(frozen=True)
class TopicSpec:
    """What one topic of a bag map says.

    Attributes
    ----------
    topic : str
    target : Target or None
        For a pose topic; None for a tf topic.
    frames : Mapping of str to Target
        For a tf topic: child frame -> target.
    position, orientation : str or tuple of str or None
        Field paths; None for a known type.
    stamp : str or None
    static : bool
        The poses hold for the whole session (``/tf_static``).
    line : int
    """

    topic: str
    target: Target | None = None
    frames: Mapping[str, Target] = field(default_factory=dict)
    position: str | tuple[str, ...] | None = None
    orientation: str | tuple[str, ...] | None = None
    stamp: str | None = None
    static: bool = False
    line: int = 0
    frame_lines: Mapping[str, int] = field(default_factory=dict)
    array: str | None = None
    match: str = "name"
    valid: str | None = None


@dataclass(frozen=True)
class BagMap:
    """A bag map file (see the module docstring)."""

    topics: tuple[TopicSpec, ...]
    world_frame: str = "world"
    time: str = "header"
    rate_hz: float | None = None
    units: str = "m"
    up: str = "z"
    max_gap_s: float | None = None
    source: str = "<bag map>"


def _target(value: Any, where: str) -> Target:
    if isinstance(value, str) and value.strip():
        return Target("any", value.strip())
    if isinstance(value, Mapping):
        kinds = [k for k in ("object", "joint") if k in value]
        if len(kinds) == 1 and isinstance(value[kinds[0]], str):
            return Target("object" if kinds[0] == "object" else "joint", value[kinds[0]])
    raise HaraInputError(f"{where}: name the scene object (NAME or {{object: NAME}}) or joint ({{joint: NAME}}). "
                         f"Got {value!r} instead.")


def _fields(value: Any, count: int, where: str) -> str | tuple[str, ...] | None:
    if value is None or (isinstance(value, str) and value.strip()):
        return value
    if isinstance(value, Sequence) and len(value) == count and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise HaraInputError(f"{where}: a field path (a.b.c) or a list of {count} field paths. Got {value!r} instead.")


def load_bag_map(path: str | Path) -> BagMap:
    """Read and check a bag map file.

    Raises
    ------
    HaraInputError
        Naming the file and line of a malformed entry.
    """
    path = Path(path)
    data = read_yaml(path, what="bag map file")
    if not isinstance(data, Mapping) or not isinstance(data.get("topics"), Mapping) or not data["topics"]:
        raise HaraInputError(f"{path}, line {line_of(data, 'topics') or 1}: a bag map needs 'topics' "
                             "(topic -> scene object or joint).")
    for key in data:
        if key not in _MAP_KEYS:
            raise HaraInputError(f"{path}, line {line_of(data, key) or 1}: unknown key {key!r}; allowed keys are "
                                 f"{', '.join(_MAP_KEYS)}.")
    topics: list[TopicSpec] = []
    for topic, value in data["topics"].items():
        line = line_of(data["topics"], topic) or 0
        where = f"{path}, line {line}"
        static = str(topic).rstrip("/").endswith("tf_static")
        if isinstance(value, Mapping) and "array" in value:
            topics.append(_array_spec(path, str(topic), value, line, static))
            continue
        if isinstance(value, Mapping) and "frames" in value:
            frames = value["frames"]
            if not isinstance(frames, Mapping) or not frames:
                raise HaraInputError(f"{where}: 'frames' must map child frame ids to scene objects or joints.")
            parsed = {}
            frame_lines = {}
            for frame, frame_target in frames.items():
                frame_line = line_of(frames, frame) or line
                parsed[str(frame).lstrip("/")] = _target(frame_target, f"{path}, line {frame_line}")
                frame_lines[str(frame).lstrip("/")] = frame_line
            topics.append(TopicSpec(str(topic), None, parsed, static=bool(value.get("static", static)), line=line,
                                    frame_lines=frame_lines))
            continue
        if isinstance(value, Mapping):
            unknown = [k for k in value if k not in _TOPIC_KEYS]
            if unknown:
                raise HaraInputError(f"{where}: unknown key {unknown[0]!r} for a topic; allowed keys are "
                                     f"{', '.join(_TOPIC_KEYS)}.")
            target = _target({k: v for k, v in value.items() if k in ("object", "joint")}, where)
            topics.append(TopicSpec(
                str(topic), target, position=_fields(value.get("position"), 3, where),
                orientation=_fields(value.get("orientation"), 4, where),
                stamp=value.get("stamp"), static=bool(value.get("static", static)), line=line))
        else:
            topics.append(TopicSpec(str(topic), _target(value, where), static=static, line=line))
    time = str(data.get("time", "header"))
    units = str(data.get("units", "m"))
    up = str(data.get("up", "z"))
    for key, value, allowed in (("time", time, ("header", "log")), ("units", units, tuple(UNIT_SCALES_M)),
                                ("up", up, ("z", "y"))):
        if value not in allowed:
            raise HaraInputError(f"{path}, line {line_of(data, key) or 1}: '{key}' must be one of {', '.join(allowed)}. "
                                 f"Got {value!r} instead.")
    rate = data.get("rate_hz")
    gap = data.get("max_gap_s")
    for key, number in (("rate_hz", rate), ("max_gap_s", gap)):
        if number is not None and (isinstance(number, bool) or not isinstance(number, (int, float))
                                   or not math.isfinite(number) or number <= 0):
            raise HaraInputError(f"{path}, line {line_of(data, key) or 1}: '{key}' must be a positive number. "
                                 f"Got {number!r} instead.")
    return BagMap(tuple(topics), str(data.get("world_frame", "world")).lstrip("/"), time,
                  float(rate) if rate is not None else None, units, up, float(gap) if gap is not None else None,
                  str(path))


def _array_spec(path: Path, topic: str, value: Mapping[str, Any], line: int, static: bool) -> TopicSpec:
    """A topic whose messages carry an array of bodies, the bodies picked by a field's value or "#index"."""
    where = f"{path}, line {line}"
    unknown = [k for k in value if k not in _ARRAY_KEYS]
    if unknown:
        raise HaraInputError(f"{where}: unknown key {unknown[0]!r} for an array topic; allowed keys are "
                             f"{', '.join(_ARRAY_KEYS)}.")
    bodies = value.get("bodies")
    if not isinstance(value["array"], str) or not value["array"].strip():
        raise HaraInputError(f"{where}: 'array' names the field that holds the bodies (e.g. bodies).")
    if not isinstance(bodies, Mapping) or not bodies:
        raise HaraInputError(f"{where}: an array topic needs 'bodies' (an element's {value.get('match', 'name')} "
                             "or \"#index\" -> scene object or joint).")
    parsed, lines = {}, {}
    for selector, target in bodies.items():
        body_line = line_of(bodies, selector) or line
        key = str(selector)
        if key.startswith("#") and not key[1:].isdigit():
            raise HaraInputError(f"{path}, line {body_line}: {key!r}: an index is '#' and a number (#0 is the first).")
        parsed[key] = _target(target, f"{path}, line {body_line}")
        lines[key] = body_line
    for key in ("match", "valid", "stamp"):
        if value.get(key) is not None and (not isinstance(value[key], str) or not value[key].strip()):
            raise HaraInputError(f"{where}: '{key}' must be a field name. Got {value[key]!r} instead.")
    return TopicSpec(topic, None, parsed, position=_fields(value.get("position"), 3, where),
                     orientation=_fields(value.get("orientation"), 4, where), stamp=value.get("stamp"),
                     static=bool(value.get("static", static)), line=line, frame_lines=lines,
                     array=value["array"].strip(), match=str(value.get("match", "name")), valid=value.get("valid"))


# --------------------------------------------------------------------------------------
# Reading messages


def _get(message: Any, path: str, where: str, msgtype: str) -> Any:
    value = message
    for part in path.split("."):
        if not hasattr(value, part):
            raise HaraInputError(f"{where}: {path!r} is not a field of {msgtype} (no {part!r}).")
        value = getattr(value, part)
    return value


def _vector(message: Any, spec: str | tuple[str, ...], axes: str, where: str, msgtype: str) -> list[float]:
    if isinstance(spec, tuple):
        return [float(_get(message, p, where, msgtype)) for p in spec]
    holder = _get(message, spec, where, msgtype)
    try:
        return [float(getattr(holder, a)) for a in axes]
    except AttributeError:
        raise HaraInputError(f"{where}: the field {spec!r} of {msgtype} has no {', '.join(axes)}.") from None


def _nanoseconds(stamp: Any) -> int:
    """A Time message (sec, nanosec) or float seconds as integer nanoseconds (exact for Time)."""
    if hasattr(stamp, "sec"):
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return int(round(float(stamp) * 1e9))


@dataclass
class _Track:
    body: SourceBody
    target: Target
    static: bool
    line: int
    times: list[int] = field(default_factory=list)  # nanoseconds
    poses: list[list[float]] = field(default_factory=list)


def _open_reader(path: Path) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise HaraInputError(f"{path}: no such bag.")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except _bag_errors() as exc:
        raise HaraInputError(f"{path}: not a readable ROS bag ({library_message(exc)}).") from exc
    return reader


#: Resampled frames per mapped message beyond which the messages' times are taken for damaged
#: (a 10 Hz tracker resampled at 120 Hz makes 12).
MAX_FRAMES_PER_MESSAGE = 1000

#: What rosbags raises for a damaged bag beside its own reader errors: an MCAP cut after its magic
#: (TypeError from ord() of nothing), a truncated record (struct.error, EOFError, IndexError), a
#: broken metadata.yaml (KeyError, ValueError), a garbled record length (OverflowError), an index
#: its own assertions catch out of order (AssertionError), ...
_DAMAGED_BAG_ERRORS = (OSError, ValueError, KeyError, TypeError, IndexError, EOFError, struct.error, OverflowError,
                       MemoryError, AssertionError)


def _bag_errors() -> tuple[type[BaseException], ...]:
    """Every error rosbags raises for a damaged bag (its modules are imported only when a bag is read)."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Ros1ReaderError
    from rosbags.rosbag2 import ReaderError as Ros2ReaderError

    return (AnyReaderError, Ros1ReaderError, Ros2ReaderError, *_DAMAGED_BAG_ERRORS)



def read_bag_tracks(path: str | Path, bag_map: BagMap) -> tuple[list[_Track], list[str], list[str]]:
    """The mapped tracks of a bag (raw samples), what was dropped, and notes."""
    path = Path(path)
    reader = _open_reader(path)
    tracks: dict[tuple[str, str], _Track] = {}
    dropped: Counter[str] = Counter()
    notes: list[str] = []
    unstamped = untracked = 0
    try:
        by_topic = {c.topic: c for c in reader.connections}
        for spec in bag_map.topics:
            if spec.topic not in by_topic:
                raise HaraInputError(f"{bag_map.source}, line {spec.line}: the topic {spec.topic!r} is not in "
                                     f"{path}; its topics are {', '.join(sorted(by_topic))}.")
        for spec in bag_map.topics:
            where = f"{bag_map.source}, line {spec.line}"
            msgtype = by_topic[spec.topic].msgtype
            if spec.array is not None:
                flagged, twice = _read_array_topic(reader, spec, bag_map, tracks, where, msgtype)
                untracked += flagged
                notes += [f"{count} messages on {spec.topic} carried {name!r} more than once; the first element "
                          "of each was kept" for name, count in twice.items()]
                continue
            if spec.frames and msgtype not in TF_TYPES:
                raise HaraInputError(f"{where}: 'frames' needs a tf topic, but {spec.topic!r} carries {msgtype}.")
            if not spec.frames:
                known = KNOWN_TYPES.get(msgtype, (None, None, None))
                position: str | tuple[str, ...] | None = spec.position or known[0]
                orientation: str | tuple[str, ...] | None = spec.orientation or known[1]
                stamp = spec.stamp or known[2]
                if position is None or orientation is None:
                    raise HaraInputError(f"{where}: the topic {spec.topic!r} carries {msgtype}; say which fields hold "
                                         "the position and orientation (position:, orientation:).")
                assert spec.target is not None
                track = tracks.setdefault((spec.topic, ""), _Track(SourceBody(spec.topic, "", "topic", where),
                                                                   spec.target, spec.static, spec.line))
            connections = [c for c in reader.connections if c.topic == spec.topic]
            for connection, log_ns, raw in reader.messages(connections=connections):
                message = reader.deserialize(raw, connection.msgtype)
                if spec.frames:
                    for transform in message.transforms:
                        parent = transform.header.frame_id.lstrip("/")
                        child = transform.child_frame_id.lstrip("/")
                        target = spec.frames.get(child)
                        if target is None or parent != bag_map.world_frame:
                            dropped[f"tf {parent or '?'} -> {child} on {spec.topic}"
                                    + ("" if target is None else f" (not a child of {bag_map.world_frame!r})")] += 1
                            continue
                        frame_track = tracks.setdefault((spec.topic, child), _Track(
                            SourceBody(child, "", "tf frame", f"{bag_map.source}, line {spec.line}"), target,
                            spec.static, spec.frame_lines.get(child, spec.line)))
                        stamp_ns = _nanoseconds(transform.header.stamp) if bag_map.time == "header" else log_ns
                        if stamp_ns == 0:
                            stamp_ns, unstamped = log_ns, unstamped + 1
                        frame_track.times.append(stamp_ns)
                        t, r = transform.transform.translation, transform.transform.rotation
                        frame_track.poses.append([t.x, t.y, t.z, r.x, r.y, r.z, r.w])
                    continue
                assert position is not None and orientation is not None
                pose = (_vector(message, position, "xyz", where, msgtype)
                        + _vector(message, orientation, "xyzw", where, msgtype))
                stamp_ns = log_ns
                if bag_map.time == "header" and stamp is not None:
                    stamp_ns = _nanoseconds(_get(message, stamp, where, msgtype))
                    if stamp_ns == 0:
                        stamp_ns, unstamped = log_ns, unstamped + 1
                track.times.append(stamp_ns)
                track.poses.append(pose)
            for child in spec.frames:
                if (spec.topic, child) not in tracks:
                    raise HaraInputError(f"{bag_map.source}, line {spec.line}: no transform {bag_map.world_frame} -> "
                                         f"{child} on {spec.topic!r} in {path}.")
    except _bag_errors() as exc:
        raise HaraInputError(f"{path}: a message cannot be decoded ({library_message(exc)}).") from exc
    finally:
        reader.close()
    if unstamped:
        notes.append(f"{unstamped} messages had a zero header stamp; their receive time was used")
    if untracked:
        notes.append(f"{untracked} array elements said they were not tracked (their valid field); left out")
    empty = [t.body.name for t in tracks.values() if not t.times]
    if empty:
        raise HaraInputError(f"{path}: no messages on {', '.join(empty)}.")
    return list(tracks.values()), [f"{n} x {what}" for what, n in dropped.items()], notes


def _read_array_topic(reader: Any, spec: TopicSpec, bag_map: BagMap, tracks: dict[tuple[str, str], _Track],
                      where: str, msgtype: str) -> tuple[int, Counter[str]]:
    """Add the samples of an array topic's bodies to ``tracks``; the number of elements flagged untracked,
    and per mapped name the number of messages that carried it more than once (the first element is kept)."""
    assert spec.array is not None
    untracked = 0
    twice: Counter[str] = Counter()
    position: str | tuple[str, ...] | None = spec.position
    orientation: str | tuple[str, ...] | None = spec.orientation
    connections = [c for c in reader.connections if c.topic == spec.topic]
    for connection, log_ns, raw in reader.messages(connections=connections):
        message = reader.deserialize(raw, connection.msgtype)
        elements = list(_get(message, spec.array, where, msgtype))
        stamp_ns = log_ns
        stamp = spec.stamp or ("header.stamp" if hasattr(message, "header") else None)
        if bag_map.time == "header" and stamp is not None:
            stamp_ns = _nanoseconds(_get(message, stamp, where, msgtype)) or log_ns
        named: dict[str, Any] = {}
        repeated: set[str] = set()
        for element in elements:
            if not hasattr(element, spec.match):
                raise HaraInputError(f"{where}: the elements of {spec.array!r} in {msgtype} have no field "
                                     f"{spec.match!r} to match on (match:).")
            name = str(getattr(element, spec.match))
            if name in named:
                repeated.add(name)
                continue
            named[name] = element
        twice.update(name for name in repeated if name in spec.frames)
        for selector, target in spec.frames.items():
            index = int(selector[1:]) if selector.startswith("#") else None
            element = (elements[index] if index < len(elements) else None) if index is not None else named.get(selector)
            if element is None:
                continue
            if spec.valid is not None and not bool(_get(element, spec.valid, where, f"an element of {spec.array!r}")):
                untracked += 1
                continue
            if position is None or orientation is None:
                nested = hasattr(element, "pose")
                position = position or ("pose.position" if nested else "position")
                orientation = orientation or ("pose.orientation" if nested else "orientation")
            track = tracks.setdefault((spec.topic, selector), _Track(
                SourceBody(selector, "", f"element of {spec.array}", where), target, spec.static,
                spec.frame_lines.get(selector, spec.line)))
            track.times.append(stamp_ns)
            track.poses.append(_vector(element, position, "xyz", where, msgtype)
                               + _vector(element, orientation, "xyzw", where, msgtype))
    for selector in spec.frames:
        if (spec.topic, selector) not in tracks:
            raise HaraInputError(f"{bag_map.source}, line {spec.frame_lines.get(selector, spec.line)}: no element "
                                 f"{selector!r} ({'index' if selector.startswith('#') else spec.match}) in "
                                 f"{spec.array!r} on {spec.topic!r}, or it was never tracked.")
    return untracked, twice


def import_rosbag(
    path: str | Path,
    bag_map: BagMap,
    *,
    scene: Scene,
    rate_hz: float | None = None,
) -> ImportResult:
    """A recording from the mapped topics of a ROS bag.

    Parameters
    ----------
    path : path
        A ROS 1 ``.bag``, a ROS 2 bag folder, or a ``.db3`` or ``.mcap`` file.
    bag_map : BagMap
    scene : Scene
        The objects and joints the bag map names.
    rate_hz : float, optional
        Frame rate of the session; overrides the bag map's, else the densest track's.

    Raises
    ------
    HaraInputError
        For an unreadable bag, a topic or frame the bag lacks, a field the messages lack, or
        a target the scene lacks; each names the bag map's line.
    """
    tracks, dropped, notes = read_bag_tracks(path, bag_map)
    assumptions: list[Assumption] = [
        Assumption("time", "header stamps" if bag_map.time == "header" else "receive (log) times",
                   "the bag map" if bag_map.time == "log" else "the default", "time: in the bag map"),
        Assumption("length units", UNIT_WORDS[bag_map.units], "ROS's REP 103" if bag_map.units == "m" else
                   "the bag map", "units: in the bag map"),
        Assumption("up axis", "z up" if bag_map.up == "z" else "y up, rotated to z up",
                   "ROS's REP 103" if bag_map.up == "z" else "the bag map", "up: in the bag map"),
        Assumption("world frame", bag_map.world_frame, "the bag map" if bag_map.world_frame != "world" else
                   "the default", "world_frame: in the bag map"),
    ]
    moving = [t for t in tracks if not t.static] or tracks
    start_ns = min(min(t.times) for t in moving)
    relative = {id(t): (np.asarray(t.times, dtype=np.int64) - start_ns) * 1e-9 for t in tracks}
    densest = max(moving, key=lambda t: len(t.times))
    stamps = np.unique(relative[id(densest)])
    steps = np.diff(stamps)
    estimated = 1.0 / float(np.median(steps)) if steps.size else 1.0
    if steps.size and np.all(np.abs(steps * estimated - 1.0) < 0.1):  # regular: the span is the better estimate
        estimated = steps.size / float(stamps[-1] - stamps[0])
    rate = rate_hz or bag_map.rate_hz or estimated
    how = "given" if rate_hz else "the bag map" if bag_map.rate_hz else f"the median step of {densest.body.name}"
    assumptions.append(Assumption("frame rate", f"{rate:.6g} Hz", how, "--rate or rate_hz:", guessed=how != "given"
                                  and not bag_map.rate_hz))
    end = max(float(relative[id(t)].max()) for t in moving)
    check_span(0.0, end, f"{path}: the mapped messages' time axis")
    frames = int(np.floor(end * rate + 1e-3)) + 1
    messages = sum(len(t.times) for t in moving)
    if frames > MAX_FRAMES_PER_MESSAGE * messages:
        raise HaraInputError(f"{path}: its {messages} mapped messages span {end:.6g} s, {frames} frames at {rate:g} Hz, "
                             f"over {MAX_FRAMES_PER_MESSAGE} frames per message: a time stamp is likely damaged (or "
                             "the rate wrong: --rate).")
    check_memory(frames * len(tracks) * 7 * 8 * 3, what=f"{path}: {frames} frames at {rate:g} Hz of {len(tracks)} "
                 "bodies", advice="give a lower --rate")
    frame_times = np.arange(frames) / rate
    max_gap = bag_map.max_gap_s or 2.5 / rate
    assumptions.append(Assumption("resampling", f"onto {frame_times.size} frames; linear/slerp across gaps up to "
                                  f"{1000 * max_gap:.0f} ms", "the default" if bag_map.max_gap_s is None else
                                  "the bag map", "max_gap_s: in the bag map"))
    poses = np.full((frame_times.size, len(tracks), 7), np.nan)
    scale = UNIT_SCALES_M[bag_map.units]
    for slot, track in enumerate(tracks):
        order = np.argsort(relative[id(track)], kind="stable")
        times = relative[id(track)][order]
        values = np.asarray(track.poses, dtype=np.float64)[order]
        check_positions(values[:, None, :3], [track.body.name], source=str(path))
        quaternions, _ = normalize_quaternions(values[:, 3:])
        values = convert_up_axis(np.concatenate([values[:, :3] * scale, quaternions], axis=1), bag_map.up)
        if track.static:
            poses[:, slot] = values[-1]
            continue
        keep = np.concatenate([np.diff(times) > 0, [True]])  # a repeated stamp keeps the last message
        poses[:, slot] = poses_at_times(times[keep], values[keep][:, None], frame_times, max_gap_s=max_gap)[:, 0]
    gaps = gap_note([(t.body.name, relative[id(t)]) for t in tracks if not t.static], max_gap,
                    option="max_gap_s: in the bag map")
    if gaps is not None:
        notes.append(gaps)
    bodies = tuple(t.body for t in tracks)
    pose_tracks = PoseTracks(frame_times, bodies, poses)
    mapping = BodyMapping({t.body.name: t.target for t in tracks}, {t.body.name: t.line for t in tracks},
                          bag_map.source)
    mapped = map_bodies(pose_tracks, scene, mapping, drop_unmapped=True, source=str(path))
    report = ImportReport("rosbag", str(path), int(frame_times.size), rate, tuple(assumptions), mapped.mapped,
                          mapped.untracked, tuple(dropped) + mapped.dropped,
                          tuple(notes) + (f"t = 0 is {start_ns * 1e-9:.9f} s on the bag's clock",))
    start = start_ns * 1e-9
    recording = Recording(scene=scene, times_s=frame_times, object_poses=mapped.object_poses,
                          joint_poses=mapped.joint_poses, start_time_unix=start if start > 1e8 else 0.0,
                          source="import", metadata={"import.rosbag": report.summary()})
    return ImportResult(recording, report)


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """Topic -> (message type, message count) of a bag, to help write a bag map."""
    reader = _open_reader(Path(path))
    try:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    finally:
        reader.close()

