"""What the views draw, as arrays: bones, gaze rays, box faces, cylinder outlines.

Pure functions shared by the Rerun logger and the matplotlib snapshot, so both show the same
lines. Vectorized over leading axes; NaN (untracked) propagates and callers drop it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.geometry import box_corners, transform_points
from hara.scene import MOTIVE_UPPER_BODY_BONES, Skeleton

#: Gaze rays are drawn at most this long from their origin, metres.
GAZE_RAY_LENGTH_M = 2.0

#: Corner indices of the 6 faces of a box (corner k = 4*ix + 2*iy + iz, see
#: :func:`hara.geometry.box_corners`), each in order around the face:
#: -x, +x, -y, +y, -z (bottom), +z (top).
BOX_FACES: NDArray[np.int64] = np.array(
    [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ],
    dtype=np.int64,
)

#: Corner index pairs of the 12 edges of a box.
BOX_EDGES: NDArray[np.int64] = np.array(
    [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]],
    dtype=np.int64,
)


def finite_rows(values: npt.ArrayLike, *, trailing_axes: int = 1) -> NDArray[np.bool_]:
    """Whether every value in the last ``trailing_axes`` axes is finite (a tracked sample).

    Parameters
    ----------
    values : array_like, shape (..., *k)
    trailing_axes : int
        How many of the last axes make up one sample (1 for points, 2 for segments).

    Returns
    -------
    ndarray of bool, shape (...)
    """
    data = np.asarray(values, dtype=np.float64)
    axes = tuple(range(data.ndim - trailing_axes, data.ndim))
    return np.asarray(np.isfinite(data).all(axis=axes), dtype=np.bool_)


def bone_pairs(skeleton: Skeleton) -> NDArray[np.int64]:
    """Joint index pairs of the bones to draw: Motive's upper-body bones the skeleton tracks.

    A joint that a rigid body stands in for (``skeleton.rigid_bodies``: a glove, a marker
    cluster on the forearm) sits wherever that body's pivot is, not at the joint, so no bone
    is drawn to it: a line between two such pivots is no limb (it was drawn 1.2 m long).

    Returns
    -------
    ndarray of int, shape (B, 2)
        Indices on the skeleton's joint axis; bones with an untracked or stand-in joint are left out.
    """
    pairs = [
        (skeleton.joints.index(a), skeleton.joints.index(b))
        for a, b in MOTIVE_UPPER_BODY_BONES
        if a in skeleton.joints and b in skeleton.joints
        and a not in skeleton.rigid_bodies and b not in skeleton.rigid_bodies
    ]
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def bone_segments(joint_poses: npt.ArrayLike, pairs: npt.ArrayLike) -> NDArray[np.float64]:
    """End points of the bones.

    Parameters
    ----------
    joint_poses : array_like, shape (..., J, 7)
        Joint poses, world frame, metres.
    pairs : array_like of int, shape (B, 2)
        From :func:`bone_pairs`.

    Returns
    -------
    ndarray, shape (..., B, 2, 3)
        NaN where a joint is untracked.
    """
    positions = np.asarray(joint_poses, dtype=np.float64)[..., :3]
    index = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return np.asarray(positions[..., index, :], dtype=np.float64)


def gaze_segments(
    origins: npt.ArrayLike, far_points: npt.ArrayLike, *, max_length_m: float = GAZE_RAY_LENGTH_M
) -> NDArray[np.float64]:
    """Gaze rays as segments from the origin toward the far point, clipped to ``max_length_m``.

    Parameters
    ----------
    origins, far_points : array_like, shape (..., 3)
        World frame, metres.
    max_length_m : float
        Longest segment drawn, metres.

    Returns
    -------
    ndarray, shape (..., 2, 3)
        NaN where the ray is undefined (NaN input or far point on the origin).
    """
    start = np.asarray(origins, dtype=np.float64)
    direction = np.asarray(far_points, dtype=np.float64) - start
    length = np.linalg.norm(direction, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(length > 0, np.minimum(length, max_length_m) / length, np.nan)
    end = start + direction * scale
    return np.stack([start, end], axis=-2)


def box_face_polygons(poses: npt.ArrayLike, sizes: npt.ArrayLike) -> NDArray[np.float64]:
    """The 6 faces of boxes as quadrilaterals.

    Parameters
    ----------
    poses : array_like, shape (..., 7)
    sizes : array_like, shape (..., 3)
        Full extents along local x, y, z, metres.

    Returns
    -------
    ndarray, shape (..., 6, 4, 3)
        World coordinates, faces in :data:`BOX_FACES` order.
    """
    corners = box_corners(poses, sizes)
    return np.asarray(corners[..., BOX_FACES, :], dtype=np.float64)


def cylinder_polygons(pose: npt.ArrayLike, size: npt.ArrayLike, *, sides: int = 16) -> list[NDArray[np.float64]]:
    """A cylinder along its local z axis as a prism: ``sides`` side quads, then bottom and top.

    Parameters
    ----------
    pose : array_like, shape (7,)
    size : array_like, shape (3,)
        Full extents; the radii are ``size[0] / 2`` and ``size[1] / 2`` (an elliptic base).
    sides : int
        Number of side faces.

    Returns
    -------
    list of ndarray
        ``sides`` quads of shape (4, 3), then the bottom and top polygons of shape
        (sides, 3), world coordinates.
    """
    extent = np.asarray(size, dtype=np.float64)
    angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.stack([0.5 * extent[0] * np.cos(angles), 0.5 * extent[1] * np.sin(angles)], axis=-1)
    bottom = transform_points(pose, np.concatenate([ring, np.full((sides, 1), -0.5 * extent[2])], axis=1))
    top = transform_points(pose, np.concatenate([ring, np.full((sides, 1), 0.5 * extent[2])], axis=1))
    following = np.roll(np.arange(sides), -1)
    quads = np.stack([bottom, bottom[following], top[following], top], axis=1)
    return [*quads, bottom, top]


def clip_polygon_to_box(
    polygon: npt.ArrayLike, low: npt.ArrayLike, high: npt.ArrayLike
) -> NDArray[np.float64]:
    """The part of a planar convex or concave polygon inside an axis-aligned box.

    Sutherland-Hodgman against the six faces of the box: a table longer than the view is
    cut at the view's edge instead of spilling over it.

    Parameters
    ----------
    polygon : array_like, shape (n, 3)
        Vertices in order around the polygon, metres.
    low, high : array_like, shape (3,)
        Opposite corners of the box, metres.

    Returns
    -------
    ndarray, shape (m, 3)
        The clipped polygon; ``m == 0`` when nothing is inside.
    """
    points = np.asarray(polygon, dtype=np.float64)
    bounds = ((np.asarray(low, dtype=np.float64), 1.0), (np.asarray(high, dtype=np.float64), -1.0))
    for axis in range(3):
        for limit, sign in bounds:
            if points.shape[0] == 0:
                return points.reshape(0, 3)
            inside = sign * (points[:, axis] - limit[axis]) >= 0
            if inside.all():
                continue
            following = np.roll(points, -1, axis=0)
            following_inside = np.roll(inside, -1)
            kept: list[NDArray[np.float64]] = []
            for here, there, here_in, there_in in zip(points, following, inside, following_inside, strict=True):
                if here_in:
                    kept.append(here)
                if here_in != there_in:
                    t = (limit[axis] - here[axis]) / (there[axis] - here[axis])
                    kept.append(here + t * (there - here))
            points = np.array(kept, dtype=np.float64).reshape(-1, 3)
    return points


def clip_segment_to_box(
    start: npt.ArrayLike, end: npt.ArrayLike, low: npt.ArrayLike, high: npt.ArrayLike
) -> NDArray[np.float64] | None:
    """The part of a segment inside an axis-aligned box (Liang-Barsky), or None.

    Parameters
    ----------
    start, end : array_like, shape (3,)
    low, high : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (2, 3), or None when the segment misses the box.
    """
    a, b = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    direction = b - a
    t_enter, t_leave = 0.0, 1.0
    for axis in range(3):
        if abs(direction[axis]) < 1e-15:
            if not lo[axis] <= a[axis] <= hi[axis]:
                return None
            continue
        t1 = (lo[axis] - a[axis]) / direction[axis]
        t2 = (hi[axis] - a[axis]) / direction[axis]
        t_enter = max(t_enter, min(t1, t2))
        t_leave = min(t_leave, max(t1, t2))
        if t_enter > t_leave:
            return None
    return np.stack([a + t_enter * direction, a + t_leave * direction])
