"""Tracked bodies of an input file, and how they become a scene's objects and joints.

Every pose importer (Motive CSV, tables, ROS bags) first decodes its file into
:class:`PoseTracks`: the poses of the bodies it found, in metres and hara's z-up world. Then
:func:`map_bodies` puts each body on a scene object or skeleton joint, by id, by name, or by
a mapping file (:func:`load_body_mapping`), and :func:`scene_for_bodies` makes a scene when
the user has none.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import compose_quaternions, invert_quaternions, rotate_vectors
from hara.scene import MOTIVE_UPPER_BODY_JOINTS, Scene, SceneObject, Skeleton, box_frame_poses
from hara.yaml_file import line_of, read_yaml

#: Full extent of the box that stands for a body of a generated scene, metres.
GENERATED_BOX_SIZE_M = 0.05

#: Rotation that carries a y-up world into hara's z-up world: +90 degrees about x,
#: so (x, y, z) -> (x, -z, y). Quaternion (x, y, z, w).
Y_UP_TO_Z_UP = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])

UNIT_SCALES_M: Mapping[str, float] = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
UNIT_WORDS: Mapping[str, str] = {"mm": "millimetres", "cm": "centimetres", "m": "metres"}


@dataclass(frozen=True)
class SourceBody:
    """One body as its file names it.

    Attributes
    ----------
    name : str
        The name in the file ("Cue Stick", "Skeleton 001_RHand", a topic, a tf frame).
    body_id : str
        The id in the file, as written ("" when the file gives none).
    kind : str
        "rigid body", "bone", "body", "topic", "tf frame".
    where : str
        Where the file names it, for messages: "line 4, column 3".
    """

    name: str
    body_id: str = ""
    kind: str = "body"
    where: str = ""

    @property
    def label(self) -> str:
        return f"{self.kind} {self.name!r}"

    @property
    def bone_name(self) -> str | None:
        """For a skeleton bone "Skeleton 001_RHand" or "Skeleton 001:RHand", "RHand"."""
        if self.kind != "bone":
            return None
        return re.split(r"[_:]", self.name)[-1]


@dataclass(frozen=True)
class PoseTracks:
    """Poses of the bodies of one file, in metres and hara's z-up world frame.

    Attributes
    ----------
    times_s : ndarray, shape (T,)
        Frame times, seconds, strictly increasing.
    bodies : tuple of SourceBody
    poses : ndarray, shape (T, B, 7)
        Position (m) and quaternion (x, y, z, w); NaN where a body was not tracked.
    """

    times_s: NDArray[np.float64]
    bodies: tuple[SourceBody, ...]
    poses: NDArray[np.float64]


@dataclass(frozen=True)
class Target:
    """A place in a scene a body's poses go to ("any" in a mapping file: an object, else a joint)."""

    kind: Literal["object", "joint", "any"]
    name: str

    def __str__(self) -> str:
        return f"{self.kind} {self.name}"


@dataclass(frozen=True)
class BodyMapping:
    """A mapping file: source body name or id -> scene object or joint (None drops it).

    Attributes
    ----------
    entries : Mapping of str to Target or None
    lines : Mapping of str to int
        The line of each entry in the file, for messages.
    source : str
        The mapping file.
    """

    entries: Mapping[str, Target | None]
    lines: Mapping[str, int] = field(default_factory=dict)
    source: str = "<mapping>"


@dataclass(frozen=True)
class MappedPoses:
    """Source poses placed on a scene's object and joint axes."""

    object_poses: NDArray[np.float64]
    joint_poses: NDArray[np.float64]
    mapped: tuple[tuple[str, str], ...]
    untracked: tuple[str, ...]
    dropped: tuple[str, ...]


# --------------------------------------------------------------------------------------
# Units and axes


def convert_up_axis(poses: npt.ArrayLike, up: str) -> NDArray[np.float64]:
    """Carry poses from a y-up or z-up world into hara's z-up world.

    With ``up="y"`` both the world and each body's local frame are turned by +90 degrees
    about x, ``(x, y, z) -> (x, -z, y)``, so a body that was level in the y-up world
    (local y up) is level in hara's (local z up).

    Parameters
    ----------
    poses : array_like, shape (..., 7)
        Position and quaternion (x, y, z, w).
    up : {"y", "z"}

    Returns
    -------
    ndarray, shape (..., 7)
    """
    values = np.asarray(poses, dtype=np.float64)
    if up == "z":
        return values.copy()
    if up != "y":
        raise HaraInputError(f"The up axis must be 'y' or 'z'. Got {up!r} instead.")
    turn = np.broadcast_to(Y_UP_TO_Z_UP, values.shape[:-1] + (4,))
    position = rotate_vectors(turn, values[..., :3])
    rotation = compose_quaternions(compose_quaternions(turn, values[..., 3:7]), invert_quaternions(turn))
    return np.concatenate([position, rotation], axis=-1)


#: No position of a lab's data comes near this in any unit (10 km in millimetres): beyond is damage.
MAX_POSITION = 1e7


def check_positions(positions: npt.ArrayLike, names: Sequence[str], *, source: str) -> None:
    """Refuse positions (T, B, 3), in the input's own unit, beyond :data:`MAX_POSITION` (or infinite):
    damaged data, which would otherwise overflow later arithmetic into zeros or NaN. Each importer
    calls it on its raw positions, before it guesses units or resamples."""
    values = np.asarray(positions, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        absurd = np.abs(values) > MAX_POSITION  # NaN (untracked) compares False
    if absurd.any():
        frame, body, axis = (int(i[0]) for i in np.nonzero(absurd))
        raise HaraInputError(f"{source}: {names[body]}'s {'xyz'[axis]} position in frame {frame} is "
                             f"{values[frame, body, axis]:g}, beyond {MAX_POSITION:g} in any unit: the data is damaged.")


def guess_length_unit(positions: npt.ArrayLike) -> str:
    """"mm" when the median distance from the origin exceeds 20 (m would be a 20 m room), else "m"."""
    values = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    norms = np.linalg.norm(values[np.isfinite(values).all(axis=1)], axis=1)
    if norms.size == 0:
        return "m"
    return "mm" if float(np.median(norms)) > 20.0 else "m"


def normalize_quaternions(quaternions: npt.ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Unit quaternions and the largest deviation of an input norm from 1 (NaN rows stay NaN)."""
    values = np.asarray(quaternions, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # a damaged 1e308 overflows the norm
        norms = np.linalg.norm(values, axis=-1, keepdims=True)
        unit = values / norms
    unit[~np.isfinite(unit).all(axis=-1) | ~np.isfinite(norms[..., 0]) | (norms[..., 0] < 1e-9)] = np.nan
    finite = norms[np.isfinite(norms) & (norms > 1e-9)]
    deviation = float(np.max(np.abs(finite - 1.0))) if finite.size else 0.0
    return unit, deviation


# --------------------------------------------------------------------------------------
# Mapping files


def load_body_mapping(path: str | Path) -> BodyMapping:
    """Read a mapping file (YAML): body name or id -> object name, ``{joint: NAME}`` or null.

    ::

        bodies:
          Cue Stick: cue_stick            # an object of the scene (or a joint, when no object has the name)
          Right Hand: {joint: RHand}      # a skeleton joint
          8BA50CF3153111EAFBAD9EE854E475AD: {object: cue_ball}   # by id
          Calibration Wand: null          # leave out

    Raises
    ------
    HaraInputError
        Naming the file and line of a malformed entry.
    """
    path = Path(path)
    data = read_yaml(path, what="mapping file")
    if not isinstance(data, Mapping) or not isinstance(data.get("bodies"), Mapping):
        raise HaraInputError(
            f"{path}, line {line_of(data, 'bodies') or 1}: a mapping file needs a 'bodies' mapping "
            "(body name or id -> target)."
        )
    bodies = data["bodies"]
    lines: dict[str, int] = {}
    entries: dict[str, Target | None] = {}
    for key, value in bodies.items():
        lines[str(key)] = line_of(bodies, key) or 0
        entries[str(key)] = _parse_target(value, f"{path}, line {lines[str(key)]}")
    return BodyMapping(entries, lines, str(path))


def mapping_from_dict(bodies: Mapping[str, str | Mapping[str, str] | None], *, source: str = "<mapping>") -> BodyMapping:
    """A :class:`BodyMapping` from plain data (the ``bodies`` mapping of a mapping file)."""
    return BodyMapping({str(k): _parse_target(v, source) for k, v in bodies.items()}, {}, source)


def _parse_target(value: object, where: str) -> Target | None:
    if value is None:
        return None
    if isinstance(value, str) and value.strip():
        return Target("any", value.strip())
    if isinstance(value, Mapping) and len(value) == 1:
        kind, name = next(iter(value.items()))
        if kind in ("object", "joint") and isinstance(name, str) and name.strip():
            return Target(kind, name.strip())
    raise HaraInputError(
        f"{where}: a body must map to an object name, {{object: NAME}}, {{joint: NAME}} or null. Got {value!r} instead."
    )


# --------------------------------------------------------------------------------------
# Mapping bodies onto a scene


def _normal(name: str) -> str:
    return re.sub(r"[\s_\-.]+", "", name).lower()


def _resolve(target: Target, scene: Scene, where: str) -> Target:
    objects, joints = scene.object_names, scene.skeleton.joints
    if target.kind == "joint" or (target.kind == "any" and target.name not in objects and target.name in joints):
        if target.name not in joints:
            raise HaraInputError(
                f"{where}: {target.name!r} is not a joint of the scene {scene.name!r}; its joints are {', '.join(joints)}."
            )
        return Target("joint", target.name)
    if target.name not in objects:
        what = "not an object" if target.kind == "object" else "neither an object nor a joint"
        raise HaraInputError(
            f"{where}: {target.name!r} is {what} of the scene {scene.name!r}; "
            f"objects are {', '.join(objects)}; joints are {', '.join(joints) or 'none'}."
        )
    return Target("object", target.name)


def _automatic_target(body: SourceBody, scene: Scene) -> tuple[Target | None, str]:
    """Target of a body without a mapping entry, and the rule that chose it."""
    bone = body.bone_name
    if bone is not None and bone in scene.skeleton.joints:
        return Target("joint", bone), "bone name"
    if body.kind == "joint":
        return (Target("joint", body.name), "joint name") if body.name in scene.skeleton.joints else (None, "")
    if body.kind == "object":
        return (Target("object", body.name), "object name") if body.name in scene.object_names else (None, "")
    if re.fullmatch(r"\d+", body.body_id.strip()):
        number = int(body.body_id)
        for obj in scene.objects:
            if obj.body_id == number:
                return Target("object", obj.name), f"id {number}"
        for joint, stand_in in scene.skeleton.rigid_bodies.items():
            if stand_in == number:
                return Target("joint", joint), f"id {number} (stand-in rigid body)"
    for obj in scene.objects:
        if _normal(obj.name) == _normal(body.name):
            return Target("object", obj.name), "name"
    if bone is None:
        for joint in scene.skeleton.joints:
            if _normal(joint) == _normal(body.name):
                return Target("joint", joint), "name"
    return None, ""


def map_bodies(
    tracks: PoseTracks,
    scene: Scene,
    mapping: BodyMapping | None = None,
    *,
    drop_unmapped: bool = False,
    source: str = "<input>",
) -> MappedPoses:
    """Put each source body's poses on a scene object or joint.

    A body maps, in this order, through its mapping-file entry (by name, then by id); as a
    skeleton bone "Skeleton 001_RHand" onto the joint of its bone name; by an integer id equal
    to an object's rigid-body id or a joint's stand-in rigid body; by its name equal to an
    object's or joint's name (ignoring case, spaces, '_' and '-'). Object poses come out in
    their box frames: each tracked pose composed with its object's ``frame_offset``.

    Parameters
    ----------
    tracks : PoseTracks
    scene : Scene
    mapping : BodyMapping, optional
    drop_unmapped : bool
        Leave out bodies that map to nothing (listed in ``dropped``) instead of refusing them.
    source : str
        The input file, for messages.

    Raises
    ------
    HaraInputError
        For a mapping entry naming a body the file does not have or a target the scene does
        not have, two bodies on one target, or (without ``drop_unmapped``) a body that maps
        to nothing; each names the file and line.
    """
    entries = dict(mapping.entries) if mapping is not None else {}
    map_source = mapping.source if mapping is not None else source
    used_entries: set[str] = set()
    count = tracks.times_s.size
    objects = np.full((count, len(scene.objects), 7), np.nan)
    joints = np.full((count, len(scene.skeleton.joints), 7), np.nan)
    filled: dict[Target, SourceBody] = {}
    mapped: list[tuple[str, str]] = []
    dropped: list[str] = []
    for index, body in enumerate(tracks.bodies):
        key = body.name if body.name in entries else body.body_id if body.body_id in entries else None
        rule = "mapping file"
        if key is not None:
            used_entries.add(key)
            entry = entries[key]
            if entry is None:
                dropped.append(f"{body.label} (null in the mapping file)")
                continue
            line = mapping.lines.get(key, 0) if mapping is not None else 0
            where = f"{map_source}, line {line}" if line else map_source
            target = _resolve(entry, scene, where)
        else:
            found, rule = _automatic_target(body, scene)
            if found is None:
                if drop_unmapped:
                    dropped.append(f"{body.label} (matches no object or joint of the scene)")
                    continue
                raise HaraInputError(
                    f"{source}, {body.where or 'header'}: the {body.label} matches no object or joint of the "
                    f"scene {scene.name!r} (objects: {', '.join(scene.object_names)}); map it in a mapping "
                    "file (--map) or leave it out with --drop-unmapped."
                )
            target = found
        if target in filled:
            other = filled[target]
            raise HaraInputError(
                f"{source}, {body.where or 'header'}: the {body.label} and the {other.label} both map to "
                f"{target}; say which one in a mapping file (--map), and map the other to null."
            )
        filled[target] = body
        axis = objects if target.kind == "object" else joints
        slot = scene.index(target.name) if target.kind == "object" else scene.skeleton.joints.index(target.name)
        axis[:, slot] = tracks.poses[:, index]
        mapped.append((body.name, f"{target} (by {rule})"))
    names = {b.name for b in tracks.bodies} | {b.body_id for b in tracks.bodies if b.body_id}
    for key in entries:
        if key not in used_entries and key not in names:
            line = mapping.lines.get(key, 0) if mapping is not None else 0
            where = f"{map_source}, line {line}" if line else map_source
            known = ", ".join(repr(b.name) for b in tracks.bodies)
            raise HaraInputError(f"{where}: the body {key!r} is not in {source}; its bodies are {known}.")
    untracked = [f"object {o}" for o in scene.object_names if Target("object", o) not in filled]
    joints_left = [j for j in scene.skeleton.joints if Target("joint", j) not in filled]
    if joints_left and len(joints_left) == len(scene.skeleton.joints) > 3:
        untracked.append(f"all {len(joints_left)} joints of the skeleton")
    else:
        untracked += [f"joint {j}" for j in joints_left]
    return MappedPoses(box_frame_poses(objects, scene), joints, tuple(mapped), tuple(untracked), tuple(dropped))


def scene_for_bodies(bodies: Sequence[SourceBody], *, name: str = "imported", source: str = "<input>") -> Scene:
    """A scene for the bodies of a file: each rigid body a 5 cm box without properties.

    Skeleton bones become the joints (in file order, one skeleton); without bones the
    skeleton is Motive's upper-body template, untracked.
    """
    rigid = [b for b in bodies if b.kind not in ("bone", "joint")]
    bones = [b for b in bodies if b.kind in ("bone", "joint")]
    numeric = [b.body_id for b in rigid if re.fullmatch(r"\d+", b.body_id.strip())]
    use_file_ids = len(numeric) == len(rigid) and len(set(numeric)) == len(numeric)
    objects: list[SceneObject] = []
    seen: set[str] = set()
    for index, body in enumerate(rigid):
        object_name = body.name
        suffix = 2
        while object_name in seen:
            object_name, suffix = f"{body.name} {suffix}", suffix + 1
        seen.add(object_name)
        objects.append(
            SceneObject(
                body_id=int(body.body_id) if use_file_ids else index + 1,
                name=object_name,
                type="imported",
                shape="cube",
                size=(GENERATED_BOX_SIZE_M,) * 3,
                color=(0.7, 0.7, 0.7, 1.0),
                properties=(),
            )
        )
    if bones:
        joint_names = tuple(dict.fromkeys(b.bone_name or b.name for b in bones))
        if set(joint_names) <= set(MOTIVE_UPPER_BODY_JOINTS):
            joint_names = MOTIVE_UPPER_BODY_JOINTS
        skeleton = Skeleton(
            joints=joint_names,
            head="Head" if "Head" in joint_names else None,
            left_hand="LHand" if "LHand" in joint_names else None,
            right_hand="RHand" if "RHand" in joint_names else None,
        )
    else:
        skeleton = Skeleton(joints=MOTIVE_UPPER_BODY_JOINTS)
    if not objects:
        raise HaraInputError(
            f"{source}: has only skeleton bones, and a scene needs at least one object; give a scene (--scene)."
        )
    return Scene(objects=tuple(objects), skeleton=skeleton, name=name)
