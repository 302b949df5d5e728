"""A session as timed ROS messages: tf, PoseStamped, markers, gaze, labels and predictions.

Frames and topics (the same for ROS 1 and ROS 2; documented in ``docs/importers.md``):

=============================== =============================== ==========================================
topic                           type                            content
=============================== =============================== ==========================================
``/tf``                         tf2_msgs/TFMessage              every tracked object and joint, each frame
``/hara/objects/NAME/pose``     geometry_msgs/PoseStamped       one object, each frame it is tracked
``/hara/joints/NAME/pose``      geometry_msgs/PoseStamped       one joint, likewise
``/hara/markers``               visualization_msgs/MarkerArray  object boxes, locked to their tf frames, 1 Hz
``/hara/gaze``                  visualization_msgs/Marker       the gaze ray (an arrow), each valid sample
``/hara/label``                 std_msgs/String                 the label, at the start of each segment
``/hara/label_marker``          visualization_msgs/Marker       the label as text above the head
``/hara/prediction``            std_msgs/String                 the same for predicted labels
``/hara/prediction_marker``     visualization_msgs/Marker
=============================== =============================== ==========================================

All poses are in the tf frame ``world``; object frames are the object names, joint frames
``skeleton_JOINT`` (characters other than letters, digits and ``_`` become ``_``). Message
times are the session's wall-clock start plus the session time.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from hara.labels import Segments
from hara.recording import Recording
from hara.scene import tracked_frame_poses

WORLD_FRAME = "world"
MARKER_PERIOD_S = 1.0
_STRING_TYPE = "std_msgs/msg/String"
_MARKER_TYPE = "visualization_msgs/msg/Marker"


@dataclass(frozen=True)
class TimedMessage:
    """One message to write: topic, ROS type, time in nanoseconds, message object."""

    topic: str
    msgtype: str
    time_ns: int
    message: Any


def ros_name(name: str) -> str:
    """``name`` as a ROS graph-name token: letters, digits and ``_``, not starting with a digit."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", name.strip()) or "unnamed"
    return f"_{token}" if token[0].isdigit() else token


def object_frame(name: str) -> str:
    return ros_name(name)


def joint_frame(name: str) -> str:
    return f"skeleton_{ros_name(name)}"


def make_message(typestore: Any, msgtype: str, **values: Any) -> Any:
    """A message of ``msgtype`` with the given fields and every other field at its default.

    Fills defaults from the type store's field definitions, so the same call builds the
    ROS 1 and the ROS 2 variant of a type (they differ in fields such as ``Header.seq``).
    """
    _, fields = typestore.fielddefs[msgtype]
    arguments = {}
    for name, (nodetype, detail) in fields:
        arguments[name] = values[name] if name in values else _default(typestore, int(nodetype), detail)
    return typestore.types[msgtype](**arguments)


_NUMPY_TYPES = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
                "octet": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
                "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64, "float32": np.float32,
                "float64": np.float64}


def _default(typestore: Any, nodetype: int, detail: Any) -> Any:
    if nodetype == 1:  # BASE
        name = detail[0]
        if name == "string":
            return ""
        if name == "bool":
            return False
        return 0.0 if name.startswith("float") else 0
    if nodetype == 2:  # NAME
        return make_message(typestore, detail)
    inner, length = detail
    if int(inner[0]) == 1 and inner[1][0] in _NUMPY_TYPES:  # numbers: numpy arrays
        return np.zeros(length if nodetype == 3 else 0, dtype=_NUMPY_TYPES[inner[1][0]])
    if nodetype == 3:  # ARRAY of messages or strings
        return [_default(typestore, int(inner[0]), inner[1]) for _ in range(length)]
    return []  # SEQUENCE


class MessageFactory:
    """Builds hara's messages for one type store (ROS 1 or ROS 2)."""

    def __init__(self, typestore: Any) -> None:
        self.typestore = typestore

    def make(self, msgtype: str, **values: Any) -> Any:
        return make_message(self.typestore, msgtype, **values)

    def header(self, time_ns: int, frame_id: str) -> Any:
        stamp = self.make("builtin_interfaces/msg/Time", sec=int(time_ns // 1_000_000_000),
                          nanosec=int(time_ns % 1_000_000_000))
        return self.make("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def pose(self, values: np.ndarray) -> Any:
        position = self.make("geometry_msgs/msg/Point", x=float(values[0]), y=float(values[1]), z=float(values[2]))
        orientation = self.make("geometry_msgs/msg/Quaternion", x=float(values[3]), y=float(values[4]),
                                z=float(values[5]), w=float(values[6]))
        return self.make("geometry_msgs/msg/Pose", position=position, orientation=orientation)

    def transform(self, time_ns: int, child: str, values: np.ndarray) -> Any:
        translation = self.make("geometry_msgs/msg/Vector3", x=float(values[0]), y=float(values[1]),
                                z=float(values[2]))
        rotation = self.make("geometry_msgs/msg/Quaternion", x=float(values[3]), y=float(values[4]),
                             z=float(values[5]), w=float(values[6]))
        transform = self.make("geometry_msgs/msg/Transform", translation=translation, rotation=rotation)
        return self.make("geometry_msgs/msg/TransformStamped", header=self.header(time_ns, WORLD_FRAME),
                         child_frame_id=child, transform=transform)

    def color(self, rgba: tuple[float, ...]) -> Any:
        return self.make("std_msgs/msg/ColorRGBA", r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]),
                         a=float(rgba[3]) if len(rgba) > 3 else 1.0)

    def duration(self, seconds: float) -> Any:
        whole = int(np.floor(seconds))
        return self.make("builtin_interfaces/msg/Duration", sec=whole, nanosec=int(round((seconds - whole) * 1e9)))

    def vector(self, x: float, y: float, z: float) -> Any:
        return self.make("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))

    def point(self, values: np.ndarray) -> Any:
        return self.make("geometry_msgs/msg/Point", x=float(values[0]), y=float(values[1]), z=float(values[2]))


def _time_ns(recording: Recording, times_s: np.ndarray) -> np.ndarray:
    # Start and offset apart: a Unix time in float64 resolves only ~0.2 us, the offsets far better.
    start_ns = int(round(recording.start_time_unix * 1e9))
    return start_ns + np.round(np.asarray(times_s, dtype=np.float64) * 1e9).astype(np.int64)


def session_messages(
    recording: Recording,
    typestore: Any,
    *,
    predictions: Segments | None = None,
    labels_as: str = "both",
) -> Iterator[TimedMessage]:
    """Every message of a session in time order per topic (see the module docstring).

    Parameters
    ----------
    recording : Recording
    typestore : rosbags Typestore
        ROS 1 or ROS 2 type store.
    predictions : Segments, optional
        Predicted labels, published like the labels on ``/hara/prediction``.
    labels_as : {"both", "string", "marker"}
        Labels (and predictions) as std_msgs/String, as text markers, or both.
    """
    factory = MessageFactory(typestore)
    scene = recording.scene
    frame_ns = _time_ns(recording, recording.times_s)
    objects = tracked_frame_poses(recording.object_poses, scene)  # as tracked: the import composes the offsets
    named = [(object_frame(o), f"/hara/objects/{ros_name(o)}/pose", objects[:, i])
             for i, o in enumerate(scene.object_names)]
    named += [(joint_frame(j), f"/hara/joints/{ros_name(j)}/pose", recording.joint_poses[:, i])
              for i, j in enumerate(scene.skeleton.joints)]
    tracked = [np.asarray(np.isfinite(poses).all(axis=1)) for _, _, poses in named]
    next_markers = -np.inf
    for index, time_ns in enumerate(frame_ns):
        transforms = [factory.transform(int(time_ns), frame, poses[index])
                      for (frame, _, poses), ok in zip(named, tracked, strict=True) if ok[index]]
        if transforms:
            yield TimedMessage("/tf", "tf2_msgs/msg/TFMessage", int(time_ns),
                               factory.make("tf2_msgs/msg/TFMessage", transforms=transforms))
        for (_, topic, poses), ok in zip(named, tracked, strict=True):
            if ok[index]:
                message = factory.make("geometry_msgs/msg/PoseStamped", header=factory.header(int(time_ns), WORLD_FRAME),
                                       pose=factory.pose(poses[index]))
                yield TimedMessage(topic, "geometry_msgs/msg/PoseStamped", int(time_ns), message)
        if recording.times_s[index] >= next_markers:
            next_markers = recording.times_s[index] + MARKER_PERIOD_S
            yield TimedMessage("/hara/markers", "visualization_msgs/msg/MarkerArray", int(time_ns),
                               _object_markers(factory, recording, int(time_ns)))
    yield from _gaze_messages(factory, recording)
    if recording.labels is not None:
        yield from _label_messages(factory, recording, recording.labels, "label", labels_as)
    if predictions is not None:
        yield from _label_messages(factory, recording, predictions, "prediction", labels_as)


def _object_markers(factory: MessageFactory, recording: Recording, time_ns: int) -> Any:
    markers = []
    identity = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    for index, obj in enumerate(recording.scene.objects):
        kind = 3 if obj.shape == "cylinder" else 1  # CYLINDER or CUBE
        markers.append(factory.make(
            _MARKER_TYPE, header=factory.header(time_ns, object_frame(obj.name)), ns="objects", id=index, type=kind,
            action=0, pose=factory.pose(identity), scale=factory.vector(*obj.size), color=factory.color(obj.color),
            lifetime=factory.duration(2 * MARKER_PERIOD_S), frame_locked=True, text=obj.name))
    return factory.make("visualization_msgs/msg/MarkerArray", markers=markers)


def _gaze_messages(factory: MessageFactory, recording: Recording) -> Iterator[TimedMessage]:
    gaze = recording.gaze
    valid = gaze.valid()
    times_ns = _time_ns(recording, gaze.times_s)
    color = factory.color((1.0, 0.85, 0.1, 0.9))
    scale = factory.vector(0.005, 0.01, 0.02)  # shaft diameter, head diameter, head length
    identity = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    for index in np.flatnonzero(valid):
        time_ns = int(times_ns[index])
        marker = factory.make(
            _MARKER_TYPE, header=factory.header(time_ns, WORLD_FRAME), ns="gaze", id=0, type=0, action=0,
            pose=factory.pose(identity), scale=scale, color=color, lifetime=factory.duration(0.1),
            points=[factory.point(gaze.origins[index]), factory.point(gaze.far_points[index])])
        yield TimedMessage("/hara/gaze", _MARKER_TYPE, time_ns, marker)


def _label_messages(factory: MessageFactory, recording: Recording, segments: Segments, name: str,
                    labels_as: str) -> Iterator[TimedMessage]:
    head = recording.scene.skeleton.index(recording.scene.skeleton.head)
    head_tracked = head is not None and bool(np.isfinite(recording.joint_poses[:, head]).all(axis=1).any())
    frame = joint_frame(recording.scene.skeleton.joints[head]) if head_tracked and head is not None else WORLD_FRAME
    lift = (0.3 if name == "label" else 0.45) + (0.0 if frame != WORLD_FRAME else 2.0)
    starts_ns = _time_ns(recording, segments.starts_s)
    for index, (label, duration) in enumerate(zip(segments.labels, segments.durations_s, strict=True)):
        time_ns = int(starts_ns[index])
        if labels_as in ("both", "string"):
            yield TimedMessage(f"/hara/{name}", _STRING_TYPE, time_ns, factory.make(_STRING_TYPE, data=label))
        if labels_as in ("both", "marker"):
            rgb = segments.vocabulary.color(label)
            marker = factory.make(
                _MARKER_TYPE, header=factory.header(time_ns, frame), ns=name, id=0, type=9, action=0,
                pose=factory.pose(np.array([0.0, 0.0, lift, 0.0, 0.0, 0.0, 1.0])), scale=factory.vector(0, 0, 0.08),
                color=factory.color((*rgb, 1.0)), lifetime=factory.duration(float(duration)), frame_locked=True,
                text=label if name == "label" else f"predicted: {label}")
            yield TimedMessage(f"/hara/{name}_marker", _MARKER_TYPE, time_ns, marker)
