"""The live loop in the Rerun viewer: the scene as it moves, the recognized label, scores and anticipated futures.

:class:`LiveViewer` takes every message the loop publishes (it stands beside the ZeroMQ
publisher, see :class:`~hara.live.publish.Fanout`) and logs, through the offline viewer's
:class:`~hara.viz.rerun_log.SessionLogger` (same entity paths, same colours, same layout as
``hara view``): at each recognition message the frames and gaze samples that arrived since
the previous one (at most ``max_rate_hz`` frames a second, picked as ``hara view`` picks them),
the scores and the predicted label; at each anticipation message its futures' trajectories.
:func:`open_viewer` makes the stream: a spawned (or already running) viewer, or an ``.rrd`` file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import rerun as rr

from hara.labels import LabelVocabulary
from hara.live.buffer import LiveBuffer
from hara.live.messages import AnticipationMessage, Message, RecognitionMessage
from hara.predictions import EMPTY_SLOT, AnticipationSeries, Predictions, Recognition
from hara.viz.rerun_log import SessionLogger
from hara.viz.rerun_session import default_blueprint, new_stream, subsample_frames

#: Frames a second the live viewer draws at most (the scene at 30 Hz; predictions are all drawn).
DEFAULT_VIEW_RATE_HZ = 30.0


class LiveViewer:
    """Logs a live loop's frames and messages to a Rerun stream.

    Parameters
    ----------
    stream : rerun.RecordingStream
        Where to log (its sink is the caller's: :func:`open_viewer`).
    buffer : LiveBuffer
        The loop's buffer, read for the frames that arrived since the last recognition message.
    vocabulary : LabelVocabulary
        The model's labels.
    max_rate_hz : float
        Frames a second drawn at most.
    strict : bool, optional
        Raise on what Rerun cannot log (tests).
    """

    def __init__(self, stream: rr.RecordingStream, buffer: LiveBuffer, vocabulary: LabelVocabulary, *,
                 max_rate_hz: float = DEFAULT_VIEW_RATE_HZ, strict: bool | None = None) -> None:
        self.stream = stream
        self.buffer = buffer
        self.vocabulary = vocabulary
        self.max_rate_hz = max_rate_hz
        self.logger = SessionLogger(stream, buffer.scene, vocabulary=vocabulary, strict=strict)
        self.frames_logged = 0
        self.messages_logged = 0
        self._frames_until_s = -math.inf
        self._gaze_until_s = -math.inf
        scene = buffer.scene
        self._objects = {name: i for i, name in enumerate(scene.object_names)}
        self._joints = {name: i for i, name in enumerate(scene.skeleton.joints)}

    def __call__(self, message: Message) -> None:
        if isinstance(message, RecognitionMessage):
            self.log_frames()
            self._log(Recognition(np.array([message.session_time_s]), np.array([message.scores]),
                                  np.array([message.label_id]),
                                  None if message.posteriors is None else np.array([message.posteriors])),
                      model=message.model)
        elif isinstance(message, AnticipationMessage) and message.futures:
            self._log(self._anticipation(message), model=message.model)

    def log_frames(self) -> None:
        """Log the frames and gaze samples that arrived since the last call."""
        new = self.buffer.after(self._frames_until_s, self._gaze_until_s)
        if len(new):
            self._frames_until_s = float(new.times_s[-1])
        if len(new.gaze):
            self._gaze_until_s = float(new.gaze.times_s.max())
        if len(new) or len(new.gaze):
            shown = subsample_frames(new, self.max_rate_hz) if len(new) > 1 else new
            self.logger.log_frames(shown)
            self.frames_logged += len(shown)

    def _log(self, part: Recognition | AnticipationSeries, *, model: str) -> None:
        scene = self.buffer.scene
        anticipation = part if isinstance(part, AnticipationSeries) else None
        self.logger.log_predictions(Predictions(
            self.vocabulary, model, recognition=part if isinstance(part, Recognition) else None,
            anticipation=anticipation, object_names=scene.object_names if anticipation is not None else (),
            joint_names=scene.skeleton.joints if anticipation is not None else ()))
        self.messages_logged += 1

    def _anticipation(self, message: AnticipationMessage) -> AnticipationSeries:
        """One message's futures as a one-row series (what moves: the object, else the hand)."""
        futures = message.futures
        steps = np.asarray(futures[0].times_s, dtype=np.float64) - message.session_time_s
        k = len(futures)
        positions = np.full((1, k, steps.size, 3), np.nan)
        objects, joints = np.full((1, k), -1), np.full((1, k), -1)
        for rank, future in enumerate(futures):  # three futures
            moved = future.object_positions if future.object_positions is not None else future.hand_positions
            if future.object is not None and future.object in self._objects:
                objects[0, rank] = self._objects[future.object]
            elif future.hand is not None and future.hand in self._joints:
                joints[0, rank] = self._joints[future.hand]
            if moved is not None and moved.shape[0] == steps.size:
                positions[0, rank] = moved
        ids = np.array([[f.label_id if f.label_id >= 0 else EMPTY_SLOT for f in futures]])
        scores = np.array([[f.score for f in futures]], dtype=np.float64)
        return AnticipationSeries(np.array([message.session_time_s]), steps, ids, scores, objects, joints, positions)

    def close(self) -> None:
        """Log what arrived last and flush the stream."""
        self.log_frames()
        self.stream.flush()


def open_viewer(*, save: Path | None, name: str, start_time_unix: float) -> rr.RecordingStream:
    """A Rerun stream for the live loop: saved to ``save`` (an .rrd), or sent to a viewer (spawned unless one runs)."""
    stream = new_stream(name)
    blueprint = default_blueprint(predictions=True)
    if save is not None:
        stream.save(save, default_blueprint=blueprint)
    else:
        stream.spawn(default_blueprint=blueprint)
    stream.send_recording_name(name)
    stream.send_recording_start_time_nanos(int(round(start_time_unix * 1e9)))
    return stream


__all__ = ["DEFAULT_VIEW_RATE_HZ", "LiveViewer", "open_viewer"]
