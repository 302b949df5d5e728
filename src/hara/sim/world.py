"""The simulated lab's geometry: object roles, table layout, placements, standing spots, grasps.

Pure functions and small records used by the script (:mod:`hara.sim.script`); nothing here
keeps state over time.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara.geometry import (
    axis_angle_quaternions,
    compose_poses,
    inverse_transform_points,
    invert_poses,
    rotate_vectors,
    transform_points,
    yaw_quaternions,
)
from hara.scene import Scene
from hara.sim.motion import UP, frames_from_axes, rest_height_offset
from hara.sim.scenario import TablePlacement

FloatArray = NDArray[np.float64]

_X_AXIS = np.array([1.0, 0.0, 0.0])
#: A lying scrubber: its long local z axis turned horizontal.
LYING = axis_angle_quaternions(_X_AXIS, np.pi / 2)


@dataclass(frozen=True)
class SceneRoles:
    """Which objects of a scene take which part in the activities (indices on the object axis)."""

    tables: tuple[int, ...]
    movables: tuple[int, ...]
    movable_planes: tuple[int, ...]
    planes: tuple[int, ...]
    pour_sources: tuple[int, ...]
    pour_targets: tuple[int, ...]
    drink_sources: tuple[int, ...]
    scrubbers: tuple[int, ...]
    scrub_targets: tuple[int, ...]
    lids: dict[int, int]

    @classmethod
    def from_scene(cls, scene: Scene) -> SceneRoles:
        lids = {i: scene.index(o.lid.base) for i, o in enumerate(scene.objects) if o.lid is not None}
        objects = scene.objects

        def having(*props: str, without: tuple[str, ...] = ()) -> tuple[int, ...]:
            return tuple(
                i
                for i, o in enumerate(objects)
                if all(o.has(p) for p in props) and not any(o.has(p) for p in without) and i not in lids
            )

        return cls(
            tables=having("plane", without=("movable",)),
            movables=having("movable"),
            movable_planes=having("movable", "plane"),
            planes=having("plane"),
            pour_sources=having("movable", "pourable"),
            pour_targets=having("pourto"),
            drink_sources=having("movable", "drinkable"),
            scrubbers=having("movable", "scrubber"),
            scrub_targets=having("scrubbable"),
            lids=lids,
        )

    def is_lying(self, index: int) -> bool:
        """Objects that rest on their side (the scrubber)."""
        return index in self.scrubbers


def layout_tables(scene: Scene, layout: Mapping[str, TablePlacement]) -> dict[int, FloatArray]:
    """Poses of the static planes: from the layout, or in a row along x when not listed."""
    placements = dict(layout)
    poses: dict[int, FloatArray] = {}
    cursor = 0.0
    for index in SceneRoles.from_scene(scene).tables:
        obj = scene.objects[index]
        place = placements.get(obj.name)
        if place is None:
            place = TablePlacement(position=(cursor + obj.size[0] / 2, 1.0), top_z=0.75, yaw_deg=0.0)
            cursor += obj.size[0] + 1.2
        centre = np.array([place.position[0], place.position[1], place.top_z - obj.size[2] / 2])
        poses[index] = np.concatenate([centre, yaw_quaternions(np.radians(place.yaw_deg))])
    return poses


def facing_yaw(table_pose: FloatArray) -> float:
    """Heading of an actor working at a table: toward the table's local +y."""
    forward = rotate_vectors(table_pose[3:], np.array([0.0, 1.0, 0.0]))
    return float(np.arctan2(forward[1], forward[0]))


def standing_spot(table_pose: FloatArray, table_size: FloatArray, point: FloatArray, standoff_m: float) -> FloatArray:
    """Where the actor stands to work at ``point`` on a table: (x, y, yaw), shape (3,).

    In front of the table's local -y edge, across from the point, kept 20 cm inside the ends.
    """
    local = inverse_transform_points(table_pose, point)
    margin = max(table_size[0] / 2 - 0.2, 0.0)
    lateral = float(np.clip(local[0], -margin, margin))
    spot = transform_points(table_pose, np.array([lateral, -table_size[1] / 2 - standoff_m, 0.0]))
    return np.array([spot[0], spot[1], facing_yaw(table_pose)])


def rest_orientation(lying: bool, yaw: float) -> FloatArray:
    """Orientation of an object resting upright (or a scrubber on its side) with heading ``yaw``."""
    heading = yaw_quaternions(yaw)
    if not lying:
        return heading
    from hara.geometry import compose_quaternions

    return compose_quaternions(heading, LYING)


def footprint_radius(size: FloatArray, lying: bool) -> float:
    """Radius of a circle around an object's footprint on a plane, metres."""
    return float(0.5 * (np.hypot(size[0], size[2]) if lying else np.hypot(size[0], size[1])))


def sample_placement(
    rng: np.random.Generator,
    *,
    size: FloatArray,
    lying: bool,
    plane_pose: FloatArray,
    plane_size: FloatArray,
    is_table: bool,
    others: list[tuple[FloatArray, float]],
    actor_yaw: float,
    near: FloatArray | None = None,
    tries: int = 32,
) -> FloatArray | None:
    """A free resting pose for an object on a plane's top, or None when none is found.

    Parameters
    ----------
    rng : numpy.random.Generator
    size : ndarray, shape (3,)
        The object's size.
    lying : bool
        Rest on its side (the scrubber) instead of upright.
    plane_pose, plane_size : ndarray, shape (7,), (3,)
    is_table : bool
        Keep to the band within the actor's reach from the table's front edge.
    others : list of (position (3,), radius)
        Objects already on the plane.
    actor_yaw : float
        Heading of the actor working there; objects face the actor (their +y toward them).
    near : ndarray, shape (3,), optional
        Prefer spots within a few centimetres of this point (putting an object back).
    tries : int

    Returns
    -------
    ndarray, shape (7,) or None
    """
    radius = footprint_radius(size, lying)
    half_x = plane_size[0] / 2 - radius - 0.01
    half_y = plane_size[1] / 2 - radius - 0.01
    if half_x < 0 or half_y < 0:
        return None
    low_y, high_y = -half_y, half_y
    if is_table:
        high_y = min(high_y, -plane_size[1] / 2 + 0.45)
        if high_y < low_y:
            return None
    candidates = np.stack([rng.uniform(-half_x, half_x, tries), rng.uniform(low_y, high_y, tries)], axis=-1)
    if near is not None:
        local_near = inverse_transform_points(plane_pose, near)[:2]
        jitter = rng.normal(0.0, 0.03, (tries // 2, 2))
        candidates[: tries // 2] = np.clip(local_near + jitter, [-half_x, low_y], [half_x, high_y])
    free = np.ones(tries, dtype=bool)
    for position, other_radius in others:
        local = inverse_transform_points(plane_pose, position)[:2]
        free &= np.linalg.norm(candidates - local, axis=1) >= radius + other_radius + 0.02
    if not free.any():
        return None
    u, v = candidates[int(np.argmax(free))]
    top = transform_points(plane_pose, np.array([u, v, plane_size[2] / 2]))
    yaw = actor_yaw + np.pi / 2 + (np.pi / 2 if lying else 0.0) + rng.normal(0.0, 0.2)
    orientation = rest_orientation(lying, yaw)
    centre = top + UP * rest_height_offset(orientation, size)
    return np.concatenate([centre, orientation])


def approach_direction(shoulder: FloatArray, target: FloatArray) -> FloatArray:
    """Horizontal unit direction from a shoulder to a target."""
    flat = np.array([target[0] - shoulder[0], target[1] - shoulder[1], 0.0])
    norm = np.linalg.norm(flat)
    return flat / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])


def side_grasp(obj_pose: FloatArray, size: FloatArray, shoulder: FloatArray, floor_z: float) -> FloatArray:
    """Palm pose grasping an upright object from the near side, just below its rim."""
    approach = approach_direction(shoulder, obj_pose[:3])
    local_approach = rotate_vectors(obj_pose[3:] * np.array([-1, -1, -1, 1.0]), approach)
    depth = float(0.5 * np.sum(np.abs(local_approach) * size))
    position = obj_pose[:3] - approach * (depth + 0.03)
    position[2] = max(obj_pose[2] + 0.5 * size[2] - min(0.03, 0.3 * size[2]), floor_z + 0.03)
    return np.concatenate([position, frames_from_axes(approach, UP)])


def bimanual_grasps(obj_pose: FloatArray, size: FloatArray, base: FloatArray) -> dict[str, FloatArray]:
    """Palm poses of both hands holding an object on its left and right sides (seen by the actor)."""
    forward = np.array([np.cos(base[2]), np.sin(base[2]), 0.0])
    left = np.cross(UP, forward)
    local_left = rotate_vectors(obj_pose[3:] * np.array([-1, -1, -1, 1.0]), left)
    half_width = float(0.5 * np.sum(np.abs(local_left) * size))
    grasps = {}
    for side, sign in (("L", 1.0), ("R", -1.0)):
        position = obj_pose[:3] + sign * left * (half_width + 0.025)
        position[2] = obj_pose[2] + 0.1 * size[2]
        grasps[side] = np.concatenate([position, frames_from_axes(forward, UP)])
    return grasps


def scrubber_grasp(obj_pose: FloatArray, size: FloatArray, shoulder: FloatArray) -> tuple[FloatArray, float]:
    """Palm pose holding a lying scrubber by its handle end, and the sign of its tip end.

    Returns
    -------
    grasp : ndarray, shape (7,)
    tip_sign : float
        +1 when the tip (the cloth) is the object's local +z end, -1 for the -z end.
    """
    ends = [transform_points(obj_pose, np.array([0.0, 0.0, s * (size[2] / 2 - 0.05)])) for s in (1.0, -1.0)]
    distances = [float(np.linalg.norm(e - shoulder)) for e in ends]
    handle = int(np.argmin(distances))
    tip_sign = -1.0 if handle == 0 else 1.0
    approach = approach_direction(shoulder, ends[handle])
    position = ends[handle] + UP * 0.035
    return np.concatenate([position, frames_from_axes(approach, UP)]), tip_sign


def lid_grasp(lid_pose: FloatArray, hinge_point: FloatArray, shoulder: FloatArray) -> FloatArray:
    """Palm pose holding a lid by its free edge (opposite the hinge)."""
    edge = transform_points(lid_pose, -hinge_point)
    approach = approach_direction(shoulder, edge)
    position = edge + UP * 0.025 - approach * 0.03
    return np.concatenate([position, frames_from_axes(approach, UP)])


def offset_in(frame_pose: FloatArray, pose: FloatArray) -> FloatArray:
    """``pose`` expressed in the frame ``frame_pose`` (the grasp offset), shape (7,)."""
    return compose_poses(invert_poses(frame_pose), pose)
