"""Temporal smoothing of per-frame scores: an HMM over the labels, decoded offline or online.

A recognizer scores every sample on its own; activities last seconds, so a label rarely
changes between two samples 100 ms apart. The smoother treats the labels as a Markov
chain whose transition probabilities are counted from the training labels (consecutive
samples of one session, with add-one smoothing) and turns each sample's scores into
per-label log-likelihoods (log probabilities, or a log-softmax of decision values).

Offline (evaluation, batch predictions), :meth:`HmmSmoother.smooth` finds the most likely
label sequence of a stretch with the Viterbi algorithm. Online (a live stream, where only
the past is known), :class:`OnlineSmoother` runs the same HMM's forward filter one step per
new sample: its posteriors are :meth:`HmmSmoother.filter`'s, step for step, and its label
is their arg-max.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.jit import compiled_or_reference, kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def transition_counts(runs: Sequence[npt.ArrayLike], labels: int) -> IntArray:
    """Transitions between consecutive labels within each run, shape (L, L): [from, to]."""
    counts = np.zeros((labels, labels), dtype=np.int64)
    for run in runs:
        ids = np.asarray(run, dtype=np.int64)
        if ids.size > 1:
            np.add.at(counts, (ids[:-1], ids[1:]), 1)
    return counts


def start_counts(runs: Sequence[npt.ArrayLike], labels: int) -> IntArray:
    """How often each label starts a run, shape (L,)."""
    return np.bincount([int(np.asarray(r)[0]) for r in runs if np.asarray(r).size], minlength=labels).astype(np.int64)


def log_emissions(scores: npt.ArrayLike, *, score_kind: str, temperature: float = 1.0) -> FloatArray:
    """Per-label log-likelihoods from scores (S, L): log p, or log-softmax(scores / temperature).

    Raises
    ------
    HaraInputError
        For an unknown score kind or a temperature that is not positive.
    """
    values = np.asarray(scores, dtype=np.float64)
    if not temperature > 0:
        raise HaraInputError(f"The smoothing temperature must be positive. Got {temperature!r} instead.")
    if score_kind == "probability":
        return np.log(np.clip(values, 1e-12, None))
    if score_kind == "decision":
        scaled = values / temperature
        scaled = scaled - scaled.max(axis=1, keepdims=True)
        return scaled - np.log(np.exp(scaled).sum(axis=1, keepdims=True))
    raise HaraInputError(f"Unknown score kind {score_kind!r}; the kinds are probability, decision.")


def viterbi(log_emission: npt.ArrayLike, log_transition: npt.ArrayLike, log_initial: npt.ArrayLike) -> IntArray:
    """The most likely state sequence, shape (T,).

    Parameters
    ----------
    log_emission : array_like, shape (T, L)
    log_transition : array_like, shape (L, L)
        ``[from, to]``.
    log_initial : array_like, shape (L,)
    """
    emission = np.asarray(log_emission, dtype=np.float64)
    transition = np.asarray(log_transition, dtype=np.float64)
    steps, labels = emission.shape
    if steps == 0:
        return np.zeros(0, dtype=np.int64)
    back = np.empty((steps, labels), dtype=np.int64)
    score = np.asarray(log_initial, dtype=np.float64) + emission[0]
    for t in range(1, steps):
        candidates = score[:, None] + transition  # [from, to]
        back[t] = np.argmax(candidates, axis=0)
        score = candidates[back[t], np.arange(labels)] + emission[t]
    path = np.empty(steps, dtype=np.int64)
    path[-1] = int(np.argmax(score))
    for t in range(steps - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def _log_normalized(log_values: FloatArray) -> FloatArray:
    peak = float(np.max(log_values))
    if not np.isfinite(peak):
        return np.full_like(log_values, -np.log(log_values.size))  # nothing is possible: forget
    return log_values - (peak + np.log(np.sum(np.exp(log_values - peak))))


@kernel
def forward_step_kernel(log_posterior, has_past, log_emission, log_transition, log_initial):  # type: ignore[no-untyped-def]
    """The forward filter's log posterior (L,) after one more sample (see :func:`forward_step`).

    ``log_posterior`` (L,) is the previous step's, read only when ``has_past``; otherwise
    the start probabilities ``log_initial`` are the prior.
    """
    labels = log_emission.size
    joint = np.empty(labels)
    if has_past:
        for to in range(labels):
            peak = log_posterior[0] + log_transition[0, to]
            for source in range(1, labels):
                value = log_posterior[source] + log_transition[source, to]
                if value > peak or math.isnan(value):
                    peak = value
            total = 0.0
            for source in range(labels):
                total += math.exp(log_posterior[source] + log_transition[source, to] - peak)
            joint[to] = peak + math.log(total) + log_emission[to]
    else:
        for to in range(labels):
            joint[to] = log_initial[to] + log_emission[to]
    peak = joint[0]
    for to in range(1, labels):
        if joint[to] > peak or math.isnan(joint[to]):
            peak = joint[to]
    out = np.empty(labels)
    if not math.isfinite(peak):  # nothing is possible: forget
        out[:] = -math.log(labels)
        return out
    total = 0.0
    for to in range(labels):
        total += math.exp(joint[to] - peak)
    shift = peak + math.log(total)
    for to in range(labels):
        out[to] = joint[to] - shift
    return out


def forward_step(log_posterior: FloatArray | None, log_emission: FloatArray, log_transition: FloatArray,
                 log_initial: FloatArray) -> FloatArray:
    """One step of the forward filter: the log posterior (L,) over labels after one more sample.

    Compiled (:func:`forward_step_kernel`), or :func:`reference_forward_step`
    where kernels are off (they agree within 1e-12). The offline :func:`forward` and the
    online :meth:`OnlineSmoother.step` both take this step, so they agree bit for bit.

    Parameters
    ----------
    log_posterior : ndarray, shape (L,), or None
        The previous step's log posterior; None at the first sample (the start probabilities apply).
    log_emission : ndarray, shape (L,)
    log_transition : ndarray, shape (L, L)
        ``[from, to]``.
    log_initial : ndarray, shape (L,)
    """
    def run_compiled() -> FloatArray:
        past = log_initial if log_posterior is None else log_posterior
        out: FloatArray = forward_step_kernel(np.ascontiguousarray(past, dtype=np.float64), log_posterior is not None,
                                                np.ascontiguousarray(log_emission, dtype=np.float64),
                                                np.ascontiguousarray(log_transition, dtype=np.float64),
                                                np.ascontiguousarray(log_initial, dtype=np.float64))
        return out

    return compiled_or_reference("forward_step_kernel", run_compiled,
                                 lambda: reference_forward_step(log_posterior, log_emission, log_transition, log_initial))


def reference_forward_step(log_posterior: FloatArray | None, log_emission: FloatArray, log_transition: FloatArray,
                           log_initial: FloatArray) -> FloatArray:
    """:func:`forward_step` in NumPy: the definition the kernel is tested against."""
    if log_posterior is None:
        prior = log_initial
    else:
        joint = log_posterior[:, None] + log_transition  # [from, to]
        peak = joint.max(axis=0)
        prior = peak + np.log(np.exp(joint - peak).sum(axis=0))
    return _log_normalized(prior + log_emission)


def forward(log_emission: npt.ArrayLike, log_transition: npt.ArrayLike, log_initial: npt.ArrayLike) -> FloatArray:
    """The filtered posteriors ``p(label_t | scores_1..t)`` of every step, shape (T, L), rows summing to 1."""
    emission = np.asarray(log_emission, dtype=np.float64)
    transition = np.asarray(log_transition, dtype=np.float64)
    initial = np.asarray(log_initial, dtype=np.float64)
    out = np.empty_like(emission)
    log_posterior: FloatArray | None = None
    for t in range(emission.shape[0]):
        log_posterior = forward_step(log_posterior, emission[t], transition, initial)
        out[t] = np.exp(log_posterior)
    return out


@dataclass(frozen=True)
class HmmSmoother:
    """Label transitions and start probabilities for :meth:`smooth`.

    Attributes
    ----------
    log_transition : ndarray, shape (L, L)
    log_initial : ndarray, shape (L,)
    temperature : float
        Divides decision values before the log-softmax.
    """

    log_transition: FloatArray
    log_initial: FloatArray
    temperature: float = 1.0

    @classmethod
    def from_runs(cls, runs: Sequence[npt.ArrayLike], labels: int, *, temperature: float = 1.0) -> HmmSmoother:
        """Count transitions (add-one smoothed) and first labels in training runs.

        Raises
        ------
        HaraInputError
            When there are no runs.
        """
        if not runs:
            raise HaraInputError("Smoothing needs training labels to count transitions in; got no runs.")
        return cls.from_counts(transition_counts(runs, labels), start_counts(runs, labels), temperature=temperature)

    @classmethod
    def from_counts(cls, transitions: npt.ArrayLike, starts: npt.ArrayLike, *, temperature: float = 1.0) -> HmmSmoother:
        """The HMM of counted transitions (L, L) ``[from, to]`` and first labels (L,), add-one smoothed.

        Raises
        ------
        HaraInputError
            When the counts are not (L, L) and (L,) non-negative numbers.
        """
        counts = np.asarray(transitions, dtype=np.float64)
        first = np.asarray(starts, dtype=np.float64)
        labels = first.size
        if counts.shape != (labels, labels) or first.ndim != 1 or not np.all(np.isfinite(counts)) \
                or not np.all(np.isfinite(first)) or counts.min(initial=0) < 0 or first.min(initial=0) < 0:
            raise HaraInputError(f"Label transition counts must be (L, L) and start counts (L,), non-negative. "
                                 f"Got shapes {counts.shape} and {first.shape} instead.")
        counts = counts + 1.0
        first = first + 1.0
        return cls(np.log(counts / counts.sum(axis=1, keepdims=True)), np.log(first / first.sum()), temperature)

    def smooth(self, scores: npt.ArrayLike, *, score_kind: str) -> IntArray:
        """Smoothed labels of one stretch of consecutive samples, shape (S,)."""
        return viterbi(log_emissions(scores, score_kind=score_kind, temperature=self.temperature),
                       self.log_transition, self.log_initial)

    def filter(self, scores: npt.ArrayLike, *, score_kind: str) -> FloatArray:
        """The forward filter's posteriors over one stretch, shape (S, L): what :class:`OnlineSmoother` gives."""
        return forward(log_emissions(scores, score_kind=score_kind, temperature=self.temperature),
                       self.log_transition, self.log_initial)

    def online(self, *, score_kind: str) -> OnlineSmoother:
        """A fresh online smoother with this HMM."""
        return OnlineSmoother(self, score_kind=score_kind)

    def smooth_runs(self, scores: npt.ArrayLike, runs: Sequence[IntArray], *, score_kind: str) -> IntArray:
        """Smoothed labels of all samples, each stretch (an index array into ``scores``) decoded on its own."""
        values = np.asarray(scores, dtype=np.float64)
        out = np.argmax(values, axis=1).astype(np.int64) if values.shape[0] else np.zeros(0, dtype=np.int64)
        for run in runs:
            out[run] = self.smooth(values[run], score_kind=score_kind)
        return out


class OnlineSmoother:
    """The HMM's forward filter, one step per new sample (a live stream's smoothing).

    Parameters
    ----------
    hmm : HmmSmoother
        The transitions (counted from training labels) and start probabilities.
    score_kind : {"probability", "decision"}
        What the scores fed to :meth:`step` are.

    Raises
    ------
    HaraInputError
        For an unknown score kind.
    """

    def __init__(self, hmm: HmmSmoother, *, score_kind: str) -> None:
        log_emissions(np.zeros((0, hmm.log_initial.size)), score_kind=score_kind, temperature=hmm.temperature)
        self.hmm = hmm
        self.score_kind = score_kind
        self._log_posterior: FloatArray | None = None

    def reset(self) -> None:
        """Forget the past: the next step starts from the start probabilities."""
        self._log_posterior = None

    @property
    def posterior(self) -> FloatArray | None:
        """The newest posterior (L,), or None before the first step."""
        return None if self._log_posterior is None else np.exp(self._log_posterior)

    def step(self, scores: npt.ArrayLike) -> FloatArray:
        """Take one sample's scores (L,); the posterior over labels after it, shape (L,).

        The filter's step is the compiled kernel of :func:`forward_step` (its NumPy
        reference where kernels are off).

        Raises
        ------
        HaraInputError
            When the scores do not have one value per label.
        """
        row = np.asarray(scores, dtype=np.float64)
        labels = self.hmm.log_initial.size
        if row.shape != (labels,):
            raise HaraInputError(f"The smoother needs {labels} scores per sample. Got shape {row.shape} instead.")
        emission = log_emissions(row[None], score_kind=self.score_kind, temperature=self.hmm.temperature)[0]
        self._log_posterior = forward_step(self._log_posterior, emission, self.hmm.log_transition,
                                           self.hmm.log_initial)
        return np.exp(self._log_posterior)

    def update(self, scores: npt.ArrayLike) -> FloatArray:
        """Several samples' scores (S, L) in time order; their posteriors, shape (S, L)."""
        rows = np.asarray(scores, dtype=np.float64)
        return np.array([self.step(row) for row in rows]).reshape(rows.shape[0], self.hmm.log_initial.size)
