"""The trajectory samplers through compiled kernels: the random draws of :mod:`hara.anticipation.samplers`
in the same order, and between them :mod:`hara.anticipation.sampler_kernels`.

:func:`compiled_trajectories` gives what ``samplers.reference_trajectories`` gives, for the
same generator state, and leaves the generator in the same state: every draw (``integers``,
``random``, ``normal``, ``uniform``, with the same sizes) stays here in Python; each stretch of
deterministic geometry between two draws is one kernel call. Every ``arctan2`` of the samplers
runs in NumPy (:func:`_arctan2`), whose SIMD implementation the C library's ``atan2`` in a kernel
may differ from in the last bit; ``sin``, ``cos`` and ``sqrt`` agree. The trajectories therefore
match the reference's bit for bit (the tests allow 1e-12).

The scene's constant arrays (indices by property, heatmap cells in the box frames, lid hinges)
are built once per scene (:func:`hara.anticipation.state.scene_constants`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from hara.anticipation.sampler_config import ACTIVITIES_OF_PROPERTY, SIDE_FACES, SamplerConfig, curve_parameter
from hara.anticipation.sampler_kernels import (
    DEG,
    drink_ends,
    lid_angle_inputs,
    lid_poses,
    place_ends,
    plane_cells,
    pour_ends,
    reach_candidates,
    reach_ends,
    scrub_cells,
    scrub_poses,
    scrub_stroke,
    scrub_turn,
    spline_poses,
    targets_in_range,
    tracked,
    warm_up,
    yaw_inputs,
)
from hara.anticipation.state import scene_constants
from hara.anticipation.trajectories import MOVES, Trajectories, bernstein_basis
from hara.features.heatmaps import HEATMAP_RANGE_M, box_cells
from hara.jit import compiled_or_reference, enabled

if TYPE_CHECKING:
    from hara.anticipation.state import Candidate, SceneState
    from hara.scene import Scene

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_HAND, _OBJECT = MOVES.index("hand"), MOVES.index("object")
_NO_INDEX = np.zeros(0, dtype=np.int64)
_CURVES: dict[tuple[float, int, bytes], tuple[FloatArray, FloatArray, FloatArray, FloatArray]] = {}
_READY: list[bool] = []
#: One sampled block: activity, what moves, object per trajectory, hand per trajectory, poses (K, F, 7).
Block = tuple[str, int, list[int], list[int], FloatArray]


@dataclass(frozen=True)
class SamplerConstants:
    """What the compiled samplers read from a scene: indices, and heatmap cells in the box frames.

    ``side_*``: the cells of the side faces of the movable objects (``side_starts`` (M + 1,) over
    ``movable``), with the object of each cell; ``top_*``: the top-face cells of the plane objects
    (``top_starts`` over ``planes``; ``plane_row`` (N,) is each object's row there, -1 for none).
    """

    sizes: FloatArray
    movable: IntArray
    side_starts: IntArray
    side_centres: FloatArray
    side_normals: FloatArray
    side_objects: IntArray
    planes: IntArray
    plane_row: IntArray
    top_starts: IntArray
    top_centres: FloatArray
    top_normals: FloatArray
    top_uv: FloatArray
    pourto: IntArray
    scrubbable: IntArray
    is_plane: tuple[bool, ...]
    is_scrubber: tuple[bool, ...]
    container_elevation_deg: tuple[float, ...]
    lids: dict[int, tuple[int, FloatArray, FloatArray]]
    samplers: tuple[tuple[tuple[str, tuple[str, ...]], ...], ...]


def _cells(sizes: FloatArray, faces: tuple[str, ...]) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Starts, centres, normals and face coordinates of the heatmap cells of boxes at the origin."""
    identity = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (sizes.shape[0], 1))
    cells = box_cells(identity, sizes, faces=faces)
    return (np.ascontiguousarray(cells.starts, dtype=np.int64), np.ascontiguousarray(cells.centres),
            np.ascontiguousarray(cells.normals), np.ascontiguousarray(cells.face_uv))


def sampler_constants(scene: Scene) -> SamplerConstants:
    """The :class:`SamplerConstants` of ``scene`` (use through :func:`scene_constants`)."""
    def indices(prop: str) -> IntArray:
        return np.array(scene.with_properties(prop), dtype=np.int64)

    sizes = np.ascontiguousarray(scene.sizes)
    movable, planes = indices("movable"), indices("plane")
    side_starts, side_centres, side_normals, _ = _cells(sizes[movable], SIDE_FACES)
    top_starts, top_centres, top_normals, top_uv = _cells(sizes[planes], ("top",))
    plane_row = np.full(len(scene.objects), -1, dtype=np.int64)
    plane_row[planes] = np.arange(planes.size)
    lids: dict[int, tuple[int, FloatArray, FloatArray]] = {}
    for i, obj in enumerate(scene.objects):
        if obj.lid is not None:
            base = scene.object_names.index(obj.lid.base) if obj.lid.base in scene.object_names else -1
            axis = np.asarray(obj.lid.hinge_axis, dtype=np.float64)
            lids[i] = (base, axis / np.linalg.norm(axis), np.asarray(obj.lid.hinge_point, dtype=np.float64))
    elevation = [float(np.clip(np.degrees(np.arctan2(2.0 * size[2], min(size[0], size[1]))), 45.0, 85.0))
                 for size in sizes]  # sample_scrubbing's for containers
    return SamplerConstants(
        sizes=sizes, movable=movable, side_starts=side_starts, side_centres=side_centres, side_normals=side_normals,
        side_objects=np.repeat(movable, np.diff(side_starts)), planes=planes, plane_row=plane_row,
        top_starts=top_starts, top_centres=top_centres, top_normals=top_normals, top_uv=top_uv,
        pourto=indices("pourto"), scrubbable=indices("scrubbable"),
        is_plane=tuple(o.has("plane") for o in scene.objects), is_scrubber=tuple(o.has("scrubber") for o in scene.objects),
        container_elevation_deg=tuple(elevation), lids=lids,
        samplers=tuple(tuple((prop, ACTIVITIES_OF_PROPERTY[prop]) for prop in ACTIVITIES_OF_PROPERTY if o.has(prop))
                       for o in scene.objects))


def _curve(times: FloatArray, horizon_s: float, scrub_points: int) -> tuple[FloatArray, FloatArray, FloatArray,
                                                                            FloatArray]:
    """(curve parameter (F,), Bernstein basis (4, F), scrubbing waypoint times, the null poses (1, F, 7))."""
    key = (float(horizon_s), int(scrub_points), times.tobytes())
    curve = _CURVES.get(key)
    if curve is None:
        s = curve_parameter(times, horizon_s)
        curve = (s, np.ascontiguousarray(bernstein_basis(s)), np.linspace(0.0, horizon_s, scrub_points + 1),
                 np.full((1, times.size, 7), np.nan))
        if len(_CURVES) > 64:
            _CURVES.clear()
        _CURVES[key] = curve
    return curve


def rejection_sample(weights: FloatArray, positive: bool, count: int, rng: np.random.Generator, *,
                     batch: int = 64, max_rounds: int = 1000) -> IntArray:
    """``samplers.importance_sample`` of ``weights`` already in [0, 1]; ``positive``: whether any is > 0."""
    if weights.size == 0 or not positive or count <= 0:
        return np.zeros(0, dtype=np.int64)
    chosen: list[IntArray] = []
    found = 0
    for _ in range(max_rounds):
        draws = rng.integers(0, weights.size, size=batch)
        accepted = draws[weights[draws] > rng.random(batch)]
        chosen.append(accepted)
        found += accepted.size
        if found >= count:
            break
    return (chosen[0] if len(chosen) == 1 else np.concatenate(chosen))[:count].astype(np.int64, copy=False)


def ready() -> bool:
    """Whether the compiled samplers run: kernels are on, and every kernel compiled (or loaded from
    numba's cache) here once, before a sampler draws (a failure midway would have spent draws)."""
    if not enabled():
        return False
    if not _READY:
        _READY.append(compiled_or_reference("anticipation samplers", warm_up, lambda: False))
    return _READY[0]


def compiled_trajectories(state: SceneState, rng: np.random.Generator, times: FloatArray, horizon_s: float,
                          config: SamplerConfig, activities: tuple[str, ...]) -> Trajectories:
    """``samplers.reference_trajectories`` through the kernels: the same draws, the same trajectories."""
    constants = scene_constants(state.scene, sampler_constants)
    s, basis, waypoint_times, null = _curve(times, horizon_s, config.scrub_points)
    geometry = (times, s, basis, waypoint_times)
    blocks: list[Block] = []
    candidates = state.candidates()
    if (not candidates or config.always_reach) and "reaching" in activities:
        _reach(state, constants, rng, geometry, config, blocks)
    for candidate in candidates:
        for prop, prop_activities in constants.samplers[candidate.object_index]:
            if any(a in activities for a in prop_activities):
                _OBJECT_SAMPLERS[prop](state, constants, candidate, rng, geometry, config, blocks)
    if "null" in activities:
        blocks.append(("null", MOVES.index("nothing"), [-1], [-1], null))
    kept = [b for b in blocks if b[0] in activities]
    if not kept:
        return Trajectories.empty(times)
    return Trajectories(tuple(b[0] for b in kept for _ in b[2]),
                        np.array([b[1] for b in kept for _ in b[2]], dtype=np.int64),
                        np.array([i for b in kept for i in b[2]], dtype=np.int64),
                        np.array([h for b in kept for h in b[3]], dtype=np.int64),
                        times, np.concatenate([b[4] for b in kept]))


#: The times after now (F,), their curve parameter (F,), its Bernstein basis (4, F), the scrubbing waypoint times.
Geometry = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def _arctan2(y: float, x: float) -> float:
    """NumPy's ``arctan2`` (a SIMD implementation that the C library's, which kernels call, may
    differ from in the last bit): the samplers' every ``arctan2`` runs here, between kernels."""
    return float(np.arctan2(y, x))


def _yaw(pose: FloatArray, on_side: bool) -> float:
    return _arctan2(*yaw_inputs(pose, on_side))


def _splines(splines: tuple[FloatArray, ...], geometry: Geometry, config: SamplerConfig) -> FloatArray:
    """The poses (K, F, 7) of the curves of :func:`spline_arrays`, their slerp angles by NumPy."""
    _, s, basis, _ = geometry
    theta = 2.0 * np.arctan2(splines[5][:, 0], splines[5][:, 1])
    poses: FloatArray = spline_poses(*splines[:5], theta, config.bezier_normal_m, basis, s)
    return poses


def _reach(state: SceneState, constants: SamplerConstants, rng: np.random.Generator, geometry: Geometry,
           config: SamplerConfig, blocks: list[Block]) -> None:
    hands = np.array(state.hands, dtype=np.int64)
    if hands.size == 0:
        return
    values, cells, hand_rows, found, positive = reach_candidates(
        state.objects, constants.movable, constants.side_starts, constants.side_centres, state.joints, hands,
        HEATMAP_RANGE_M)
    picked = rejection_sample(values, positive, config.samples_per_activity, rng) if found else _NO_INDEX
    if picked.size:
        splines, owners, moving = reach_ends(picked, cells, hand_rows, constants.side_objects, constants.side_centres,
                                             constants.side_normals, state.objects, hands, state.joints,
                                             state.joints_before, config.reach_offset_m)
        blocks.append(("reaching", _HAND, owners.tolist(), moving.tolist(), _splines(splines, geometry, config)))


def _place(state: SceneState, constants: SamplerConstants, candidate: Candidate, rng: np.random.Generator,
           geometry: Geometry, config: SamplerConfig, blocks: list[Block]) -> None:
    obj = candidate.object_index
    pose = state.objects[obj]
    values, rows, owners, used, positive = plane_cells(state.objects, constants.planes, obj, constants.top_starts,
                                                       constants.top_uv, pose, constants.sizes, HEATMAP_RANGE_M)
    picked = rejection_sample(values, positive, config.samples_per_activity, rng) if used else _NO_INDEX
    if picked.size:
        on_side = constants.is_scrubber[obj]
        splines = place_ends(picked, rows, owners, constants.top_centres, constants.top_normals, state.objects, pose,
                             state.objects_before[obj], constants.sizes[obj], on_side, _yaw(pose, on_side))
        blocks.append(("placing", _OBJECT, [obj] * picked.size, [candidate.hand] * picked.size,
                       _splines(splines, geometry, config)))


def _drink(state: SceneState, constants: SamplerConstants, candidate: Candidate, rng: np.random.Generator,
           geometry: Geometry, config: SamplerConfig, blocks: list[Block]) -> None:
    obj, count = candidate.object_index, config.samples_per_activity
    if state.head is None or not tracked(state.joints[state.head]):
        return
    position_noise = rng.normal(0.0, config.drink_position_std_m, size=(count, 3))
    tilt_deg = rng.normal(config.drink_tilt_deg, config.drink_tilt_std_deg, size=count)
    splines = drink_ends(state.joints[state.head], state.objects[obj], state.objects_before[obj], position_noise,
                         tilt_deg, _yaw(state.objects[obj], False), config.mouth_forward_m, config.mouth_below_m)
    blocks.append(("drinking", _OBJECT, [obj] * count, [candidate.hand] * count, _splines(splines, geometry, config)))


def _pour(state: SceneState, constants: SamplerConstants, candidate: Candidate, rng: np.random.Generator,
          geometry: Geometry, config: SamplerConfig, blocks: list[Block]) -> None:
    obj = candidate.object_index
    targets, scores, positive = targets_in_range(state.objects, constants.sizes, constants.pourto, obj,
                                                 config.pour_range_m)
    picked = targets[rejection_sample(scores, positive, config.samples_per_activity, rng)]
    if picked.size == 0:
        return
    position_noise = rng.normal(size=(picked.size, 3))
    tilt_deg = rng.normal(config.pour_tilt_deg, config.pour_tilt_std_deg, size=picked.size)
    splines = pour_ends(state.objects[obj], state.objects_before[obj], state.objects, constants.sizes, picked,
                        position_noise, tilt_deg, _yaw(state.objects[obj], False), config.pour_height_m,
                        config.pour_spread)
    blocks.append(("pouring", _OBJECT, [obj] * picked.size, [candidate.hand] * picked.size,
                   _splines(splines, geometry, config)))


def _scrub(state: SceneState, constants: SamplerConstants, candidate: Candidate, rng: np.random.Generator,
           geometry: Geometry, config: SamplerConfig, blocks: list[Block]) -> None:
    times, _, _, waypoint_times = geometry
    obj, sizes = candidate.object_index, constants.sizes
    targets, scores, positive = targets_in_range(state.objects, sizes, constants.scrubbable, obj,
                                                 config.scrub_range_m)
    pose, length, viewer = state.objects[obj], float(sizes[obj, 2]), state.joints[candidate.hand]
    for target in targets[rejection_sample(scores, positive, config.samples_per_activity, rng)].tolist():
        target_pose, inside = state.objects[target], not constants.is_plane[target]
        if inside:
            points = rng.uniform(-1.0, 1.0, size=(config.scrub_points, 3))
            elevation = constants.container_elevation_deg[target]
        else:
            start = constants.top_starts[constants.plane_row[target]]
            values, any_positive = scrub_cells(pose, length, target_pose, sizes[target], constants.top_uv, start,
                                               constants.top_starts[constants.plane_row[target] + 1], HEATMAP_RANGE_M)
            points = constants.top_centres[start + rejection_sample(values, any_positive, config.scrub_points, rng)]
            elevation = config.scrub_plane_elevation_deg
        if points.shape[0] == 0:
            continue
        elevation_deg = rng.normal(elevation, config.scrub_elevation_std_deg)
        turn = _arctan2(*scrub_turn(pose, length, target_pose, viewer, elevation_deg))
        waypoints, stroke, slerp_args = scrub_stroke(pose, length, target_pose, sizes[target], points, inside, viewer,
                                                     elevation_deg, turn)
        poses = scrub_poses(pose, stroke, waypoints, 2.0 * _arctan2(slerp_args[0], slerp_args[1]), times,
                            waypoint_times)
        blocks.append(("scrubbing", _OBJECT, [obj], [candidate.hand], poses[None]))


def _lid(state: SceneState, constants: SamplerConstants, candidate: Candidate, rng: np.random.Generator,
         geometry: Geometry, config: SamplerConfig, blocks: list[Block]) -> None:
    _, s, _, _ = geometry
    lid = candidate.object_index
    if lid not in constants.lids:
        return
    base, axis, hinge = constants.lids[lid]
    if base < 0:
        state.scene.index(state.scene.objects[lid].lid.base)  # type: ignore[union-attr]  # raises as the reference
    if not tracked(state.objects[base]):
        return
    angle = 2.0 * np.arctan2(*lid_angle_inputs(state.objects[base], state.objects[lid], axis))
    now = float(np.pi - np.mod(np.pi - angle, 2.0 * np.pi))  # state.lid_angle
    if not math.isfinite(now):
        return
    if now < math.pi:
        targets = rng.uniform(max(now, 0.0), np.pi, size=config.samples_per_activity)
        poses = lid_poses(state.objects[base], state.objects[lid], axis, hinge, now, targets, s, False)
        blocks.append(("opening", _OBJECT, [lid] * targets.size, [candidate.hand] * targets.size, poses))
    if now > config.lid_closed_deg * DEG:
        poses = lid_poses(state.objects[base], state.objects[lid], axis, hinge, now, s, s, True)
        blocks.append(("closing", _OBJECT, [lid], [candidate.hand], poses))


_OBJECT_SAMPLERS = {"movable": _place, "drinkable": _drink, "pourable": _pour, "scrubber": _scrub, "openable": _lid}
