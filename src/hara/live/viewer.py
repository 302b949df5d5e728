"""The live loop in the Rerun viewer: the scene as it moves, the recognized label, scores and anticipated futures.

:class:`LiveViewer` takes every message the loop publishes (it stands beside the ZeroMQ
publisher, see :class:`~hara.live.publish.Fanout`) and logs, through the offline viewer's
:class:`~hara.viz.rerun_log.SessionLogger` (same entity paths, same colours, same layout as
``hara view``): at each recognition message the frames and gaze samples that arrived since
the previous one (at most ``max_rate_hz`` frames a second, picked as ``hara view`` picks them),
the scores and the predicted label; at each anticipation message its futures' trajectories.
:func:`open_viewer` makes the stream: a spawned (or already running) viewer, or an ``.rrd`` file.

The logging runs on a thread of its own: the loop's thread only copies the new frames out of
the buffer and queues them with the message, so the viewer adds little to the latency of the
messages on the socket. When the viewer falls behind by ``queue_size`` items, newer items are
dropped and counted (``dropped``), unless ``wait_when_behind`` (a replay as fast as possible,
where every step counts).
"""

from __future__ import annotations

import math
import queue
import threading
from pathlib import Path

import numpy as np
import rerun as rr

from hara.labels import LabelVocabulary
from hara.live.buffer import LiveBuffer
from hara.live.messages import AnticipationMessage, Message, RecognitionMessage
from hara.predictions import EMPTY_SLOT, AnticipationSeries, Predictions, Recognition
from hara.recording import Recording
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
    queue_size : int
        Items (frames and a message) waiting for the logging thread at most.
    wait_when_behind : bool
        Wait for room in the queue instead of dropping (a replay as fast as possible).

    Notes
    -----
    Call :meth:`close` at the end: it logs what is queued, and raises what the thread raised.
    """

    def __init__(self, stream: rr.RecordingStream, buffer: LiveBuffer, vocabulary: LabelVocabulary, *,
                 max_rate_hz: float = DEFAULT_VIEW_RATE_HZ, strict: bool | None = None, queue_size: int = 256,
                 wait_when_behind: bool = False) -> None:
        self.stream = stream
        self.buffer = buffer
        self.vocabulary = vocabulary
        self.max_rate_hz = max_rate_hz
        self.logger = SessionLogger(stream, buffer.scene, vocabulary=vocabulary, strict=strict)
        self.frames_logged = 0
        self.messages_logged = 0
        #: Items not logged because the logging thread was behind.
        self.dropped = 0
        self.wait_when_behind = wait_when_behind
        self._queue: queue.Queue[tuple[Recording | None, Message | None]] = queue.Queue(maxsize=queue_size)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="hara-live-rerun", daemon=True)
        self._thread.start()
        self._frames_until_s = -math.inf
        self._gaze_until_s = -math.inf
        scene = buffer.scene
        self._objects = {name: i for i, name in enumerate(scene.object_names)}
        self._joints = {name: i for i, name in enumerate(scene.skeleton.joints)}

    def __call__(self, message: Message) -> None:
        """Queue the message (with the frames that arrived since the last recognition message) for logging."""
        if isinstance(message, RecognitionMessage):
            self._put(self._new_frames(), message)
        elif isinstance(message, AnticipationMessage) and message.futures:
            self._put(None, message)

    def _put(self, frames: Recording | None, message: Message | None) -> None:
        try:
            self._queue.put((frames, message), block=self.wait_when_behind)
        except queue.Full:
            self.dropped += 1

    def _new_frames(self) -> Recording | None:
        """The frames and gaze samples that arrived since the last call (copies), None when none did."""
        new = self.buffer.after(self._frames_until_s, self._gaze_until_s)
        if len(new):
            self._frames_until_s = float(new.times_s[-1])
        if len(new.gaze):
            self._gaze_until_s = float(new.gaze.times_s.max())
        return new if len(new) or len(new.gaze) else None

    def _run(self) -> None:
        while True:
            frames, message = self._queue.get()
            if frames is None and message is None:
                return
            if self._error is not None:
                continue  # after an error, drain without logging
            try:
                if frames is not None:
                    self._log_frames(frames)
                if message is not None:
                    self._log_message(message)
            except BaseException as error:  # raised again by close(), on the caller's thread
                self._error = error

    def _log_message(self, message: Message) -> None:
        if isinstance(message, RecognitionMessage):
            self._log(Recognition(np.array([message.session_time_s]), np.array([message.scores]),
                                  np.array([message.label_id]),
                                  None if message.posteriors is None else np.array([message.posteriors])),
                      model=message.model)
        elif isinstance(message, AnticipationMessage):
            self._log(self._anticipation(message), model=message.model)

    def _log_frames(self, new: Recording) -> None:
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

    def close(self, timeout_s: float = 30.0) -> None:
        """Log what is queued and what arrived last, stop the thread and flush the stream.

        Raises
        ------
        BaseException
            What logging raised on the thread.
        """
        last = self._new_frames()
        if last is not None:
            self._queue.put((last, None))
        self._queue.put((None, None))
        self._thread.join(timeout_s)
        self.stream.flush()
        if self._error is not None:
            raise self._error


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
