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
    current_label_ids : ndarray of int64, shape (S,), optional
        The true label at the sample's time (what persistence carries forward); -1 where unknown.
    """

    session_ids: IntArray
    times_s: FloatArray
    future_label_ids: IntArray
    rows: IntArray
    current_label_ids: IntArray | None = None

    @property
    def changes(self) -> NDArray[np.bool_]:
        """The *change samples*: the label ``horizon`` later differs from the label now (shape (S,))."""
        if self.current_label_ids is None:
            return np.zeros(self.times_s.size, dtype=bool)
        out: NDArray[np.bool_] = (self.current_label_ids >= 0) & (self.current_label_ids != self.future_label_ids)
        return out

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
                               future_label_ids=dataset.label_ids[future[rows]], rows=rows,
                               current_label_ids=dataset.label_ids[rows])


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
    labels_possible : ndarray of int64, shape (S,), optional
        How many labels the method could rank at each step (the labels of its sampled
        trajectories; a direct model's known labels; 1 for the true label carried forward):
        top-k means little where it is at most k.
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
    labels_possible: IntArray | None = None

    @property
    def top1_ids(self) -> IntArray:
        """The best label of each step (the background where nothing was ranked)."""
        out: IntArray = np.where(self.ranked_ids[:, 0] >= 0, self.ranked_ids[:, 0], self.vocabulary.background_id)
        return out

    @property
    def top1(self) -> FrameMetrics:
        return frame_metrics(self.true_ids, self.top1_ids, len(self.vocabulary))

    @property
    def top1_on_changes(self) -> FrameMetrics:
        """Per-class and macro F1 of the top-1 on the change samples (the label changes within the horizon)."""
        changes = self.samples.changes
        return frame_metrics(self.true_ids[changes], self.top1_ids[changes], len(self.vocabulary))

    def top_k_accuracy(self, *, trajectories: bool = False, changes_only: bool = False) -> float:
        ranked = self.trajectory_ranked_ids if trajectories else self.ranked_ids
        hits = np.any(ranked == self.true_ids[:, None], axis=1)
        if changes_only:
            hits = hits[self.samples.changes]
        return float(np.mean(hits)) if hits.size else 0.0

    def mean_labels_possible(self) -> float:
        """The mean number of labels the method could rank per step (NaN when unknown)."""
        if self.labels_possible is None or not self.labels_possible.size:
            return float("nan")
        return float(np.mean(self.labels_possible))

    def lead_times_s(self) -> FloatArray:
        """How long before each segment start the method already ranked the new label first, seconds.

        A segment start is a step whose true label now differs from the previous step's of the
        same session (one step period earlier). Its lead is the time from the earliest step of
        the unbroken run of steps just before it whose top-1 is the new label, to the start; 0
        where the step just before did not rank it first. One value per segment start.
        """
        current = self.samples.current_label_ids
        if current is None or current.size < 2:
            return np.zeros(0)
        times, sessions, top1 = self.samples.times_s, self.samples.session_ids, self.top1_ids
        period = float(np.median(np.diff(times))) if times.size > 1 else 1.0
        follows = (sessions[1:] == sessions[:-1]) & np.isclose(np.diff(times), period, rtol=1e-3)
        leads = []
        for i in np.flatnonzero(follows & (current[1:] != current[:-1])) + 1:
            new, j = current[i], i
            while j > 0 and follows[j - 1] and top1[j - 1] == new and current[j - 1] != new:
                j -= 1
            leads.append(times[i] - times[j])
        return np.asarray(leads, dtype=np.float64)

    def median_lead_s(self) -> tuple[float, float]:
        """The median lead of the segment starts the method anticipated (NaN for none), and their share."""
        leads = self.lead_times_s()
        ahead = leads[leads > 0]
        return (float(np.median(ahead)) if ahead.size else float("nan"),
                float(ahead.size / leads.size) if leads.size else float("nan"))

    def latency_ms(self) -> dict[str, float]:
        ms = 1000.0 * self.latency_s
        return {f"p{q}": float(np.percentile(ms, q)) for q in (50, 95, 99)} | {"mean": float(ms.mean())}

    def to_dict(self) -> dict[str, Any]:
        """The JSON of `hara anticipate` and `hara demo`."""
        top1 = self.top1.to_dict(self.vocabulary)
        changes = self.top1_on_changes.to_dict(self.vocabulary)
        lead, anticipated = self.median_lead_s()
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
            "change_samples": int(self.samples.changes.sum()),
            "change_top3_accuracy": self.top_k_accuracy(changes_only=True),
            "change_top1_accuracy": changes["accuracy"],
            "change_top1_macro_f1": changes["macro_f1"],
            "labels_possible": _finite_or_none(self.mean_labels_possible()),
            "median_lead_s": _finite_or_none(lead),
            "anticipated_starts": _finite_or_none(anticipated),
            "mean_trajectories": float(self.trajectories_per_step.mean()) if self.true_ids.size else 0.0,
            "latency_ms": self.latency_ms(),
        } | ({} if self.fit_s is None else {"fit_s": self.fit_s})


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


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
                                  step_times_s=anticipator.times_s, labels_possible=kept.labels_possible)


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
    ranked, ranked_scores, latency = _ranked_now(model, validation, samples, top_k, threads)
    none = np.full((len(samples), top_k), -1, dtype=np.int64)
    steps = future_times(horizon_s)
    return AnticipationEvaluation(name=name or f"direct {model.name}", method="direct",
                                  vocabulary=validation.vocabulary, horizon_s=horizon_s,
                                  true_ids=samples.future_label_ids, ranked_ids=ranked,
                                  trajectory_ranked_ids=ranked.copy(), latency_s=latency,
                                  trajectories_per_step=np.zeros(len(samples), dtype=np.int64), samples=samples,
                                  ranked_scores=ranked_scores, ranked_objects=none, ranked_joints=none.copy(),
                                  ranked_poses=np.full((len(samples), top_k, steps.size, 7), np.nan),
                                  step_times_s=steps, fit_s=fit_s,
                                  labels_possible=np.full(len(samples), model.classes_.size, dtype=np.int64))


def _ranked_now(model: Recognizer, validation: Dataset, samples: AnticipationSamples, top_k: int,
                threads: int | None) -> tuple[IntArray, FloatArray, FloatArray]:
    """The ``top_k`` labels of ``model``'s scores at each sample, from its live window; their scores, and seconds."""
    sessions = _Sessions(validation)
    ranked = np.full((len(samples), top_k), -1, dtype=np.int64)
    ranked_scores = np.full((len(samples), top_k), np.nan)
    latency = np.zeros(len(samples))
    with limited_threads(threads):
        for i, (session, t) in enumerate(zip(samples.session_ids, samples.times_s, strict=True)):
            recording = sessions.get(int(session))
            start = time.perf_counter()
            scores = recognize(model, live_window(recording, float(t), model), [float(t)]).scores[0]
            latency[i] = time.perf_counter() - start
            ranked[i] = np.argsort(-scores, kind="stable")[:top_k]
            ranked_scores[i] = scores[ranked[i]]
    return ranked, ranked_scores, latency


def evaluate_persistence(validation: Dataset, *, horizon_s: float = DEFAULT_HORIZON_S, top_k: int = DEFAULT_TOP_K,
                         rate_hz: float = ANTICIPATION_RATE_HZ, samples: AnticipationSamples | None = None,
                         recognizer: Recognizer | None = None, threads: int | None = 1) -> AnticipationEvaluation:
    """The baselines that anticipate nothing: the label now carried forward ``horizon_s``.

    Without ``recognizer``, the true label now (one label per step: an upper bound of "it stays
    as it is"); with it, what a robot without anticipation has: the recognizer's labels now,
    ranked by its scores (arg-max, no smoothing), from the live window of each step.
    """
    samples = samples or anticipation_samples(validation, horizon_s=horizon_s, rate_hz=rate_hz)
    count = len(samples)
    ranked = np.full((count, top_k), -1, dtype=np.int64)
    ranked_scores = np.full((count, top_k), np.nan)
    latency = np.zeros(count)
    if recognizer is None:
        if samples.current_label_ids is None:
            raise HaraInputError("Persistence needs each sample's label now; these samples do not carry it.")
        ranked[:, 0] = samples.current_label_ids
        ranked_scores[:, 0] = 1.0
        name, possible = "persistence (the true label now)", np.ones(count, dtype=np.int64)
    else:
        ranked, ranked_scores, latency = _ranked_now(recognizer, validation, samples, top_k, threads)
        name = f"persistence (the label {recognizer.name} recognizes now)"
        possible = np.full(count, recognizer.classes_.size, dtype=np.int64)
    none = np.full((count, top_k), -1, dtype=np.int64)
    steps = future_times(horizon_s)
    return AnticipationEvaluation(name=name, method="persistence", vocabulary=validation.vocabulary,
                                  horizon_s=horizon_s, true_ids=samples.future_label_ids, ranked_ids=ranked,
                                  trajectory_ranked_ids=ranked.copy(), latency_s=latency,
                                  trajectories_per_step=np.zeros(count, dtype=np.int64), samples=samples,
                                  ranked_scores=ranked_scores, ranked_objects=none, ranked_joints=none.copy(),
                                  ranked_poses=np.full((count, top_k, steps.size, 7), np.nan), step_times_s=steps,
                                  labels_possible=possible)


def anticipation_table(evaluations: Sequence[AnticipationEvaluation]) -> str:
    """Markdown in the shape of thesis Table 6.2, with the change samples, lead times and latency percentiles.

    Columns: top-k accuracy and the mean number of labels the method could rank (top-k is
    trivial where that is at most k), top-1 macro F1, the same two on the change samples (the
    label ``horizon`` later differs from the label now: where anticipation is tested), the
    median lead before a segment start of the starts it ranked first ahead (and their share),
    per-class F1 of the top-1, and latency.
    """
    if not evaluations:
        return ""
    names = evaluations[0].vocabulary.names
    k = evaluations[0].ranked_ids.shape[1]
    changes = int(evaluations[0].samples.changes.sum())
    lines = [f"| scorer | top-{k} acc. | labels possible | top-1 macro F1 | changes ({changes}): top-{k} | "
             "changes: top-1 macro F1 | lead s (share) | " + " | ".join(names) + " | p50 ms | p95 ms | p99 ms |",
             "|---|---|---|---|---|---|---|" + "---|" * len(names) + "---|---|---|"]
    for result in evaluations:
        top1 = result.top1
        cells = " | ".join(f"{v:.2f}" if here else "—" for v, here in zip(top1.f1, top1.present, strict=True))
        latency = result.latency_ms()
        possible = result.mean_labels_possible()
        lead, share = result.median_lead_s()
        lead_cell = "—" if not np.isfinite(share) else (f"{lead:.1f} ({100 * share:.0f} %)" if share > 0 else "0 (0 %)")
        lines.append(f"| {result.name} | {result.top_k_accuracy():.3f} | "
                     f"{'—' if not np.isfinite(possible) else f'{possible:.1f}'} | {top1.macro_f1:.3f} | "
                     f"{result.top_k_accuracy(changes_only=True):.3f} | {result.top1_on_changes.macro_f1:.3f} | "
                     f"{lead_cell} | {cells} | {latency['p50']:.1f} | {latency['p95']:.1f} | {latency['p99']:.1f} |")
    return "\n".join(lines)
