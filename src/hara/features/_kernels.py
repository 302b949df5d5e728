"""Component-wise geometry kernels for many boxes per frame (the features' hot path).

:mod:`hara.geometry` is the reference for every formula here; these kernels compute the
same values (tests check them against it) but faster for the shapes the features need:
many frames times many boxes, or many frames times all box pairs.

Speed comes from two choices. Rotations are 3 x 3 matrices computed once per frame and
box, so no quaternion is rotated again for every point. And arrays are *component-first*:
a set of positions is ``(3, ...)``, a set of rotation matrices ``(3, 3, ...)`` with
``R[c][d]`` the element of row ``c`` and column ``d``, so every arithmetic step works on a
contiguous block of scalars and broadcasting over the leading axes (frames, primary and
reference boxes) stays cheap.

Everything is float64; NaN inputs give NaN outputs without warnings.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Ray direction components below this (of a unit direction) count as zero in the
#: ray-box kernel; the distance error is at most ``1e-12`` times the ray parameter.
_DIRECTION_EPS = 1e-12
# Reductions as bare ufunc methods: the np.sum/np.max wrappers cost more than the work on
# the small arrays of a live window.
_add, _max, _min = np.add.reduce, np.maximum.reduce, np.minimum.reduce

#: The ray-box kernel reports distances below this as 0 (a hit), metres.
_HIT_TOLERANCE_M = 1e-12

#: Sign patterns of the 8 box corners, shape (8, 3), in the corner order of
#: :func:`hara.geometry.box_corners`.
_CORNER_SIGNS: FloatArray = np.array(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)


def component_first(values: npt.ArrayLike) -> FloatArray:
    """Move the last axis to the front as a contiguous array: ``(..., k)`` -> ``(k, ...)``."""
    arr = np.asarray(values, dtype=np.float64)
    return np.ascontiguousarray(arr.transpose((arr.ndim - 1,) + tuple(range(arr.ndim - 1))))


def _rotation_map() -> FloatArray:
    """The linear map from ``q q^T`` (16 products) to ``(R - I) |q|^2`` (9 entries), shape (9, 16)."""
    m = np.zeros((3, 3, 4, 4))
    x, y, z, w = 0, 1, 2, 3

    def put(row: int, col: int, *terms: tuple[float, int, int]) -> None:
        for coefficient, a, b in terms:
            m[row, col, a, b] += coefficient

    put(0, 0, (-2, y, y), (-2, z, z))
    put(0, 1, (2, x, y), (-2, w, z))
    put(0, 2, (2, x, z), (2, w, y))
    put(1, 0, (2, x, y), (2, w, z))
    put(1, 1, (-2, x, x), (-2, z, z))
    put(1, 2, (2, y, z), (-2, w, x))
    put(2, 0, (2, x, z), (-2, w, y))
    put(2, 1, (2, y, z), (2, w, x))
    put(2, 2, (-2, x, x), (-2, y, y))
    return m.reshape(9, 16)


_ROTATION_MAP = _rotation_map()


def rotation_components(quaternions: npt.ArrayLike) -> FloatArray:
    """Rotation matrices of quaternions, component-first.

    The formula of :func:`hara.geometry.matrices_from_quaternions`, written as one
    matrix product: each entry of ``R - I`` is a fixed combination of the products
    ``q_a q_b`` divided by ``|q|^2``.

    Parameters
    ----------
    quaternions : array_like, shape (..., 4)
        ``(x, y, z, w)``, scalar last; need not be unit (a zero quaternion gives NaN).

    Returns
    -------
    ndarray, shape (3, 3, ...)
        ``R[c][d]``: row ``c``, column ``d`` of the matrix that maps local to world
        coordinates. Column 2 is the top-face normal.
    """
    q = component_first(quaternions)
    shape = q.shape[1:]
    flat = q.reshape(4, -1)
    norm2 = _add(flat * flat, 0)
    products = (flat[:, None, :] * flat[None, :, :]).reshape(16, -1)
    rotation = (_ROTATION_MAP @ products) / np.where(norm2 > 0.0, norm2, np.nan)
    rotation[[0, 4, 8]] += 1.0
    return rotation.reshape((3, 3) + shape)


def to_local(points: FloatArray, positions: FloatArray | float, rotations: FloatArray) -> FloatArray:
    """World points in box frames: ``R^T (point - position)``, component-first.

    ``points`` (3, ...), ``positions`` (3, ...), ``rotations`` (3, 3, ...) broadcast
    against each other over their trailing axes; ``positions=0`` turns directions.
    """
    out: FloatArray = _add((points - positions)[:, None] * rotations, 0)
    return out


def point_box_distances(local_points: FloatArray, half_sizes: FloatArray) -> FloatArray:
    """Distance from points given in a box's frame to the solid box.

    Parameters
    ----------
    local_points : ndarray, shape (3, ...)
        Points in the box frame (m).
    half_sizes : ndarray, shape (3, ...)
        Half extents (m), broadcast against ``local_points``.

    Returns
    -------
    ndarray, shape (...)
        Distance (m); exactly 0 inside or on the box.
    """
    excess = np.maximum(np.abs(local_points) - half_sizes, 0.0)
    out: FloatArray = np.sqrt(_add(excess * excess, 0))
    return out


def ray_box_distances(
    local_origins: FloatArray, local_directions: FloatArray, half_sizes: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Exact distance between rays (``t >= 0``) and solid boxes, in the boxes' frames.

    With slab times ``a_i <= b_i`` (where coordinate ``i`` of ``o + t d`` enters and
    leaves ``[-h_i, h_i]``) the squared distance is
    ``f(t) = sum_i d_i^2 ((a_i - t)_+^2 + (t - b_i)_+^2)``, convex and piecewise
    quadratic with the 6 knots ``a_i, b_i``. Its derivative is nondecreasing and linear
    between knots, so the unconstrained minimum lies between the largest knot where the
    derivative is negative and the smallest where it is not, found by a linear
    interpolation without sorting; clamping it to ``t >= 0`` gives the minimum over the ray.
    The distance is then evaluated at that point exactly.

    Parameters
    ----------
    local_origins : ndarray, shape (3, ...)
        Ray origins in the box frames (m).
    local_directions : ndarray, shape (3, ...)
        Unit ray directions in the box frames (a zero vector measures from the origin).
    half_sizes : ndarray, shape (3, ...)
        Half extents (m).

    Returns
    -------
    distance : ndarray, shape (...)
        Smallest distance (m), exactly 0 for a ray that meets the box (below 1e-12 m);
        NaN where the whole box lies behind the origin (all its corners project negatively
        onto the direction), as in :func:`hara.geometry.ray_box_distances`.
    entry : ndarray, shape (...)
        For a ray that meets the box, the ray parameter (m along the unit direction) where
        it enters (0 when the origin is inside); +inf for a ray that misses. Used to
        break ties between several boxes that the ray passes through.
    """
    o, d, h = local_origins, local_directions, half_sizes
    with np.errstate(invalid="ignore", divide="ignore"):
        flat = np.abs(d) < _DIRECTION_EPS
        inverse = 1.0 / np.where(flat, 1.0, d)
        t_plus = (h - o) * inverse
        t_minus = (-h - o) * inverse
        enter = np.where(flat, -np.inf, np.minimum(t_plus, t_minus))
        leave = np.maximum(t_plus, t_minus)
        weight = np.where(flat, 0.0, d * d)
        # Knots of a flat axis are meaningless but harmless: it has weight 0, and extra
        # evaluation points do not change a function that is linear between the others.
        knots = np.concatenate([np.where(flat, 0.0, enter), leave])  # (6, ...)
        # Derivative / 2 at each knot (rows) from each axis (columns), summed over axes:
        # (k - b)_+ - (a - k)_+ = k - clip(k, a, b) for a <= b.
        at_knots = knots[:, None]
        slope = _add(weight[None] * (at_knots - np.minimum(np.maximum(at_knots, enter[None]), leave[None])), 1)
        below = slope < 0.0
        k_lo = _max(np.where(below, knots, -np.inf), 0)
        s_lo = _max(np.where(below, slope, -np.inf), 0)
        k_hi = _min(np.where(below, np.inf, knots), 0)
        s_hi = _min(np.where(below, np.inf, slope), 0)
        any_below = s_lo > -np.inf
        step = -s_lo / (s_hi - s_lo)
        t_best = np.maximum(np.where(any_below, k_lo + step * (k_hi - k_lo), k_hi), 0.0)
        excess = np.maximum(np.abs(o + t_best * d) - h, 0.0)
        distance = np.sqrt(_add(excess * excess, 0))
        # A ray that meets the box has its best point on the box up to rounding: snap that
        # to exactly 0 so that such boxes tie, and rank them by where the ray enters.
        hits = distance < _HIT_TOLERANCE_M
        entry = np.where(hits, np.maximum(_max(enter, 0), 0.0), np.inf)
        behind = _add(h * np.abs(d) - o * d, 0) < 0.0
    return np.where(behind, np.nan, np.where(hits, 0.0, distance)), entry


def box_pair_measures(
    positions_a: FloatArray,
    rotations_a: FloatArray,
    half_sizes_a: FloatArray,
    positions_b: FloatArray,
    rotations_b: FloatArray,
    half_sizes_b: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Corner distance, normal angle and centre distance of box pairs (a, b).

    The corner distance is :func:`hara.geometry.corner_box_distances` (smallest distance
    from the 8 corners of a to the solid box b). The corners of a in b's frame are
    ``c + sum_m s_m u_m`` for the 8 sign patterns ``s``, with ``c`` a's centre and
    ``u_m = h_a[m] R_b^T R_a[:, m]`` a's scaled axes, both in b's frame; no point is rotated
    8 times. The same quantities give the angle between the top normals (``u_2`` is a's
    normal in b's frame, scaled by ``h_a[2]``) and the centre distance (``|c|``).

    Parameters
    ----------
    positions_a, positions_b : ndarray, shape (3, ...)
        Box centres (m), broadcast against each other (e.g. ``(3, F, N, 1)`` against
        ``(3, F, 1, N)`` for all pairs of ``N`` boxes in ``F`` frames).
    rotations_a, rotations_b : ndarray, shape (3, 3, ...)
        Rotation matrices (see :func:`rotation_components`), broadcast likewise.
    half_sizes_a, half_sizes_b : ndarray, shape (3, ...)
        Half extents (m), broadcast likewise.

    Returns
    -------
    distance : ndarray, shape (...)
        Corner distance (m).
    normal_angle : ndarray, shape (...)
        Angle between the top-face normals, radians in ``[0, pi]``.
    centre_distance : ndarray, shape (...)
        Distance between the centres (m).
    """
    trailing = max(np.ndim(positions_a), np.ndim(positions_b), np.ndim(rotations_a) - 1,
                   np.ndim(rotations_b) - 1) - 1
    half_a = _expand(half_sizes_a, trailing)
    half_b = _expand(half_sizes_b, trailing)
    centre = _add((positions_a - positions_b)[:, None] * rotations_b, 0)
    axes = np.einsum("cm...,cd...->md...", rotations_a * half_a[None], rotations_b)  # u_m[d]
    normal = axes[2]
    normal_angle = np.arctan2(np.hypot(normal[0], normal[1]), normal[2])
    corners = (_CORNER_SIGNS @ axes.reshape(3, -1)).reshape((8,) + axes.shape[1:])  # (8, 3, ...)
    corners += centre[None]
    np.abs(corners, out=corners)
    corners -= half_b[None]
    np.maximum(corners, 0.0, out=corners)
    corners *= corners
    squared = corners[:, 0] + corners[:, 1]
    squared += corners[:, 2]
    distance: FloatArray = np.sqrt(_min(squared, 0))
    centre_distance: FloatArray = np.sqrt(_add(centre * centre, 0))
    return distance, normal_angle, centre_distance


def _expand(components: FloatArray, trailing: int) -> FloatArray:
    """Insert axes after the component axis so that ``(3, ...)`` has ``trailing`` more axes."""
    arr = np.asarray(components, dtype=np.float64)
    return arr.reshape((arr.shape[0],) + (1,) * (trailing - (arr.ndim - 1)) + arr.shape[1:])


def tilt_angles(rotations: FloatArray) -> FloatArray:
    """Angle between the top-face normal and world +z, radians in ``[0, pi]``."""
    out: FloatArray = np.arctan2(np.hypot(rotations[0][2], rotations[1][2]), rotations[2][2])
    return out


def centre_distances(points_a: FloatArray, points_b: FloatArray) -> FloatArray:
    """Euclidean distance between component-first points, shape (...)."""
    delta = points_a - points_b
    out: FloatArray = np.sqrt(_add(delta * delta, 0))
    return out
