"""Heatmaps over box faces (thesis 3.4 "Heatmaps", DESIGN.md 5).

A heatmap is a grid of cells of about 5 cm over chosen faces of a box, each with the value
``1 - min(distance, 1 m) / 1 m``: 1 where the distance is 0, 0 from 1 m on.

* :func:`object_heatmap`: distance from each cell centre to a point (a hand, say).
* :func:`plane_heatmap`: over the top face of a plane object, the 2-D distance from each
  cell to an object's plane coordinates (its centre projected into the plane frame, see
  :func:`plane_coordinates`).

Both take an optional occlusion check: a cell is 0 when an occluder box rests on the face
(its lowest point, measured along the face normal, lies within
:data:`OCCLUSION_TOLERANCE_M` of the face) and covers the cell (the ray from the cell
centre along the face normal meets the box). The anticipation draws target cells from
these maps by rejection sampling.

Faces are named ``top`` (+z), ``bottom`` (-z), ``+x``, ``-x``, ``+y`` and ``-y`` in the
box's frame. Each face has 2-D coordinates ``(u, v)`` with origin at the face centre:
the top face uses the box's ``(x, y)`` (the plane coordinates of
:func:`hara.geometry.points_in_plane_frames`); see :data:`FACE_AXES` for the others.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import geometry
from hara.errors import HaraInputError

FloatArray = NDArray[np.float64]

FACES: tuple[str, ...] = ("top", "bottom", "+x", "-x", "+y", "-y")
#: Per face: local axis index and sign of (u, v, outward normal). Each triple is right-handed.
FACE_AXES: dict[str, tuple[tuple[int, float], tuple[int, float], tuple[int, float]]] = {
    "top": ((0, 1.0), (1, 1.0), (2, 1.0)),
    "bottom": ((0, 1.0), (1, -1.0), (2, -1.0)),
    "+x": ((1, 1.0), (2, 1.0), (0, 1.0)),
    "-x": ((1, -1.0), (2, 1.0), (0, -1.0)),
    "+y": ((2, 1.0), (0, 1.0), (1, 1.0)),
    "-y": ((2, 1.0), (0, -1.0), (1, -1.0)),
}
#: Target cell size, metres; a face of extent e gets ``max(1, round(e / size))`` cells per side.
HEATMAP_CELL_M = 0.05
#: Distances at or beyond this give 0, metres.
HEATMAP_RANGE_M = 1.0
#: How far (along the face normal) an occluder's lowest point may be from the face to rest on it.
OCCLUSION_TOLERANCE_M = 0.02


@dataclass(frozen=True)
class Heatmap:
    """Cells over box faces and their values.

    Attributes
    ----------
    centres : ndarray, shape (C, 3)
        Cell centres in the world frame, metres.
    normals : ndarray, shape (C, 3)
        Outward unit normals of the cells' faces, world frame.
    values : ndarray, shape (C,)
        ``1 - min(distance, 1 m) / 1 m``; 0 for occluded cells.
    faces : tuple of str
        The faces of the map, in cell order.
    face_index : ndarray of int64, shape (C,)
        Which of ``faces`` each cell lies on.
    face_uv : ndarray, shape (C, 2)
        Cell centres in their face's 2-D coordinates, metres.
    cell_area_m2 : ndarray, shape (C,)
        Area of each cell, square metres (cells of a face are equal; faces differ).
    """

    centres: FloatArray
    normals: FloatArray
    values: FloatArray
    faces: tuple[str, ...]
    face_index: NDArray[np.int64]
    face_uv: FloatArray
    cell_area_m2: FloatArray


@dataclass(frozen=True)
class _FaceGrid:
    local_centres: FloatArray
    local_normals: FloatArray
    face_index: NDArray[np.int64]
    face_uv: FloatArray
    cell_area_m2: FloatArray


def _check_faces(faces: tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(faces, str):
        faces = (faces,)
    faces = tuple(faces)
    unknown = [f for f in faces if f not in FACES]
    if unknown or not faces:
        raise HaraInputError(
            f"Heatmap faces must be some of {', '.join(FACES)}. Got {list(faces)!r} instead."
        )
    return faces


@lru_cache(maxsize=256)
def _face_grid(size: tuple[float, float, float], faces: tuple[str, ...], cell_m: float) -> _FaceGrid:
    """Cell layout in the box frame; cached because a scene has few box sizes."""
    centres, normals, index, uv, area = [], [], [], [], []
    for face_number, face in enumerate(faces):
        (u_axis, u_sign), (v_axis, v_sign), (n_axis, n_sign) = FACE_AXES[face]
        extent_u, extent_v = size[u_axis], size[v_axis]
        count_u = max(1, int(round(extent_u / cell_m)))
        count_v = max(1, int(round(extent_v / cell_m)))
        u = (np.arange(count_u) + 0.5) * extent_u / count_u - extent_u / 2
        v = (np.arange(count_v) + 0.5) * extent_v / count_v - extent_v / 2
        grid_u, grid_v = (g.ravel() for g in np.meshgrid(u, v, indexing="ij"))
        local = np.zeros((grid_u.size, 3))
        local[:, u_axis] = u_sign * grid_u
        local[:, v_axis] = v_sign * grid_v
        local[:, n_axis] = n_sign * size[n_axis] / 2
        normal = np.zeros(3)
        normal[n_axis] = n_sign
        centres.append(local)
        normals.append(np.broadcast_to(normal, local.shape))
        index.append(np.full(grid_u.size, face_number, dtype=np.int64))
        uv.append(np.stack([grid_u, grid_v], axis=-1))
        area.append(np.full(grid_u.size, extent_u * extent_v / (count_u * count_v)))
    grid = _FaceGrid(np.concatenate(centres), np.concatenate(normals), np.concatenate(index),
                     np.concatenate(uv), np.concatenate(area))
    for array in (grid.local_centres, grid.local_normals, grid.face_index, grid.face_uv, grid.cell_area_m2):
        array.flags.writeable = False
    return grid


def _pose_and_size(pose: npt.ArrayLike, size: npt.ArrayLike, what: str) -> tuple[FloatArray, tuple[float, float, float]]:
    p = np.asarray(pose, dtype=np.float64)
    s = np.asarray(size, dtype=np.float64)
    if p.shape != (7,) or s.shape != (3,) or not (np.all(np.isfinite(s)) and np.all(s > 0)):
        raise HaraInputError(
            f"The {what} needs a pose of 7 numbers and a size of 3 positive numbers in metres. "
            f"Got shapes {p.shape} and {s.shape} instead."
        )
    return p, (float(s[0]), float(s[1]), float(s[2]))


def _vector(value: npt.ArrayLike, length: int, what: str) -> FloatArray:
    out = np.asarray(value, dtype=np.float64)
    if out.shape != (length,):
        raise HaraInputError(f"The heatmap's {what} must be {length} numbers in metres. Got shape {out.shape} instead.")
    return out


def _check_cell(cell_size_m: float) -> float:
    if not np.isfinite(cell_size_m) or cell_size_m <= 0:
        raise HaraInputError(f"The heatmap cell size must be a positive number of metres. Got {cell_size_m!r} instead.")
    return float(cell_size_m)


def _values(distance: FloatArray) -> FloatArray:
    out: FloatArray = 1.0 - np.minimum(distance, HEATMAP_RANGE_M) / HEATMAP_RANGE_M
    return np.where(np.isnan(out), 0.0, out)


def _occluded(
    centres: FloatArray, normals: FloatArray, occluder_poses: FloatArray, occluder_sizes: FloatArray
) -> NDArray[np.bool_]:
    """Cells covered by an occluder that rests on the cell's face, shape (C,)."""
    if occluder_poses.shape[0] == 0:
        return np.zeros(centres.shape[0], dtype=bool)
    corners = geometry.box_corners(occluder_poses, occluder_sizes)  # (K, 8, 3)
    # Height of each occluder's lowest corner above each cell's face plane, (C, K).
    offsets = np.sum(centres * normals, axis=-1)[:, None, None]
    heights = np.min(np.einsum("kpj,cj->ckp", corners, normals) - offsets, axis=-1)
    resting = np.abs(heights) <= OCCLUSION_TOLERANCE_M
    reach = geometry.ray_box_distances(
        centres[:, None, :], (centres + normals)[:, None, :], occluder_poses[None], occluder_sizes[None]
    )
    covered: NDArray[np.bool_] = np.any(resting & (reach == 0.0), axis=-1)
    return covered


def _occluder_arrays(
    occluder_poses: npt.ArrayLike | None, occluder_sizes: npt.ArrayLike | None
) -> tuple[FloatArray, FloatArray] | None:
    if occluder_poses is None and occluder_sizes is None:
        return None
    poses = np.asarray(occluder_poses if occluder_poses is not None else np.zeros((0, 0)), dtype=np.float64)
    sizes = np.asarray(occluder_sizes if occluder_sizes is not None else np.zeros((0, 0)), dtype=np.float64)
    if poses.ndim != 2 or sizes.ndim != 2 or poses.shape[1:] != (7,) or sizes.shape != (poses.shape[0], 3):
        raise HaraInputError(
            "The occlusion check needs occluder_poses (K, 7) and occluder_sizes (K, 3) for the same K occluders. "
            f"Got shapes {poses.shape} and {sizes.shape} instead."
        )
    tracked = np.all(np.isfinite(poses), axis=-1)
    return poses[tracked], sizes[tracked]


def _heatmap(
    pose: FloatArray,
    size: tuple[float, float, float],
    faces: tuple[str, ...],
    cell_m: float,
    distances: Callable[[FloatArray, FloatArray], FloatArray],
    occluders: tuple[FloatArray, FloatArray] | None,
) -> Heatmap:
    """The cells of ``faces`` and their values; ``distances(world_centres, face_uv)`` gives (C,)."""
    grid = _face_grid(size, faces, cell_m)
    centres = geometry.transform_points(pose, grid.local_centres)
    normals = geometry.rotate_vectors(pose[3:7], grid.local_normals)
    values = _values(distances(centres, grid.face_uv))
    if occluders is not None:
        values = np.where(_occluded(centres, normals, *occluders), 0.0, values)
    return Heatmap(centres, normals, values, faces, grid.face_index, grid.face_uv, grid.cell_area_m2)


def object_heatmap(
    pose: npt.ArrayLike,
    size: npt.ArrayLike,
    point: npt.ArrayLike,
    *,
    faces: tuple[str, ...] = FACES,
    cell_size_m: float = HEATMAP_CELL_M,
    occluder_poses: npt.ArrayLike | None = None,
    occluder_sizes: npt.ArrayLike | None = None,
) -> Heatmap:
    """Heatmap of the distance from a point to the cells of chosen faces of a box.

    Parameters
    ----------
    pose : array_like, shape (7,)
        The box's pose: centre (m) and quaternion ``(x, y, z, w)``.
    size : array_like, shape (3,)
        Full extents along local x, y, z (m).
    point : array_like, shape (3,)
        World point (m), e.g. a hand; NaN gives an all-zero map.
    faces : tuple of str
        Faces to cover (default all six), in the order of the cells.
    cell_size_m : float
        Target cell size (default 5 cm).
    occluder_poses, occluder_sizes : array_like, shape (K, 7) and (K, 3), optional
        Boxes for the occlusion check (leave out the box itself); untracked ones are ignored.

    Returns
    -------
    Heatmap

    Raises
    ------
    HaraInputError
        For a malformed pose, size, face name, cell size or occluder arrays.
    """
    box_pose, box_size = _pose_and_size(pose, size, "heatmap's box")
    target = _vector(point, 3, "point")
    return _heatmap(box_pose, box_size, _check_faces(faces), _check_cell(cell_size_m),
                    lambda centres, uv: np.linalg.norm(centres - target, axis=-1),
                    _occluder_arrays(occluder_poses, occluder_sizes))


def plane_heatmap(
    plane_pose: npt.ArrayLike,
    plane_size: npt.ArrayLike,
    plane_xy: npt.ArrayLike,
    *,
    cell_size_m: float = HEATMAP_CELL_M,
    occluder_poses: npt.ArrayLike | None = None,
    occluder_sizes: npt.ArrayLike | None = None,
) -> Heatmap:
    """Heatmap over a plane's top face of the distance to an object's plane coordinates.

    Parameters
    ----------
    plane_pose : array_like, shape (7,)
        The plane object's pose.
    plane_size : array_like, shape (3,)
        Its full extents (m).
    plane_xy : array_like, shape (2,)
        The object's ``(x, y)`` in the plane frame (m), e.g. from :func:`plane_coordinates`
        or :attr:`PairFeatures.position_in_reference`; NaN gives an all-zero map.
    cell_size_m, occluder_poses, occluder_sizes
        As in :func:`object_heatmap` (leave the plane and the object itself out of the occluders).

    Returns
    -------
    Heatmap
        Over the ``top`` face; ``face_uv`` are plane coordinates.

    Raises
    ------
    HaraInputError
        For a malformed pose, size, cell size or occluder arrays.
    """
    box_pose, box_size = _pose_and_size(plane_pose, plane_size, "plane heatmap's plane")
    target = _vector(plane_xy, 2, "plane_xy")
    return _heatmap(box_pose, box_size, ("top",), _check_cell(cell_size_m),
                    lambda centres, uv: np.linalg.norm(uv - target, axis=-1),
                    _occluder_arrays(occluder_poses, occluder_sizes))


@dataclass(frozen=True)
class BoxCells:
    """The cells of chosen faces of several boxes, in world coordinates (for many maps at once).

    Attributes
    ----------
    centres, normals : ndarray, shape (C, 3)
        Cell centres (m) and outward unit face normals, box after box.
    face_uv : ndarray, shape (C, 2)
        Cell centres in their face's 2-D coordinates (for the top face: plane coordinates), m.
    owner : ndarray of int64, shape (C,)
        The box (row of the poses given) of each cell.
    starts : ndarray of int64, shape (B + 1,)
        Box ``b``'s cells are ``starts[b]:starts[b + 1]``.
    """

    centres: FloatArray
    normals: FloatArray
    face_uv: FloatArray
    owner: NDArray[np.int64]
    starts: NDArray[np.int64]

    def values(self, points: npt.ArrayLike) -> FloatArray:
        """The heatmap value of every cell for every point, shape (P, C): as :func:`object_heatmap`."""
        targets = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
        return _values(np.linalg.norm(self.centres[None] - targets, axis=-1))

    def plane_values(self, plane_xy: npt.ArrayLike) -> FloatArray:
        """Top-face cells' values for one point's plane coordinates in each box (B, 2), shape (C,).

        As :func:`plane_heatmap` of box ``b`` and ``plane_xy[b]``.
        """
        xy = np.asarray(plane_xy, dtype=np.float64).reshape(-1, 2)
        return _values(np.linalg.norm(self.face_uv - xy[self.owner], axis=-1))


def box_cells(poses: npt.ArrayLike, sizes: npt.ArrayLike, *, faces: tuple[str, ...] = FACES,
              cell_size_m: float = HEATMAP_CELL_M) -> BoxCells:
    """The cells of ``faces`` of boxes (B, 7) of sizes (B, 3), in one vectorized transform.

    Box ``b``'s cells, normals and :meth:`BoxCells.values` for a point are those of
    ``object_heatmap(poses[b], sizes[b], point, faces=faces)`` (without occlusion).
    """
    box_poses = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    box_sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 3)
    faces, cell_m = _check_faces(faces), _check_cell(cell_size_m)
    grids = [_face_grid((float(x), float(y), float(z)), faces, cell_m) for x, y, z in box_sizes]
    counts = np.array([g.local_centres.shape[0] for g in grids], dtype=np.int64)
    owner = np.repeat(np.arange(len(grids), dtype=np.int64), counts)
    if not grids:
        empty = np.zeros((0, 3))
        return BoxCells(empty, empty.copy(), np.zeros((0, 2)), owner, np.zeros(1, dtype=np.int64))
    local = np.concatenate([g.local_centres for g in grids])
    local_normals = np.concatenate([g.local_normals for g in grids])
    centres = geometry.transform_points(box_poses[owner], local)
    normals = geometry.rotate_vectors(box_poses[owner, 3:7], local_normals)
    uv = np.concatenate([g.face_uv for g in grids])
    return BoxCells(centres, normals, uv, owner, np.concatenate([[0], np.cumsum(counts)]))


def plane_coordinates(plane_pose: npt.ArrayLike, plane_size: npt.ArrayLike, points: npt.ArrayLike) -> FloatArray:
    """World points in a plane's 2-D top-face coordinates, shape (..., 2), metres."""
    out: FloatArray = geometry.points_in_plane_frames(points, plane_pose, plane_size)[..., :2]
    return out
