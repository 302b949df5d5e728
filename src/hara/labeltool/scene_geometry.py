"""What the labeling tool's scene view draws at one frame, as arrays (no Qt).

Both views take these: the OpenGL view places each object's local mesh with its pose matrix,
the 2D view draws the outlines of the object boxes seen from above and from the side. The
lines come from :mod:`hara.viz.shapes`, as in the Rerun view and the snapshots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.geometry import box_corners, matrices_from_quaternions
from hara.recording import GAZE_MAX_GAP_S, GazeStream, Recording, align_gaze
from hara.recording_file import RecordingHeader
from hara.scene import SceneObject
from hara.viz.shapes import BOX_FACES, bone_pairs, bone_segments, gaze_segments

#: The hands' paths are drawn over this many past seconds.
TRAIL_S = 1.0


@dataclass(frozen=True)
class SceneFrame:
    """The scene at one frame.

    Attributes
    ----------
    time_s : float
        The frame's time, seconds from the session start.
    object_poses : ndarray, shape (N, 7)
        NaN for an untracked object.
    object_corners : ndarray, shape (N, 8, 3)
        Box corners, world frame, metres (corner order of :func:`hara.geometry.box_corners`).
    bones : ndarray, shape (B, 2, 3)
        Tracked bones only.
    joints : ndarray, shape (J', 3)
        Tracked joints only.
    gaze : ndarray, shape (2, 3), or None
        The gaze ray from the eye, at most 2 m long; None without gaze.
    hand_trails : tuple of ndarray, each (n, 3)
        Each tracked hand's positions over the last :data:`TRAIL_S` seconds, oldest first.
    """

    time_s: float
    object_poses: NDArray[np.float64]
    object_corners: NDArray[np.float64]
    bones: NDArray[np.float64]
    joints: NDArray[np.float64]
    gaze: NDArray[np.float64] | None
    hand_trails: tuple[NDArray[np.float64], ...]

    @property
    def tracked(self) -> NDArray[np.bool_]:
        """Per object, whether its pose is known, shape (N,)."""
        return np.asarray(np.isfinite(self.object_poses).all(axis=1), dtype=np.bool_)


def frame_index(times_s: NDArray[np.float64], time_s: float) -> int:
    """The frame shown at ``time_s``: the latest at or before it (the first before the start)."""
    return int(np.clip(np.searchsorted(times_s, time_s, side="right") - 1, 0, max(times_s.size - 1, 0)))


def header_frame_period_s(header: RecordingHeader | None) -> float:
    """The mean time between a file's frames from its header, seconds (1/120 without two frames)."""
    if header is None or header.n_frames < 2:
        return 1.0 / 120.0
    return (header.last_time_s - header.first_time_s) / (header.n_frames - 1)


def header_frame_index(header: RecordingHeader | None, time_s: float) -> int:
    """:func:`frame_index` from a file's header alone, for frames evenly spaced (while the frames load)."""
    if header is None or header.n_frames < 2:
        return 0
    index = np.floor((time_s - header.first_time_s) / header_frame_period_s(header) + 1e-6)  # a frame's own time
    return int(np.clip(index, 0, header.n_frames - 1))


def scene_frame(recording: Recording, frame: int, *, trail_s: float = TRAIL_S) -> SceneFrame:
    """The geometry of ``recording`` at ``frame``; costs what one frame and the trail hold (no whole-session pass)."""
    scene = recording.scene
    t = float(recording.times_s[frame])
    poses = recording.object_poses[frame]
    corners = box_corners(poses, scene.sizes)
    segments = bone_segments(recording.joint_poses[frame], bone_pairs(scene.skeleton))
    bones = segments[np.isfinite(segments).all(axis=(1, 2))]
    joints = recording.joint_poses[frame, :, :3]
    joints = joints[np.isfinite(joints).all(axis=1)]
    # only the samples around the frame: aligning the whole stream would cost what the session holds
    near = slice(*np.searchsorted(recording.gaze.times_s, [t - 2 * GAZE_MAX_GAP_S, t + 2 * GAZE_MAX_GAP_S]))
    stream = GazeStream(recording.gaze.times_s[near], recording.gaze.origins[near], recording.gaze.far_points[near],
                        recording.gaze.confidence[near])
    gaze = align_gaze(stream, recording.times_s[frame:frame + 1])
    ray: NDArray[np.float64] | None = None
    if gaze.valid[0]:
        candidate = gaze_segments(gaze.origins[0], gaze.far_points[0])
        ray = candidate if np.isfinite(candidate).all() else None
    first = int(np.searchsorted(recording.times_s, t - trail_s, side="left"))
    trails = []
    for joint in (scene.skeleton.left_hand, scene.skeleton.right_hand):
        index = scene.skeleton.index(joint)
        if index is not None:
            path = recording.joint_poses[first:frame + 1, index, :3]
            trails.append(path[np.isfinite(path).all(axis=1)])
    return SceneFrame(t, poses, corners, bones, joints, ray, tuple(trails))


def pose_matrices(poses: npt.ArrayLike) -> NDArray[np.float64]:
    """4 x 4 homogeneous world-from-object matrices of poses.

    Parameters
    ----------
    poses : array_like, shape (..., 7)
        Position (m) and quaternion (x, y, z, w).

    Returns
    -------
    ndarray, shape (..., 4, 4)
    """
    values = np.asarray(poses, dtype=np.float64)
    out = np.zeros((*values.shape[:-1], 4, 4))
    out[..., :3, :3] = matrices_from_quaternions(values[..., 3:])
    out[..., :3, 3] = values[..., :3]
    out[..., 3, 3] = 1.0
    return out


def object_mesh(obj: SceneObject, *, sides: int = 20) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A triangle mesh of an object in its own frame: a box, or a prism for a cylinder.

    Returns
    -------
    vertices : ndarray, shape (V, 3)
        Metres, object frame.
    faces : ndarray of int, shape (F, 3)
        Vertex indices of each triangle.
    """
    half = 0.5 * np.asarray(obj.size, dtype=np.float64)
    if obj.shape != "cylinder":
        vertices = box_corners(np.array([0, 0, 0, 0, 0, 0, 1.0]), obj.size)
        quads = BOX_FACES
        faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        return vertices, outward(vertices, faces.astype(np.int64))
    angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.stack([half[0] * np.cos(angles), half[1] * np.sin(angles)], axis=1)
    bottom = np.concatenate([ring, np.full((sides, 1), -half[2])], axis=1)
    top = np.concatenate([ring, np.full((sides, 1), half[2])], axis=1)
    vertices = np.concatenate([bottom, top, [[0.0, 0.0, -half[2]], [0.0, 0.0, half[2]]]])
    k = np.arange(sides)
    following = (k + 1) % sides
    side_faces = np.concatenate([np.stack([k, following, sides + following], axis=1),
                                 np.stack([k, sides + following, sides + k], axis=1)])
    caps = np.concatenate([np.stack([np.full(sides, 2 * sides), following, k], axis=1),
                           np.stack([np.full(sides, 2 * sides + 1), sides + k, sides + following], axis=1)])
    return vertices, outward(vertices, np.concatenate([side_faces, caps]).astype(np.int64))


def outward(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.int64]:
    """The triangles of a convex mesh wound counter-clockwise seen from outside (what face culling keeps).

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
    faces : ndarray of int, shape (F, 3)

    Returns
    -------
    ndarray of int, shape (F, 3)
        ``faces`` with the last two corners swapped where the normal pointed inwards.
    """
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inwards = np.einsum("fk,fk->f", normals, corners.mean(axis=1) - vertices.mean(axis=0)) < 0
    fixed = faces.copy()
    fixed[inwards] = faces[inwards][:, [0, 2, 1]]
    return fixed


def outlines_2d(points: npt.ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The convex outlines of point sets (a box's 8 corners seen along an axis), vectorized over sets.

    A point is on the outline when it lies on an edge that has every other point on one side;
    the outline's points, ordered by angle around their centroid, go round it counter-clockwise.

    Parameters
    ----------
    points : array_like, shape (..., n, 2)

    Returns
    -------
    ordered : ndarray, shape (..., n, 2)
        The points, those on the outline first and in order.
    on_outline : ndarray of bool, shape (..., n)
        Which entries of ``ordered`` are on the outline (a prefix).
    """
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[-2]
    i, j = np.triu_indices(n, 1)
    edge = p[..., j, :] - p[..., i, :]  # (..., E, 2)
    to_points = p[..., None, :, :] - p[..., i, None, :]  # (..., E, n, 2)
    cross = edge[..., None, 0] * to_points[..., 1] - edge[..., None, 1] * to_points[..., 0]
    scale = np.abs(cross).max(axis=(-2, -1), keepdims=True) + 1e-15
    tolerance = 1e-9 * scale
    on_hull = (cross >= -tolerance).all(axis=-1) | (cross <= tolerance).all(axis=-1)  # (..., E)
    on_hull &= np.abs(edge).max(axis=-1) > 1e-12  # two points on one spot make no edge
    incidence = (i[:, None] == np.arange(n)) | (j[:, None] == np.arange(n))  # (E, n): the edge's two ends
    member = (on_hull[..., :, None] & incidence).any(axis=-2)
    centre = np.where(member[..., None], p, 0.0).sum(axis=-2) / np.maximum(member.sum(axis=-1), 1)[..., None]
    angle = np.arctan2(p[..., 1] - centre[..., None, 1], p[..., 0] - centre[..., None, 0])
    order = np.argsort(np.where(member, angle, np.inf), axis=-1, kind="stable")
    ordered = np.take_along_axis(p, order[..., None], axis=-2)
    return ordered, np.take_along_axis(member, order, axis=-1)


def scene_extent(recording: Recording) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A box around the furniture and the actor over the session (sampled), for the views' initial framing.

    Returns
    -------
    low, high : ndarray, shape (3,)
        Metres; z starts at the floor.
    """
    if len(recording) == 0:
        return np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 2.0])
    frames = np.unique(np.linspace(0, len(recording) - 1, 25).astype(np.int64))
    corners = box_corners(recording.object_poses[frames], recording.scene.sizes).reshape(-1, 3)
    joints = recording.joint_poses[frames, :, :3].reshape(-1, 3)
    points = np.concatenate([corners, joints])
    points = points[np.isfinite(points).all(axis=1)]
    if points.size == 0:
        return np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 2.0])
    low, high = points.min(axis=0) - 0.1, points.max(axis=0) + 0.1
    low[2] = min(low[2], 0.0)
    return low, high
