"""Compiled kernels of the trajectory samplers: the deterministic geometry between their random draws.

:mod:`hara.anticipation.compiled_samplers` draws every random number in Python, with the same
calls on the same generator as the NumPy samplers of :mod:`hara.anticipation.samplers`; what lies
between two draws (heatmap values of box-face cells, candidate distances, Bezier curves and
slerp, upright and tilted orientations, lid poses, scrubbing waypoints) is one kernel call here,
and so are the poses of :func:`hara.anticipation.state.scene_state` and the distances of its
candidates. All kernels live in this one module because numba's cache keys a kernel on its own
file only: a kernel compiled into another module's cached kernel would go stale unnoticed.

Each kernel computes what the NumPy code of :mod:`hara.geometry`, :mod:`hara.features.heatmaps`
and the samplers computes for one element, with the same operations in the same order (sums left
to right, as NumPy reduces a last axis of 3 or 4; ``np.maximum``-like NaN handling; a quaternion
normalized wherever NumPy normalizes it), so that the results match bit for bit. Two functions
are left to NumPy because its SIMD implementations differ from the C library's in the last bit:
``arctan2`` (the kernels return its arguments, ``*_inputs``/``*_args``, and take the angles) and
the ``pow`` of the Bezier basis (the caller passes :func:`~hara.anticipation.trajectories.bernstein_basis`).
``sin``, ``cos`` and ``sqrt`` agree.

Conventions: a quaternion is a 4-tuple ``(x, y, z, w)`` (normalized by every function that reads
it, as in :mod:`hara.geometry`), a vector a 3-tuple, a pose a row ``(7,)`` of an array.
"""

from __future__ import annotations

import math

import numpy as np

from hara.jit import kernel

#: Below this sine slerp interpolates linearly (``hara.geometry``'s threshold).
SLERP_EPS = 1e-9
UP = (0.0, 0.0, 1.0)
DEG = math.pi / 180.0  # np.radians(x) is x * (pi / 180)


# --------------------------------------------------------------------------------------
# Quaternions and vectors


@kernel
def unit(q):  # type: ignore[no-untyped-def]
    """``q / |q|`` (``geometry._normalize``); a zero quaternion gives NaN."""
    length = math.sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3])
    return (q[0] / length, q[1] / length, q[2] / length, q[3] / length)


@kernel
def rotate(q, v):  # type: ignore[no-untyped-def]
    """``geometry.rotate_vectors(q, v)``."""
    return rotate_unit(unit(q), v)


@kernel
def rotate_unit(u, v):  # type: ignore[no-untyped-def]
    """:func:`rotate` by ``u = unit(q)`` (normalized once for many vectors: the same numbers)."""
    x, y, z, w = u
    tx, ty, tz = 2.0 * (y * v[2] - z * v[1]), 2.0 * (z * v[0] - x * v[2]), 2.0 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx))


@kernel
def cross(a, b):  # type: ignore[no-untyped-def]
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def dot(a, b) -> float:  # type: ignore[no-untyped-def]
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]


@kernel
def norm(v) -> float:  # type: ignore[no-untyped-def]
    return math.sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2])


@kernel
def compose(a, b):  # type: ignore[no-untyped-def]
    """``geometry.compose_quaternions(a, b)``: ``b`` first, then ``a``."""
    w = a[3] * b[3] - ((a[0] * b[0] + a[1] * b[1]) + a[2] * b[2])
    c = cross(a, b)
    return unit(((a[3] * b[0] + b[3] * a[0]) + c[0], (a[3] * b[1] + b[3] * a[1]) + c[1],
                 (a[3] * b[2] + b[3] * a[2]) + c[2], w))


@kernel
def invert(q):  # type: ignore[no-untyped-def]
    """``geometry.invert_quaternions(q)``."""
    x, y, z, w = unit(q)
    return (-x, -y, -z, w)


@kernel
def axis_angle(axis, angle: float):  # type: ignore[no-untyped-def]
    """``geometry.axis_angle_quaternions(axis, angle)`` (not normalized)."""
    half = 0.5 * angle
    sine = math.sin(half)
    return (axis[0] * sine, axis[1] * sine, axis[2] * sine, math.cos(half))


@kernel
def yaw_quaternion(yaw: float):  # type: ignore[no-untyped-def]
    half = 0.5 * yaw
    return (0.0, 0.0, math.sin(half), math.cos(half))


@kernel
def yaw_inputs(pose, on_side: bool):  # type: ignore[no-untyped-def]
    """The ``(y, x)`` of ``samplers._upright``'s yaw: of the local x axis, or of the local z axis on its side."""
    axis = rotate(orientation(pose), (0.0, 0.0, 1.0) if on_side else (1.0, 0.0, 0.0))
    return axis[1], axis[0]


@kernel
def upright(yaw: float, on_side: bool):  # type: ignore[no-untyped-def]
    """``samplers._upright``: upright with the heading ``yaw`` kept, or lying with local z along it."""
    if not on_side:
        return yaw_quaternion(yaw)
    return compose(yaw_quaternion(yaw), axis_angle((0.0, 1.0, 0.0), math.pi / 2))


@kernel
def rest_height(q, size) -> float:  # type: ignore[no-untyped-def]
    """``geometry.rest_height(q, size)``: half the vertical extent of the box."""
    x, y, z, w = unit(q)
    r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    return 0.5 * ((abs(r20) * size[0] + abs(r21) * size[1]) + abs(r22) * size[2])


@kernel
def horizontal_direction(frm, to, fallback):  # type: ignore[no-untyped-def]
    """``samplers.horizontal_direction``: unit horizontal direction, ``fallback`` when vertical."""
    d = ((to[0] - frm[0]) * 1.0, (to[1] - frm[1]) * 1.0, (to[2] - frm[2]) * 0.0)
    length = norm(d)
    if not length > 1e-6:
        return (fallback[0], fallback[1], fallback[2])
    return (d[0] / length, d[1] / length, d[2] / length)  # np.maximum(length, 1e-12) is length here


@kernel
def turn_axis(a, b):  # type: ignore[no-untyped-def]
    """``samplers.rotation_between`` up to its ``arctan2``: (unit axis, sine, cosine) of the turn from ``a`` to ``b``."""
    axis = cross(a, b)
    sine = norm(axis)
    if not sine > 1e-9:
        axis = cross(a, (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0))
    length = norm(axis)
    return (axis[0] / length, axis[1] / length, axis[2] / length), sine, dot(a, b)


@kernel
def slerp_ends(q0, q1):  # type: ignore[no-untyped-def]
    """``geometry.slerp_quaternions``'s unit ends (``q1`` flipped onto ``q0``'s side) and its angle's
    ``arctan2`` arguments ``(|b - a|, |b + a|)`` (the angle is ``2 arctan2(...)``)."""
    a, b = unit(q0), unit(q1)
    if ((a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]) + a[3] * b[3] < 0.0:
        b = (-b[0], -b[1], -b[2], -b[3])
    d0, d1, d2, d3 = b[0] - a[0], b[1] - a[1], b[2] - a[2], b[3] - a[3]
    s0, s1, s2, s3 = b[0] + a[0], b[1] + a[1], b[2] + a[2], b[3] + a[3]
    return a, b, (math.sqrt(((d0 * d0 + d1 * d1) + d2 * d2) + d3 * d3),
                  math.sqrt(((s0 * s0 + s1 * s1) + s2 * s2) + s3 * s3))


@kernel
def slerp_at(a, b, theta: float, sine: float, t: float):  # type: ignore[no-untyped-def]
    if sine < SLERP_EPS:
        c0, c1 = 1.0 - t, t
    else:
        c0, c1 = math.sin((1.0 - t) * theta) / sine, math.sin(t * theta) / sine
    return unit((c0 * a[0] + c1 * b[0], c0 * a[1] + c1 * b[1], c0 * a[2] + c1 * b[2], c0 * a[3] + c1 * b[3]))


# --------------------------------------------------------------------------------------
# Poses, boxes, heatmap cells


@kernel
def position(pose):  # type: ignore[no-untyped-def]
    return (pose[0], pose[1], pose[2])


@kernel
def orientation(pose):  # type: ignore[no-untyped-def]
    return (pose[3], pose[4], pose[5], pose[6])


@kernel
def transform_point(pose, v):  # type: ignore[no-untyped-def]
    """``geometry.transform_points(pose, v)``."""
    return transform_unit(pose, unit(orientation(pose)), v)


@kernel
def transform_unit(pose, u, v):  # type: ignore[no-untyped-def]
    """:func:`transform_point` with the pose's quaternion normalized once, ``u``."""
    r = rotate_unit(u, v)
    return (pose[0] + r[0], pose[1] + r[1], pose[2] + r[2])


@kernel
def cell(pose, u, local_centres, local_normals, c: int):  # type: ignore[no-untyped-def]
    """World centre and normal of cell ``c`` (rows of the local cell arrays) of the box at ``pose`` (``u`` its unit quaternion)."""
    centre = transform_unit(pose, u, (local_centres[c, 0], local_centres[c, 1], local_centres[c, 2]))
    return centre, rotate_unit(u, (local_normals[c, 0], local_normals[c, 1], local_normals[c, 2]))


@kernel
def to_local(pose, point):  # type: ignore[no-untyped-def]
    """``geometry.inverse_transform_points(pose, point)``."""
    return rotate(invert(orientation(pose)), (point[0] - pose[0], point[1] - pose[1], point[2] - pose[2]))


@kernel
def tracked(pose) -> bool:  # type: ignore[no-untyped-def]
    for i in range(pose.shape[0]):
        if not math.isfinite(pose[i]):
            return False
    return True


@kernel
def excess(value: float, half: float) -> float:
    """``np.maximum(abs(value) - half, 0)``: NaN stays NaN."""
    out = abs(value) - half
    return 0.0 if out < 0.0 else out


@kernel
def box_distance(point, pose, size) -> float:  # type: ignore[no-untyped-def]
    """``geometry.point_box_distances``: from a world point to the solid box, 0 inside."""
    local = to_local(pose, point)
    e0, e1, e2 = excess(local[0], 0.5 * size[0]), excess(local[1], 0.5 * size[1]), excess(local[2], 0.5 * size[2])
    return math.sqrt((e0 * e0 + e1 * e1) + e2 * e2)


@kernel
def heat(distance: float, range_m: float) -> float:
    """``heatmaps._values``: ``1 - min(distance, range) / range``, 0 for NaN."""
    if distance != distance:
        return 0.0
    return 1.0 - (distance if distance < range_m else range_m) / range_m


@kernel
def plane_xy(plane, size, point):  # type: ignore[no-untyped-def]
    """``heatmaps.plane_coordinates``: the point in the plane's top-face coordinates (x, y)."""
    local = to_local(plane, point)
    return (local[0] - 0.0, local[1] - 0.0)


@kernel
def spline_arrays(count: int):  # type: ignore[no-untyped-def]
    """Room for K curves of ``samplers._spline_poses``: start and earlier poses (K, 7), ends and end
    normals (K, 3), end orientations (K, 4) and the ``arctan2`` arguments of their slerp angles (K, 2)."""
    return (np.empty((count, 7)), np.empty((count, 7)), np.empty((count, 3)), np.empty((count, 3)),
            np.empty((count, 4)), np.empty((count, 2)))


@kernel
def set_spline(splines, k: int, start, before, end, normal, end_orientation) -> None:  # type: ignore[no-untyped-def]
    """Row ``k`` of :func:`spline_arrays`: a curve from pose ``start`` (7,) to ``end``, ending turned to ``end_orientation``."""
    starts, befores, ends, normals, end_orientations, slerp_args = splines
    for i in range(7):
        starts[k, i], befores[k, i] = start[i], before[i]
    for i in range(3):
        ends[k, i], normals[k, i] = end[i], normal[i]
    for i in range(4):
        end_orientations[k, i] = end_orientation[i]
    slerp_args[k, 0], slerp_args[k, 1] = slerp_ends(orientation(start), end_orientation)[2]


@kernel
def spline_poses(starts, befores, ends, normals, end_orientations, theta, bezier_normal_m: float, basis,
                 s):  # type: ignore[no-untyped-def]
    """``samplers._spline_poses`` of the curves of :func:`spline_arrays`: poses (K, F, 7).

    The Bezier curve runs from the start position (the second control point continues the
    motion since ``befores``) to the end (the third control point lies ``bezier_normal_m`` out
    along the end normal); the orientation slerps from the start's to the end's by the angles
    ``theta`` (K,). ``basis`` (4, F) holds the Bernstein polynomials at the curve parameters ``s``.
    """
    poses = np.empty((starts.shape[0], s.shape[0], 7))
    for k in range(starts.shape[0]):
        start, before, end, normal = starts[k], befores[k], ends[k], normals[k]
        p0 = position(start)
        p1 = (p0[0] + (start[0] - before[0]), p0[1] + (start[1] - before[1]), p0[2] + (start[2] - before[2]))
        p2 = (end[0] + bezier_normal_m * normal[0], end[1] + bezier_normal_m * normal[1],
              end[2] + bezier_normal_m * normal[2])
        a, b, _ = slerp_ends(orientation(start), (end_orientations[k, 0], end_orientations[k, 1],
                                                  end_orientations[k, 2], end_orientations[k, 3]))
        sine = math.sin(theta[k])
        for f in range(s.shape[0]):
            c0, c1, c2, c3 = basis[0, f], basis[1, f], basis[2, f], basis[3, f]
            for i in range(3):
                poses[k, f, i] = ((c0 * p0[i] + c1 * p1[i]) + c2 * p2[i]) + c3 * end[i]
            q = slerp_at(a, b, theta[k], sine, s[f])
            poses[k, f, 3], poses[k, f, 4], poses[k, f, 5], poses[k, f, 6] = q[0], q[1], q[2], q[3]
    return poses


# --------------------------------------------------------------------------------------
# Candidates


@kernel
def nearest_objects(joints, hands, objects, sizes, has_property):  # type: ignore[no-untyped-def]
    """Per property row ``p`` of ``has_property`` (P, N) and hand: the nearest such object (box distance).

    Returns (index (P, H) int64, -1 where every distance is NaN; distance (P, H), metres): the
    first smallest finite distance, as ``np.nanargmin`` over ``state.hand_distances()``.
    """
    properties, count = has_property.shape[0], hands.shape[0]
    index = np.full((properties, count), -1, dtype=np.int64)
    distance = np.full((properties, count), np.nan)
    for row in range(count):
        point = position(joints[hands[row]])
        for obj in range(objects.shape[0]):
            d = box_distance(point, objects[obj], sizes[obj])
            if not math.isfinite(d):
                continue
            for p in range(properties):
                if has_property[p, obj] and (index[p, row] < 0 or d < distance[p, row]):
                    index[p, row], distance[p, row] = obj, d
    return index, distance


@kernel
def state_poses(object_poses, joint_poses, now: int, before: int, hands):  # type: ignore[no-untyped-def]
    """``state.scene_state``'s poses: objects and joints at frame ``now`` (copies), at frame ``before``
    (where tracked there, else now's), and whether each of the ``hands`` joints is tracked now."""
    objects, joints = object_poses[now].copy(), joint_poses[now].copy()
    objects_before, joints_before = object_poses[before].copy(), joint_poses[before].copy()
    for earlier, current in ((objects_before, objects), (joints_before, joints)):
        for i in range(earlier.shape[0]):
            for j in range(earlier.shape[1]):
                if not math.isfinite(earlier[i, j]):
                    earlier[i, j] = current[i, j]
    tracked_hands = np.zeros(hands.shape[0], dtype=np.bool_)
    for h in range(hands.shape[0]):
        tracked_hands[h] = tracked(joints[hands[h]])
    return objects, joints, objects_before, joints_before, tracked_hands


@kernel
def targets_in_range(objects, sizes, with_property, obj: int, range_m: float):  # type: ignore[no-untyped-def]
    """``samplers._targets_in_range``: (targets, scores ``1 - d / range``, any score positive)."""
    targets = np.zeros(with_property.shape[0], dtype=np.int64)
    scores = np.zeros(with_property.shape[0])
    found, positive = 0, False
    point = position(objects[obj])
    for i in with_property:
        if i == obj or not tracked(objects[i]):
            continue
        d = box_distance(point, objects[i], sizes[i])
        if d <= range_m:
            targets[found], scores[found] = i, 1.0 - d / range_m
            positive = positive or scores[found] > 0.0
            found += 1
    return targets[:found], scores[:found], positive


# --------------------------------------------------------------------------------------
# Reaching and placing


@kernel
def reach_candidates(objects, movable, cell_starts, local_centres, joints, hands,
                     range_m: float):  # type: ignore[no-untyped-def]
    """The candidates of reaching in the order (object, hand, cell), as ``sample_reaching`` lists them.

    ``cell_starts`` (M + 1,) and ``local_centres`` (C, 3): the side-face cells of the movable
    objects ``movable`` (M,) in their box frames. Returns (values, cell rows, hand rows, tracked
    movable objects found, any value positive).
    """
    total = 0
    for m in range(movable.shape[0]):
        if tracked(objects[movable[m]]):
            total += (cell_starts[m + 1] - cell_starts[m]) * hands.shape[0]
    values = np.zeros(total)
    cells = np.zeros(total, dtype=np.int64)
    hand_rows = np.zeros(total, dtype=np.int64)
    n, found, positive = 0, 0, False
    for m in range(movable.shape[0]):
        pose = objects[movable[m]]
        if not tracked(pose):
            continue
        found += 1
        u = unit(orientation(pose))
        for h in range(hands.shape[0]):
            target = position(joints[hands[h]])
            for c in range(cell_starts[m], cell_starts[m + 1]):
                centre = transform_unit(pose, u, (local_centres[c, 0], local_centres[c, 1], local_centres[c, 2]))
                values[n] = heat(norm((centre[0] - target[0], centre[1] - target[1], centre[2] - target[2])), range_m)
                positive = positive or values[n] > 0.0
                cells[n], hand_rows[n] = c, h
                n += 1
    return values, cells, hand_rows, found, positive


@kernel
def reach_ends(picked, cells, hand_rows, cell_objects, local_centres, local_normals, objects, hands, joints,
               joints_before, offset_m: float):  # type: ignore[no-untyped-def]
    """Reaching curves to the picked candidates (:func:`spline_arrays`), their objects and hand joints (K,)."""
    count = picked.shape[0]
    splines = spline_arrays(count)
    owners, moving = np.empty(count, dtype=np.int64), np.empty(count, dtype=np.int64)
    for k in range(count):
        c, hand = cells[picked[k]], hands[hand_rows[picked[k]]]
        owners[k], moving[k] = cell_objects[c], hand
        pose = objects[cell_objects[c]]
        centre, normal = cell(pose, unit(orientation(pose)), local_centres, local_normals, c)
        end = (centre[0] + offset_m * normal[0], centre[1] + offset_m * normal[1], centre[2] + offset_m * normal[2])
        set_spline(splines, k, joints[hand], joints_before[hand], end, normal, orientation(joints[hand]))
    return splines, owners, moving


@kernel
def plane_cells(objects, planes, exclude: int, cell_starts, local_uv, point, sizes,
                range_m: float):  # type: ignore[no-untyped-def]
    """The top-face cells of the tracked ``planes`` (P,) but ``exclude``, valued by ``point``'s plane coordinates.

    As ``box_cells(..., faces=("top",))`` and ``plane_values(plane_coordinates(...))`` in
    ``sample_placing``. Returns (values (C,), each cell's row in the local cell arrays (C,) and
    plane object (C,), planes used, any value positive).
    """
    total = 0
    for p in range(planes.shape[0]):
        if planes[p] != exclude and tracked(objects[planes[p]]):
            total += cell_starts[p + 1] - cell_starts[p]
    values, rows, owners = np.zeros(total), np.zeros(total, dtype=np.int64), np.zeros(total, dtype=np.int64)
    n, used, positive = 0, 0, False
    for p in range(planes.shape[0]):
        pose = objects[planes[p]]
        if planes[p] == exclude or not tracked(pose):
            continue
        used += 1
        xy = plane_xy(pose, sizes[planes[p]], point)
        for c in range(cell_starts[p], cell_starts[p + 1]):
            du, dv = local_uv[c, 0] - xy[0], local_uv[c, 1] - xy[1]
            values[n] = heat(math.sqrt(du * du + dv * dv), range_m)
            positive = positive or values[n] > 0.0
            rows[n], owners[n] = c, planes[p]
            n += 1
    return values, rows, owners, used, positive


@kernel
def place_ends(picked, rows, owners, local_centres, local_normals, objects, pose, before, size, on_side: bool,
               yaw: float):  # type: ignore[no-untyped-def]
    """Placing curves (:func:`spline_arrays`) of the object at ``pose`` onto the picked cells of
    :func:`plane_cells`, resting upright (or on its side) with the heading ``yaw`` kept."""
    splines = spline_arrays(picked.shape[0])
    rest = upright(yaw, on_side)
    height = rest_height(rest, size)
    for k in range(picked.shape[0]):
        plane = objects[owners[picked[k]]]
        centre, normal = cell(plane, unit(orientation(plane)), local_centres, local_normals, rows[picked[k]])
        end = (centre[0] + normal[0] * height, centre[1] + normal[1] * height, centre[2] + normal[2] * height)
        set_spline(splines, k, pose, before, end, normal, rest)
    return splines


# --------------------------------------------------------------------------------------
# Drinking and pouring: the object carried upright and tilted (samplers._tilted)


@kernel
def tilted(axis, angle: float, yaw: float):  # type: ignore[no-untyped-def]
    """Upright with the heading ``yaw``, then tilted about ``axis`` by ``angle`` (radians)."""
    return compose(axis_angle(axis, angle), upright(yaw, False))


@kernel
def drink_ends(head, pose, before, position_noise, tilt_deg, yaw: float, forward_m: float,
               below_m: float):  # type: ignore[no-untyped-def]
    """``sample_drinking``'s curves (:func:`spline_arrays`) after its draws: ``position_noise`` (K, 3) m,
    ``tilt_deg`` (K,); ``yaw`` the cup's heading."""
    facing = rotate(orientation(head), (1.0, 0.0, 0.0))
    forward = horizontal_direction(position(head), position(pose), (facing[0] * 1.0, facing[1] * 1.0, facing[2] * 0.0))
    mouth = ((head[0] + forward_m * forward[0]) - below_m * UP[0], (head[1] + forward_m * forward[1]) - below_m * UP[1],
             (head[2] + forward_m * forward[2]) - below_m * UP[2])
    axis = cross(UP, (-forward[0], -forward[1], -forward[2]))
    splines = spline_arrays(tilt_deg.shape[0])
    for k in range(tilt_deg.shape[0]):
        end = (mouth[0] + position_noise[k, 0], mouth[1] + position_noise[k, 1], mouth[2] + position_noise[k, 2])
        set_spline(splines, k, pose, before, end, (0.0, 0.0, 0.0), tilted(axis, tilt_deg[k] * DEG, yaw))
    return splines


@kernel
def pour_ends(pose, before, objects, sizes, picked, position_noise, tilt_deg, yaw: float, height_m: float,
              spread: float):  # type: ignore[no-untyped-def]
    """``sample_pouring``'s curves (:func:`spline_arrays`) after its draws: over the containers ``picked`` (K,)."""
    splines = spline_arrays(picked.shape[0])
    for k in range(picked.shape[0]):
        container, size = objects[picked[k]], sizes[picked[k]]
        lift = size[2] / 2 + height_m
        above = (container[0] + UP[0] * lift, container[1] + UP[1] * lift, container[2] + UP[2] * lift)
        width = spread * (size[0] if size[0] <= size[1] else size[1])
        end = (above[0] + position_noise[k, 0] * width, above[1] + position_noise[k, 1] * width,
               above[2] + position_noise[k, 2] * (0.2 * width))
        toward = horizontal_direction(position(pose), position(container), (1.0, 0.0, 0.0))
        set_spline(splines, k, pose, before, end, (0.0, 0.0, 0.0), tilted(cross(UP, toward), tilt_deg[k] * DEG, yaw))
    return splines


# --------------------------------------------------------------------------------------
# Scrubbing


@kernel
def scrub_cells(scrubber, length: float, target, size, local_uv, start: int, stop: int,
                range_m: float):  # type: ignore[no-untyped-def]
    """``plane_heatmap`` values (C,) of a plane target's top cells (``start:stop`` of the local cell
    arrays) for the scrubber's +z end, and whether any is positive."""
    xy = plane_xy(target, size, transform_point(scrubber, (0.0, 0.0, length / 2)))
    values = np.zeros(stop - start)
    positive = False
    for c in range(start, stop):
        du, dv = local_uv[c, 0] - xy[0], local_uv[c, 1] - xy[1]
        values[c - start] = heat(math.sqrt(du * du + dv * dv), range_m)
        positive = positive or values[c - start] > 0.0
    return values, positive


@kernel
def interp(x: float, xp, fp, axis: int) -> float:  # type: ignore[no-untyped-def]
    """``np.interp(x, xp, fp[:, axis])`` for increasing ``xp`` (NumPy's formula, its NaN retry included)."""
    last = xp.shape[0] - 1
    if x != x:
        return x
    if x < xp[0]:
        return fp[0, axis]
    if x >= xp[last]:
        return fp[last, axis]
    j = 0
    while xp[j + 1] <= x:
        j += 1
    if xp[j] == x:
        return fp[j, axis]
    slope = (fp[j + 1, axis] - fp[j, axis]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j, axis]
    if out != out:
        out = slope * (x - xp[j + 1]) + fp[j + 1, axis]
        if out != out and fp[j, axis] == fp[j + 1, axis]:
            out = fp[j, axis]
    return out


@kernel
def scrub_aim(scrubber, length: float, target, viewer, elevation_deg: float):  # type: ignore[no-untyped-def]
    """The scrubber's tip (its end nearer the target, local), the tip's current direction and the
    stick direction it turns to (``elevation_deg`` below the horizontal, towards the target as seen
    from ``viewer``), as ``sample_scrubbing`` has them."""
    half = length / 2
    ends = ((0.0, 0.0, half), (0.0, 0.0, -half))
    tip0, tip1 = transform_point(scrubber, ends[0]), transform_point(scrubber, ends[1])
    near0 = norm((tip0[0] - target[0], tip0[1] - target[1], tip0[2] - target[2]))
    near1 = norm((tip1[0] - target[0], tip1[1] - target[1], tip1[2] - target[2]))
    tip = ends[1] if near0 == near0 and (near1 != near1 or near1 < near0) else ends[0]  # np.argmin
    e = elevation_deg * DEG
    toward = horizontal_direction(position(viewer), position(target), (1.0, 0.0, 0.0))
    stick = (toward[0] * math.cos(e) - UP[0] * math.sin(e), toward[1] * math.cos(e) - UP[1] * math.sin(e),
             toward[2] * math.cos(e) - UP[2] * math.sin(e))
    tip_length = norm(tip)
    current = rotate(orientation(scrubber), (tip[0] / tip_length, tip[1] / tip_length, tip[2] / tip_length))
    return tip, current, stick


@kernel
def scrub_turn(scrubber, length: float, target, viewer, elevation_deg: float):  # type: ignore[no-untyped-def]
    """The ``arctan2`` arguments (sine, cosine) of the turn of the tip onto the stick (:func:`scrub_aim`)."""
    _, current, stick = scrub_aim(scrubber, length, target, viewer, elevation_deg)
    _, sine, cosine = turn_axis(current, stick)
    return sine, cosine


@kernel
def scrub_stroke(scrubber, length: float, target, size, points, inside: bool, viewer, elevation_deg: float,
                 turn: float):  # type: ignore[no-untyped-def]
    """The scrubber's waypoints (P + 1, 3) (its centre now, then with the tip on each stroke point),
    its stroke orientation (4,) (turned by ``turn`` radians) and the ``arctan2`` arguments (2,)
    of the slerp onto it.

    ``points`` (P, 3): the stroke points in the target's frame (cell centres of a plane's top),
    or with ``inside`` the uniform draws in [-1, 1) that place them inside the container.
    """
    tip, current, stick = scrub_aim(scrubber, length, target, viewer, elevation_deg)
    axis, _, _ = turn_axis(current, stick)
    stroke = compose(axis_angle(axis, turn), orientation(scrubber))
    offset = rotate(stroke, tip)
    scale = (0.6 * (size[0] / 2), 0.6 * (size[1] / 2), max(size[2] / 2 - 0.02, 0.0))
    u = unit(orientation(target))
    waypoints = np.empty((points.shape[0] + 1, 3))
    waypoints[0, 0], waypoints[0, 1], waypoints[0, 2] = scrubber[0], scrubber[1], scrubber[2]
    for j in range(points.shape[0]):
        local = (points[j, 0], points[j, 1], points[j, 2])
        if inside:
            local = (local[0] * scale[0], local[1] * scale[1], local[2] * scale[2])
        point = transform_unit(target, u, local)
        for d in range(3):
            waypoints[j + 1, d] = point[d] - offset[d]
    slerp_args = slerp_ends(orientation(scrubber), stroke)[2]
    return waypoints, np.array([stroke[0], stroke[1], stroke[2], stroke[3]]), np.array([slerp_args[0], slerp_args[1]])


@kernel
def scrub_poses(scrubber, stroke, waypoints, theta: float, times, waypoint_times):  # type: ignore[no-untyped-def]
    """One scrubbing trajectory (F, 7): straight legs between the waypoints at ``waypoint_times``, the
    scrubber turning to ``stroke`` (by the slerp angle ``theta``) on the first leg."""
    knots = waypoint_times[:waypoints.shape[0]]
    a, b, _ = slerp_ends(orientation(scrubber), (stroke[0], stroke[1], stroke[2], stroke[3]))
    sine = math.sin(theta)
    poses = np.empty((times.shape[0], 7))
    for f in range(times.shape[0]):
        for d in range(3):
            poses[f, d] = interp(times[f], knots, waypoints, d)
        leg = times[f] / waypoint_times[1]
        leg = 0.0 if leg < 0.0 else (1.0 if leg > 1.0 else leg)
        poses[f, 3], poses[f, 4], poses[f, 5], poses[f, 6] = slerp_at(a, b, theta, sine, leg)
    return poses


# --------------------------------------------------------------------------------------
# Lids


@kernel
def lid_angle_inputs(base, lid, axis):  # type: ignore[no-untyped-def]
    """The ``arctan2`` arguments of ``state.lid_angle``: the lid's rotation relative to its base, as
    (its vector part along the unit hinge ``axis``, its scalar part)."""
    relative = compose(invert(orientation(base)), orientation(lid))
    return (relative[0] * axis[0] + relative[1] * axis[1]) + relative[2] * axis[2], relative[3]


@kernel
def compose_pose(a, b):  # type: ignore[no-untyped-def]
    """``geometry.compose_poses`` of poses given as (position, quaternion) tuples."""
    r = rotate(a[1], b[0])
    return ((a[0][0] + r[0], a[0][1] + r[1], a[0][2] + r[2]), compose(a[1], b[1]))


@kernel
def invert_pose(a):  # type: ignore[no-untyped-def]
    """``geometry.invert_poses`` (the quaternion conjugated, not normalized)."""
    q = (-a[1][0], -a[1][1], -a[1][2], a[1][3])
    r = rotate(q, a[0])
    return ((-r[0], -r[1], -r[2]), q)


@kernel
def hinged(axis, hinge, angle: float):  # type: ignore[no-untyped-def]
    """The lid frame turned by ``angle`` about the hinge, in the closed lid's frame (``lid_poses.hinged``)."""
    rotation = axis_angle(axis, angle)
    r = rotate(rotation, hinge)
    return ((hinge[0] - r[0], hinge[1] - r[1], hinge[2] - r[2]), rotation)


@kernel
def lid_poses(base, lid, axis, hinge, now: float, targets, s, closing: bool):  # type: ignore[no-untyped-def]
    """``samplers.lid_poses`` for the angles of opening (``now`` to each of ``targets`` (K,), along ``s``)
    or, with ``closing``, of closing (``now`` to 0): poses (K, F, 7), or (1, F, 7) closing."""
    base_pose = (position(base), orientation(base))
    axis_t, hinge_t = (axis[0], axis[1], axis[2]), (hinge[0], hinge[1], hinge[2])
    closed = compose_pose(compose_pose(invert_pose(base_pose), (position(lid), orientation(lid))),
                          invert_pose(hinged(axis_t, hinge_t, now)))
    count = 1 if closing else targets.shape[0]
    poses = np.empty((count, s.shape[0], 7))
    for k in range(count):
        for f in range(s.shape[0]):
            angle = now * (1.0 - s[f]) if closing else now + (targets[k] - now) * s[f]
            pose = compose_pose(base_pose, compose_pose(closed, hinged(axis_t, hinge_t, angle)))
            poses[k, f, 0], poses[k, f, 1], poses[k, f, 2] = pose[0]
            poses[k, f, 3], poses[k, f, 4], poses[k, f, 5], poses[k, f, 6] = pose[1]
    return poses


# --------------------------------------------------------------------------------------


def warm_up() -> bool:
    """Call every kernel once on small arrays of the types the samplers pass (compiling or loading them)."""
    objects = np.tile([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0], (3, 1))
    sizes, one = np.full((3, 3), 0.1), np.ones(1)
    index, hands, points, s = np.zeros(1, dtype=np.int64), np.arange(1, dtype=np.int64), np.zeros((1, 3)), np.ones(1)
    basis, pose, starts = np.ones((4, 1)), objects[0], np.array([0, 1], dtype=np.int64)
    nearest_objects(objects, hands, objects, sizes, np.ones((2, 3), dtype=np.bool_))
    state_poses(objects[None], objects[None], 0, 0, hands)
    targets_in_range(objects, sizes, index, 1, 1.0)
    reach_candidates(objects, index, starts, points, objects, hands, 1.0)
    splines = reach_ends(index, index, index, index, points, points, objects, hands, objects, objects, 0.1)[0]
    spline_poses(*splines[:5], one, 0.1, basis, s)
    plane_cells(objects, index, 1, starts, points[:, :2].copy(), pose, sizes, 1.0)
    place_ends(index, index, index, points, points, objects, pose, pose, sizes[0], True, 0.5)
    drink_ends(pose, pose, pose, points, one, 0.5, 0.1, 0.1)
    pour_ends(pose, pose, objects, sizes, index, points, one, 0.5, 0.1, 0.1)
    scrub_cells(pose, 0.1, pose, sizes[0], points[:, :2].copy(), 0, 1, 1.0)
    scrub_turn(pose, 0.1, pose, pose, 45.0)
    waypoints, stroke, _ = scrub_stroke(pose, 0.1, pose, sizes[0], points, True, pose, 45.0, 0.5)
    scrub_poses(pose, stroke, waypoints, 0.5, s, np.array([0.0, 1.0]))
    lid_angle_inputs(pose, pose, sizes[0])
    lid_poses(pose, pose, sizes[0], sizes[0], 0.5, s, s, False)
    return bool(tracked(pose)) and bool(yaw_inputs(pose, True)[0] == 0.0)
