"""The 3D part of a snapshot: what is drawn, where the view is cut and where the camera stands.

The view is a box around the actor, the paths of the last second and the objects within
reach; everything is clipped to it, so a long table ends at the edge of the picture instead
of shrinking the actor. The camera looks from the front and the side of the busier hand,
so reaching, pouring and scrubbing show in profile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib import patheffects
from matplotlib.transforms import Bbox
from mpl_toolkits.mplot3d import Axes3D, proj3d
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from numpy.typing import NDArray

from hara.geometry import box_corners
from hara.labels import LabelVocabulary
from hara.predictions import EMPTY_SLOT, AnticipationSeries
from hara.recording import Recording, align_gaze
from hara.viz.colors import GAZE_COLOR
from hara.viz.shapes import (
    bone_pairs,
    bone_segments,
    box_face_polygons,
    clip_polygon_to_box,
    clip_segment_to_box,
    cylinder_polygons,
    finite_rows,
    gaze_segments,
)

#: The view frames what lies within this distance (in the floor plane) of the actor, metres.
_AREA_M = 0.6
#: A hand path at least this long sets the camera across it, metres.
_STROKE_M = 0.1
#: An object that moved at least this far during the trail gets its path drawn.
_MOVING_M = 0.03
_MARGIN_M = 0.12
_MIN_SPAN_M = np.array([0.9, 0.9, 0.6])
ELEVATION_DEG = 32.0


@dataclass(frozen=True)
class Path3D:
    """A path to draw: positions over time (oldest first), its colour and legend text."""

    positions: NDArray[np.float64]
    color: tuple[float, float, float]
    label: str | None = None
    width: float = 2.2


def _darker(color: tuple[float, ...], factor: float = 0.6) -> tuple[float, float, float]:
    return (color[0] * factor, color[1] * factor, color[2] * factor)


def _hand_indices(recording: Recording) -> list[int]:
    skeleton = recording.scene.skeleton
    return [i for i in (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand)) if i is not None]


def trail_paths(recording: Recording, frame: int, trail_s: float, hand_color: tuple[float, float, float]) -> list[Path3D]:
    """Paths of the hands, and of every object that moved, over the ``trail_s`` before ``frame``."""
    if trail_s <= 0:
        return []
    t = recording.times_s[frame]
    frames = np.flatnonzero((recording.times_s >= t - trail_s) & (recording.times_s <= t))
    paths = [
        Path3D(recording.joint_poses[frames, index, :3], hand_color, f"hand paths, last {trail_s:g} s" if n == 0 else None)
        for n, index in enumerate(_hand_indices(recording))
    ]
    for index, obj in enumerate(recording.scene.objects):
        positions = recording.object_poses[frames, index, :3]
        finite = positions[np.isfinite(positions).all(axis=1)]
        if finite.shape[0] >= 2 and float(np.ptp(finite, axis=0).max()) >= _MOVING_M:
            paths.append(Path3D(positions, _darker(obj.color, 0.85), width=3.2))
    return paths


def anticipated_paths(anticipation: AnticipationSeries | None, time_s: float, vocabulary: LabelVocabulary) -> list[Path3D]:
    """The trajectories of the latest anticipation at or before ``time_s``, best first."""
    if anticipation is None:
        return []
    index = anticipation.index_at(time_s)
    if index is None:
        return []
    paths = []
    for rank in range(anticipation.top_k):
        label_id = int(anticipation.label_ids[index, rank])
        points = anticipation.positions[index, rank]
        points = points[np.isfinite(points).all(axis=1)]
        if label_id == EMPTY_SLOT or points.shape[0] < 1:
            continue
        name = f"{rank + 1}. {vocabulary.names[label_id]} {anticipation.scores[index, rank]:.2f}"
        paths.append(Path3D(points, vocabulary.color(label_id), name))
    return paths


def view_box(recording: Recording, frame: int, paths: list[Path3D]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The box the view shows: the actor, the paths, the objects and table area around them.

    Returns
    -------
    low, high : ndarray, shape (3,)
        Opposite corners, metres.
    """
    joints = recording.joint_poses[frame, :, :3]
    joints = joints[np.isfinite(joints).all(axis=1)]
    points = [joints, *(p.positions for p in paths)]
    if joints.size:
        centre = joints.mean(axis=0)
        area_low = np.array([centre[0] - _AREA_M, centre[1] - _AREA_M, -np.inf])
        area_high = np.array([centre[0] + _AREA_M, centre[1] + _AREA_M, np.inf])
        poses = recording.object_poses[frame]
        for index, obj in enumerate(recording.scene.objects):
            if not np.all(np.isfinite(poses[index])):
                continue
            if obj.has("movable"):
                if np.linalg.norm(poses[index, :2] - centre[:2]) <= _AREA_M:
                    points.append(box_corners(poses[index], obj.size))
            else:  # a table: the part of its top around the actor
                top = box_face_polygons(poses[index], obj.size)[5]
                points.append(clip_polygon_to_box(top, area_low, area_high))
    stacked = np.concatenate([p.reshape(-1, 3) for p in points])
    stacked = stacked[np.isfinite(stacked).all(axis=1)]
    if stacked.size == 0:
        return np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 2.0])
    low, high = stacked.min(axis=0) - _MARGIN_M, stacked.max(axis=0) + _MARGIN_M
    middle, span = (low + high) / 2, np.maximum(high - low, _MIN_SPAN_M)
    return middle - span / 2, middle + span / 2


def camera_azimuth_deg(recording: Recording, frame: int, trail_s: float) -> float:
    """Where the camera stands: across the busier hand's motion, in front of the actor.

    The camera looks at right angles to the main direction of the hand that moved more
    over the trail (a reach, a scrubbing stroke), from the side the chest faces; without
    such motion it looks at the actor nearly in profile, from the side of that hand.
    """
    skeleton = recording.scene.skeleton
    joints = recording.joint_poses[frame, :, :3]
    left, right = skeleton.index("LShoulder"), skeleton.index("RShoulder")
    if left is None or right is None or not np.all(np.isfinite(joints[[left, right]])):
        return -60.0
    to_right = joints[right, :2] - joints[left, :2]
    to_right = to_right / max(float(np.linalg.norm(to_right)), 1e-9)
    facing = np.array([-to_right[1], to_right[0]])  # z x right: where the chest points
    camera = 0.35 * facing + to_right
    hands = _hand_indices(recording)
    if len(hands) == 2 and trail_s > 0:
        t = recording.times_s[frame]
        frames = np.flatnonzero((recording.times_s >= t - trail_s) & (recording.times_s <= t))
        paths = recording.joint_poses[frames][:, hands, :2]  # (n, 2 hands, xy)
        moved = np.nansum(np.linalg.norm(np.diff(paths, axis=0), axis=-1), axis=0)
        busy = int(np.argmax(moved))
        side = 1.0 if busy == 1 else -1.0
        camera = 0.35 * facing + side * to_right
        path = paths[:, busy]
        path = path[finite_rows(path)]
        if path.shape[0] >= 3 and float(np.ptp(path, axis=0).max()) >= _STROKE_M:
            _, _, axes = np.linalg.svd(path - path.mean(axis=0), full_matrices=False)
            across = np.array([-axes[0, 1], axes[0, 0]])
            ahead = facing + 0.5 * side * to_right  # in front, on the busy hand's side
            across = across if across @ ahead >= 0 else -across
            camera = across + 0.35 * side * to_right
    return float(np.rad2deg(np.arctan2(camera[1], camera[0])))


def draw_objects(ax: Axes3D, recording: Recording, frame: int, low: NDArray[np.float64], high: NDArray[np.float64]) -> None:
    """Object boxes and cylinders in their colours and orientations, clipped to the view."""
    polygons: list[NDArray[np.float64]] = []
    faces: list[tuple[float, ...]] = []
    edges: list[tuple[float, ...]] = []
    for index, obj in enumerate(recording.scene.objects):
        pose = recording.object_poses[frame, index]
        if not np.all(np.isfinite(pose)):
            continue
        shapes = cylinder_polygons(pose, obj.size) if obj.shape == "cylinder" else list(box_face_polygons(pose, obj.size))
        alpha = 0.5 if obj.has("plane") and not obj.has("movable") else 0.75
        for shape in shapes:
            clipped = clip_polygon_to_box(shape, low, high)
            if clipped.shape[0] >= 3:
                polygons.append(clipped)
                faces.append((*obj.color[:3], alpha))
                edges.append((*_darker(obj.color, 0.45), 1.0))
    if polygons:
        # autolim=False: matplotlib 3.11 autoscales over the uninitialized padding of ragged polygons.
        ax.add_collection3d(Poly3DCollection(polygons, facecolors=faces, edgecolors=edges, linewidths=0.7),
                            autolim=False)


def ghost_frames(recording: Recording, frame: int, trail_s: float, count: int = 3) -> list[int]:
    """``count`` earlier frames spread over the ``trail_s`` before ``frame``, oldest first."""
    if trail_s <= 0 or count <= 0:
        return []
    t = recording.times_s[frame]
    wanted = t - trail_s * np.arange(count, 0, -1) / count
    indices = np.clip(np.searchsorted(recording.times_s, wanted), 0, frame)
    return sorted({int(i) for i in indices if i < frame})


def draw_ghosts(
    ax: Axes3D,
    recording: Recording,
    frame: int,
    trail_s: float,
    color: tuple[float, float, float],
    low: NDArray[np.float64],
    high: NDArray[np.float64],
) -> None:
    """Faded copies of the moving objects and of the skeleton at earlier moments of the trail.

    A stroke of the scrubber, the tilt of a pouring cup and a reaching arm show as a fan
    of outlines, where a path alone would hide behind the object.
    """
    ghosts = ghost_frames(recording, frame, trail_s)
    if not ghosts:
        return
    now = recording.object_poses[frame]
    pairs = bone_pairs(recording.scene.skeleton)
    for age, ghost in enumerate(ghosts):
        alpha = 0.12 + 0.18 * (age + 1) / len(ghosts)
        polygons, edges = [], []
        for index, obj in enumerate(recording.scene.objects):
            then = recording.object_poses[ghost, index]
            if not (np.all(np.isfinite(then)) and np.all(np.isfinite(now[index]))) or not obj.has("movable"):
                continue
            moved = np.linalg.norm(box_corners(then, obj.size) - box_corners(now[index], obj.size), axis=-1).max()
            if moved < _MOVING_M:
                continue
            shapes = cylinder_polygons(then, obj.size) if obj.shape == "cylinder" else list(box_face_polygons(then, obj.size))
            for shape in shapes:
                clipped = clip_polygon_to_box(shape, low, high)
                if clipped.shape[0] >= 3:
                    polygons.append(clipped)
                    edges.append((*_darker(obj.color, 0.5), min(1.0, 2.5 * alpha)))
        if polygons:
            ax.add_collection3d(Poly3DCollection(polygons, facecolors=(0.5, 0.5, 0.5, 0.5 * alpha),
                                                 edgecolors=edges, linewidths=0.8), autolim=False)
        segments = bone_segments(recording.joint_poses[ghost], pairs)
        keep = np.isfinite(segments).all(axis=(1, 2))
        shift = np.linalg.norm(recording.joint_poses[ghost, :, :3] - recording.joint_poses[frame, :, :3], axis=-1)
        if keep.any() and np.nanmax(shift, initial=0.0) >= _MOVING_M:
            ax.add_collection3d(Line3DCollection(segments[keep], colors=[(*color, alpha)], linewidths=3.0),
                                autolim=False)


def draw_trails(ax: Axes3D, paths: list[Path3D]) -> None:
    """Paths fading into the past."""
    for path in paths:
        segments = np.stack([path.positions[:-1], path.positions[1:]], axis=1)
        keep = np.isfinite(segments).all(axis=(1, 2))
        if not keep.any():
            continue
        fade = np.linspace(0.05, 0.95, segments.shape[0])[keep]
        ax.add_collection3d(Line3DCollection(segments[keep], colors=[(*path.color, a) for a in fade],
                                             linewidths=path.width, label=path.label), autolim=False)


def stand_in_mask(recording: Recording) -> NDArray[np.bool_]:
    """Per joint, whether a rigid body stands in for it (``skeleton.rigid_bodies``), shape (J,)."""
    skeleton = recording.scene.skeleton
    return np.array([joint in skeleton.rigid_bodies for joint in skeleton.joints], dtype=bool)


def draw_skeleton(ax: Axes3D, recording: Recording, frame: int, color: tuple[float, float, float]) -> None:
    """Bones as thick lines, joints as dots, the head as a ball, the hands ringed.

    Stand-in joints (rigid bodies) get no bones and no dot here: :func:`draw_stand_ins`
    draws them as what they are.
    """
    segments = bone_segments(recording.joint_poses[frame], bone_pairs(recording.scene.skeleton))
    keep = np.isfinite(segments).all(axis=(1, 2))
    if keep.any():
        ax.add_collection3d(Line3DCollection(segments[keep], colors=[color], linewidths=4.5), autolim=False)
    joints = recording.joint_poses[frame, :, :3]
    finite = finite_rows(joints)
    dots = finite & ~stand_in_mask(recording)
    if dots.any():
        ax.scatter(*joints[dots].T, s=22, color=[color], depthshade=False)
    skeleton = recording.scene.skeleton
    head = skeleton.index(skeleton.head)
    if head is not None and finite[head]:
        ax.scatter(*joints[head : head + 1].T, s=300, color=[color], depthshade=False)
    hands = [i for i in _hand_indices(recording) if finite[i]]
    if hands:
        ax.scatter(*joints[hands].T, s=90, facecolors="white", edgecolors=[color], linewidths=2.5, depthshade=False)


#: Object names are written this far above the object's highest corner, metres.
_NAME_LIFT_M = 0.03
#: A name that would cover an earlier one moves up by its height this many times at most.
_NAME_TRIES = 6
_NAME_STYLE: dict[str, object] = {
    "fontsize": 10, "ha": "center", "va": "bottom", "zorder": 20,
    "path_effects": [patheffects.withStroke(linewidth=3.0, foreground="white")],
}


@dataclass(frozen=True)
class Name3D:
    """A text to write at a point of the scene, in a colour."""

    text: str
    anchor: NDArray[np.float64]
    color: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _inside(point: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64]) -> bool:
    return bool(np.all(point >= low) and np.all(point <= high))


def object_names(recording: Recording, frame: int, low: NDArray[np.float64], high: NDArray[np.float64]
                 ) -> list[Name3D]:
    """Each tracked object's name above its box, inside the view.

    An object whose top lies above the view (a long cue stick) gets its name at the view's
    top over its centre; a table whose centre lies outside the view gets it over the part
    of its top the view shows.
    """
    names = []
    for index, obj in enumerate(recording.scene.objects):
        pose = recording.object_poses[frame, index]
        if not np.all(np.isfinite(pose)):
            continue
        anchor = np.array([pose[0], pose[1], box_corners(pose, obj.size)[:, 2].max() + _NAME_LIFT_M])
        if _inside(pose[:3], low, high):
            anchor = np.clip(anchor, low, high)
        elif not _inside(anchor, low, high):
            top = clip_polygon_to_box(box_face_polygons(pose, obj.size)[5], low, high)
            if top.shape[0] < 3:
                continue
            anchor = np.array([*top[:, :2].mean(axis=0), top[:, 2].max() + _NAME_LIFT_M])
            if not _inside(anchor, low, high):
                continue
        names.append(Name3D(obj.name, anchor))
    return names


def _stand_ins_in_view(recording: Recording, frame: int, low: NDArray[np.float64], high: NDArray[np.float64]
                       ) -> NDArray[np.bool_]:
    joints = recording.joint_poses[frame, :, :3]
    return stand_in_mask(recording) & finite_rows(joints) & np.all((joints >= low) & (joints <= high), axis=1)


def stand_in_names(recording: Recording, frame: int, color: tuple[float, float, float],
                   low: NDArray[np.float64], high: NDArray[np.float64]) -> list[Name3D]:
    """"RHand (stand-in)" over each stand-in joint the view shows."""
    joints = recording.joint_poses[frame, :, :3]
    shown = _stand_ins_in_view(recording, frame, low, high)
    return [Name3D(f"{recording.scene.skeleton.joints[i]} (stand-in)", joints[i] + [0.0, 0.0, _NAME_LIFT_M],
                   _darker(color, 0.7)) for i in np.flatnonzero(shown)]


def draw_names(ax: Axes3D, names: list[Name3D]) -> None:
    """Write the names where their anchors appear, each moved up until it covers no earlier one.

    Call it after :func:`set_view`: names are placed in the picture's plane (2D annotations
    at the projected anchors), so what one name would cover is known.
    """
    if not names:
        return
    renderer = ax.figure.canvas.get_renderer()  # type: ignore[attr-defined]
    anchors = np.array([name.anchor for name in names])
    x, y, _ = proj3d.proj_transform(anchors[:, 0], anchors[:, 1], anchors[:, 2], ax.get_proj())
    placed: list[Bbox] = []
    for name, xy in zip(names, np.column_stack([x, y]), strict=True):
        text = ax.annotate(name.text, xy=tuple(xy), xycoords="data", xytext=(0.0, 0.0), textcoords="offset points",
                           color=name.color, **_NAME_STYLE)  # type: ignore[arg-type]
        for _ in range(_NAME_TRIES):
            box = text.get_window_extent(renderer)
            if not any(box.overlaps(other) for other in placed):
                break
            text.set_position((0.0, text.get_position()[1] + box.height * 72.0 / ax.figure.dpi))
        placed.append(text.get_window_extent(renderer))


def draw_stand_ins(ax: Axes3D, recording: Recording, frame: int, color: tuple[float, float, float],
                   low: NDArray[np.float64], high: NDArray[np.float64]) -> None:
    """Joints that a rigid body stands in for: a white diamond at the body's pivot (named by
    :func:`stand_in_names`)."""
    joints = recording.joint_poses[frame, :, :3]
    shown = _stand_ins_in_view(recording, frame, low, high)
    if shown.any():
        ax.scatter(*joints[shown].T, s=120, marker="D", facecolors="white", edgecolors=[color], linewidths=2.5,
                   depthshade=False, label="joint stand-ins (rigid bodies)")


def draw_gaze(ax: Axes3D, recording: Recording, frame: int, low: NDArray[np.float64], high: NDArray[np.float64]) -> None:
    """The gaze ray (at most 2 m), clipped to the view."""
    gaze = align_gaze(recording.gaze, recording.times_s[frame : frame + 1])
    if not gaze.valid[0]:
        return
    ray = gaze_segments(gaze.origins[0], gaze.far_points[0])
    if not np.all(np.isfinite(ray)):
        return
    clipped = clip_segment_to_box(ray[0], ray[1], low, high)
    if clipped is None:
        return
    ax.plot(*clipped.T, color=GAZE_COLOR, linewidth=2.8, linestyle=(0, (5, 2.5)), label="gaze")
    if np.allclose(clipped[1], ray[1]):
        ax.scatter(*ray[1:].T, s=40, color=[GAZE_COLOR], depthshade=False)


def draw_anticipation(ax: Axes3D, paths: list[Path3D]) -> None:
    """Anticipated trajectories in their label colours, best thickest, end points marked."""
    for rank, path in enumerate(paths):
        width = max(1.8, 4.5 - 1.2 * rank)
        # a dark outline keeps a future apart from the skeleton when both wear the same label colour
        outline = [patheffects.Stroke(linewidth=width + 2.5, foreground="black"), patheffects.Normal()]
        ax.plot(*path.positions.T, color=path.color, linewidth=width, label=path.label, path_effects=outline)
        ax.scatter(*path.positions[-1:].T, s=70, color=[path.color], edgecolors="black", linewidths=0.8,
                   depthshade=False)


def set_view(ax: Axes3D, low: NDArray[np.float64], high: NDArray[np.float64], azimuth_deg: float) -> None:
    """Equal scale on every axis over the box, the camera at ``azimuth_deg``."""
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_zlim(low[2], high[2])
    ax.set_box_aspect(tuple(high - low), zoom=1.12)
    ax.view_init(elev=ELEVATION_DEG, azim=azimuth_deg)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.computed_zorder = False  # drawn in the order added: objects, then actor, gaze, futures
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((0.95, 0.95, 0.95, 1.0))
