"""Vectorized rigid-body geometry for motion-capture data.

Conventions
-----------
* Units are metres and radians; the world frame has z pointing up.
* Quaternions are ``(x, y, z, w)`` with the scalar **last** (the order of
  :meth:`scipy.spatial.transform.Rotation.as_quat`). Inputs need not be unit
  length; every function normalizes them first.
* A pose is a ``(..., 7)`` array: position ``(x, y, z)`` followed by the
  orientation quaternion ``(x, y, z, w)``. It maps the local coordinates of a
  frame to world coordinates: ``world = position + rotate(q, local)``.
* A box is given by its pose (centre and orientation) and its size
  ``(..., 3)``: the full extents along its local x, y and z axes. The *top
  face* is the face at local ``z = +size_z / 2``.
* Everything is float64 and vectorized over leading axes with NumPy
  broadcasting between arguments. NaN inputs (missing tracking data)
  propagate to NaN outputs; nothing raises or warns because of them.

The module has no dependencies inside :mod:`hara` and holds only pure
functions.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

__all__ = [
    "angles_between_normals", "axis_angle_quaternions", "box_corners", "compose_poses", "compose_quaternions",
    "corner_box_distances", "inverse_transform_points", "invert_poses", "invert_quaternions",
    "matrices_from_quaternions", "point_box_distances", "points_in_plane_frames",
    "quaternions_from_matrices", "ray_box_distances", "ray_plane_intersections",
    "relative_orientations", "rest_height", "rotate_vectors", "slerp_quaternions", "tilt_angles",
    "top_normals", "transform_points", "yaw_quaternions",
]

FloatArray = NDArray[np.float64]

#: Sign patterns of the 8 box corners, shape (8, 3). Corner ``k`` has signs
#: ``(sx, sy, sz)`` with ``k = 4 * ix + 2 * iy + iz`` and ``i = 0`` for the
#: negative side, ``1`` for the positive side.
_CORNER_SIGNS: FloatArray = np.array(
    list(itertools.product((-1.0, 1.0), repeat=3)), dtype=np.float64
)

#: Below this |sin(angle)| slerp falls back to linear interpolation.
_SLERP_EPS = 1e-9
#: Below this |cos(angle)| between ray and plane normal the ray is parallel.
_PARALLEL_EPS = 1e-12
#: Largest ray parameter (m) considered by ray_box_distances.
_T_CAP = 1e100


# --- helpers ----------


def _as_float(x: npt.ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _normalize(v: FloatArray) -> FloatArray:
    """Scale vectors along the last axis to unit length (zero -> NaN)."""
    length = np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))  # np.linalg.norm's sum, without its overhead
    with np.errstate(invalid="ignore", divide="ignore"):
        out: FloatArray = v / length
    return out


def cross(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Cross products of 3-vectors along the last axis, broadcast, shape (..., 3).

    The same as ``np.cross`` for 3-vectors, at a fraction of its overhead on small arrays
    (the anticipation samplers call it many times per step).
    """
    a_, b_ = _as_float(a), _as_float(b)
    ax, ay, az = a_[..., 0], a_[..., 1], a_[..., 2]
    bx, by, bz = b_[..., 0], b_[..., 1], b_[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _canonical(q: FloatArray) -> FloatArray:
    """Flip quaternions so that ``w >= 0``."""
    out: FloatArray = np.where(q[..., 3:4] < 0.0, -q, q)
    return out


def _split_poses(poses: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    p = _as_float(poses)
    return p[..., :3], p[..., 3:7]


def _ray_in_box_frame(
    origins: npt.ArrayLike, far_points: npt.ArrayLike, poses: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Ray origin and unit direction in the local frame of ``poses``.

    A zero direction stays zero; NaN stays NaN.
    """
    o_world = _as_float(origins)
    _, q = _split_poses(poses)
    o = inverse_transform_points(poses, o_world)
    d = rotate_vectors(invert_quaternions(q), _as_float(far_points) - o_world)
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    nonzero = n > 0.0
    d = np.where(nonzero, d / np.where(nonzero, n, 1.0), d)
    return o, d


# --- quaternions and rotations ----------


def matrices_from_quaternions(q: npt.ArrayLike) -> FloatArray:
    """Rotation matrices from quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions ``(x, y, z, w)``, scalar last; normalized internally.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rotation matrices ``R`` such that ``R @ v`` rotates ``v``.
    """
    qn = _normalize(_as_float(q))
    x, y, z, w = qn[..., 0], qn[..., 1], qn[..., 2], qn[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    r = np.stack(
        [
            1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
        ],
        axis=-1,
    )
    return r.reshape(qn.shape[:-1] + (3, 3))


def quaternions_from_matrices(R: npt.ArrayLike) -> FloatArray:
    """Unit quaternions from rotation matrices.

    Uses Shepperd's method: of the four algebraically equivalent formulas,
    each element uses the one whose pivot (``trace``, ``R00``, ``R11`` or
    ``R22``) is largest, which keeps it well conditioned for every rotation,
    including half turns.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions ``(x, y, z, w)``, scalar last, with ``w >= 0``.
    """
    m = _as_float(R)
    r00, r01, r02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    r10, r11, r12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    r20, r21, r22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    tr = r00 + r11 + r22
    # Row k is 4 * pivot_k * q, with pivot x, y, z, w respectively.
    cand = np.stack(
        [
            np.stack([1.0 + 2.0 * r00 - tr, r01 + r10, r02 + r20, r21 - r12], -1),
            np.stack([r01 + r10, 1.0 + 2.0 * r11 - tr, r12 + r21, r02 - r20], -1),
            np.stack([r02 + r20, r12 + r21, 1.0 + 2.0 * r22 - tr, r10 - r01], -1),
            np.stack([r21 - r12, r02 - r20, r10 - r01, 1.0 + tr], -1),
        ],
        axis=-2,
    )
    choice = np.asarray(np.argmax(np.stack([r00, r11, r22, tr], -1), axis=-1))
    q = np.take_along_axis(cand, choice[..., None, None], axis=-2)[..., 0, :]
    return _canonical(_normalize(q))


def rotate_vectors(q: npt.ArrayLike, v: npt.ArrayLike) -> FloatArray:
    """Apply rotations to vectors.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions ``(x, y, z, w)``; normalized internally.
    v : array_like, shape (..., 3)
        Vectors (any unit).

    Returns
    -------
    ndarray, shape (..., 3)
        Rotated vectors (same unit as ``v``).
    """
    qn = _normalize(_as_float(q))
    vv = _as_float(v)
    x, y, z, w = qn[..., 0], qn[..., 1], qn[..., 2], qn[..., 3]
    vx, vy, vz = vv[..., 0], vv[..., 1], vv[..., 2]
    # v + w t + u x t with t = 2 u x v, written out per component (u = the vector part).
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return np.stack([vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz),
                     vz + w * tz + (x * ty - y * tx)], axis=-1)


def compose_quaternions(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> FloatArray:
    """Compose rotations: apply ``q_b`` first, then ``q_a``.

    Parameters
    ----------
    q_a, q_b : array_like, shape (..., 4)
        Quaternions ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (..., 4)
        The normalized Hamilton product ``q_a * q_b`` (sign not
        canonicalized).
    """
    a, b = _as_float(q_a), _as_float(q_b)
    va, wa = a[..., :3], a[..., 3:4]
    vb, wb = b[..., :3], b[..., 3:4]
    w = wa * wb - np.sum(va * vb, axis=-1, keepdims=True)
    v = wa * vb + wb * va + cross(va, vb)
    return _normalize(np.concatenate([v, w], axis=-1))


def invert_quaternions(q: npt.ArrayLike) -> FloatArray:
    """Inverse rotations.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit conjugates ``(-x, -y, -z, w) / |q|``.
    """
    out: FloatArray = _normalize(_as_float(q)) * np.array([-1.0, -1.0, -1.0, 1.0])
    return out


def slerp_quaternions(
    q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike
) -> FloatArray:
    """Spherical linear interpolation along the shortest path.

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
        Start and end quaternions ``(x, y, z, w)``.
    t : array_like, shape (...)
        Interpolation parameter; ``0`` gives ``q0``, ``1`` gives ``q1``
        (up to sign). Values outside ``[0, 1]`` extrapolate.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions. ``q1`` is negated where needed so that the
        rotation angle travelled is at most pi. Nearly identical inputs use
        normalized linear interpolation.
    """
    a = _normalize(_as_float(q0))
    b = _normalize(_as_float(q1))
    tt = _as_float(t)[..., None]
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -b, b)
    # Angle between the 4-vectors, accurate also when it is tiny.
    theta = 2.0 * np.arctan2(
        np.linalg.norm(b - a, axis=-1, keepdims=True),
        np.linalg.norm(b + a, axis=-1, keepdims=True),
    )
    s = np.sin(theta)
    small = s < _SLERP_EPS
    safe_s = np.where(small, 1.0, s)
    c0 = np.where(small, 1.0 - tt, np.sin((1.0 - tt) * theta) / safe_s)
    c1 = np.where(small, tt, np.sin(tt * theta) / safe_s)
    return _normalize(c0 * a + c1 * b)


# --- poses and points ----------


def transform_points(poses: npt.ArrayLike, points: npt.ArrayLike) -> FloatArray:
    """Map local coordinates of the pose frames to world coordinates.

    Parameters
    ----------
    poses : array_like, shape (..., 7)
        Poses: position (m) then quaternion ``(x, y, z, w)``.
    points : array_like, shape (..., 3)
        Points in the local frame (m).

    Returns
    -------
    ndarray, shape (..., 3)
        Points in the world frame (m).
    """
    p, q = _split_poses(poses)
    out: FloatArray = p + rotate_vectors(q, points)
    return out


def inverse_transform_points(
    poses: npt.ArrayLike, points: npt.ArrayLike
) -> FloatArray:
    """Map world coordinates to the local coordinates of the pose frames.

    Parameters
    ----------
    poses : array_like, shape (..., 7)
        Poses: position (m) then quaternion ``(x, y, z, w)``.
    points : array_like, shape (..., 3)
        Points in the world frame (m).

    Returns
    -------
    ndarray, shape (..., 3)
        Points in the local frame (m).
    """
    p, q = _split_poses(poses)
    return rotate_vectors(invert_quaternions(q), _as_float(points) - p)


def points_in_plane_frames(
    points: npt.ArrayLike, plane_poses: npt.ArrayLike, plane_sizes: npt.ArrayLike
) -> FloatArray:
    """Express points in the frame of a box's top face.

    The frame has the box's orientation and its origin at the centre of the
    top face, i.e. the local box coordinates minus ``(0, 0, size_z / 2)``.

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Points in the world frame (m).
    plane_poses : array_like, shape (..., 7)
        Poses of the boxes whose top face defines the plane.
    plane_sizes : array_like, shape (..., 3)
        Full box extents along local x, y, z (m).

    Returns
    -------
    ndarray, shape (..., 3)
        ``(x, y, z)`` in the top-face frame (m); ``z`` is the height above
        the top face.
    """
    local = inverse_transform_points(plane_poses, points)
    hz = 0.5 * _as_float(plane_sizes)[..., 2]
    zero = np.zeros_like(hz)
    out: FloatArray = local - np.stack([zero, zero, hz], axis=-1)
    return out


# --- boxes ----------


def box_corners(poses: npt.ArrayLike, sizes: npt.ArrayLike) -> FloatArray:
    """World coordinates of the 8 corners of boxes.

    Parameters
    ----------
    poses : array_like, shape (..., 7)
        Box poses: centre (m) then quaternion ``(x, y, z, w)``.
    sizes : array_like, shape (..., 3)
        Full extents along local x, y, z (m).

    Returns
    -------
    ndarray, shape (..., 8, 3)
        Corners in world coordinates (m). Corner ``k = 4*ix + 2*iy + iz``
        sits at local ``(sx, sy, sz) * size / 2`` where ``i = 0`` means sign
        ``-1`` and ``i = 1`` means ``+1``.
    """
    local = _CORNER_SIGNS * (0.5 * _as_float(sizes))[..., None, :]
    return transform_points(_as_float(poses)[..., None, :], local)


def point_box_distances(
    points: npt.ArrayLike, poses: npt.ArrayLike, sizes: npt.ArrayLike
) -> FloatArray:
    """Euclidean distance from points to solid boxes.

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Points in the world frame (m).
    poses : array_like, shape (..., 7)
        Box poses: centre (m) then quaternion ``(x, y, z, w)``.
    sizes : array_like, shape (..., 3)
        Full extents along local x, y, z (m).

    Returns
    -------
    ndarray, shape (...)
        Distance (m); ``0`` for points inside or on the box.
    """
    local = inverse_transform_points(poses, points)
    excess = np.maximum(np.abs(local) - 0.5 * _as_float(sizes), 0.0)
    out: FloatArray = np.linalg.norm(excess, axis=-1)
    return out


def corner_box_distances(
    poses_a: npt.ArrayLike,
    sizes_a: npt.ArrayLike,
    poses_b: npt.ArrayLike,
    sizes_b: npt.ArrayLike,
) -> FloatArray:
    """Smallest distance from any corner of box a to the solid box b.

    A simplified object-pair distance: it is not symmetric, and it is an
    upper bound on the true box-box distance (it can be positive for
    intersecting boxes when no corner of a lies inside b).

    Parameters
    ----------
    poses_a, poses_b : array_like, shape (..., 7)
        Box poses: centre (m) then quaternion ``(x, y, z, w)``.
    sizes_a, sizes_b : array_like, shape (..., 3)
        Full extents along local x, y, z (m).

    Returns
    -------
    ndarray, shape (...)
        Distance (m).
    """
    corners = box_corners(poses_a, sizes_a)
    d = point_box_distances(
        corners, _as_float(poses_b)[..., None, :], _as_float(sizes_b)[..., None, :]
    )
    out: FloatArray = np.min(d, axis=-1)
    return out


def ray_box_distances(
    origins: npt.ArrayLike,
    far_points: npt.ArrayLike,
    poses: npt.ArrayLike,
    sizes: npt.ArrayLike,
) -> FloatArray:
    """Exact smallest distance between rays and solid boxes.

    The ray starts at ``origin`` and runs through ``far_point`` without end
    (parameter ``t >= 0``). In the box frame, with half extents ``h``, the
    squared distance of the ray point ``o + t d`` to the box is
    ``f(t) = sum_i max(0, |o_i + t d_i| - h_i) ** 2``: convex and piecewise
    quadratic, with breakpoints where a coordinate crosses ``+-h_i``. Its
    minimum over ``t >= 0`` is therefore attained at ``t = 0``, at a
    breakpoint, or at the stationary point of one quadratic piece. All these
    candidates (the stationary point of each piece clamped to that piece,
    all clamped to ``t >= 0``) are evaluated with the exact ``f`` and the
    smallest value is taken. This is exact up to rounding, with no
    iteration or sampling (``t`` is capped at 1e100 m against overflow).

    Parameters
    ----------
    origins : array_like, shape (..., 3)
        Ray origins (e.g. the eye) in the world frame (m).
    far_points : array_like, shape (..., 3)
        Any point further along each ray (m); the direction is
        ``far_point - origin``.
    poses : array_like, shape (..., 7)
        Box poses: centre (m) then quaternion ``(x, y, z, w)``.
    sizes : array_like, shape (..., 3)
        Full extents along local x, y, z (m).

    Returns
    -------
    ndarray, shape (...)
        Distance (m); ``0`` where the ray hits the box. NaN where the box
        lies behind the origin, i.e. all 8 corners have a negative
        projection onto the ray direction (undefined). A zero direction
        (``far_point == origin``) gives the distance from the origin.
    """
    o, d = _ray_in_box_frame(origins, far_points, poses)
    h = 0.5 * _as_float(sizes)
    o, d, h = np.broadcast_arrays(o, d, h)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        nz = d != 0.0
        sd = np.where(nz, d, 1.0)
        breaks = np.concatenate(
            [np.where(nz, (h - o) / sd, 0.0), np.where(nz, (-h - o) / sd, 0.0)], -1
        )
        zeros = np.zeros(o.shape[:-1] + (1,))
        # Capping t keeps near-parallel axes from overflowing (0 * inf).
        knots = np.sort(np.concatenate([zeros, np.clip(breaks, 0.0, _T_CAP)], -1))
        # Pieces [lo, hi]: between consecutive knots, and beyond the last one.
        lo = knots
        hi = np.concatenate([knots[..., 1:], np.full_like(zeros, _T_CAP)], -1)
        mid = 0.5 * (lo + hi)
        # Active axes and their signs are constant inside a piece: read at mid.
        ox, dx, hx = o[..., None, :], d[..., None, :], h[..., None, :]
        p_mid = ox + mid[..., None] * dx
        active = np.abs(p_mid) > hx
        offset = ox - np.sign(p_mid) * hx
        num = -np.sum(np.where(active, offset * dx, 0.0), -1)
        den = np.sum(np.where(active, dx * dx, 0.0), -1)
        t_stat = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), mid)
        t_stat = np.clip(t_stat, lo, hi)
        cand = np.concatenate([knots, t_stat], -1)
        pts = ox + cand[..., None] * dx
        f = np.sum(np.maximum(np.abs(pts) - hx, 0.0) ** 2, -1)
        dist = np.sqrt(np.min(f, -1))
    # Largest projection of a corner onto d is sum(h |d|) - o . d.
    behind = np.sum(h * np.abs(d), -1) - np.sum(o * d, -1) < 0.0
    out: FloatArray = np.where(behind, np.nan, dist)
    return out


def ray_plane_intersections(
    origins: npt.ArrayLike,
    far_points: npt.ArrayLike,
    plane_poses: npt.ArrayLike,
    plane_sizes: npt.ArrayLike,
) -> FloatArray:
    """Where rays meet the (infinite) plane of a box's top face.

    Parameters
    ----------
    origins : array_like, shape (..., 3)
        Ray origins in the world frame (m).
    far_points : array_like, shape (..., 3)
        Any point further along each ray (m).
    plane_poses : array_like, shape (..., 7)
        Box poses: centre (m) then quaternion ``(x, y, z, w)``.
    plane_sizes : array_like, shape (..., 3)
        Full extents along local x, y, z (m); the plane is local
        ``z = size_z / 2``.

    Returns
    -------
    ndarray, shape (..., 2)
        Hit point ``(x, y)`` in the box's local frame (m), not clipped to
        the face. NaN where the ray is parallel to the plane (including a
        zero direction) or the hit lies behind the origin (``t < 0``).
    """
    o, d = _ray_in_box_frame(origins, far_points, plane_poses)
    hz = 0.5 * _as_float(plane_sizes)[..., 2]
    dz = d[..., 2]
    parallel = np.abs(dz) < _PARALLEL_EPS
    t = (hz - o[..., 2]) / np.where(parallel, 1.0, dz)
    valid = ~parallel & (t >= 0.0)
    xy = o[..., :2] + t[..., None] * d[..., :2]
    out: FloatArray = np.where(valid[..., None], xy, np.nan)
    return out


# --- normals and orientations ----------


def top_normals(q: npt.ArrayLike) -> FloatArray:
    """Unit normals of the top faces (local +z axes) in the world frame.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Orientations ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (..., 3)
        Unit vectors ``(x, y, z)``.
    """
    qn = _normalize(_as_float(q))
    x, y, z, w = qn[..., 0], qn[..., 1], qn[..., 2], qn[..., 3]
    return np.stack(
        [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)],
        axis=-1,
    )


def tilt_angles(q: npt.ArrayLike) -> FloatArray:
    """Angle between the top normal and world +z.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Orientations ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (...)
        Angle in radians, in ``[0, pi]`` (0 = upright, pi = upside down).
    """
    n = top_normals(q)
    out: FloatArray = np.arctan2(np.hypot(n[..., 0], n[..., 1]), n[..., 2])
    return out


def angles_between_normals(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> FloatArray:
    """Angle between the top normals of two orientations.

    Computed as ``atan2(|n_a x n_b|, n_a . n_b)``, accurate near 0 and pi.

    Parameters
    ----------
    q_a, q_b : array_like, shape (..., 4)
        Orientations ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (...)
        Angle in radians, in ``[0, pi]``.
    """
    na, nb = top_normals(q_a), top_normals(q_b)
    out: FloatArray = np.arctan2(
        np.linalg.norm(cross(na, nb), axis=-1), np.sum(na * nb, axis=-1)
    )
    return out


def relative_orientations(
    q_primary: npt.ArrayLike, q_reference: npt.ArrayLike
) -> FloatArray:
    """Orientation of the primary expressed in the reference's frame.

    Parameters
    ----------
    q_primary, q_reference : array_like, shape (..., 4)
        World orientations ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternion ``inverse(q_reference) * q_primary`` with ``w >= 0``,
        so that ``compose_quaternions(q_reference, result)`` equals
        ``q_primary`` up to sign.
    """
    return _canonical(
        compose_quaternions(invert_quaternions(q_reference), q_primary)
    )


# --------------------------------------------------------------------------------------
# Rotations from angles, and poses


def yaw_quaternions(yaw_rad: npt.ArrayLike) -> FloatArray:
    """Rotations about world z by ``yaw_rad``, shape (..., 4), (x, y, z, w)."""
    half = 0.5 * np.asarray(yaw_rad, dtype=np.float64)
    zero = np.zeros_like(half)
    return np.stack([zero, zero, np.sin(half), np.cos(half)], axis=-1)


def axis_angle_quaternions(axis: npt.ArrayLike, angle_rad: npt.ArrayLike) -> FloatArray:
    """Rotations by ``angle_rad`` about unit ``axis``.

    Parameters
    ----------
    axis : array_like, shape (..., 3)
        Unit rotation axes.
    angle_rad : array_like, shape (...)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    half = 0.5 * np.asarray(angle_rad, dtype=np.float64)
    vector = np.asarray(axis, dtype=np.float64) * np.sin(half)[..., None]
    return np.concatenate([vector, np.cos(half)[..., None]], axis=-1)


def compose_poses(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """The pose ``a * b``: frame ``b`` given in frame ``a``, expressed in the world. Shape (..., 7)."""
    pa, qa = np.asarray(a, dtype=np.float64)[..., :3], np.asarray(a, dtype=np.float64)[..., 3:]
    pb, qb = np.asarray(b, dtype=np.float64)[..., :3], np.asarray(b, dtype=np.float64)[..., 3:]
    return np.concatenate([pa + rotate_vectors(qa, pb), compose_quaternions(qa, qb)], axis=-1)


def invert_poses(a: npt.ArrayLike) -> FloatArray:
    """Inverse poses, shape (..., 7)."""
    pose = np.asarray(a, dtype=np.float64)
    q_inv = pose[..., 3:] * np.array([-1.0, -1.0, -1.0, 1.0])
    return np.concatenate([-rotate_vectors(q_inv, pose[..., :3]), q_inv], axis=-1)


def rest_height(q: npt.ArrayLike, size: npt.ArrayLike) -> FloatArray:
    """Half the vertical extent of boxes with orientations ``q``: the centre height above their support."""
    rotation = matrices_from_quaternions(q)
    out: FloatArray = 0.5 * np.sum(np.abs(rotation[..., 2, :]) * np.asarray(size, dtype=np.float64), axis=-1)
    return out
