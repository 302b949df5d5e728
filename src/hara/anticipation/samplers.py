"""The hand-made trajectory samplers of thesis 5.1, one per activity, and the null trajectory.

Each sampler takes the current :class:`~hara.anticipation.state.SceneState`, a random
generator and the times after now to give poses at, and returns
:class:`~hara.anticipation.trajectories.Trajectories` (empty where the activity is not
possible from this state). A trajectory spans the horizon: its curve parameter is
``time / horizon``.

Targets (thesis 5.1, :class:`SamplerConfig` holds every number):

reaching
    Cells of heatmaps over the four sides of every movable object (the distance to a
    hand), drawn by importance sampling; the target lies 5 cm out from the cell along the
    face normal; the hand follows a cubic Bezier curve.
placing
    Cells of the top-face heatmaps of every other plane object (the distance to the held
    object's position in the plane's coordinates); the object rests on the cell in its
    canonical orientation (upright with its heading kept; the scrubber on its side).
drinking
    A point in front of the head (towards the cup), jittered by a normal distribution
    (3 cm); the cup tilted towards the face by N(90 deg, 5 deg).
pouring
    A pourto object within 1 m, drawn by importance sampling on ``1 - distance / 1 m``; the
    cup over its centre (normal jitter scaled by the container's size), tilted towards it by
    N(145 deg, 10 deg).
scrubbing
    A scrubbable object within 1 m, drawn as for pouring; on a plane, stroke points drawn
    from its top-face heatmap, in a container uniformly inside it; the scrubber's tip goes
    from point to point in straight lines, at an elevation drawn around one that fits the
    target (steeper for narrow containers).
opening, closing
    The lid turns about its hinge to angles drawn between the current one and 180 deg
    (opening, while below 180 deg), or to 0 (closing, while above 5 deg).
null
    Nothing moves.

Importance sampling is the thesis's rejection scheme: a uniformly drawn cell (or object) is
accepted when its value exceeds a uniform draw in [0, 1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import geometry
from hara.anticipation import compiled_samplers
from hara.anticipation.sampler_config import (
    ACTIVITIES,
    ACTIVITIES_OF_PROPERTY,
    SIDE_FACES,
    SamplerConfig,
    curve_parameter,
)
from hara.anticipation.state import Candidate, SceneState, lid_angle
from hara.anticipation.trajectories import MOVES, Trajectories, cubic_bezier
from hara.features.heatmaps import box_cells, plane_coordinates, plane_heatmap
from hara.geometry import rest_height

FloatArray = NDArray[np.float64]

UP = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------------------
# Helpers


def importance_sample(values: npt.ArrayLike, count: int, rng: np.random.Generator, *,
                      batch: int = 64, max_rounds: int = 1000) -> NDArray[np.int64]:
    """``count`` indices drawn by the thesis's rejection scheme (probability proportional to value).

    An index drawn uniformly is accepted when its value exceeds a uniform draw; values are
    clipped to [0, 1]. Returns fewer indices (none) when no value is positive.
    """
    weights = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return compiled_samplers.rejection_sample(weights, bool(np.any(weights > 0)), count, rng, batch=batch,
                                            max_rounds=max_rounds)


def heading(q: npt.ArrayLike) -> FloatArray:
    """Yaw (radians) of the horizontal direction of the local x axis, shape (...)."""
    x_axis = geometry.rotate_vectors(q, np.array([1.0, 0.0, 0.0]))
    out: FloatArray = np.arctan2(x_axis[..., 1], x_axis[..., 0])
    return out


def rotation_between(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """The smallest rotations taking unit vectors ``a`` onto ``b``, quaternions (..., 4)."""
    a_, b_ = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    axis = geometry.cross(a_, b_)
    sine = np.linalg.norm(axis, axis=-1)
    cosine = np.sum(a_ * b_, axis=-1)
    fallback = geometry.cross(a_, np.where(np.abs(a_[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    axis = np.where(sine[..., None] > 1e-9, axis, fallback)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return geometry.axis_angle_quaternions(axis, np.arctan2(sine, cosine))


def horizontal_direction(frm: npt.ArrayLike, to: npt.ArrayLike, fallback: npt.ArrayLike) -> FloatArray:
    """Unit horizontal directions from ``frm`` to ``to``; ``fallback`` where they lie above each other."""
    d = np.asarray(to, dtype=np.float64) - np.asarray(frm, dtype=np.float64)
    d = d * np.array([1.0, 1.0, 0.0])
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    out: FloatArray = np.where(length > 1e-6, d / np.maximum(length, 1e-12), np.asarray(fallback, dtype=np.float64))
    return out


def _spline_poses(state: SceneState, start: FloatArray, before: FloatArray, ends: FloatArray, normals: FloatArray,
                  end_orientations: FloatArray, s: FloatArray, config: SamplerConfig) -> FloatArray:
    """Poses (K, F, 7) along the thesis's Bezier curves with linearly interpolated orientation.

    ``start`` and ``before`` are one pose (7,) for all K curves or one each (K, 7).
    """
    count = ends.shape[0]
    p0 = np.broadcast_to(start[..., :3], (count, 3))
    p1 = p0 + (start[..., :3] - before[..., :3])
    p2 = ends + config.bezier_normal_m * normals
    points = cubic_bezier(p0, p1, p2, ends, s)
    q0 = np.broadcast_to(start[..., None, 3:], (count, s.size, 4))
    q1 = np.broadcast_to(end_orientations[:, None, :], (count, s.size, 4))
    orientations = geometry.slerp_quaternions(q0, q1, np.broadcast_to(s, (count, s.size)))
    return np.concatenate([points, orientations], axis=-1)


def _upright(q: npt.ArrayLike, *, on_side: bool = False) -> FloatArray:
    """The canonical orientation with the heading kept: upright, or lying with local z horizontal."""
    q_ = np.asarray(q, dtype=np.float64)
    if not on_side:
        return geometry.yaw_quaternions(heading(q_))
    long_axis = geometry.rotate_vectors(q_, np.array([0.0, 0.0, 1.0]))
    yaw = np.arctan2(long_axis[..., 1], long_axis[..., 0])
    lie = geometry.axis_angle_quaternions(np.array([0.0, 1.0, 0.0]), np.pi / 2)  # local z onto x
    return geometry.compose_quaternions(geometry.yaw_quaternions(yaw), lie)


def _tracked(poses: FloatArray) -> NDArray[np.bool_]:
    return np.asarray(np.isfinite(poses).all(axis=-1))


# --------------------------------------------------------------------------------------
# The samplers


def sample_reaching(state: SceneState, rng: np.random.Generator, times_s: FloatArray, horizon_s: float,
                    config: SamplerConfig) -> Trajectories:
    """Reaching: the hand towards the side of a movable object."""
    scene = state.scene
    objects = np.array([obj for obj in scene.with_properties("movable") if _tracked(state.objects[obj])],
                       dtype=np.int64)
    hands = np.array(state.hands, dtype=np.int64)
    if objects.size == 0 or hands.size == 0:
        return Trajectories.empty(times_s)
    cells = box_cells(state.objects[objects], scene.sizes[objects], faces=SIDE_FACES)
    values = cells.values(state.joints[hands, :3])  # (hands, cells)
    # The candidates in the order object, hand, cell: the rejection sampling draws among them by position.
    order = [(h, c) for b in range(objects.size) for h in range(hands.size)
             for c in [np.arange(cells.starts[b], cells.starts[b + 1])]]
    hand_rows = np.concatenate([np.full(c.size, h) for h, c in order])
    cell_rows = np.concatenate([c for _, c in order])
    picked = importance_sample(values[hand_rows, cell_rows], config.samples_per_activity, rng)
    if picked.size == 0:
        return Trajectories.empty(times_s)
    cell, hand = cell_rows[picked], hands[hand_rows[picked]]
    ends = cells.centres[cell] + config.reach_offset_m * cells.normals[cell]
    starts = state.joints[hand]
    poses = _spline_poses(state, starts, state.joints_before[hand], ends, cells.normals[cell], starts[:, 3:],
                          curve_parameter(times_s, horizon_s), config)
    count = picked.size
    return Trajectories(("reaching",) * count, np.full(count, MOVES.index("hand"), dtype=np.int64),
                        objects[cells.owner[cell]], hand.astype(np.int64), np.asarray(times_s, dtype=np.float64),
                        poses)


def sample_placing(state: SceneState, candidate: Candidate, rng: np.random.Generator, times_s: FloatArray,
                   horizon_s: float, config: SamplerConfig) -> Trajectories:
    """Placing: the held object onto the top of another plane object, in its canonical orientation."""
    scene, obj = state.scene, candidate.object_index
    pose = state.objects[obj]
    planes = np.array([plane for plane in scene.with_properties("plane")
                       if plane != obj and _tracked(state.objects[plane])], dtype=np.int64)
    if planes.size == 0:
        return Trajectories.empty(times_s)
    cells = box_cells(state.objects[planes], scene.sizes[planes], faces=("top",))
    xy = plane_coordinates(state.objects[planes], scene.sizes[planes], pose[:3])
    centres, normals = cells.centres, cells.normals
    picked = importance_sample(cells.plane_values(xy), config.samples_per_activity, rng)
    if picked.size == 0:
        return Trajectories.empty(times_s)
    orientation = _upright(pose[3:], on_side=scene.objects[obj].has("scrubber"))
    ends = centres[picked] + normals[picked] * rest_height(orientation, scene.sizes[obj])
    poses = _spline_poses(state, pose, state.objects_before[obj], ends, normals[picked],
                          np.broadcast_to(orientation, (picked.size, 4)), curve_parameter(times_s, horizon_s), config)
    return Trajectories.of("placing", "object", obj, candidate.hand, times_s, poses)


def _tilted(state: SceneState, obj: int, ends: FloatArray, axes: FloatArray, angles: FloatArray, times_s: FloatArray,
            horizon_s: float, config: SamplerConfig) -> FloatArray:
    """Poses of an upright object carried to ``ends`` and tilted about ``axes`` by ``angles``."""
    pose = state.objects[obj]
    tilt = geometry.axis_angle_quaternions(axes, angles)
    orientations = geometry.compose_quaternions(tilt, np.broadcast_to(_upright(pose[3:]), tilt.shape))
    no_normal = np.zeros_like(ends)
    return _spline_poses(state, pose, state.objects_before[obj], ends, no_normal, orientations,
                         curve_parameter(times_s, horizon_s), config)


def sample_drinking(state: SceneState, candidate: Candidate, rng: np.random.Generator, times_s: FloatArray,
                    horizon_s: float, config: SamplerConfig) -> Trajectories:
    """Drinking: the cup to a point in front of the head, tilted about 90 degrees towards the face."""
    obj = candidate.object_index
    if state.head is None or not _tracked(state.joints[state.head]):
        return Trajectories.empty(times_s)
    head = state.joints[state.head]
    forward = horizontal_direction(head[:3], state.objects[obj, :3],
                                   geometry.rotate_vectors(head[3:], np.array([1.0, 0.0, 0.0])) * [1.0, 1.0, 0.0])
    mouth = head[:3] + config.mouth_forward_m * forward - config.mouth_below_m * UP
    count = config.samples_per_activity
    ends = mouth + rng.normal(0.0, config.drink_position_std_m, size=(count, 3))
    angles = np.radians(rng.normal(config.drink_tilt_deg, config.drink_tilt_std_deg, size=count))
    axes = np.broadcast_to(geometry.cross(UP, -forward), (count, 3))
    poses = _tilted(state, obj, ends, axes, angles, times_s, horizon_s, config)
    return Trajectories.of("drinking", "object", obj, candidate.hand, times_s, poses)


def _targets_in_range(state: SceneState, obj: int, prop: str, range_m: float) -> tuple[NDArray[np.int64], FloatArray]:
    """Tracked objects with ``prop`` (not ``obj``) within ``range_m`` of ``obj``'s centre, and their scores."""
    scene = state.scene
    others = np.array([i for i in scene.with_properties(prop) if i != obj and _tracked(state.objects[i])],
                      dtype=np.int64)
    if others.size == 0:
        return others, np.zeros(0)
    distance = geometry.point_box_distances(state.objects[obj, :3][None], state.objects[others], scene.sizes[others])
    near = distance <= range_m
    return others[near], 1.0 - distance[near] / range_m


def sample_pouring(state: SceneState, candidate: Candidate, rng: np.random.Generator, times_s: FloatArray,
                   horizon_s: float, config: SamplerConfig) -> Trajectories:
    """Pouring: the cup over a container within reach, tilted about 145 degrees towards it."""
    obj, scene = candidate.object_index, state.scene
    containers, scores = _targets_in_range(state, obj, "pourto", config.pour_range_m)
    picked = containers[importance_sample(scores, config.samples_per_activity, rng)]
    if picked.size == 0:
        return Trajectories.empty(times_s)
    sizes = scene.sizes[picked]
    above = state.objects[picked, :3] + UP * (sizes[:, 2:3] / 2 + config.pour_height_m)
    spread = config.pour_spread * np.minimum(sizes[:, 0], sizes[:, 1])
    ends = above + rng.normal(size=(picked.size, 3)) * np.stack([spread, spread, 0.2 * spread], axis=-1)
    toward = horizontal_direction(state.objects[obj, :3], state.objects[picked, :3], [1.0, 0.0, 0.0])
    angles = np.radians(rng.normal(config.pour_tilt_deg, config.pour_tilt_std_deg, size=picked.size))
    poses = _tilted(state, obj, ends, geometry.cross(UP, toward), angles, times_s, horizon_s, config)
    return Trajectories.of("pouring", "object", obj, candidate.hand, times_s, poses)


def _scrub_points(state: SceneState, scrubber: int, target: int, tip: FloatArray, rng: np.random.Generator,
                  config: SamplerConfig) -> FloatArray:
    """Stroke points on a plane's top (heatmap) or inside a container (uniform), shape (P, 3)."""
    scene = state.scene
    pose, size = state.objects[target], scene.sizes[target]
    if scene.objects[target].has("plane"):
        heat = plane_heatmap(pose, size, plane_coordinates(pose, size, tip))
        picked = importance_sample(heat.values, config.scrub_points, rng)
        return heat.centres[picked]
    inner = rng.uniform(-1.0, 1.0, size=(config.scrub_points, 3))
    half = np.asarray(size) / 2
    local = inner * np.array([0.6 * half[0], 0.6 * half[1], max(half[2] - 0.02, 0.0)])
    return geometry.transform_points(pose, local)


def sample_scrubbing(state: SceneState, candidate: Candidate, rng: np.random.Generator, times_s: FloatArray,
                     horizon_s: float, config: SamplerConfig) -> Trajectories:
    """Scrubbing: the scrubber's tip in straight strokes over a plane or inside a container."""
    obj, scene = candidate.object_index, state.scene
    targets, scores = _targets_in_range(state, obj, "scrubbable", config.scrub_range_m)
    picked = targets[importance_sample(scores, config.samples_per_activity, rng)]
    pose, length = state.objects[obj], float(scene.sizes[obj][2])
    ends_local = np.array([[0.0, 0.0, length / 2], [0.0, 0.0, -length / 2]])
    viewer = state.joints[candidate.hand, :3]
    segments = config.scrub_points
    waypoint_times = np.linspace(0.0, horizon_s, segments + 1)
    parts = []
    for target in picked:
        # The tip is the scrubber's end nearer the target.
        tips = geometry.transform_points(pose, ends_local)
        tip_local = ends_local[int(np.argmin(np.linalg.norm(tips - state.objects[target, :3], axis=1)))]
        points = _scrub_points(state, obj, int(target), tips[0], rng, config)
        if points.shape[0] == 0:
            continue
        size = scene.sizes[target]
        if scene.objects[target].has("plane"):
            elevation = config.scrub_plane_elevation_deg
        else:  # narrow, deep containers need a steeper scrubber
            elevation = float(np.clip(np.degrees(np.arctan2(2.0 * size[2], min(size[0], size[1]))), 45.0, 85.0))
        e = np.radians(rng.normal(elevation, config.scrub_elevation_std_deg))
        toward = horizontal_direction(viewer, state.objects[target, :3], [1.0, 0.0, 0.0])
        stick = toward * np.cos(e) - UP * np.sin(e)
        current_tip = geometry.rotate_vectors(pose[3:], tip_local / np.linalg.norm(tip_local))
        orientation = geometry.compose_quaternions(rotation_between(current_tip, stick), pose[3:])
        centres = points - geometry.rotate_vectors(orientation, tip_local)
        waypoints = np.concatenate([pose[:3][None], centres])
        positions = np.stack([np.interp(times_s, waypoint_times[: waypoints.shape[0]], waypoints[:, axis])
                              for axis in range(3)], axis=-1)
        first_leg = np.clip(times_s / waypoint_times[1], 0.0, 1.0)
        orientations = geometry.slerp_quaternions(np.broadcast_to(pose[3:], (times_s.size, 4)),
                                                  np.broadcast_to(orientation, (times_s.size, 4)), first_leg)
        poses = np.concatenate([positions, orientations], axis=-1)[None]
        parts.append(Trajectories.of("scrubbing", "object", obj, candidate.hand, times_s, poses))
    return Trajectories.concat(parts, times_s)


def lid_poses(state: SceneState, lid: int, angles: npt.ArrayLike) -> FloatArray:
    """Poses (..., 7) of a lid turned about its hinge to ``angles`` (radians), its base kept still."""
    obj = state.scene.objects[lid]
    assert obj.lid is not None
    base = state.objects[state.scene.index(obj.lid.base)]
    axis = np.asarray(obj.lid.hinge_axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    hinge = np.asarray(obj.lid.hinge_point, dtype=np.float64)

    def hinged(angle: npt.ArrayLike) -> FloatArray:
        a = np.asarray(angle, dtype=np.float64)
        rotation = geometry.axis_angle_quaternions(np.broadcast_to(axis, a.shape + (3,)), a)
        return np.concatenate([hinge - geometry.rotate_vectors(rotation, hinge), rotation], axis=-1)

    now = lid_angle(state, lid)
    closed = geometry.compose_poses(geometry.compose_poses(geometry.invert_poses(base), state.objects[lid]),
                                    geometry.invert_poses(hinged(now)))
    return geometry.compose_poses(base, geometry.compose_poses(closed, hinged(angles)))


def sample_lid(state: SceneState, candidate: Candidate, rng: np.random.Generator, times_s: FloatArray,
               horizon_s: float, config: SamplerConfig) -> Trajectories:
    """Opening (several target angles) and closing (to 0) of a lid about its hinge."""
    lid = candidate.object_index
    obj = state.scene.objects[lid]
    if obj.lid is None or not _tracked(state.objects[state.scene.index(obj.lid.base)]):
        return Trajectories.empty(times_s)
    now = lid_angle(state, lid)
    if not np.isfinite(now):
        return Trajectories.empty(times_s)
    s = curve_parameter(times_s, horizon_s)
    parts = []
    if now < np.pi:
        targets = rng.uniform(max(now, 0.0), np.pi, size=config.samples_per_activity)
        angles = now + (targets[:, None] - now) * s[None, :]
        parts.append(Trajectories.of("opening", "object", lid, candidate.hand, times_s, lid_poses(state, lid, angles)))
    if now > np.radians(config.lid_closed_deg):
        angles = (now * (1.0 - s))[None, :]
        parts.append(Trajectories.of("closing", "object", lid, candidate.hand, times_s, lid_poses(state, lid, angles)))
    return Trajectories.concat(parts, times_s)


def null_trajectory(times_s: FloatArray) -> Trajectories:
    """The null trajectory: nothing moves."""
    return Trajectories.of("null", "nothing", -1, -1, times_s, np.full((1, times_s.size, 7), np.nan))


CandidateSampler = Callable[[SceneState, Candidate, np.random.Generator, FloatArray, float, SamplerConfig],
                            Trajectories]
#: The sampler of each object property that makes activities possible (see :data:`ACTIVITIES_OF_PROPERTY`).
OBJECT_SAMPLERS: dict[str, CandidateSampler] = {
    "movable": sample_placing,
    "drinkable": sample_drinking,
    "pourable": sample_pouring,
    "scrubber": sample_scrubbing,
    "openable": sample_lid,
}

def sample_trajectories(state: SceneState, rng: np.random.Generator, times_s: npt.ArrayLike, horizon_s: float,
                        config: SamplerConfig | None = None,
                        activities: tuple[str, ...] = ACTIVITIES) -> Trajectories:
    """Every trajectory the current state allows (thesis 5.1), the null trajectory last.

    The geometry runs in compiled kernels (:mod:`hara.anticipation.compiled_samplers`); where they
    are off or do not compile, in :func:`reference_trajectories`. Both make the same random draws
    and give the same trajectories.

    Parameters
    ----------
    state : SceneState
    rng : numpy.random.Generator
    times_s : array_like, shape (F,)
        Seconds after now, increasing, > 0.
    horizon_s : float
        The trajectories end (their curve parameter reaches 1) at this time.
    config : SamplerConfig, optional
        Default: the thesis's numbers.
    activities : tuple of str
        The activities to sample (those the model's labels know); the rest are skipped.
    """
    config = config or SamplerConfig()
    times = np.asarray(times_s, dtype=np.float64)
    if compiled_samplers.ready():
        return compiled_samplers.compiled_trajectories(state, rng, times, horizon_s, config, activities)
    return reference_trajectories(state, rng, times, horizon_s, config, activities)


def reference_trajectories(state: SceneState, rng: np.random.Generator, times_s: npt.ArrayLike, horizon_s: float,
                           config: SamplerConfig | None = None,
                           activities: tuple[str, ...] = ACTIVITIES) -> Trajectories:
    """:func:`sample_trajectories` by the NumPy samplers of this module (the compiled path's reference)."""
    config = config or SamplerConfig()
    times = np.asarray(times_s, dtype=np.float64)
    candidates = state.reference_candidates()
    parts: list[Trajectories] = []
    if not candidates or config.always_reach:
        if "reaching" in activities:
            parts.append(sample_reaching(state, rng, times, horizon_s, config))
    for candidate in candidates:
        obj = state.scene.objects[candidate.object_index]
        for prop, sampler in OBJECT_SAMPLERS.items():
            if obj.has(prop) and set(ACTIVITIES_OF_PROPERTY[prop]) & set(activities):
                parts.append(sampler(state, candidate, rng, times, horizon_s, config))
    if "null" in activities:
        parts.append(null_trajectory(times))
    trajectories = Trajectories.concat(parts, times)
    keep = [i for i, a in enumerate(trajectories.activities) if a in activities]
    return trajectories if len(keep) == len(trajectories) else trajectories.take(keep)
