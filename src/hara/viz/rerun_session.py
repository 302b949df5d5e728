"""A whole session to Rerun: the stream, the default layout, a file or a viewer.

``hara view`` is :func:`view_session`; :func:`log_session` is the part a test or a notebook
calls with a stream of its own (``stream.memory_recording()``, ``stream.save(...)``).
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from hara.errors import HaraInputError
from hara.predictions import Predictions
from hara.recording import Recording
from hara.viz.heatmaps import hand_heatmaps, sample_frame_indices
from hara.viz.rerun_log import TIMELINE, SessionLogger

APPLICATION_ID = "hara"
RRD_SUFFIX = ".rrd"


def new_stream(recording_name: str, *, recording_id: str | None = None) -> rr.RecordingStream:
    """A fresh recording stream (not the global one) named after the session.

    Parameters
    ----------
    recording_name : str
        Shown in the viewer's recording list (the session file's name).
    recording_id : str, optional
        Default: a new random id, so two sessions in one process never merge.
    """
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    return stream


def default_blueprint(*, predictions: bool) -> rrb.Blueprint:
    """The layout: the 3D scene left, the label timeline (and scores) right."""
    side: list[rrb.View] = [rrb.StateTimelineView(origin="/labels", name="Labels (true, predicted)")]
    if predictions:
        side.append(rrb.TimeSeriesView(origin="/scores", name="Scores per label"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="Scene"),
            rrb.Vertical(*side),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def subsample_frames(recording: Recording, rate_hz: float) -> Recording:
    """The first frame of every 1/``rate_hz`` of session time (all gaze samples kept).

    Raises
    ------
    HaraInputError
        When ``rate_hz`` is not positive.
    """
    if not rate_hz > 0:
        raise HaraInputError(f"The frame rate to show must be positive (Hz). Got {rate_hz!r} instead.")
    if rate_hz >= recording.frame_rate_hz:
        return recording
    keep = sample_frame_indices(recording.times_s, rate_hz, frame_period_s=recording.frame_period_s)
    return dataclasses.replace(
        recording,
        times_s=recording.times_s[keep],
        object_poses=recording.object_poses[keep],
        joint_poses=recording.joint_poses[keep],
    )


def log_session(
    stream: rr.RecordingStream,
    recording: Recording,
    *,
    predictions: Predictions | None = None,
    heatmaps: bool = False,
    heatmap_rate_hz: float = 10.0,
    max_rate_hz: float | None = None,
    strict: bool | None = None,
) -> SessionLogger:
    """Log a whole recording (and its predictions) to ``stream``; returns the logger.

    The returned logger can go on logging later frames of the same session (live use).

    Parameters
    ----------
    stream : rerun.RecordingStream
    recording : Recording
    predictions : Predictions, optional
    heatmaps : bool
        Also log hand-proximity heatmaps (:func:`hara.viz.heatmaps.hand_heatmaps`).
    heatmap_rate_hz : float
    max_rate_hz : float, optional
        Log at most this many motion-capture frames per second (smaller files); all by default.
    strict : bool, optional

    Raises
    ------
    HaraInputError
        When the predictions do not fit the session (labels, objects, joints).
    """
    vocabulary = recording.labels.vocabulary if recording.labels is not None else None
    if vocabulary is None and predictions is not None:
        vocabulary = predictions.vocabulary
    logger = SessionLogger(stream, recording.scene, vocabulary=vocabulary, strict=strict)
    stream.send_recording_start_time_nanos(int(round(recording.start_time_unix * 1e9)))
    logger.log_recording(recording if max_rate_hz is None else subsample_frames(recording, max_rate_hz))
    if predictions is not None:
        logger.log_predictions(predictions)
    if heatmaps:
        logger.log_heatmaps(hand_heatmaps(recording, rate_hz=heatmap_rate_hz))
    return logger


def display_available(environ: Mapping[str, str] | None = None) -> bool:
    """Whether a graphical display exists (``$DISPLAY`` or ``$WAYLAND_DISPLAY`` is set)."""
    env = os.environ if environ is None else environ
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def default_rrd_path(session: Path) -> Path:
    """Where ``hara view`` saves without a display: next to the session, suffix ``.rrd``."""
    return session.with_suffix(RRD_SUFFIX)


@dataclass(frozen=True)
class ViewTarget:
    """Where ``hara view`` sends the session: a viewer (``save_path`` None) or a file."""

    save_path: Path | None
    reason: str


def choose_view_target(
    session: Path, save: Path | None, *, environ: Mapping[str, str] | None = None, force: bool = False
) -> ViewTarget:
    """Open the viewer where a display exists and ``--save`` is not given; save otherwise.

    Raises
    ------
    HaraInputError
        When the file to save exists and ``force`` is False, its folder is missing, or it
        does not end in ``.rrd``.
    """
    if save is None and display_available(environ):
        return ViewTarget(None, "a display is available")
    path = save if save is not None else default_rrd_path(session)
    reason = "--save was given" if save is not None else "no display ($DISPLAY, $WAYLAND_DISPLAY) is set"
    if path.suffix != RRD_SUFFIX:
        raise HaraInputError(f"{path}: a Rerun recording file must end in {RRD_SUFFIX}.")
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")
    return ViewTarget(path, reason)


def save_session_rrd(
    path: str | Path,
    recording: Recording,
    *,
    predictions: Predictions | None = None,
    heatmaps: bool = False,
    max_rate_hz: float | None = None,
    force: bool = False,
    strict: bool | None = None,
    recording_name: str | None = None,
) -> Path:
    """Log a session into a new ``.rrd`` file (with the default layout).

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, or the predictions do not fit.
    """
    path = Path(path)
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    stream = new_stream(recording_name or path.stem)
    stream.save(path, default_blueprint=default_blueprint(predictions=predictions is not None))
    try:
        stream.send_recording_name(recording_name or path.stem)
        log_session(stream, recording, predictions=predictions, heatmaps=heatmaps, max_rate_hz=max_rate_hz,
                    strict=strict)
        stream.flush()
    finally:
        stream.disconnect()
    return path


def spawn_session_viewer(
    recording: Recording,
    *,
    predictions: Predictions | None = None,
    heatmaps: bool = False,
    max_rate_hz: float | None = None,
    recording_name: str = "session",
) -> None:
    """Start a Rerun viewer and stream the session into it."""
    stream = new_stream(recording_name)
    stream.spawn(default_blueprint=default_blueprint(predictions=predictions is not None))
    try:
        stream.send_recording_name(recording_name)
        log_session(stream, recording, predictions=predictions, heatmaps=heatmaps, max_rate_hz=max_rate_hz)
        stream.flush()
    finally:
        stream.disconnect()


__all__ = [
    "APPLICATION_ID",
    "TIMELINE",
    "ViewTarget",
    "choose_view_target",
    "default_blueprint",
    "default_rrd_path",
    "display_available",
    "log_session",
    "new_stream",
    "save_session_rrd",
    "spawn_session_viewer",
    "subsample_frames",
]
