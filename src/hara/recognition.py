"""One call from a model and a recording (a session or a live window) to per-frame scores and labels.

>>> from hara.recognition import recognize
>>> result = recognize(model, recording, times_s)                       # doctest: +SKIP
>>> result.scores.shape, result.label_ids                               # doctest: +SKIP
((S, L), array([...]))

:func:`recognize` computes the model's inputs at the sample times
(``model.input_kind.compute``), scores them, and labels them: by arg-max, by an
:class:`~hara.smoothing.OnlineSmoother` (causal: the forward filter, one step per time,
its state carried from call to call, as a live stream needs), or by an
:class:`~hara.smoothing.HmmSmoother` (Viterbi over the times given, offline). A live
window cut with :func:`live_window` gives each time what the whole recording gives it, so
batch predictions, the live loop, the labeling tool and evaluation share one path.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.anticipation.anticipator import Anticipator, anticipate_times
from hara.data.datasets import Dataset, ProgressCallback
from hara.data.inputs import input_window
from hara.errors import HaraInputError
from hara.features.frames import uniform_sample_times
from hara.models.base import Recognizer
from hara.predictions import Predictions, Recognition, session_fingerprint
from hara.recording import Recording
from hara.smoothing import HmmSmoother, OnlineSmoother

FloatArray = NDArray[np.float64]

#: What labels the scores: nothing (arg-max), the online filter, or Viterbi.
Smoother = OnlineSmoother | HmmSmoother | None


def recognize(model: Recognizer, recording: Recording, times_s: npt.ArrayLike, *,
              smoother: Smoother = None) -> Recognition:
    """Per-class scores and labels of ``model`` at ``times_s`` of ``recording``.

    Parameters
    ----------
    model : Recognizer
        A fitted recognizer.
    recording : Recording
        A whole session, or a live window reaching at least ``model.input_kind.reach_s``
        (plus :data:`~hara.data.inputs.WINDOW_MARGIN_S`) before the earliest time.
    times_s : array_like, shape (S,)
        Seconds from the session start, strictly increasing.
    smoother : OnlineSmoother or HmmSmoother, optional
        An online smoother is stepped once per time, in order, and keeps its state for the
        next call; an HMM smoother decodes the times as one stretch with Viterbi.

    Returns
    -------
    Recognition
        ``posteriors`` are set when smoothed online.

    Raises
    ------
    HaraInputError
        When the model is not fitted or does not fit the recording (labels, scene), or the
        times are not strictly increasing finite seconds.
    """
    times = np.asarray(times_s, dtype=np.float64)
    if times.ndim != 1 or not np.all(np.isfinite(times)) or (times.size > 1 and np.any(np.diff(times) <= 0)):
        raise HaraInputError("Recognition times must be a 1-D array of strictly increasing, finite seconds.")
    model._require_fitted()
    scores = model.scores(model.input_kind.compute(recording, times))
    return label_scores(times, scores, score_kind=model.score_kind, smoother=smoother)


def label_scores(times_s: npt.ArrayLike, scores: npt.ArrayLike, *, score_kind: str,
                 smoother: Smoother = None) -> Recognition:
    """Scores (S, L) at increasing times labelled as :func:`recognize` labels them.

    For scores computed otherwise (a dataset's cached inputs, say): evaluation labels its
    stretches of samples with it.
    """
    times = np.asarray(times_s, dtype=np.float64)
    values = np.asarray(scores, dtype=np.float64)
    if smoother is None:
        ids = np.argmax(values, axis=1) if values.shape[0] else np.zeros(0, dtype=np.int64)
        return Recognition(times, values, ids)
    if isinstance(smoother, OnlineSmoother):
        if smoother.score_kind != score_kind:
            raise HaraInputError(f"The online smoother takes {smoother.score_kind} scores; the model gives "
                                 f"{score_kind} scores.")
        posteriors = smoother.update(values)
        ids = np.argmax(posteriors, axis=1) if values.shape[0] else np.zeros(0, dtype=np.int64)
        return Recognition(times, values, ids, posteriors)
    return Recognition(times, values, smoother.smooth(values, score_kind=score_kind))


def smoother_for(train: Dataset, *, temperature: float = 1.0) -> HmmSmoother:
    """An HMM smoother with the label transitions of the training samples (each stretch of consecutive samples)."""
    return HmmSmoother.from_runs([train.label_ids[r] for r in train.runs()], len(train.vocabulary),
                                 temperature=temperature)


def smoother_for_model(model: Recognizer, *, temperature: float = 1.0) -> HmmSmoother:
    """The HMM of the label transitions counted in ``model``'s training data (stored in its file).

    Raises
    ------
    HaraInputError
        When the model was trained without stretches of consecutive samples, or by a hara
        that did not store them (train it again).
    """
    stored = getattr(model, "label_transitions_", None)
    if stored is None:
        raise HaraInputError(f"The model {model.name!r} carries no label transitions to smooth with (trained on "
                             "data without consecutive samples, or by an older hara): train it again, or use "
                             "--smooth none.")
    return HmmSmoother.from_counts(stored[0], stored[1], temperature=temperature)


#: How predictions are smoothed: the online filter (what a live stream gets), Viterbi, or not at all.
SMOOTHING = ("online", "viterbi", "none")
#: Sample times scored at once by :func:`predict_recording` (bounds the memory of long sessions).
PREDICT_BLOCK = 3000


def predict_recording(model: Recognizer, recording: Recording, *, rate_hz: float = 10.0, smooth: str = "online",
                      anticipator: Anticipator | None = None, every_s: float = 1.0,
                      progress: ProgressCallback | None = None, session: str = "") -> Predictions:
    """What ``hara predict`` writes for one session, labeled or not: recognition at ``rate_hz``, smoothed
    with the model's own HMM, and (with an anticipator) anticipations every ``every_s`` seconds.

    Raises
    ------
    HaraInputError
        For an unknown smoothing, a model without label transitions when smoothing, a session
        without frames, or one the model does not fit.
    """
    if smooth not in SMOOTHING:
        raise HaraInputError(f"Unknown smoothing {smooth!r}; the choices are {', '.join(SMOOTHING)}.")
    if len(recording) == 0:
        raise HaraInputError("The session has no frames to predict on.")
    times = uniform_sample_times(recording, rate_hz)
    smoother: Smoother = None
    if smooth != "none":
        hmm = smoother_for_model(model)
        smoother = hmm.online(score_kind=model.score_kind) if smooth == "online" else hmm
    parts = []
    for start in range(0, times.size, PREDICT_BLOCK):
        parts.append(recognize(model, recording, times[start:start + PREDICT_BLOCK]).scores)
        if progress is not None:
            progress(min(start + PREDICT_BLOCK, times.size), times.size)
    recognition = label_scores(times, np.concatenate(parts), score_kind=model.score_kind, smoother=smoother)
    anticipation = None
    if anticipator is not None:
        when = uniform_sample_times(recording, 1.0 / every_s)
        ranked = anticipate_times(anticipator, lambda _: recording, np.zeros(when.size, dtype=np.int64), when)
        anticipation = ranked.series(when, anticipator.times_s)
    metadata = {"smooth": smooth, "rate_hz": f"{rate_hz:g}", "session_fingerprint": session_fingerprint(recording)}
    if anticipator is not None:
        metadata.update({"horizon_s": f"{anticipator.horizon_s:g}", "anticipation_every_s": f"{every_s:g}",
                         "anticipation_scorer": anticipator.model.name})
    return Predictions(vocabulary=model.vocabulary_, model=model.name, recognition=recognition,
                       anticipation=anticipation, object_names=recording.scene.object_names,
                       joint_names=recording.scene.skeleton.joints,
                       score_kind=model.score_kind, session=session, metadata=metadata)


def live_window(recording: Recording, time_s: float, model: Recognizer) -> Recording:
    """The stretch of ``recording`` that ``model``'s inputs at ``time_s`` read: what a live source must keep."""
    return input_window(recording, time_s, model.input_kind.reach_s)


__all__ = ["SMOOTHING", "Smoother", "label_scores", "live_window", "predict_recording", "recognize", "smoother_for",
           "smoother_for_model"]
