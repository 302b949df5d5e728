"""The scene model: which rigid body is which object, its size, colour and properties.

A scene file is YAML (see ``docs/file-format.md`` and ``hara/data/thesis_scene.yaml``)::

    name: thesis
    objects:
      3: {name: cup, type: cup, shape: cylinder, size: [0.08, 0.08, 0.10],
          color: [0.9, 0.9, 0.95, 1.0], properties: [movable, pourable, drinkable, scrubbable]}
    skeleton: {joints: [Hip, ..., RHand], head: Head, left_hand: LHand, right_hand: RHand}
    gaze: {headset: 10}

Every value is checked on load; an error names the file, the object and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import compose_poses, invert_poses
from hara.yaml_file import at_line, line_of, parse_yaml, read_yaml

#: The fixed object property vocabulary, in the order of an object's 0/1 property vector.
PROPERTIES: tuple[str, ...] = (
    "movable",
    "plane",
    "pourable",
    "pourto",
    "drinkable",
    "openable",
    "scrubber",
    "scrubbable",
)
SHAPES: tuple[str, ...] = ("cube", "cylinder")

#: OptiTrack Motive's upper-body skeleton template, in Motive's bone names.
MOTIVE_UPPER_BODY_JOINTS: tuple[str, ...] = (
    "Hip",
    "Ab",
    "Chest",
    "Neck",
    "Head",
    "LShoulder",
    "LUArm",
    "LFArm",
    "LHand",
    "RShoulder",
    "RUArm",
    "RFArm",
    "RHand",
)

#: Pairs of joints drawn as skeleton lines.
MOTIVE_UPPER_BODY_BONES: tuple[tuple[str, str], ...] = (
    ("Hip", "Ab"),
    ("Ab", "Chest"),
    ("Chest", "Neck"),
    ("Neck", "Head"),
    ("Chest", "LShoulder"),
    ("LShoulder", "LUArm"),
    ("LUArm", "LFArm"),
    ("LFArm", "LHand"),
    ("Chest", "RShoulder"),
    ("RShoulder", "RUArm"),
    ("RUArm", "RFArm"),
    ("RFArm", "RHand"),
)

_OBJECT_KEYS = ("name", "type", "shape", "size", "color", "properties", "lid", "offset")
_OFFSET_KEYS = ("position", "orientation")

#: The identity pose: position (m) and quaternion (x, y, z, w).
IDENTITY_POSE: tuple[float, float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
_TOP_KEYS = ("name", "objects", "skeleton", "gaze")
_SKELETON_KEYS = ("joints", "head", "left_hand", "right_hand", "rigid_bodies")
_GAZE_KEYS = ("headset", "eye_in_headset")


@dataclass(frozen=True)
class Lid:
    """How a lid is attached to the object it closes.

    Attributes
    ----------
    base : str
        Name of the object the lid closes.
    hinge_axis : tuple of 3 float
        Unit direction of the hinge in the lid's local frame.
    hinge_point : tuple of 3 float
        A point on the hinge in the lid's local frame, metres.
    """

    base: str
    hinge_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    hinge_point: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SceneObject:
    """One tracked object of the scene (a rigid body).

    Attributes
    ----------
    body_id : int
        The motion-capture rigid-body id.
    name : str
        Unique name, used in features and files.
    type : str
        Human-readable kind of object ("table", "cup", ...).
    shape : {"cube", "cylinder"}
        Used for drawing only; geometry treats every object as a box.
    size : tuple of 3 float
        Full extents along the local x, y, z axes, metres.
    color : tuple of 4 float
        RGBA in 0..1.
    properties : tuple of str
        Properties from :data:`PROPERTIES`, in that order.
    lid : Lid or None
        For an openable lid, the base it closes and its hinge.
    frame_offset : tuple of 7 float
        The box frame in the tracked rigid-body frame: position (m) and unit quaternion
        (x, y, z, w). Importers and live capture compose ``tracked * frame_offset``, so
        recordings hold box-frame poses (local z is the top, the box centred on the origin);
        the scene keeps the offset for reference. Identity by default.
    """

    body_id: int
    name: str
    type: str
    shape: str
    size: tuple[float, float, float]
    color: tuple[float, float, float, float]
    properties: tuple[str, ...]
    lid: Lid | None = None
    frame_offset: tuple[float, float, float, float, float, float, float] = IDENTITY_POSE

    @property
    def has_frame_offset(self) -> bool:
        """Whether the offset differs from the identity (by more than 1e-9)."""
        return not np.allclose(self.frame_offset, IDENTITY_POSE, rtol=0.0, atol=1e-9)

    def has(self, prop: str) -> bool:
        """Whether the object has the property ``prop``."""
        return prop in self.properties

    @property
    def property_vector(self) -> NDArray[np.float64]:
        """The 0/1 vector of the object's properties in :data:`PROPERTIES` order, shape (8,)."""
        return np.array([p in self.properties for p in PROPERTIES], dtype=np.float64)


@dataclass(frozen=True)
class Skeleton:
    """The tracked body joints and which of them the features use.

    Attributes
    ----------
    joints : tuple of str
        Joint names in the order of the recording's joint axis.
    head, left_hand, right_hand : str or None
        The joints the features use; None when the lab does not track them.
    rigid_bodies : Mapping of str to int
        Joints that a rigid body stands in for (a glove, a marker cluster): joint -> body id.
    """

    joints: tuple[str, ...] = MOTIVE_UPPER_BODY_JOINTS
    head: str | None = "Head"
    left_hand: str | None = "LHand"
    right_hand: str | None = "RHand"
    rigid_bodies: Mapping[str, int] = field(default_factory=dict)

    def index(self, joint: str | None) -> int | None:
        """Index of ``joint`` on the joint axis, or None when it is not tracked."""
        if joint is None or joint not in self.joints:
            return None
        return self.joints.index(joint)


@dataclass(frozen=True)
class Scene:
    """Objects, skeleton and gaze headset of a recording.

    Attributes
    ----------
    objects : tuple of SceneObject
        In the order of the recording's object axis.
    skeleton : Skeleton
    headset_id : int or None
        Rigid-body id of the gaze headset, None when gaze comes in world coordinates.
    eye_in_headset : tuple of 7 float
        Pose (position, quaternion x y z w) of the eye tracker's frame in the headset
        rigid body's frame: the calibration transform that carries gaze into the world.
    name : str
    """

    objects: tuple[SceneObject, ...]
    skeleton: Skeleton = field(default_factory=Skeleton)
    headset_id: int | None = None
    eye_in_headset: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    name: str = "scene"

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    @property
    def body_ids(self) -> tuple[int, ...]:
        return tuple(o.body_id for o in self.objects)

    @property
    def sizes(self) -> NDArray[np.float64]:
        """Object sizes, shape (N, 3), metres."""
        return np.array([o.size for o in self.objects], dtype=np.float64).reshape(-1, 3)

    @property
    def property_matrix(self) -> NDArray[np.float64]:
        """0/1 properties, shape (N, 8), columns in :data:`PROPERTIES` order."""
        return np.array([o.property_vector for o in self.objects]).reshape(-1, len(PROPERTIES))

    def index(self, name: str) -> int:
        """Index of the object called ``name`` on the object axis."""
        for i, obj in enumerate(self.objects):
            if obj.name == name:
                return i
        raise KeyError(f"The scene {self.name!r} has no object {name!r}; it has {list(self.object_names)}.")

    def object(self, name: str) -> SceneObject:
        return self.objects[self.index(name)]

    def with_properties(self, prop: str) -> tuple[int, ...]:
        """Indices of the objects that have property ``prop``."""
        return tuple(i for i, o in enumerate(self.objects) if prop in o.properties)

    def to_dict(self) -> dict[str, Any]:
        """The scene as plain data in the layout of a scene file."""
        objects: dict[int, dict[str, Any]] = {}
        for obj in self.objects:
            entry: dict[str, Any] = {
                "name": obj.name,
                "type": obj.type,
                "shape": obj.shape,
                "size": list(obj.size),
                "color": list(obj.color),
                "properties": list(obj.properties),
            }
            if obj.lid is not None:
                entry["lid"] = {
                    "base": obj.lid.base,
                    "hinge_axis": list(obj.lid.hinge_axis),
                    "hinge_point": list(obj.lid.hinge_point),
                }
            if obj.has_frame_offset:
                entry["offset"] = {
                    "position": [round(v, 6) + 0.0 for v in obj.frame_offset[:3]],  # + 0.0: no "-0.0"
                    "orientation": [round(v, 6) + 0.0 for v in obj.frame_offset[3:]],
                }
            objects[obj.body_id] = entry
        skeleton: dict[str, Any] = {
            "joints": list(self.skeleton.joints),
            "head": self.skeleton.head,
            "left_hand": self.skeleton.left_hand,
            "right_hand": self.skeleton.right_hand,
        }
        if self.skeleton.rigid_bodies:
            skeleton["rigid_bodies"] = dict(self.skeleton.rigid_bodies)
        return {
            "name": self.name,
            "objects": objects,
            "skeleton": skeleton,
            "gaze": {"headset": self.headset_id, "eye_in_headset": list(self.eye_in_headset)},
        }

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def replace_objects(self, objects: Sequence[SceneObject]) -> Scene:
        return dataclasses.replace(self, objects=tuple(objects))

    @property
    def frame_offsets(self) -> NDArray[np.float64]:
        """Each object's :attr:`SceneObject.frame_offset`, shape (N, 7)."""
        return np.array([obj.frame_offset for obj in self.objects], dtype=np.float64).reshape(-1, 7)

    @property
    def has_frame_offsets(self) -> bool:
        """Whether any object's frame offset differs from the identity."""
        return any(obj.has_frame_offset for obj in self.objects)


def box_frame_poses(tracked_poses: NDArray[np.float64], scene: Scene) -> NDArray[np.float64]:
    """Box-frame poses ``tracked * frame_offset`` of the scene's objects, shape (..., N, 7); NaN stays NaN.

    Returns the input unchanged (not a copy) when no object has an offset.
    """
    if not scene.has_frame_offsets:
        return tracked_poses
    return compose_poses(tracked_poses, np.broadcast_to(scene.frame_offsets, np.shape(tracked_poses)))


def tracked_frame_poses(box_poses: NDArray[np.float64], scene: Scene) -> NDArray[np.float64]:
    """The inverse of :func:`box_frame_poses`: the rigid-body frames ``box * frame_offset^-1``, shape (..., N, 7)."""
    if not scene.has_frame_offsets:
        return box_poses
    inverse = invert_poses(scene.frame_offsets)
    return compose_poses(box_poses, np.broadcast_to(inverse, np.shape(box_poses)))


# --------------------------------------------------------------------------------------
# Loading and validation


def default_scene() -> Scene:
    """The thesis scene (Table 3.1), shipped as ``hara/data/thesis_scene.yaml``."""
    text = resources.files("hara").joinpath("data/thesis_scene.yaml").read_text(encoding="utf-8")
    return parse_scene(parse_yaml(text, source="thesis_scene.yaml"), source="thesis_scene.yaml")


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file.

    Raises
    ------
    HaraInputError
        When the file is missing, is not YAML (see :func:`hara.yaml_file.read_yaml`), or a
        value is not allowed; the message names the file and line.
    """
    path = Path(path)
    return parse_scene(read_yaml(path, what="scene file"), source=str(path))


def scene_from_yaml(text: str, *, source: str = "<scene>") -> Scene:
    """Parse a scene from YAML text (as stored inside a recording file)."""
    return parse_scene(parse_yaml(text, source=source), source=source)


def parse_scene(data: Any, *, source: str = "<scene>") -> Scene:
    """Validate plain data (as loaded from YAML) and build a :class:`Scene`.

    Raises
    ------
    HaraInputError
        Naming ``source``, the line (for data from :mod:`hara.yaml_file`), the object and
        the allowed values.
    """
    if not isinstance(data, Mapping):
        raise HaraInputError(f"{at_line(source, data)}: a scene file must be a mapping with the key 'objects'.")
    _check_keys(data, _TOP_KEYS, f"{source}", "the scene")
    raw_objects = data.get("objects")
    if not isinstance(raw_objects, Mapping) or not raw_objects:
        raise HaraInputError(
            f"{at_line(source, data, 'objects')}: 'objects' must map rigid-body ids to object descriptions, "
            "and list at least one."
        )
    keys = list(raw_objects)
    objects = []
    for key, entry in raw_objects.items():
        objects.append(_parse_object(key, entry, source, at_line(source, raw_objects, key)))
    names = [o.name for o in objects]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        second = next(key for i, key in enumerate(keys) if names[i] in names[:i])
        raise HaraInputError(
            f"{at_line(source, raw_objects, second)}: object names must be unique; {duplicates} appear more than once."
        )
    for key, obj in zip(keys, objects, strict=True):
        if obj.lid is not None and obj.lid.base not in names:
            raise HaraInputError(
                f"{at_line(source, raw_objects[key], 'lid')}: the lid {obj.name!r} closes {obj.lid.base!r}, "
                "which is not an object of the scene."
            )
    skeleton = _parse_skeleton(data.get("skeleton"), source)
    headset_id, eye_in_headset = _parse_gaze(data.get("gaze"), source)
    used_ids = {o.body_id for o in objects}
    if headset_id is not None and headset_id in used_ids:
        raise HaraInputError(
            f"{at_line(source, data.get('gaze'), 'headset')}: the gaze headset's rigid body {headset_id} is also an object."
        )
    name = data.get("name", Path(source).stem)
    return Scene(
        objects=tuple(objects),
        skeleton=skeleton,
        headset_id=headset_id,
        eye_in_headset=eye_in_headset,
        name=str(name),
    )


def _check_keys(entry: Mapping[Any, Any], allowed: Sequence[str], source: str, what: str) -> None:
    unknown = [k for k in entry if k not in allowed]
    if unknown:
        raise HaraInputError(
            f"{at_line(source, entry, unknown[0])}: unknown key {str(unknown[0])!r} in {what}; "
            f"allowed keys are {', '.join(allowed)}."
        )


def _object_in(name: str, source: str, entry: Any, key: str) -> str:
    """"object 'cup' in line 12 of scene.yaml", the line of ``key`` (the object's when it is absent)."""
    line = line_of(entry, key)
    return f"object {name!r} in {source}" if line is None else f"object {name!r} in line {line} of {source}"


def _numbers(value: Any, count: int) -> tuple[float, ...] | None:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != count:
        return None
    try:
        numbers = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return None
    if any(isinstance(v, bool) for v in value) or not all(np.isfinite(numbers)):
        return None
    return numbers


def _parse_object(key: Any, entry: Any, source: str, at: str) -> SceneObject:
    """One object; ``at`` is ``source`` with the line of its key, for messages."""
    try:
        body_id = int(key)
    except (TypeError, ValueError):
        raise HaraInputError(f"{at}: object key {key!r} must be an integer rigid-body id.") from None
    if not isinstance(entry, Mapping):
        raise HaraInputError(f"{at}: the object with id {body_id} must be a mapping with name, size, ...")
    name = entry.get("name")
    if not isinstance(name, str) or not name.strip():
        raise HaraInputError(f"{at}: the object with id {body_id} needs a 'name' (a non-empty string).")
    _check_keys(entry, _OBJECT_KEYS, source, f"object {name!r}")
    shape = entry.get("shape", "cube")
    if shape not in SHAPES:
        raise HaraInputError(
            f"The 'shape' of {_object_in(name, source, entry, 'shape')} must be one of {', '.join(SHAPES)}. "
            f"Got {shape!r} instead."
        )
    size = _numbers(entry.get("size"), 3)
    if size is None or min(size) <= 0:
        raise HaraInputError(
            f"The 'size' of {_object_in(name, source, entry, 'size')} must be 3 positive numbers in metres. "
            f"Got {entry.get('size')!r} instead."
        )
    color = _numbers(entry.get("color", [0.7, 0.7, 0.7, 1.0]), 4)
    if color is None or min(color) < 0 or max(color) > 1:
        raise HaraInputError(
            f"The 'color' of {_object_in(name, source, entry, 'color')} must be 4 numbers (RGBA) between 0 and 1. "
            f"Got {entry.get('color')!r} instead."
        )
    raw_props = entry.get("properties", [])
    where = _object_in(name, source, entry, "properties")
    if isinstance(raw_props, str) or not isinstance(raw_props, Sequence):
        raise HaraInputError(f"The 'properties' of {where} must be a list. Got {raw_props!r} instead.")
    for prop in raw_props:
        if prop not in PROPERTIES:
            raise HaraInputError(
                f"Unknown property {prop!r} of {where}; allowed properties are {', '.join(PROPERTIES)}."
            )
    properties = tuple(p for p in PROPERTIES if p in raw_props)
    lid = _parse_lid(entry.get("lid"), name, source, size)
    if lid is not None and "openable" not in properties:
        raise HaraInputError(f"The 'lid' of {_object_in(name, source, entry, 'lid')} needs the property 'openable'.")
    return SceneObject(
        body_id=body_id,
        name=name,
        type=str(entry.get("type", name)),
        shape=shape,
        size=(size[0], size[1], size[2]),
        color=(color[0], color[1], color[2], color[3]),
        properties=properties,
        lid=lid,
        frame_offset=_parse_offset(entry.get("offset"), name, source, entry),
    )


def _parse_offset(
    raw: Any, name: str, source: str, entry: Mapping[Any, Any]
) -> tuple[float, float, float, float, float, float, float]:
    """An object's ``offset: {position: [x, y, z], orientation: [qx, qy, qz, qw]}``, quaternion normalized."""
    if raw is None:
        return IDENTITY_POSE
    if not isinstance(raw, Mapping):
        raise HaraInputError(
            f"{at_line(source, entry, 'offset')}: the 'offset' of object {name!r} must be a mapping with "
            f"'position' (3 numbers, m) and 'orientation' (a quaternion x y z w). Got {raw!r} instead."
        )
    _check_keys(raw, _OFFSET_KEYS, source, f"the offset of object {name!r}")
    position = _numbers(raw.get("position", [0.0, 0.0, 0.0]), 3)
    if position is None:
        raise HaraInputError(
            f"{at_line(source, raw, 'position')}: the offset 'position' of object {name!r} must be 3 finite "
            f"numbers in metres. Got {raw.get('position')!r} instead."
        )
    quaternion = _numbers(raw.get("orientation", [0.0, 0.0, 0.0, 1.0]), 4)
    norm = math.hypot(*quaternion) if quaternion is not None else 0.0
    if quaternion is None or abs(norm - 1.0) > 0.01:
        raise HaraInputError(
            f"{at_line(source, raw, 'orientation')}: the offset 'orientation' of object {name!r} must be a unit "
            f"quaternion of 4 finite numbers (x, y, z, w). Got {raw.get('orientation')!r} instead."
        )
    q = tuple(v / norm for v in quaternion)
    return (position[0], position[1], position[2], q[0], q[1], q[2], q[3])


def _parse_lid(raw: Any, name: str, source: str, size: tuple[float, ...]) -> Lid | None:
    if raw is None:
        return None
    if not isinstance(raw, Mapping) or not isinstance(raw.get("base"), str):
        raise HaraInputError(
            f"The 'lid' of {_object_in(name, source, raw, 'base')} must be a mapping with 'base' (the object it closes)."
        )
    _check_keys(raw, ("base", "hinge_axis", "hinge_point"), source, f"the lid of object {name!r}")
    axis = _numbers(raw.get("hinge_axis", [1.0, 0.0, 0.0]), 3)
    if axis is None or not 1e-9 <= math.hypot(*axis) < math.inf:  # hypot: 1e200 squared would overflow
        raise HaraInputError(
            f"The 'hinge_axis' of {_object_in(name, source, raw, 'hinge_axis')} must be 3 numbers, not all zero. "
            f"Got {raw.get('hinge_axis')!r} instead."
        )
    point = _numbers(raw.get("hinge_point", [0.0, -size[1] / 2, 0.0]), 3)
    if point is None:
        raise HaraInputError(
            f"The 'hinge_point' of {_object_in(name, source, raw, 'hinge_point')} must be 3 numbers in metres. "
            f"Got {raw.get('hinge_point')!r} instead."
        )
    unit = np.asarray(axis) / math.hypot(*axis)
    return Lid(
        base=raw["base"],
        hinge_axis=(float(unit[0]), float(unit[1]), float(unit[2])),
        hinge_point=(point[0], point[1], point[2]),
    )


def _parse_skeleton(raw: Any, source: str) -> Skeleton:
    if raw is None:
        return Skeleton()
    if not isinstance(raw, Mapping):
        raise HaraInputError(f"{at_line(source, raw)}: 'skeleton' must be a mapping with 'joints'.")
    _check_keys(raw, _SKELETON_KEYS, source, "'skeleton'")
    joints = raw.get("joints", list(MOTIVE_UPPER_BODY_JOINTS))
    at_joints = at_line(source, raw, "joints")
    if isinstance(joints, str) or not isinstance(joints, Sequence) or not all(isinstance(j, str) for j in joints):
        raise HaraInputError(f"{at_joints}: 'skeleton.joints' must be a list of joint names. Got {joints!r} instead.")
    if len(set(joints)) != len(joints):
        raise HaraInputError(f"{at_joints}: 'skeleton.joints' lists a joint twice.")
    roles: dict[str, str | None] = {}
    for role, default in (("head", "Head"), ("left_hand", "LHand"), ("right_hand", "RHand")):
        value = raw.get(role, default if default in joints else None)
        if value is not None and value not in joints:
            raise HaraInputError(
                f"{at_line(source, raw, role)}: 'skeleton.{role}' is {value!r}, "
                f"which is not one of the joints {list(joints)}."
            )
        roles[role] = value
    rigid_bodies = raw.get("rigid_bodies", {}) or {}
    if not isinstance(rigid_bodies, Mapping):
        raise HaraInputError(
            f"{at_line(source, raw, 'rigid_bodies')}: 'skeleton.rigid_bodies' must map joint names to rigid-body ids."
        )
    parsed_bodies: dict[str, int] = {}
    for joint, body in rigid_bodies.items():
        if joint not in joints:
            raise HaraInputError(
                f"{at_line(source, rigid_bodies, joint)}: 'skeleton.rigid_bodies' names {joint!r}, "
                f"which is not one of the joints {list(joints)}."
            )
        if isinstance(body, bool) or not isinstance(body, int):
            raise HaraInputError(
                f"{at_line(source, rigid_bodies, joint)}: the rigid body for joint {joint!r} must be an integer id. "
                f"Got {body!r}."
            )
        parsed_bodies[str(joint)] = body
    return Skeleton(
        joints=tuple(joints),
        head=roles["head"],
        left_hand=roles["left_hand"],
        right_hand=roles["right_hand"],
        rigid_bodies=parsed_bodies,
    )


def _parse_gaze(raw: Any, source: str) -> tuple[int | None, tuple[float, ...]]:
    identity = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    if raw is None:
        return None, identity
    if not isinstance(raw, Mapping):
        raise HaraInputError(f"{at_line(source, raw)}: 'gaze' must be a mapping with 'headset' (a rigid-body id).")
    _check_keys(raw, _GAZE_KEYS, source, "'gaze'")
    headset = raw.get("headset")
    if headset is not None and (isinstance(headset, bool) or not isinstance(headset, int)):
        raise HaraInputError(
            f"{at_line(source, raw, 'headset')}: 'gaze.headset' must be an integer rigid-body id. "
            f"Got {headset!r} instead."
        )
    pose = _numbers(raw.get("eye_in_headset", list(identity)), 7)
    if pose is None or not 1e-9 <= math.hypot(*pose[3:]) < math.inf:
        raise HaraInputError(
            f"{at_line(source, raw, 'eye_in_headset')}: 'gaze.eye_in_headset' must be a pose of 7 numbers "
            "(x y z qx qy qz qw). "
            f"Got {raw.get('eye_in_headset')!r} instead."
        )
    quat = np.asarray(pose[3:]) / math.hypot(*pose[3:])
    return headset, tuple(pose[:3]) + tuple(float(q) for q in quat)
