"""Pre-labeling: a model's smoothed segmentation of a session, as the labels to start editing from.

The model's recognition, smoothed online (:func:`hara.recognition.predict_recording` with
``smooth="online"``), gives a label and posteriors every 100 ms; runs of equal labels become
segments, and a segment's confidence is the mean posterior of its label over its samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.predictions import Predictions, Recognition
from hara.recording import Recording
from hara.recording_file import RecordingHeader

if TYPE_CHECKING:  # the models and their features load only when a model pre-labels
    from hara.models.base import Recognizer


@dataclass(frozen=True)
class PreLabels:
    """A model's labeling of a session.

    Attributes
    ----------
    segments : Segments
        Runs of equal predicted labels, covering the session.
    confidence : ndarray, shape (K,)
        Mean posterior of each segment's label over its samples, 0..1 (NaN without posteriors).
    recognition : Recognition
        The per-sample predictions (the rows under the labels).
    score_kind : {"probability", "decision"}
    model : str
    """

    segments: Segments
    confidence: NDArray[np.float64]
    recognition: Recognition
    score_kind: str
    model: str


def sample_confidence(recognition: Recognition, score_kind: str) -> NDArray[np.float64]:
    """Per sample, the belief in its predicted label: the posterior, the probability score, or NaN.

    Returns
    -------
    ndarray, shape (P,)
    """
    if recognition.posteriors is not None:
        return np.asarray(recognition.posteriors[np.arange(len(recognition)), recognition.label_ids], dtype=np.float64)
    if score_kind == "probability":
        return np.asarray(recognition.scores[np.arange(len(recognition)), recognition.label_ids], dtype=np.float64)
    return np.full(len(recognition), np.nan)


def prelabels_from_recognition(recognition: Recognition, vocabulary: LabelVocabulary, *, start_s: float,
                               end_s: float, score_kind: str = "probability", model: str = "") -> PreLabels:
    """Segments from runs of equal predicted labels over ``[start_s, end_s]``.

    A sample's label holds from its time to the next sample's (the online filter is causal);
    the first label also covers the time before the first sample.

    Raises
    ------
    HaraInputError
        When no prediction lies within the span.
    """
    inside = (recognition.times_s >= start_s) & (recognition.times_s < end_s)
    times, ids = recognition.times_s[inside], recognition.label_ids[inside]
    if times.size == 0:
        raise HaraInputError(f"No prediction lies within the session ({start_s:.3f} s to {end_s:.3f} s).")
    confidence = sample_confidence(recognition, score_kind)[inside]
    run_starts = np.concatenate([[0], np.flatnonzero(ids[1:] != ids[:-1]) + 1])
    bounds = np.concatenate([[start_s], times[run_starts[1:]], [end_s]])
    counts = np.diff(np.concatenate([run_starts, [ids.size]]))
    means = np.add.reduceat(np.nan_to_num(confidence, nan=0.0), run_starts) / counts
    unknown = np.add.reduceat(np.isnan(confidence).astype(np.int64), run_starts) > 0
    means = np.where(unknown, np.nan, means)
    segments = Segments(bounds, ids[run_starts], vocabulary)
    return PreLabels(segments, means, recognition, score_kind, model)


def prelabel_with_model(model: Recognizer, recording: Recording) -> PreLabels:
    """The model's online-smoothed segmentation of ``recording`` (10 Hz predictions).

    Raises
    ------
    HaraInputError
        When the model does not fit the recording, carries no label transitions to smooth with,
        or its labels differ from the session's.
    """
    from hara.recognition import predict_recording

    vocabulary: LabelVocabulary = model.vocabulary_
    _check_vocabulary(vocabulary, recording, f"the model {model.name!r}")
    predictions = predict_recording(model, recording, smooth="online")
    assert predictions.recognition is not None
    start, end = session_span(recording)
    return prelabels_from_recognition(predictions.recognition, vocabulary, start_s=start, end_s=end,
                                      score_kind=model.score_kind, model=model.name)


def prelabels_from_predictions(predictions: Predictions, recording: Recording, *, source: str) -> PreLabels:
    """The segmentation of a predictions file (``hara predict``) made for ``recording``.

    Raises
    ------
    HaraInputError
        When the file is for another session, holds no recognition, or its labels differ from the session's.
    """
    predictions.check_session(recording, source=source)
    if predictions.recognition is None or len(predictions.recognition) == 0:
        raise HaraInputError(f"{source}: the predictions file holds no recognition to pre-label with.")
    _check_vocabulary(predictions.vocabulary, recording, source)
    start, end = session_span(recording)
    return prelabels_from_recognition(predictions.recognition, predictions.vocabulary, start_s=start, end_s=end,
                                      score_kind=predictions.score_kind, model=predictions.model)


def session_span(recording: Recording) -> tuple[float, float]:
    """The time the labels of ``recording`` cover: its own labels' span, else its frames' (:func:`frames_span`).

    Raises
    ------
    HaraInputError
        When the recording has neither labels nor frames.
    """
    n = len(recording)
    first, last = (float(recording.times_s[0]), float(recording.times_s[-1])) if n else (np.nan, np.nan)
    return _labels_or_frames_span(recording.labels, first, last, n)


def header_span(header: RecordingHeader) -> tuple[float, float]:
    """The span :func:`session_span` gives, from a file's header alone (the same numbers, without the frames).

    Raises
    ------
    HaraInputError
        When the session has neither labels nor frames.
    """
    return _labels_or_frames_span(header.labels, header.first_time_s, header.last_time_s, header.n_frames)


def _labels_or_frames_span(labels: Segments | None, first_time_s: float, last_time_s: float,
                           n_frames: int) -> tuple[float, float]:
    if labels is not None:
        return float(labels.boundaries_s[0]), float(labels.boundaries_s[-1])
    if n_frames == 0:
        raise HaraInputError("The session has no frames to label.")
    return frames_span(first_time_s, last_time_s, n_frames)


def frames_span(first_time_s: float, last_time_s: float, n_frames: int) -> tuple[float, float]:
    """From the first frame to the end of the last one, seconds (one mean frame period after it).

    The mean period needs only the first and last times, so the header of a file gives the same
    span as its frames; 1/120 s for a single frame.
    """
    period = (last_time_s - first_time_s) / (n_frames - 1) if n_frames > 1 else 1.0 / 120.0
    return first_time_s, last_time_s + period


def _check_vocabulary(vocabulary: LabelVocabulary, recording: Recording, source: str) -> None:
    if recording.labels is not None and recording.labels.vocabulary != vocabulary:
        raise HaraInputError(f"{source}: its labels {list(vocabulary.names)} differ from the session's "
                             f"{list(recording.labels.vocabulary.names)}.")
