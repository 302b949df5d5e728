"""Evaluating anticipation as thesis 6.4 does, for sampled trajectories and for direct models.

Validation samples at 1 Hz (those of the validation split whose time is a whole second
and whose session still has a label ``horizon`` later); each sample's seed comes from its
time and session (:func:`~hara.anticipation.anticipator.seed_for_time`), so every scorer
ranks the same trajectories. Reported: top-k accuracy against the true label ``horizon``
later (the labels of the k best, one per label; and, as the thesis counts, of the k best
trajectories), per-class and macro F1 of the top-1, the confusion matrix, and the latency
of each step (sampling, rollout, features and scoring) as percentiles.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from hara.anticipation.anticipator import (
    DEFAULT_HORIZON_S,
    DEFAULT_TOP_K,
    Anticipator,
    anticipate_times,
)
from hara.anticipation.datadriven import future_rows
from hara.anticipation.rollout import future_times
from hara.data.datasets import Dataset, ProgressCallback
from hara.data.metrics import FrameMetrics, frame_metrics
from hara.errors import HaraInputError
from hara.labels import LabelVocabulary
from hara.models.base import Recognizer
from hara.recognition import live_window, recognize
from hara.recording import Recording

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
#: Samples per second of the anticipation evaluation (the thesis's 1 Hz).
ANTICIPATION_RATE_HZ = 1.0


@dataclass(frozen=True)
class AnticipationSamples:
    """The evaluation samples: where to anticipate from and what happened ``horizon`` later.

    Attributes
    ----------
    session_ids : ndarray of int64, shape (S,)
        Index into the dataset's sessions.
    times_s : ndarray, shape (S,)
    future_label_ids : ndarray of int64, shape (S,)
        The true label at ``time + horizon``.
    rows : ndarray of int64, shape (S,)
        Each sample's row in the dataset it was drawn from.
    """

    session_ids: IntArray
    times_s: FloatArray
    future_label_ids: IntArray
    rows: IntArray

    def __len__(self) -> int:
        return int(self.times_s.size)


def future_label_rows(dataset: Dataset, horizon_s: float) -> IntArray:
    """For each sample the row of the same session's sample ``horizon_s`` later, -1 where there is none."""
    return future_rows(dataset.session_ids, dataset.times_s, horizon_s)


def anticipation_samples(dataset: Dataset, *, horizon_s: float = DEFAULT_HORIZON_S,
                         rate_hz: float = ANTICIPATION_RATE_HZ) -> AnticipationSamples:
    """The samples at ``rate_hz`` (times on that grid) that have a labeled sample ``horizon_s`` later.

    Raises
    ------
    HaraInputError
        When none has.
    """
    if rate_hz <= 0:
        raise HaraInputError(f"The anticipation sample rate must be positive. Got {rate_hz!r}.")
    future = future_label_rows(dataset, horizon_s)
    period = 1.0 / rate_hz
    on_grid = np.abs(dataset.times_s / period - np.round(dataset.times_s / period)) < 1e-6 / period + 1e-9
    rows = np.flatnonzero(on_grid & (future >= 0))
    if rows.size == 0:
        raise HaraInputError(f"No validation sample at {rate_hz:g} Hz has a label {horizon_s:g} s later; "
                             "the validation part is too short.")
    return AnticipationSamples(session_ids=dataset.session_ids[rows], times_s=dataset.times_s[rows],
                               future_label_ids=dataset.label_ids[future[rows]], rows=rows)


@dataclass(frozen=True)
class AnticipationEvaluation:
    """One scorer's anticipation results.

    Attributes
    ----------
    name : str
        The row's name (the model, "direct hgb", "svm + data-driven", ...).
    method : str
        ``sampled`` (trajectories scored by a recognizer) or ``direct``.
    vocabulary : LabelVocabulary
    horizon_s : float
    true_ids : ndarray of int64, shape (S,)
    ranked_ids : ndarray of int64, shape (S, k)
        The best k labels per sample, one per label (-1 pads where fewer were possible).
    trajectory_ranked_ids : ndarray of int64, shape (S, k)
        The labels of the best k trajectories (may repeat; the thesis's count). Equal to
        ``ranked_ids`` for direct models.
    latency_s : ndarray, shape (S,)
        Seconds per anticipation step.
    trajectories_per_step : ndarray of int64, shape (S,)
    samples : AnticipationSamples
        Where each step anticipated from.
    ranked_scores : ndarray, shape (S, k)
        The scores of ``ranked_ids`` (NaN pads).
    ranked_objects, ranked_joints : ndarray of int64, shape (S, k)
        What each ranked trajectory moves: an object, or a joint (reaching); -1 otherwise.
    ranked_poses : ndarray, shape (S, k, F, 7)
        The moving object's or hand's poses at ``step_times_s`` after the step (NaN where
        nothing moves; all NaN for direct models, which sample no trajectories).
    step_times_s : ndarray, shape (F,)
    fit_s : float or None
        Training seconds of a direct model.
    """

    name: str
    method: str
    vocabulary: LabelVocabulary
    horizon_s: float
    true_ids: IntArray
    ranked_ids: IntArray
    trajectory_ranked_ids: IntArray
    latency_s: FloatArray
    trajectories_per_step: IntArray
    samples: AnticipationSamples
    ranked_scores: FloatArray
    ranked_objects: IntArray
    ranked_joints: IntArray
    ranked_poses: FloatArray
    step_times_s: FloatArray
    fit_s: float | None = None

    @property
    def top1(self) -> FrameMetrics:
        predicted = np.where(self.ranked_ids[:, 0] >= 0, self.ranked_ids[:, 0], self.vocabulary.background_id)
        return frame_metrics(self.true_ids, predicted, len(self.vocabulary))

    def top_k_accuracy(self, *, trajectories: bool = False) -> float:
        ranked = self.trajectory_ranked_ids if trajectories else self.ranked_ids
        return float(np.mean(np.any(ranked == self.true_ids[:, None], axis=1))) if self.true_ids.size else 0.0

    def latency_ms(self) -> dict[str, float]:
        ms = 1000.0 * self.latency_s
        return {f"p{q}": float(np.percentile(ms, q)) for q in (50, 95, 99)} | {"mean": float(ms.mean())}

    def to_dict(self) -> dict[str, Any]:
        """The JSON of `hara anticipate` and `hara demo`."""
        top1 = self.top1.to_dict(self.vocabulary)
        return {
            "method": self.method,
            "horizon_s": self.horizon_s,
            "top_k": int(self.ranked_ids.shape[1]),
            "top3_accuracy": self.top_k_accuracy(),
            "top3_accuracy_trajectories": self.top_k_accuracy(trajectories=True),
            "top1_accuracy": top1["accuracy"],
            "top1_macro_f1": top1["macro_f1"],
            "per_class_f1": top1["per_class_f1"],
            "n_samples": int(self.true_ids.size),
            "mean_trajectories": float(self.trajectories_per_step.mean()) if self.true_ids.size else 0.0,
            "latency_ms": self.latency_ms(),
        } | ({} if self.fit_s is None else {"fit_s": self.fit_s})


@contextmanager
def limited_threads(threads: int | None) -> Iterator[None]:
    """BLAS, OpenMP and (when loaded) PyTorch limited to ``threads`` threads; None changes nothing."""
    if threads is None:
        yield
        return
    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    try:
        if torch is not None:
            torch.set_num_threads(threads)
        with threadpool_limits(threads):
            yield
    finally:
        if torch is not None and before is not None:
            torch.set_num_threads(before)


class _Sessions:
    """Session recordings read once each, the latest kept (samples come session by session)."""

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset
        self._index: int | None = None
        self._recording: Recording | None = None

    def get(self, index: int) -> Recording:
        if index != self._index:
            self._recording, self._index = self.dataset.recording(index, purpose="to anticipate on"), index
        assert self._recording is not None
        return self._recording


def evaluate_sampled(anticipator: Anticipator, validation: Dataset, *, name: str | None = None,
                     rate_hz: float = ANTICIPATION_RATE_HZ, progress: ProgressCallback | None = None,
                     samples: AnticipationSamples | None = None, threads: int | None = 1) -> AnticipationEvaluation:
    """Anticipation with sampled trajectories scored by ``anticipator``'s model (thesis 6.4).

    ``threads`` limits the BLAS, OpenMP and PyTorch threads while stepping (default 1: the
    latency of one core; None leaves them as they are).
    """
    if tuple(validation.vocabulary.names) != tuple(anticipator.model.vocabulary_.names):
        raise HaraInputError(f"The model was trained with the labels {list(anticipator.model.vocabulary_.names)}; "
                             f"the data has {list(validation.vocabulary.names)}.")
    samples = samples or anticipation_samples(validation, horizon_s=anticipator.horizon_s, rate_hz=rate_hz)
    sessions = _Sessions(validation)
    with limited_threads(threads):
        kept = anticipate_times(anticipator, sessions.get, samples.session_ids, samples.times_s, progress=progress)
    by_trajectory, latency, counts = kept.by_trajectory, kept.latency_s, kept.trajectory_counts
    return AnticipationEvaluation(name=name or anticipator.model.name, method="sampled",
                                  vocabulary=validation.vocabulary, horizon_s=anticipator.horizon_s,
                                  true_ids=samples.future_label_ids, ranked_ids=kept.ids,
                                  trajectory_ranked_ids=by_trajectory, latency_s=latency,
                                  trajectories_per_step=counts, samples=samples, ranked_scores=kept.scores,
                                  ranked_objects=kept.objects, ranked_joints=kept.joints, ranked_poses=kept.poses,
                                  step_times_s=anticipator.times_s)


def direct_training_set(train: Dataset, horizon_s: float) -> Dataset:
    """The training samples relabeled with the label ``horizon_s`` later (those that have one)."""
    future = future_label_rows(train, horizon_s)
    keep = np.flatnonzero(future >= 0)
    if keep.size == 0:
        raise HaraInputError(f"No training sample has a label {horizon_s:g} s later.")
    return train.subset(keep).relabeled(train.label_ids[future[keep]])


def evaluate_direct(model: Recognizer, validation: Dataset, *, horizon_s: float = DEFAULT_HORIZON_S,
                    top_k: int = DEFAULT_TOP_K, name: str | None = None, rate_hz: float = ANTICIPATION_RATE_HZ,
                    samples: AnticipationSamples | None = None, threads: int | None = 1,
                    fit_s: float | None = None) -> AnticipationEvaluation:
    """A direct anticipation model (trained on :func:`direct_training_set`): its top k labels now.

    The latency is per sample of one model call on the current inputs, features included.
    """
    samples = samples or anticipation_samples(validation, horizon_s=horizon_s, rate_hz=rate_hz)
    sessions = _Sessions(validation)
    ranked = np.full((len(samples), top_k), -1, dtype=np.int64)
    latency = np.zeros(len(samples))
    ranked_scores = np.full((len(samples), top_k), np.nan)
    with limited_threads(threads):
        for i, (session, t) in enumerate(zip(samples.session_ids, samples.times_s, strict=True)):
            recording = sessions.get(int(session))
            start = time.perf_counter()
            scores = recognize(model, live_window(recording, float(t), model), [float(t)]).scores[0]
            latency[i] = time.perf_counter() - start
            ranked[i] = np.argsort(-scores, kind="stable")[:top_k]
            ranked_scores[i] = scores[ranked[i]]
    none = np.full((len(samples), top_k), -1, dtype=np.int64)
    steps = future_times(horizon_s)
    return AnticipationEvaluation(name=name or f"direct {model.name}", method="direct",
                                  vocabulary=validation.vocabulary, horizon_s=horizon_s,
                                  true_ids=samples.future_label_ids, ranked_ids=ranked,
                                  trajectory_ranked_ids=ranked.copy(), latency_s=latency,
                                  trajectories_per_step=np.zeros(len(samples), dtype=np.int64), samples=samples,
                                  ranked_scores=ranked_scores, ranked_objects=none, ranked_joints=none.copy(),
                                  ranked_poses=np.full((len(samples), top_k, steps.size, 7), np.nan),
                                  step_times_s=steps, fit_s=fit_s)


def anticipation_table(evaluations: Sequence[AnticipationEvaluation]) -> str:
    """Markdown in the shape of thesis Table 6.2, with latency percentiles."""
    if not evaluations:
        return ""
    names = evaluations[0].vocabulary.names
    lines = ["| scorer | top-3 acc. | top-1 macro F1 | " + " | ".join(names) + " | p50 ms | p95 ms | p99 ms |",
             "|---|---|---|" + "---|" * len(names) + "---|---|---|"]
    for result in evaluations:
        top1 = result.top1
        cells = " | ".join(f"{v:.2f}" if here else "—" for v, here in zip(top1.f1, top1.present, strict=True))
        latency = result.latency_ms()
        lines.append(f"| {result.name} | {result.top_k_accuracy():.3f} | {top1.macro_f1:.3f} | {cells} | "
                     f"{latency['p50']:.1f} | {latency['p95']:.1f} | {latency['p99']:.1f} |")
    return "\n".join(lines)
