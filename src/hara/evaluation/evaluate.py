"""Evaluate a fitted recognizer on validation samples: frame and segment metrics, raw and smoothed."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.data.datasets import Dataset
from hara.data.metrics import FrameMetrics, frame_metrics
from hara.evaluation.metrics import SegmentMetrics, segment_metrics
from hara.labels import LabelVocabulary
from hara.models.base import Recognizer
from hara.predictions import Predictions, Recognition
from hara.recognition import label_scores
from hara.smoothing import HmmSmoother

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Evaluation:
    """A model's results on validation samples.

    Attributes
    ----------
    model : str
        The model's registry name.
    vocabulary : LabelVocabulary
    score_kind : str
    true_ids, predicted_ids : ndarray of int64, shape (S,)
    smoothed_ids : ndarray of int64, shape (S,), or None
        Labels after HMM smoothing (None without a smoother).
    scores : ndarray, shape (S, L)
    frame, smoothed_frame : FrameMetrics (the second None without smoothing)
    segments, smoothed_segments : SegmentMetrics
    n_train, n_val : int
    predict_s : float
        Seconds to score the validation samples (features not included).
    fit_s : float or None
        Seconds the training took, when known.
    """

    model: str
    vocabulary: LabelVocabulary
    score_kind: str
    true_ids: IntArray
    predicted_ids: IntArray
    smoothed_ids: IntArray | None
    scores: FloatArray
    frame: FrameMetrics
    smoothed_frame: FrameMetrics | None
    segments: SegmentMetrics
    smoothed_segments: SegmentMetrics | None
    n_train: int
    n_val: int
    predict_s: float
    fit_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``results.json``: ``macro_f1``, ``per_class_f1``, ``accuracy``, counts, times, more."""
        raw = self.frame.to_dict(self.vocabulary)
        out: dict[str, Any] = {
            "macro_f1": raw["macro_f1"],
            "per_class_f1": raw["per_class_f1"],
            "accuracy": raw["accuracy"],
            "n_train": self.n_train,
            "n_val": self.n_val,
            "fit_s": self.fit_s,
            "predict_s": self.predict_s,
            "score_kind": self.score_kind,
            "per_class_precision": raw["per_class_precision"],
            "per_class_recall": raw["per_class_recall"],
            "support": raw["support"],
            "confusion": raw["confusion"],
            "segments": self.segments.to_dict(),
        }
        if self.smoothed_frame is not None and self.smoothed_segments is not None:
            smooth = self.smoothed_frame.to_dict(self.vocabulary)
            out["smoothed"] = {
                "macro_f1": smooth["macro_f1"],
                "per_class_f1": smooth["per_class_f1"],
                "accuracy": smooth["accuracy"],
                "confusion": smooth["confusion"],
                "segments": self.smoothed_segments.to_dict(),
            }
        return out


def evaluate(
    model: Recognizer,
    validation: Dataset,
    *,
    smoother: HmmSmoother | None = None,
    fit_s: float | None = None,
) -> Evaluation:
    """Score ``validation`` with ``model`` and compute every metric, raw and (with a smoother) smoothed.

    Raises
    ------
    HaraInputError
        When the model does not fit the data (labels, features) or the data is empty.
    """
    start = time.perf_counter()
    scores = model.scores(validation)
    predict_s = time.perf_counter() - start
    predicted = np.argmax(scores, axis=1).astype(np.int64)
    true = validation.label_ids
    labels = len(model.vocabulary_)
    background = model.vocabulary_.background_id
    runs = validation.runs()
    smoothed = None
    if smoother is not None:  # each stretch of consecutive samples decoded on its own, as recognize does
        smoothed = predicted.copy()
        for run in runs:
            smoothed[run] = label_scores(validation.times_s[run], scores[run], score_kind=model.score_kind,
                                         smoother=smoother).label_ids
    return Evaluation(
        model=model.name,
        vocabulary=model.vocabulary_,
        score_kind=model.score_kind,
        true_ids=true,
        predicted_ids=predicted,
        smoothed_ids=smoothed,
        scores=scores,
        frame=frame_metrics(true, predicted, labels),
        smoothed_frame=None if smoothed is None else frame_metrics(true, smoothed, labels),
        segments=segment_metrics([true[r] for r in runs], [predicted[r] for r in runs], background_id=background),
        smoothed_segments=None if smoothed is None else segment_metrics(
            [true[r] for r in runs], [smoothed[r] for r in runs], background_id=background),
        n_train=int(model.n_train_),
        n_val=len(validation),
        predict_s=predict_s,
        fit_s=fit_s,
    )


def recognition_predictions(evaluation: Evaluation, validation: Dataset, session: int, *, smoothed: bool = False) -> Predictions:
    """The predictions file content (``hara view --predictions``) of one session's validation samples."""
    rows = np.flatnonzero(validation.session_ids == session)
    rows = rows[np.argsort(validation.times_s[rows], kind="stable")]
    ids = evaluation.smoothed_ids if smoothed and evaluation.smoothed_ids is not None else evaluation.predicted_ids
    info = validation.sessions[session]
    return Predictions(
        vocabulary=evaluation.vocabulary,
        model=evaluation.model,
        recognition=Recognition(validation.times_s[rows], evaluation.scores[rows], ids[rows]),
        score_kind=evaluation.score_kind,
        session=info.path or info.name,
        metadata={"samples": "validation", "smoothed": str(smoothed and evaluation.smoothed_ids is not None).lower()},
    )
