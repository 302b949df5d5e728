"""Heatmaps on object surfaces, for drawing (thesis 3.4 and Figure 3.3).

A heatmap is a grid of cells of about 5 cm over chosen faces of an object's box, each with a
value in 0..1: ``1 - min(distance, 1 m) / 1 m``. The grid lives in the object's own frame,
so a viewer moves it with the object and only the values change over time.

:func:`hand_heatmaps` computes the hand-proximity heatmaps that ``hara view --heatmaps``
shows: the top faces of plane objects and the side faces of movable objects, valued by the
distance from each cell centre to the nearer hand (Figure 3.3b). Anything else that makes
a :class:`HeatmapSeries` (the anticipator's sampling heatmaps) is drawn the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import transform_points
from hara.recording import Recording
from hara.scene import SceneObject

#: Face name -> (axis of its normal, sign of the normal).
FACES: dict[str, tuple[int, float]] = {
    "-x": (0, -1.0),
    "+x": (0, 1.0),
    "-y": (1, -1.0),
    "+y": (1, 1.0),
    "bottom": (2, -1.0),
    "top": (2, 1.0),
}
SIDE_FACES: tuple[str, ...] = ("-x", "+x", "-y", "+y")
#: Cells float this far off the face so that they do not flicker with it, metres.
_FACE_OFFSET_M = 0.002
_CELL_THICKNESS_M = 0.001
_BLOCK_FRAMES = 512


@dataclass(frozen=True)
class SurfaceGrid:
    """The cells of a heatmap on faces of one object, in the object's local frame.

    Attributes
    ----------
    object_index : int
        The object on the scene's object axis.
    centers_local : ndarray, shape (C, 3)
        Cell centres in the object's frame, metres.
    half_sizes_local : ndarray, shape (C, 3)
        Half extents of each (flat) cell along the object's local axes, metres.
    """

    object_index: int
    centers_local: NDArray[np.float64]
    half_sizes_local: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.centers_local.shape[0])


@dataclass(frozen=True)
class HeatmapSeries:
    """Heatmap values over time for a set of grids.

    Attributes
    ----------
    times_s : ndarray, shape (H,)
        Seconds from the session start.
    grids : tuple of SurfaceGrid
    values : tuple of ndarray, each shape (H, C_i)
        Values in 0..1 per time and cell of ``grids[i]``; NaN where undefined.
    """

    times_s: NDArray[np.float64]
    grids: tuple[SurfaceGrid, ...]
    values: tuple[NDArray[np.float64], ...]

    def __post_init__(self) -> None:
        if len(self.grids) != len(self.values):
            raise HaraInputError(f"A heatmap series needs one value array per grid; got {len(self.grids)} grids "
                                 f"and {len(self.values)} value arrays.")
        for grid, values in zip(self.grids, self.values, strict=True):
            if np.shape(values) != (np.size(self.times_s), len(grid)):
                raise HaraInputError(
                    f"Heatmap values for object {grid.object_index} must have shape "
                    f"({np.size(self.times_s)}, {len(grid)}). Got {np.shape(values)} instead."
                )


def surface_grid(
    obj: SceneObject, object_index: int, faces: Sequence[str], *, cell_size_m: float = 0.05
) -> SurfaceGrid:
    """Cells of about ``cell_size_m`` covering the named faces of an object's box.

    Parameters
    ----------
    obj : SceneObject
    object_index : int
    faces : sequence of str
        Names from :data:`FACES` ("top", "bottom", "-x", "+x", "-y", "+y").
    cell_size_m : float
        Target cell edge; each face gets a whole number of equal cells (at least one).

    Raises
    ------
    HaraInputError
        For an unknown face name or a cell size that is not positive.
    """
    if not cell_size_m > 0:
        raise HaraInputError(f"The heatmap cell size must be positive metres. Got {cell_size_m!r} instead.")
    size = np.asarray(obj.size, dtype=np.float64)
    centers: list[NDArray[np.float64]] = []
    halves: list[NDArray[np.float64]] = []
    for face in faces:
        if face not in FACES:
            raise HaraInputError(f"Unknown face {face!r}; the faces are {', '.join(FACES)}.")
        axis, sign = FACES[face]
        u, v = [a for a in range(3) if a != axis]
        n_u = max(1, int(round(size[u] / cell_size_m)))
        n_v = max(1, int(round(size[v] / cell_size_m)))
        cu = (np.arange(n_u) + 0.5) / n_u * size[u] - size[u] / 2
        cv = (np.arange(n_v) + 0.5) / n_v * size[v] - size[v] / 2
        grid_u, grid_v = np.meshgrid(cu, cv, indexing="ij")
        face_centers = np.zeros((n_u * n_v, 3))
        face_centers[:, u] = grid_u.ravel()
        face_centers[:, v] = grid_v.ravel()
        face_centers[:, axis] = sign * (size[axis] / 2 + _FACE_OFFSET_M)
        half = np.zeros(3)
        half[u], half[v], half[axis] = size[u] / n_u / 2, size[v] / n_v / 2, _CELL_THICKNESS_M / 2
        centers.append(face_centers)
        halves.append(np.tile(half, (n_u * n_v, 1)))
    return SurfaceGrid(
        object_index=object_index,
        centers_local=np.concatenate(centers) if centers else np.zeros((0, 3)),
        half_sizes_local=np.concatenate(halves) if halves else np.zeros((0, 3)),
    )


def point_heatmap_values(
    grid: SurfaceGrid,
    object_poses: npt.ArrayLike,
    points: npt.ArrayLike,
    *,
    max_distance_m: float = 1.0,
) -> NDArray[np.float64]:
    """Cell values ``1 - min(d, max) / max`` for the distance d to the nearest of some points.

    Parameters
    ----------
    grid : SurfaceGrid
    object_poses : array_like, shape (H, 7)
        The grid object's pose at each time.
    points : array_like, shape (H, M, 3)
        Points per time (the hands); NaN points are ignored.
    max_distance_m : float
        Distances at or beyond this give 0.

    Returns
    -------
    ndarray, shape (H, C)
        NaN where the object or every point is untracked.
    """
    poses = np.asarray(object_poses, dtype=np.float64)
    targets = np.asarray(points, dtype=np.float64)
    nearest = np.full((poses.shape[0], len(grid)), np.inf)
    # In blocks of times: a whole session at once would need gigabytes for the distances.
    for start in range(0, poses.shape[0], _BLOCK_FRAMES):
        block = slice(start, start + _BLOCK_FRAMES)
        centers = transform_points(poses[block, None, :], grid.centers_local[None])  # (h, C, 3)
        distances = np.linalg.norm(centers[:, :, None, :] - targets[block, None, :, :], axis=-1)  # (h, C, M)
        distances = np.where(np.isnan(distances), np.inf, distances)
        if distances.shape[-1]:
            nearest[block] = distances.min(axis=-1)
    values = 1.0 - np.minimum(nearest, max_distance_m) / max_distance_m
    return np.where(np.isfinite(nearest), values, np.nan)


def hand_heatmap_grids(objects: Sequence[SceneObject], *, cell_size_m: float = 0.05) -> tuple[SurfaceGrid, ...]:
    """Grids on the top faces of plane objects and the side faces of movable objects."""
    grids = []
    for index, obj in enumerate(objects):
        faces = (("top",) if obj.has("plane") else ()) + (SIDE_FACES if obj.has("movable") else ())
        if faces:
            grids.append(surface_grid(obj, index, faces, cell_size_m=cell_size_m))
    return tuple(grids)


def sample_frame_indices(times_s: npt.ArrayLike, rate_hz: float, *, frame_period_s: float) -> NDArray[np.int64]:
    """The first frame of every 1/``rate_hz`` interval of the session clock.

    Frames are chosen by the absolute time bin, and a window's first frame only when the
    frame before it (``frame_period_s`` earlier) lies in another bin, so the chunks of a
    live stream pick the same frames as the whole recording.
    """
    times = np.asarray(times_s, dtype=np.float64)
    if times.size == 0:
        return np.zeros(0, dtype=np.int64)
    bins = np.floor(times * rate_hz + 1e-9).astype(np.int64)
    before = int(np.floor((times[0] - frame_period_s) * rate_hz + 1e-9))
    first = np.concatenate([[bins[0] != before], bins[1:] != bins[:-1]])
    return np.flatnonzero(first).astype(np.int64)


def hand_heatmaps(
    recording: Recording,
    *,
    rate_hz: float = 10.0,
    cell_size_m: float = 0.05,
    max_distance_m: float = 1.0,
) -> HeatmapSeries:
    """Hand-proximity heatmaps of a recording (or a live window of it), sampled at ``rate_hz``.

    Parameters
    ----------
    recording : Recording
    rate_hz : float
        Heatmaps per second of session time (they are expensive; 10 Hz shows the motion).
    cell_size_m : float
    max_distance_m : float

    Raises
    ------
    HaraInputError
        When ``rate_hz`` is not positive.
    """
    if not rate_hz > 0:
        raise HaraInputError(f"The heatmap rate must be positive (Hz). Got {rate_hz!r} instead.")
    frames = sample_frame_indices(recording.times_s, rate_hz, frame_period_s=recording.frame_period_s)
    skeleton = recording.scene.skeleton
    hands = [i for i in (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand)) if i is not None]
    hand_positions = recording.joint_poses[frames][:, hands, :3]
    grids = hand_heatmap_grids(recording.scene.objects, cell_size_m=cell_size_m)
    values = tuple(
        point_heatmap_values(
            grid,
            recording.object_poses[frames, grid.object_index],
            hand_positions,
            max_distance_m=max_distance_m,
        )
        for grid in grids
    )
    return HeatmapSeries(recording.times_s[frames], grids, values)
