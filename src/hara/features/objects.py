"""Per-frame features of each object and of each object pair (thesis 3.4, DESIGN.md 5).

Per object: the tilt angle (top-face normal against world z), the gaze distance (smallest
distance between the object box and the gaze ray; NaN when the box lies behind the eye or
gaze is invalid), the distances from the box surface to the head and to each hand, and for
plane objects where the gaze ray meets the top plane in the plane's 2-D coordinates.

Per ordered pair (primary ``i``, reference ``j``): the primary's position in the reference's
top-plane frame (``x, y`` of its centre; ``z`` of its lowest corner, the height above the
plane; only for plane references), the corner distance (smallest distance of the primary's
8 corners to the reference box), the primary's orientation relative to the reference and
the angle between their top normals.

Every array is frame-first; NaN marks a missing value (untracked object or joint, invalid
gaze, a frame before the recording, a pair of an object with itself).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import geometry
from hara.errors import HaraInputError
from hara.features import _kernels
from hara.features.frames import FrameGeometry, frame_geometry, scene_constants, take_frames
from hara.recording import Recording

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class ObjectFeatures:
    """Per-frame features of every object.

    Attributes
    ----------
    frame_indices : ndarray of int64, shape (F,)
    angle : ndarray, shape (F, N)
        Tilt of the top-face normal from world +z, radians in ``[0, pi]``.
    gaze_distance : ndarray, shape (F, N)
        Smallest box-to-gaze-ray distance, metres; NaN behind the eye or without gaze.
    head_distance, left_hand_distance, right_hand_distance : ndarray, shape (F, N)
        Distance from the joint to the box (0 inside), metres.
    gaze_in_plane : ndarray, shape (F, N, 2)
        For plane objects, where the gaze ray meets the top plane, in the top face's
        ``(x, y)`` (metres, not clipped to the face); NaN for other objects, a ray parallel
        to the plane or a hit behind the eye.
    """

    frame_indices: IntArray
    angle: FloatArray
    gaze_distance: FloatArray
    head_distance: FloatArray
    left_hand_distance: FloatArray
    right_hand_distance: FloatArray
    gaze_in_plane: FloatArray


@dataclass(frozen=True)
class ObjectMeasures:
    """What the SVM vector reads per frame and object, with the keys that break ties.

    Attributes
    ----------
    values : ndarray, shape (8, F, N)
        Rows, in order: angle, gaze distance, head distance, left-hand distance, right-hand
        distance (the vector's feature order; see ``ObjectFeatures``), then the tie keys:
        gaze entry (the ray parameter where the gaze ray enters a box it meets, +inf for a
        box it misses) and the distances from the left and the right hand to the box centre.
    """

    values: FloatArray

    FEATURE_ROWS = slice(0, 5)
    #: Per primary group (gaze, left hand, right hand): the row ranked by and its tie key.
    GROUP_KEY_ROWS = (1, 3, 4)
    GROUP_TIE_ROWS = (5, 6, 7)


def object_measures(frames: FrameGeometry) -> ObjectMeasures:
    """Angles, gaze and joint distances of every object at the frames (vectorized)."""
    positions, rotations = frames.positions, frames.rotations
    half = frames.half_sizes[:, None, :]
    out = np.empty((8,) + positions.shape[1:])
    out[0] = _kernels.tilt_angles(rotations)
    if np.isfinite(frames.gaze_origins).any():
        local_origins = _kernels.to_local(frames.gaze_origins[:, :, None], positions, rotations)
        local_directions = _kernels.to_local(frames.gaze_directions[:, :, None], 0.0, rotations)
        out[1], out[5] = _kernels.ray_box_distances(local_origins, local_directions, half)
    else:  # no gaze in these frames (or features without gaze): skip the costliest kernel
        out[1] = np.nan
        out[5] = np.inf
    # Head, left hand, right hand together: (3, 3 joints, F, 1) against the boxes (3, 1, F, N).
    joints = frames.joints[..., None]
    local = _kernels.to_local(joints, positions[:, None], rotations[:, :, None])
    out[2:5] = _kernels.point_box_distances(local, half[:, None])
    out[6:8] = _kernels.centre_distances(joints[:, 1:], positions[:, None])
    return ObjectMeasures(out)


def _frames_or_all(recording: Recording, frame_indices: npt.ArrayLike | None) -> IntArray:
    if frame_indices is None:
        return np.arange(len(recording), dtype=np.int64)
    frames = np.asarray(frame_indices)
    if frames.size == 0:
        return np.zeros(0, dtype=np.int64)
    if frames.ndim != 1 or not np.issubdtype(frames.dtype, np.integer) or np.any(frames < -1) or np.any(
            frames >= len(recording)):
        raise HaraInputError(
            f"Frame indices must be a 1-D array of integers from -1 to {len(recording) - 1}. "
            f"Got an array of shape {frames.shape} and type {frames.dtype} instead."
        )
    return frames.astype(np.int64)


def object_features(recording: Recording, frame_indices: npt.ArrayLike | None = None) -> ObjectFeatures:
    """Per-frame features of every object of a recording.

    Parameters
    ----------
    recording : Recording
        A whole session or a live window.
    frame_indices : array_like of int, shape (F,), optional
        Frames to compute (default: all); -1 gives an all-NaN row.

    Returns
    -------
    ObjectFeatures
    """
    frames = _frames_or_all(recording, frame_indices)
    geom = frame_geometry(recording, frames)
    measures = object_measures(geom).values
    constants = scene_constants(recording.scene)
    planes = constants.planes
    gaze_in_plane = np.full(measures.shape[1:] + (2,), np.nan)
    if planes.any():
        poses = take_frames(recording.object_poses, frames, frames >= 0)[:, planes]
        origins = geom.gaze_origins.T
        far_points = origins + geom.gaze_directions.T
        gaze_in_plane[:, planes] = geometry.ray_plane_intersections(
            origins[:, None], far_points[:, None], poses, constants.sizes[planes]
        )
    return ObjectFeatures(
        frame_indices=frames,
        angle=measures[0],
        gaze_distance=measures[1],
        head_distance=measures[2],
        left_hand_distance=measures[3],
        right_hand_distance=measures[4],
        gaze_in_plane=gaze_in_plane,
    )


# --------------------------------------------------------------------------------------
# Pairs


@dataclass(frozen=True)
class PairFeatures:
    """Per-frame features of every ordered object pair ``[primary i, reference j]``.

    Attributes
    ----------
    frame_indices : ndarray of int64, shape (F,)
    position_in_reference : ndarray, shape (F, N, N, 3)
        The primary in the reference's top-plane frame (origin at the centre of the top
        face, the reference's orientation): ``x, y`` of the primary's centre and ``z`` of
        its lowest corner (its height above the plane), metres. Only for plane references;
        NaN elsewhere.
    distance : ndarray, shape (F, N, N)
        Smallest distance of the primary's 8 corners to the reference box, metres.
    relative_orientation : ndarray, shape (F, N, N, 4)
        The primary's orientation in the reference's frame, quaternion ``(x, y, z, w)``
        with ``w >= 0``.
    normal_angle : ndarray, shape (F, N, N)
        Angle between the two top-face normals, radians in ``[0, pi]``.

    The diagonal (an object with itself) is NaN in every array.
    """

    frame_indices: IntArray
    position_in_reference: FloatArray
    distance: FloatArray
    relative_orientation: FloatArray
    normal_angle: FloatArray


@dataclass(frozen=True)
class PairMeasures:
    """What the SVM vector reads per frame and ordered pair.

    Attributes
    ----------
    values : ndarray, shape (3, F, N, N)
        Rows: corner distance, normal angle (the vector's pair-feature order), and the
        distance between the two centres (the tie key of the corner distance). The
        diagonal (an object with itself) is NaN.
    """

    values: FloatArray


def pair_measures(frames: FrameGeometry) -> PairMeasures:
    """Corner distances, normal angles and centre distances of all pairs (vectorized)."""
    p, r, h = frames.positions, frames.rotations, frames.half_sizes
    count = p.shape[-1]
    out = np.empty((3,) + p.shape[1:] + (count,))
    out[0], out[1], out[2] = _kernels.box_pair_measures(
        p[:, :, :, None], r[:, :, :, :, None], h[:, :, None], p[:, :, None, :], r[:, :, :, None, :], h[:, None, :]
    )
    out[:, :, np.arange(count), np.arange(count)] = np.nan
    return PairMeasures(out)


def selected_pair_measures(
    frames: FrameGeometry, rows: IntArray, primary: IntArray, reference: IntArray
) -> tuple[FloatArray, FloatArray]:
    """Corner distance and normal angle of chosen pairs only.

    ``rows`` (frame rows), ``primary`` and ``reference`` (object indices) are integer arrays
    that broadcast to one shape (...); returns two arrays of that shape.
    """
    count = frames.positions.shape[-1]
    positions = frames.positions.reshape(3, -1)
    rotations = frames.rotations.reshape(9, -1)
    # Flat gathers: np.take on one flat index is much faster than indexing two axes at once.
    flat_a = rows * count + primary
    flat_b = rows * count + reference
    r_a = np.take(rotations, flat_a, axis=1).reshape((3, 3) + flat_a.shape)
    r_b = np.take(rotations, flat_b, axis=1).reshape((3, 3) + flat_b.shape)
    distance, angle, _ = _kernels.box_pair_measures(
        np.take(positions, flat_a, axis=1), r_a, np.take(frames.half_sizes, primary, axis=1),
        np.take(positions, flat_b, axis=1), r_b, np.take(frames.half_sizes, reference, axis=1),
    )
    return distance, angle


def pair_features(recording: Recording, frame_indices: npt.ArrayLike | None = None) -> PairFeatures:
    """Per-frame features of every ordered object pair of a recording.

    Parameters
    ----------
    recording : Recording
    frame_indices : array_like of int, shape (F,), optional
        Frames to compute (default: all, which takes ``F * N * N * 9`` floats of memory);
        -1 gives an all-NaN row.

    Returns
    -------
    PairFeatures
    """
    frames = _frames_or_all(recording, frame_indices)
    measures = pair_measures(frame_geometry(recording, frames, with_gaze=False)).values
    constants = scene_constants(recording.scene)
    poses = take_frames(recording.object_poses, frames, frames >= 0)
    sizes, planes = constants.sizes, constants.planes
    count = sizes.shape[0]
    diagonal = np.eye(count, dtype=bool)
    primary, reference = poses[:, :, None, :], poses[:, None, :, :]
    relative = geometry.relative_orientations(primary[..., 3:], reference[..., 3:])
    relative = np.where(diagonal[..., None], np.nan, relative)
    position = np.full(measures.shape[1:] + (3,), np.nan)
    if planes.any():
        plane_poses = poses[:, None, planes, :]
        plane_sizes = sizes[None, planes, :]
        centre = geometry.points_in_plane_frames(primary[..., :3], plane_poses, plane_sizes)
        corners = geometry.box_corners(poses, sizes)  # (F, N, 8, 3)
        corner_heights = geometry.points_in_plane_frames(
            corners[:, :, None, :, :], plane_poses[:, :, :, None, :], plane_sizes[:, :, None, :]
        )[..., 2]
        lowest = np.min(corner_heights, axis=-1)
        position[:, :, planes] = np.concatenate([centre[..., :2], lowest[..., None]], axis=-1)
        position = np.where(diagonal[..., None], np.nan, position)
    return PairFeatures(
        frame_indices=frames,
        position_in_reference=position,
        distance=measures[0],
        relative_orientation=relative,
        normal_angle=measures[1],
    )
