"""Log a session to Rerun: the scene, skeleton, gaze, labels, predictions and heatmaps.

:class:`SessionLogger` writes to a :class:`rerun.RecordingStream` with the columnar API
(``send_columns``): one call per entity for a whole batch of frames, so a 30-minute session
logs in seconds. The same object takes a whole recording in one call or a live source's
new frames chunk by chunk (``recording.window(start, end)``); it remembers what it logged
last, so chunks give the same data as the whole file.

Entity paths (everything on the timeline :data:`TIMELINE`, seconds from the session start):

==============================  ==================================================================
``world``                       view coordinates: right-handed, z up, metres
``world/objects/<name>``        the object's transform per tracked frame, its box or cylinder
                                (scene colour, label = name) logged when tracking starts, and an
                                empty shape when tracking is lost
``world/objects/<name>/heatmap``  heatmap cells in the object's frame, colours per heatmap time
``world/skeleton``              bones as line strips per frame; their colour, the true label's,
                                logged when the label changes
``world/skeleton/joints``       joint positions as points, coloured as the bones
``world/gaze``                  the gaze ray per raw gaze sample, clipped to 2 m (empty on a blink)
``world/anticipation/<k>``      the k-th best anticipated trajectory, in its label's colour,
                                labelled "<label> <score>"
``labels/true``                 state changes of the true label (state timeline, label colours)
``labels/predicted``            state changes of the predicted label
``scores/<label>``              the recognizer's per-class score over time, in the label's colour
==============================  ==================================================================
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.predictions import EMPTY_SLOT, AnticipationSeries, Predictions, Recognition
from hara.recording import Recording
from hara.scene import Scene, SceneObject
from hara.viz.colors import GAZE_COLOR, SKELETON_COLOR, heat_colors, rgba_u8
from hara.viz.heatmaps import HeatmapSeries
from hara.viz.shapes import GAZE_RAY_LENGTH_M, bone_pairs, bone_segments, finite_rows, gaze_segments

#: The timeline everything is logged on: seconds from the session start (a duration).
TIMELINE = "session_time"

SKELETON_RADIUS_M = 0.012
JOINT_RADIUS_M = 0.02
GAZE_RADIUS_M = 0.004
ANTICIPATION_RADIUS_M = (0.010, 0.007, 0.005)  # by rank; later ranks use the last
_NEUTRAL = -1  # the skeleton's colour index when a frame has no label (the last row of the colours)


def entity_part(name: str) -> str:
    """A name (object, label) made safe as one part of an entity path."""
    return str(rr.escape_entity_path_part(name))


def object_path(name: str) -> str:
    return f"world/objects/{entity_part(name)}"


def score_path(label: str) -> str:
    return f"scores/{entity_part(label)}"


def anticipation_path(rank: int) -> str:
    return f"world/anticipation/{rank}"


class SessionLogger:
    """Logs frames, labels, predictions and heatmaps of one session to a Rerun stream.

    Parameters
    ----------
    stream : rerun.RecordingStream
        Where to log; its sink (file, viewer, memory) is the caller's choice.
    scene : Scene
        The session's scene (objects, skeleton).
    vocabulary : LabelVocabulary, optional
        The session's labels; the thesis's eight by default. Labels and predictions logged
        later must use it.
    strict : bool, optional
        Raise on data Rerun cannot log (tests), instead of warning; default: Rerun's global mode.
    gaze_ray_length_m : float
        Gaze rays are drawn at most this long.

    Notes
    -----
    Static data (view coordinates, label colours, line widths) is logged when the logger
    is made. Each ``log_*`` call logs one batch; call them in time order for a live source.
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        scene: Scene,
        *,
        vocabulary: LabelVocabulary | None = None,
        strict: bool | None = None,
        gaze_ray_length_m: float = GAZE_RAY_LENGTH_M,
    ) -> None:
        self.stream = stream
        self.scene = scene
        self.vocabulary = vocabulary or LabelVocabulary()
        self.strict = strict
        self.gaze_ray_length_m = gaze_ray_length_m
        self._bones = bone_pairs(scene.skeleton)
        self._label_rgba = rgba_u8(self.vocabulary.colors)
        # What was logged last, so that the next chunk continues it instead of repeating it.
        self._object_tracked: list[bool | None] = [None] * len(scene.objects)
        self._last_true_label: int | None = None
        self._last_skeleton_label: int | None = None
        self._last_predicted_label: int | None = None
        self._score_styles_logged = False
        self._anticipation_ranks_logged = 0
        self._heatmap_cells_logged: set[int] = set()
        self._log_static()

    # ----------------------------------------------------------------------------------
    # Static

    def _log(self, path: str, entity: rr.AsComponents | Iterable[rr.DescribedComponentBatch], *, static: bool) -> None:
        self.stream.log(path, entity, static=static, strict=self.strict)

    def _send(self, path: str, times_s: NDArray[np.float64], columns: Iterable[rr.ComponentColumn]) -> None:
        self.stream.send_columns(
            path, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times_s, dtype=np.float64))],
            columns=list(columns), strict=self.strict,
        )

    def _log_static(self) -> None:
        self._log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        configuration = rr.StateConfiguration(values=list(self.vocabulary.names), colors=self._label_rgba)
        self._log("labels/true", configuration, static=True)
        self._log("labels/predicted", configuration, static=True)
        self._log("world/skeleton", rr.LineStrips3D.from_fields(radii=SKELETON_RADIUS_M), static=True)
        self._log("world/skeleton/joints", rr.Points3D.from_fields(radii=JOINT_RADIUS_M), static=True)
        self._log("world/gaze", rr.LineStrips3D.from_fields(radii=GAZE_RADIUS_M, colors=rgba_u8(GAZE_COLOR)), static=True)

    # ----------------------------------------------------------------------------------
    # Frames

    def log_recording(self, recording: Recording) -> None:
        """Log a recording or a live window of one: frames, gaze and the labels in its span."""
        self.log_frames(recording)
        if recording.labels is not None and len(recording):
            end = float(recording.times_s[-1]) + recording.frame_period_s
            start = float(recording.times_s[0])
            bounds = recording.labels.boundaries_s
            if start < bounds[-1] and end > bounds[0]:
                self.log_labels(recording.labels.clipped(start, end))

    def log_frames(self, recording: Recording) -> None:
        """Log the object poses, skeleton and raw gaze samples of ``recording``.

        The skeleton is coloured by the true label where the recording has labels, and
        in :data:`SKELETON_COLOR` otherwise (a live source).

        Raises
        ------
        HaraInputError
            When the recording's scene has other objects or joints than the logger's, or
            its labels another vocabulary.
        """
        if recording.labels is not None:
            self._check_vocabulary(recording.labels.vocabulary, "labels")
        if recording.scene.object_names != self.scene.object_names or (
            recording.scene.skeleton.joints != self.scene.skeleton.joints
        ):
            raise HaraInputError(
                f"The frames are of the scene {recording.scene.name!r} with objects "
                f"{list(recording.scene.object_names)}; this logger draws {list(self.scene.object_names)}."
            )
        if len(recording) == 0:
            return
        for index, obj in enumerate(self.scene.objects):
            self._log_object(index, obj, recording.times_s, recording.object_poses[:, index])
        self._log_skeleton(recording)
        self._log_gaze(recording)

    def _log_object(self, index: int, obj: SceneObject, times: NDArray[np.float64], poses: NDArray[np.float64]) -> None:
        path = object_path(obj.name)
        tracked = finite_rows(poses)
        if tracked.any():
            self._send(path, times[tracked], rr.Transform3D.columns(
                translation=poses[tracked, :3], quaternion=poses[tracked, 3:7]))
        previous = self._object_tracked[index]
        changed = np.concatenate([[previous is None or bool(tracked[0]) != previous], tracked[1:] != tracked[:-1]])
        starts = np.flatnonzero(changed)
        self._object_tracked[index] = bool(tracked[-1])
        if starts.size == 0:
            return
        # A shape at the start of every tracked run, an empty one where tracking is lost.
        counts = tracked[starts].astype(np.int64)
        shown = int(counts.sum())
        color = np.tile(rgba_u8(obj.color), (shown, 1))
        label = [obj.name] * shown
        if obj.shape == "cylinder":
            shape = rr.Cylinders3D.columns(
                lengths=np.full(shown, obj.size[2]),
                radii=np.full(shown, 0.5 * max(obj.size[0], obj.size[1])),
                colors=color, labels=label, fill_mode=["Solid"] * shown,
            )
        else:
            shape = rr.Boxes3D.columns(
                half_sizes=np.tile(0.5 * np.asarray(obj.size), (shown, 1)),
                colors=color, labels=label, fill_mode=["Solid"] * shown,
            )
        self._send(path, times[starts], shape.partition(counts))

    def _log_skeleton(self, recording: Recording) -> None:
        times = recording.times_s
        segments = bone_segments(recording.joint_poses, self._bones)  # (T, B, 2, 3)
        drawn = finite_rows(segments, trailing_axes=2)
        counts = drawn.sum(axis=1)
        self._send("world/skeleton", times, rr.LineStrips3D.columns(
            strips=segments[drawn].astype(np.float32)).partition(counts))
        positions = recording.joint_poses[..., :3]
        finite = finite_rows(positions)
        self._send("world/skeleton/joints", times, rr.Points3D.columns(
            positions=positions[finite].astype(np.float32)).partition(finite.sum(axis=1)))
        # One colour for all bones, logged only when it changes: the true label's, or neutral.
        labels = (recording.labels.label_ids_at(times) if recording.labels is not None
                  else np.full(times.size, _NEUTRAL))
        last = self._last_skeleton_label
        changed = np.concatenate([[last is None or int(labels[0]) != last], labels[1:] != labels[:-1]])
        self._last_skeleton_label = int(labels[-1])
        if not changed.any():
            return
        colors = np.concatenate([self._label_rgba, rgba_u8(SKELETON_COLOR)[None]])[labels[changed]]
        for path in ("world/skeleton", "world/skeleton/joints"):
            archetype = rr.LineStrips3D if path == "world/skeleton" else rr.Points3D
            self._send(path, times[changed], archetype.columns(colors=colors))

    def _log_gaze(self, recording: Recording) -> None:
        gaze = recording.gaze
        if len(gaze) == 0:
            return
        rays = gaze_segments(gaze.origins, gaze.far_points, max_length_m=self.gaze_ray_length_m)
        drawn = gaze.valid() & finite_rows(rays, trailing_axes=2)
        order = np.argsort(gaze.times_s, kind="stable")
        self._send("world/gaze", gaze.times_s[order], rr.LineStrips3D.columns(
            strips=rays[order][drawn[order]].astype(np.float32)).partition(drawn[order].astype(np.int64)))

    # ----------------------------------------------------------------------------------
    # Labels and predictions

    def _check_vocabulary(self, vocabulary: LabelVocabulary, what: str) -> None:
        if vocabulary != self.vocabulary:
            raise HaraInputError(
                f"The {what} use the labels {list(vocabulary.names)}, the session {list(self.vocabulary.names)}."
            )

    def _state_changes(self, path: str, times: NDArray[np.float64], ids: NDArray[np.int64], last: int | None) -> int | None:
        """Log the label at every change of ``ids`` (after ``last``); returns the new last label."""
        if ids.size == 0:
            return last
        changed = np.concatenate([[last is None or int(ids[0]) != last], ids[1:] != ids[:-1]])
        states = [self.vocabulary.names[i] for i in ids[changed]]
        if states:
            self._send(path, times[changed], rr.StateChange.columns(state=states))
        return int(ids[-1])

    def log_labels(self, segments: Segments) -> None:
        """Log the true label at the start of every run of equal labels.

        Raises
        ------
        HaraInputError
            When the segments use another vocabulary than the logger.
        """
        self._check_vocabulary(segments.vocabulary, "labels")
        runs = segments.merged_runs()
        self._last_true_label = self._state_changes("labels/true", runs.starts_s, runs.label_ids, self._last_true_label)

    def log_predictions(self, predictions: Predictions) -> None:
        """Log predicted labels, per-class scores and anticipated trajectories.

        Raises
        ------
        HaraInputError
            When the predictions use another vocabulary, or anticipate for other objects or
            joints, than the session.
        """
        self._check_vocabulary(predictions.vocabulary, "predictions")
        predictions.check_scene(self.scene.object_names, self.scene.skeleton.joints, source="the predictions")
        if predictions.recognition is not None:
            self._log_recognition(predictions.recognition)
        if predictions.anticipation is not None:
            self._log_anticipation(predictions.anticipation)

    def _log_recognition(self, recognition: Recognition) -> None:
        if not self._score_styles_logged:
            for label_id, label in enumerate(self.vocabulary.names):
                self._log(score_path(label), rr.SeriesLines(colors=self._label_rgba[label_id], names=label), static=True)
            self._score_styles_logged = True
        if len(recognition) == 0:
            return
        for label_id, label in enumerate(self.vocabulary.names):
            self._send(score_path(label), recognition.times_s, rr.Scalars.columns(scalars=recognition.scores[:, label_id]))
        self._last_predicted_label = self._state_changes(
            "labels/predicted", recognition.times_s, recognition.label_ids, self._last_predicted_label
        )

    def _log_anticipation(self, anticipation: AnticipationSeries) -> None:
        for rank in range(self._anticipation_ranks_logged, anticipation.top_k):
            radius = ANTICIPATION_RADIUS_M[min(rank, len(ANTICIPATION_RADIUS_M) - 1)]
            self._log(anticipation_path(rank), rr.LineStrips3D.from_fields(radii=radius), static=True)
        self._anticipation_ranks_logged = max(self._anticipation_ranks_logged, anticipation.top_k)
        if len(anticipation) == 0:
            return
        positions = anticipation.positions  # (A, K, S, 3)
        for rank in range(anticipation.top_k):
            ids = anticipation.label_ids[:, rank]
            points = positions[:, rank]
            finite = finite_rows(points)
            drawn = (ids != EMPTY_SLOT) & (finite.sum(axis=1) >= 2)
            strips = [points[a][finite[a]] for a in np.flatnonzero(drawn)]
            labels = [
                f"{self.vocabulary.names[ids[a]]} {anticipation.scores[a, rank]:.2f}" for a in np.flatnonzero(drawn)
            ]
            counts = drawn.astype(np.int64)
            self._send(anticipation_path(rank), anticipation.times_s, rr.LineStrips3D.columns(
                strips=strips, colors=self._label_rgba[ids[drawn]], labels=labels).partition(counts))

    # ----------------------------------------------------------------------------------
    # Heatmaps

    def log_heatmaps(self, heatmaps: HeatmapSeries) -> None:
        """Log heatmap cells on their objects (cells once, colours per heatmap time)."""
        times = np.asarray(heatmaps.times_s, dtype=np.float64)
        for grid, values in zip(heatmaps.grids, heatmaps.values, strict=True):
            path = f"{object_path(self.scene.objects[grid.object_index].name)}/heatmap"
            if grid.object_index not in self._heatmap_cells_logged:
                self._log(path, rr.Boxes3D(centers=grid.centers_local, half_sizes=grid.half_sizes_local,
                                           fill_mode="Solid"), static=True)
                self._heatmap_cells_logged.add(grid.object_index)
            if times.size == 0 or len(grid) == 0:
                continue
            colors = heat_colors(values).reshape(-1, 4)
            self._send(path, times, rr.Boxes3D.columns(colors=colors).partition(np.full(times.size, len(grid))))
