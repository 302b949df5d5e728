"""The compiled SVM vector's kernels: :func:`svm_kernel` and the scalar geometry it calls (one
box, one ray, one pair at a time). :mod:`hara.features.compiled` is the documented interface.

All of them live in this one module because numba's cache keys a kernel on its own file only:
a kernel compiled into another module's cached kernel would go stale unnoticed when edited.

Each function computes what its vectorized counterpart in :mod:`hara.features._kernels`
computes for one element, with the same operations in the same order (sums of three
terms left to right, NaN-propagating minima and maxima like ``np.minimum``), so that the
compiled vector matches the NumPy one bit for bit; only ``arctan2`` may differ in the last
bit, where NumPy uses a SIMD implementation and numba the C library's.

Arrays here are frame-first and small: a rotation is a ``(3, 3)`` matrix ``R[c, d]``
(row ``c``, column ``d``, mapping local to world coordinates), a point ``(3,)`` in metres.
"""

from __future__ import annotations

import math

import numpy as np

from hara.jit import kernel


@kernel
def nan_max(a: float, b: float) -> float:
    """``np.maximum(a, b)``: NaN when either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@kernel
def nan_min(a: float, b: float) -> float:
    """``np.minimum(a, b)``: NaN when either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@kernel
def rotation_matrix(quaternion, out) -> None:  # type: ignore[no-untyped-def]
    """Write the rotation matrix of ``quaternion`` (4,) ``(x, y, z, w)`` into ``out`` (3, 3).

    The formula of :func:`hara.features._kernels.rotation_components`: each entry of
    ``R - I`` is two products ``q_a q_b`` times +-2 over ``|q|^2`` (a zero quaternion gives NaN).
    """
    x, y, z, w = quaternion[0], quaternion[1], quaternion[2], quaternion[3]
    norm2 = x * x + y * y + z * z + w * w
    if not norm2 > 0.0:
        norm2 = math.nan
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out[0, 0] = (-2.0 * yy + -2.0 * zz) / norm2 + 1.0
    out[0, 1] = (2.0 * xy + -2.0 * wz) / norm2
    out[0, 2] = (2.0 * xz + 2.0 * wy) / norm2
    out[1, 0] = (2.0 * xy + 2.0 * wz) / norm2
    out[1, 1] = (-2.0 * xx + -2.0 * zz) / norm2 + 1.0
    out[1, 2] = (2.0 * yz + -2.0 * wx) / norm2
    out[2, 0] = (2.0 * xz + -2.0 * wy) / norm2
    out[2, 1] = (2.0 * yz + 2.0 * wx) / norm2
    out[2, 2] = (-2.0 * xx + -2.0 * yy) / norm2 + 1.0


@kernel
def tilt_angle(rotation) -> float:  # type: ignore[no-untyped-def]
    """Angle between the top-face normal (column 2) and world +z, radians in ``[0, pi]``."""
    return math.atan2(math.hypot(rotation[0, 2], rotation[1, 2]), rotation[2, 2])


@kernel
def local_component(point, position, rotation, d: int) -> float:  # type: ignore[no-untyped-def]
    """Component ``d`` of ``R^T (point - position)``: the world point in the box frame."""
    return ((point[0] - position[0]) * rotation[0, d] + (point[1] - position[1]) * rotation[1, d]
            + (point[2] - position[2]) * rotation[2, d])


@kernel
def point_box_distance(point, position, rotation, half) -> float:  # type: ignore[no-untyped-def]
    """Distance (m) from a world point (3,) to the solid box; exactly 0 inside."""
    e0 = _excess(local_component(point, position, rotation, 0), half[0])
    e1 = _excess(local_component(point, position, rotation, 1), half[1])
    e2 = _excess(local_component(point, position, rotation, 2), half[2])
    return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@kernel
def point_distance(a, b) -> float:  # type: ignore[no-untyped-def]
    """Euclidean distance between two points (3,)."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@kernel
def _slab(o: float, d: float, h: float, eps: float):  # type: ignore[no-untyped-def]
    """Slab times of one axis: (enter, leave, weight, the knot at entry) as the vectorized kernel has them."""
    flat = abs(d) < eps
    inverse = 1.0 / (1.0 if flat else d)
    t_plus = (h - o) * inverse
    t_minus = (-h - o) * inverse
    enter = -math.inf if flat else nan_min(t_plus, t_minus)
    leave = nan_max(t_plus, t_minus)
    weight = 0.0 if flat else d * d
    return enter, leave, weight, 0.0 if flat else enter


@kernel
def _slope(knot: float, slab0, slab1, slab2) -> float:  # type: ignore[no-untyped-def]
    """Half the derivative of the squared distance at ``knot``, summed over the axes in order."""
    slope = slab0[2] * (knot - nan_min(nan_max(knot, slab0[0]), slab0[1]))
    slope = slope + slab1[2] * (knot - nan_min(nan_max(knot, slab1[0]), slab1[1]))
    return slope + slab2[2] * (knot - nan_min(nan_max(knot, slab2[0]), slab2[1]))


@kernel
def _bracket(knot: float, slope: float, bounds):  # type: ignore[no-untyped-def]
    """``bounds`` (k_lo, s_lo, k_hi, s_hi) updated with one knot and its slope."""
    if slope < 0.0:
        return nan_max(bounds[0], knot), nan_max(bounds[1], slope), bounds[2], bounds[3]
    return bounds[0], bounds[1], nan_min(bounds[2], knot), nan_min(bounds[3], slope)


@kernel
def _excess(value: float, h: float) -> float:
    """``np.maximum(abs(value) - h, 0)``: NaN stays NaN."""
    excess = abs(value) - h
    return 0.0 if excess < 0.0 else excess


@kernel
def ray_box_distance(origin, direction, position, rotation, half, constants):  # type: ignore[no-untyped-def]
    """(distance, entry) between a world ray and a solid box, as ``_kernels.ray_box_distances``.

    ``origin`` (3,) in metres, ``direction`` (3,) unit (or zero) in world coordinates; the
    box is ``position`` (3,), ``rotation`` (3, 3), ``half`` (3,); ``constants`` (2,) holds
    ``_DIRECTION_EPS`` and ``_HIT_TOLERANCE_M`` (m). Distance is NaN when the box
    lies behind the origin and exactly 0 for a hit; entry is the ray parameter where a hit
    enters the box (0 from inside), +inf for a miss.
    """
    o0 = local_component(origin, position, rotation, 0)
    o1 = local_component(origin, position, rotation, 1)
    o2 = local_component(origin, position, rotation, 2)
    d0 = direction[0] * rotation[0, 0] + direction[1] * rotation[1, 0] + direction[2] * rotation[2, 0]
    d1 = direction[0] * rotation[0, 1] + direction[1] * rotation[1, 1] + direction[2] * rotation[2, 1]
    d2 = direction[0] * rotation[0, 2] + direction[1] * rotation[1, 2] + direction[2] * rotation[2, 2]
    eps = constants[0]
    slab0, slab1, slab2 = _slab(o0, d0, half[0], eps), _slab(o1, d1, half[1], eps), _slab(o2, d2, half[2], eps)
    bounds = (-math.inf, -math.inf, math.inf, math.inf)
    for knot in (slab0[3], slab1[3], slab2[3], slab0[1], slab1[1], slab2[1]):
        bounds = _bracket(knot, _slope(knot, slab0, slab1, slab2), bounds)
    k_lo, s_lo, k_hi, s_hi = bounds
    if s_lo > -math.inf:
        t_best = k_lo + (-s_lo / (s_hi - s_lo)) * (k_hi - k_lo)
    else:
        t_best = k_hi
    t_best = nan_max(t_best, 0.0)
    e0, e1, e2 = _excess(o0 + t_best * d0, half[0]), _excess(o1 + t_best * d1, half[1]), _excess(o2 + t_best * d2, half[2])
    distance = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    behind = (half[0] * abs(d0) - o0 * d0) + (half[1] * abs(d1) - o1 * d1) + (half[2] * abs(d2) - o2 * d2)
    entry = math.inf
    if distance < constants[1]:
        entry = nan_max(nan_max(nan_max(slab0[0], slab1[0]), slab2[0]), 0.0)
        distance = 0.0
    if behind < 0.0:
        distance = math.nan
    return distance, entry


@kernel
def _scaled_axis(rotation_a, half_a, rotation_b, m: int, d: int) -> float:  # type: ignore[no-untyped-def]
    """Component ``d`` in b's frame of a's axis ``m`` scaled by its half extent (the einsum's order)."""
    return (rotation_a[0, m] * half_a[m] * rotation_b[0, d] + rotation_a[1, m] * half_a[m] * rotation_b[1, d]
            + rotation_a[2, m] * half_a[m] * rotation_b[2, d])


@kernel
def _corner_squared(s0: float, s1: float, s2: float, u0, u1, u2, centre, half_b) -> float:  # type: ignore[no-untyped-def]
    """Squared distance of the corner ``centre + s0 u0 + s1 u1 + s2 u2`` to box b (all in b's frame)."""
    e0 = _excess(s0 * u0[0] + s1 * u1[0] + s2 * u2[0] + centre[0], half_b[0])
    e1 = _excess(s0 * u0[1] + s1 * u1[1] + s2 * u2[1] + centre[1], half_b[1])
    e2 = _excess(s0 * u0[2] + s1 * u1[2] + s2 * u2[2] + centre[2], half_b[2])
    return e0 * e0 + e1 * e1 + e2 * e2


@kernel
def box_pair_measure(position_a, rotation_a, half_a, position_b, rotation_b, half_b, with_angle: bool):  # type: ignore[no-untyped-def]
    """(corner distance, normal angle, centre distance) of boxes a and b, as ``_kernels.box_pair_measures``.

    Positions (3,) in metres, rotations (3, 3), half extents (3,). The corner distance is the
    smallest distance (m) of a's 8 corners to the solid box b, the angle (radians) that
    between the top normals (NaN unless ``with_angle``), the centre distance (m) that
    between the centres.
    """
    centre = (local_component(position_a, position_b, rotation_b, 0),
              local_component(position_a, position_b, rotation_b, 1),
              local_component(position_a, position_b, rotation_b, 2))
    u0 = (_scaled_axis(rotation_a, half_a, rotation_b, 0, 0), _scaled_axis(rotation_a, half_a, rotation_b, 0, 1),
          _scaled_axis(rotation_a, half_a, rotation_b, 0, 2))
    u1 = (_scaled_axis(rotation_a, half_a, rotation_b, 1, 0), _scaled_axis(rotation_a, half_a, rotation_b, 1, 1),
          _scaled_axis(rotation_a, half_a, rotation_b, 1, 2))
    u2 = (_scaled_axis(rotation_a, half_a, rotation_b, 2, 0), _scaled_axis(rotation_a, half_a, rotation_b, 2, 1),
          _scaled_axis(rotation_a, half_a, rotation_b, 2, 2))
    normal_angle = math.atan2(math.hypot(u2[0], u2[1]), u2[2]) if with_angle else math.nan
    # The corners in the order of _kernels._CORNER_SIGNS (x slowest, z fastest); the minimum keeps NaN.
    smallest = _corner_squared(-1.0, -1.0, -1.0, u0, u1, u2, centre, half_b)
    smallest = nan_min(smallest, _corner_squared(-1.0, -1.0, 1.0, u0, u1, u2, centre, half_b))
    smallest = nan_min(smallest, _corner_squared(-1.0, 1.0, -1.0, u0, u1, u2, centre, half_b))
    smallest = nan_min(smallest, _corner_squared(-1.0, 1.0, 1.0, u0, u1, u2, centre, half_b))
    smallest = nan_min(smallest, _corner_squared(1.0, -1.0, -1.0, u0, u1, u2, centre, half_b))
    smallest = nan_min(smallest, _corner_squared(1.0, -1.0, 1.0, u0, u1, u2, centre, half_b))
    smallest = nan_min(smallest, _corner_squared(1.0, 1.0, -1.0, u0, u1, u2, centre, half_b))
    smallest = nan_min(smallest, _corner_squared(1.0, 1.0, 1.0, u0, u1, u2, centre, half_b))
    centre_distance = math.sqrt(centre[0] * centre[0] + centre[1] * centre[1] + centre[2] * centre[2])
    return math.sqrt(smallest), normal_angle, centre_distance


@kernel
def normal_angle(rotation_a, half_a, rotation_b) -> float:  # type: ignore[no-untyped-def]
    """The normal angle of :func:`box_pair_measure` alone (radians)."""
    return math.atan2(math.hypot(_scaled_axis(rotation_a, half_a, rotation_b, 2, 0),
                                 _scaled_axis(rotation_a, half_a, rotation_b, 2, 1)),
                      _scaled_axis(rotation_a, half_a, rotation_b, 2, 2))


@kernel
def tie_less(a: float, b: float) -> bool:
    """``a`` sorts before ``b`` in NumPy's order (NaN last, NaNs equal)."""
    return a < b or (a == a and b != b)


@kernel
def nearest(keys, ties, out) -> None:  # type: ignore[no-untyped-def]
    """Write into ``out`` (count,) the indices of the ``count`` smallest finite ``keys`` (N,).

    The order of :func:`hara.features.svm.nearest_indices`: by key, then by ``ties`` (N,)
    with NaN last, then by index; slots without a finite key get -1.
    """
    count = out.shape[0]
    filled = 0
    for j in range(keys.shape[0]):
        key = keys[j]
        if not math.isfinite(key):
            continue
        tie = ties[j]
        position = filled
        while position > 0:  # insertion: an equal (key, tie) keeps the lower index first
            other = out[position - 1]
            if key < keys[other] or (key == keys[other] and tie_less(tie, ties[other])):
                position -= 1
            else:
                break
        if position >= count:
            continue
        last = filled if filled < count else count - 1
        for k in range(last, position, -1):
            out[k] = out[k - 1]
        out[position] = j
        if filled < count:
            filled += 1
    for k in range(filled, count):
        out[k] = -1


# --------------------------------------------------------------------------------------
# The SVM kernel (in this module with the geometry it calls: numba's cache does not see
# changes in another module's kernels)


@kernel
def _object_measures(poses, joints, origins, far_points, half, constants, rotations, measures):  # type: ignore[no-untyped-def]
    """Rotations (F, N, 3, 3) and the 8 rows of ``ObjectMeasures`` per frame and object (F, N, 8)."""
    frames, count = poses.shape[0], poses.shape[1]
    direction = np.empty(3)
    for f in range(frames):
        for c in range(3):
            direction[c] = far_points[f, c] - origins[f, c]
        length = math.sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2])
        if not length > 0.0:  # a zero direction stays zero, NaN stays NaN
            length = 1.0
        for c in range(3):
            direction[c] = direction[c] / length
        for i in range(count):
            rotation = rotations[f, i]
            rotation_matrix(poses[f, i, 3:7], rotation)
            position = poses[f, i, 0:3]
            row = measures[f, i]
            row[0] = tilt_angle(rotation)
            row[1], row[5] = ray_box_distance(origins[f], direction, position, rotation, half[i], constants)
            for j in range(3):
                row[2 + j] = point_box_distance(joints[f, j], position, rotation, half[i])
            row[6] = point_distance(joints[f, 1], position)
            row[7] = point_distance(joints[f, 2], position)


@kernel
def _put(values, valid, s: int, column: int, value: float) -> None:  # type: ignore[no-untyped-def]
    if math.isfinite(value):
        values[s, column] = value
        valid[s, column] = True


@kernel
def _put_changes(values, valid, s: int, column: int, now: float, past, scales) -> None:  # type: ignore[no-untyped-def]
    """The value at ``t`` and its scaled changes against ``past`` (L,), at ``column`` onwards."""
    _put(values, valid, s, column, now)
    for lag in range(past.shape[0]):
        _put(values, valid, s, column + 1 + lag, (now - past[lag]) * scales[lag])


#: Frames times objects squared up to which the kernel keeps the lag frames' pairs (16 MB).
_PAIR_CACHE_MAX = 1 << 20


@kernel
def svm_kernel(poses, joints, origins, far_points, half, props, table, distance_scales, angle_scales,  # type: ignore[no-untyped-def]
               constants, values, valid, primaries, references) -> None:
    """Fill ``values``/``valid`` (S, 684), zeroed, ``primaries`` (S, 9) and ``references`` (S, 9, 3).

    The arguments are those of :func:`hara.features.compiled.svm_feature_arrays`, contiguous:
    ``poses`` (F, N, 7), ``joints`` (F, 3, 3), ``origins`` and ``far_points`` (F, 3), ``half``
    (N, 3), ``props`` (N, P), ``table`` (S, 1 + L) int64; ``distance_scales`` and
    ``angle_scales`` (L,) scale the temporal changes, ``constants`` (2,) see
    :func:`ray_box_distance`.
    """
    frames, count = poses.shape[0], poses.shape[1]
    samples, lags = table.shape[0], table.shape[1] - 1
    groups, per_group = 3, primaries.shape[1] // 3
    per_primary = references.shape[2]
    n_props = props.shape[1]
    width = 1 + lags
    slot_width = n_props + 5 * width + per_primary * (n_props + 2 * width)
    rotations = np.empty((frames, count, 3, 3))
    measures = np.empty((frames, count, 8))
    _object_measures(poses, joints, origins, far_points, half, constants, rotations, measures)
    keys = np.empty(count)
    ties = np.empty(count)
    # Per sample, each primary's row of pair measures at t: corner distance, centre distance.
    rows = np.empty((count, count, 2))
    row_of = np.full(count, -1, dtype=np.int64)
    first_slot = np.full(count, -1, dtype=np.int64)  # the slot of this sample that an object filled first
    # Pairs at the lag frames (distance, angle), kept when samples share frames (a grid, the
    # rollout's common past) unless that takes too much memory.
    cached = frames * count * count <= _PAIR_CACHE_MAX
    pair_cache = np.empty((frames if cached else 0, count, count, 2))
    pair_known = np.zeros((frames if cached else 0, count, count), dtype=np.bool_)
    past = np.empty(lags)
    past_angle = np.empty(lags)
    for s in range(samples):
        now = table[s, 0]
        # Primaries: gaze distance (tie: gaze entry), left and right hand distance (tie: centre).
        for g in range(groups):
            for i in range(count):
                keys[i] = measures[now, i, (1, 3, 4)[g]] if now >= 0 else math.nan
                ties[i] = measures[now, i, (5, 6, 7)[g]] if now >= 0 else math.nan
            nearest(keys, ties, primaries[s, g * per_group:(g + 1) * per_group])
        for p in range(primaries.shape[1]):
            prim = primaries[s, p]
            base = p * slot_width
            if prim < 0:
                references[s, p, :] = -1
                continue
            if row_of[prim] == s:  # a slot of another group holds the same object: the same columns
                q = first_slot[prim]
                references[s, p, :] = references[s, q, :]
                values[s, base:base + slot_width] = values[s, q * slot_width:(q + 1) * slot_width]
                valid[s, base:base + slot_width] = valid[s, q * slot_width:(q + 1) * slot_width]
                continue
            row_of[prim] = s
            first_slot[prim] = p
            for j in range(count):  # the pair row at t
                if j == prim:
                    rows[prim, j, 0] = rows[prim, j, 1] = math.nan
                else:  # only the chosen references need their angle
                    d, _, c = box_pair_measure(poses[now, prim, 0:3], rotations[now, prim], half[prim],
                                               poses[now, j, 0:3], rotations[now, j], half[j], False)
                    rows[prim, j, 0], rows[prim, j, 1] = d, c
            nearest(rows[prim, :, 0], rows[prim, :, 1], references[s, p])
            for k in range(n_props):
                _put(values, valid, s, base + k, props[prim, k])
            for feature in range(5):
                for lag in range(lags):
                    frame = table[s, 1 + lag]
                    past[lag] = measures[frame, prim, feature] if frame >= 0 else math.nan
                _put_changes(values, valid, s, base + n_props + feature * width, measures[now, prim, feature], past,
                             angle_scales if feature == 0 else distance_scales)
            for r in range(per_primary):
                ref = references[s, p, r]
                if ref < 0:
                    continue
                column = base + n_props + 5 * width + r * (n_props + 2 * width)
                for k in range(n_props):
                    _put(values, valid, s, column + k, props[ref, k])
                for lag in range(lags):
                    frame = table[s, 1 + lag]
                    if frame >= 0 and cached and pair_known[frame, prim, ref]:
                        past[lag], past_angle[lag] = pair_cache[frame, prim, ref, 0], pair_cache[frame, prim, ref, 1]
                    elif frame >= 0:
                        past[lag], past_angle[lag], _ = box_pair_measure(
                            poses[frame, prim, 0:3], rotations[frame, prim], half[prim],
                            poses[frame, ref, 0:3], rotations[frame, ref], half[ref], True)
                        if cached:
                            pair_known[frame, prim, ref] = True
                            pair_cache[frame, prim, ref, 0], pair_cache[frame, prim, ref, 1] = past[lag], past_angle[lag]
                    else:
                        past[lag] = past_angle[lag] = math.nan
                _put_changes(values, valid, s, column + n_props, rows[prim, ref, 0], past, distance_scales)
                _put_changes(values, valid, s, column + n_props + width,
                             normal_angle(rotations[now, prim], half[prim], rotations[now, ref]), past_angle, angle_scales)
