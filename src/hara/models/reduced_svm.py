"""Reduced-set SVMs: fewer kernel centres, fitted to reproduce a fitted SVM's decision values.

A hara SVM scores a sample with ``exp(-gamma |x - v|^2) @ W + b`` over all of its support
vectors (:class:`~hara.models.kernels.KernelExpansion`); a thesis-size ``svm`` (57,600
training samples) keeps about 22,000-24,000 of them, and one anticipation step of 8-40 samples
then spends 13-33 ms in the kernel product (13 ms for 8 samples on one thread of a 2-core Xeon). :func:`reduce_svm` builds a faster form of the
same model:

1. **Centres.** The support vectors are grouped by class (a one-vs-one SVC stores them by
   class; for the one-vs-rest wrapper a vector's group is the class of its largest weight),
   the ``vectors`` centres are shared out over the groups in proportion to their sizes, and
   each group's centres are a random subset of its support vectors. (k-means centroids were
   tried first: finding 4,000 for the thesis-size ``svm`` took 3.5 min, and that version,
   with a float32 Gram matrix, kept only 74 % of the labels; the random subset costs
   nothing and keeps 94 % with the float64 Gram matrix. The two were not compared on
   otherwise equal terms.)
2. **Weights.** The weights and intercepts are fitted by ridge-regularized least squares so
   that the reduced expansion's decision values match the exact model's on the fitting
   inputs (the training split): all decision columns from one Gram matrix of the centres,
   accumulated over blocks of samples. The intercepts are not penalized.

The reduced model is a model of the same registered type with smaller arrays, so it saves,
loads and scores as the exact one does, with scores of the same shape and meaning:

* ``svm``, ``svm_nogaze`` and ``svm_proba`` keep the one-vs-one layout (``dual_coef``,
  ``intercept``, ``n_support``): a centre of class c enters only the pairs (c, j), as a
  support vector of class c does, so each pair's decision values are fitted from the
  centres of its two classes. ``svm_proba`` keeps its Platt sigmoids, applied to the
  reduced decision values.
* ``svm_ovr`` keeps its layout (``weights`` of every centre for every class).

The reduced model's ``training_["reduced"]`` records where it came from and what it lost
(:meth:`Reduction.to_dict`). The exact model stays the default: nothing reduces a model
unless asked (``hara reduce``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.data.inputs import ModelInputs
from hara.data.metrics import frame_metrics
from hara.errors import HaraInputError
from hara.models.base import ModelState, Recognizer, TrainingData, create
from hara.models.kernels import KernelExpansion, ovo_pair_weights, rbf_kernel
from hara.models.svm import SvmOvrRecognizer, SvmRecognizer

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The models :func:`reduce_svm` takes.
REDUCIBLE_MODELS: tuple[str, ...] = ("svm", "svm_nogaze", "svm_ovr", "svm_proba")
#: Fitting samples per block of the Gram matrix (bounds the kernel block to BLOCK x vectors x 4 bytes).
FIT_BLOCK_SAMPLES = 4096
#: Default: fit on at most this many training samples (a random subset of larger splits).
DEFAULT_FIT_SAMPLES = 30_000
#: Default ridge penalty, relative to the mean diagonal of the centred Gram matrix.
DEFAULT_RIDGE = 1e-6
#: Samples per batch in the timings: an anticipation step scores about 8-40 futures.
BATCH_SAMPLES = 8


# --------------------------------------------------------------------------------------
# The exact model's arrays


@dataclass(frozen=True)
class _SvmArrays:
    """A fitted SVM's expansion in one form for both layouts.

    ``weights`` (V, P) has one column per decision value: per class pair (i, j) in libsvm's
    order for one-vs-one models (``pairs`` holds i and j), per class for one-vs-rest ones
    (``pairs`` is None). ``groups`` (V,) is each vector's class position (0..K-1).
    """

    vectors: NDArray[np.float32]
    weights: FloatArray
    intercepts: FloatArray
    groups: IntArray
    pairs: tuple[IntArray, IntArray] | None


def _svm_arrays(model: Recognizer) -> _SvmArrays:
    # The model's own state is the one complete description of its expansion (what its file holds).
    arrays = model._get_state().arrays
    vectors = np.asarray(arrays["support_vectors"], dtype=np.float32)
    if isinstance(model, SvmOvrRecognizer):
        weights = np.asarray(arrays["weights"], dtype=np.float64)
        return _SvmArrays(vectors, weights, np.asarray(arrays["intercepts"], dtype=np.float64).reshape(-1),
                          np.argmax(weights, axis=1).astype(np.int64), None)
    counts = np.asarray(arrays["n_support"], dtype=np.int64).reshape(-1)
    weights, first, second = ovo_pair_weights(arrays["dual_coef"], counts)
    groups = np.repeat(np.arange(counts.size, dtype=np.int64), counts)
    return _SvmArrays(vectors, weights, np.asarray(arrays["intercept"], dtype=np.float64).reshape(-1), groups,
                      (first, second))


def check_reducible(model: Recognizer, vectors: int, *, ridge: float = DEFAULT_RIDGE) -> int:
    """Refuse a model that is not a fitted hara SVM, a vector count outside 1..V-1, or a ridge
    penalty that is not a positive number.

    Returns
    -------
    int
        The exact model's support vector count V.

    Raises
    ------
    HaraInputError
    """
    if not isinstance(model, (SvmRecognizer, SvmOvrRecognizer)):
        raise HaraInputError(f"The model {model.name!r} is not an SVM; only {', '.join(REDUCIBLE_MODELS)} models "
                             "have support vectors to reduce.")
    if not hasattr(model, "support_count_"):
        raise HaraInputError(f"The model {model.name!r} is not fitted yet; fit it or load a model file.")
    exact = int(model.support_count_)
    if isinstance(vectors, bool) or not isinstance(vectors, (int, np.integer)) or not 1 <= vectors < exact:
        raise HaraInputError(f"The reduced model's vector count must be a whole number from 1 to {exact - 1} "
                             f"(fewer than the model's {exact} support vectors). Got {vectors!r} instead.")
    if isinstance(ridge, bool) or not isinstance(ridge, (int, float)) or not np.isfinite(ridge) or ridge <= 0:
        raise HaraInputError(f"The ridge penalty must be a positive number. Got {ridge!r} instead.")
    return exact


# --------------------------------------------------------------------------------------
# Centres


def share_out(counts: IntArray, total: int) -> IntArray:
    """``total`` centres shared out over groups of ``counts`` vectors, in proportion to their sizes.

    Every non-empty group gets at least one while ``total`` allows (else the largest groups
    get one each); no group gets more than it has vectors. Needs ``total <= counts.sum()``.

    Returns
    -------
    ndarray of int64, shape (K,)
        Summing to ``total``.
    """
    counts = np.asarray(counts, dtype=np.int64)
    out = np.zeros(counts.size, dtype=np.int64)
    present = np.flatnonzero(counts > 0)
    if total < present.size:
        largest = present[np.argsort(-counts[present], kind="stable")[:total]]
        out[largest] = 1
        return out
    out[present] = 1
    spare, room = total - present.size, counts - out
    if spare == 0:
        return out
    share = spare * room / room.sum()
    whole = np.floor(share).astype(np.int64)
    # Largest remainders take the rest; a share below a group's room never rounds past it.
    rest = spare - int(whole.sum())
    order = np.argsort(-(share - whole), kind="stable")[:rest]
    whole[order] += 1
    return out + whole


def _centres(arrays: _SvmArrays, total: int, *, classes: int, rng: np.random.Generator) -> tuple[NDArray[np.float32], IntArray]:
    """A random subset of each group's support vectors; the centres (M, D) and their groups (M,), by group."""
    sizes = np.bincount(arrays.groups, minlength=classes)
    allotted = share_out(sizes, total)
    chosen = [np.flatnonzero(arrays.groups == group) for group in range(classes)]
    rows = np.concatenate([np.sort(rng.choice(members, size=int(count), replace=False))
                           for members, count in zip(chosen, allotted, strict=True)])
    return arrays.vectors[rows], arrays.groups[rows]


# --------------------------------------------------------------------------------------
# Weights


@dataclass(frozen=True)
class _Normal:
    """The centred normal equations of the least-squares fit: ``gram`` (M, M), ``cross`` (M, P),
    the kernel means (M,) and target means (P,) over the ``samples`` fitting inputs."""

    gram: FloatArray
    cross: FloatArray
    kernel_means: FloatArray
    target_means: FloatArray
    samples: int


def _normal_equations(values: NDArray[np.float32], centres: NDArray[np.float32], exact: KernelExpansion,
                      gamma: float, *, block: int = FIT_BLOCK_SAMPLES) -> _Normal:
    size, outputs = centres.shape[0], exact.weights.shape[1]
    gram = np.zeros((size, size))
    cross = np.zeros((size, outputs))
    kernel_sum = np.zeros(size)
    target_sum = np.zeros(outputs)
    for start in range(0, values.shape[0], block):
        part = values[start:start + block]
        # float64: with a small ridge the nearly collinear kernel columns need it (a float32 Gram
        # matrix of the thesis-size model's centres was numerically singular).
        kernel = rbf_kernel(part, centres, gamma).astype(np.float64)
        targets = exact(part)
        gram += kernel.T @ kernel
        cross += kernel.T @ targets
        kernel_sum += kernel.sum(axis=0)
        target_sum += targets.sum(axis=0)
    samples = values.shape[0]
    kernel_means, target_means = kernel_sum / samples, target_sum / samples
    gram -= samples * np.outer(kernel_means, kernel_means)
    cross -= samples * np.outer(kernel_means, target_means)
    return _Normal(gram, cross, kernel_means, target_means, samples)


def _ridge(normal: _Normal, rows: IntArray, columns: IntArray | slice, ridge: float) -> tuple[FloatArray, FloatArray]:
    """Weights (len(rows), C) and intercepts (C,) of the centres ``rows`` for the decision ``columns``."""
    from scipy.linalg import LinAlgError, solve

    targets = normal.cross[rows][:, columns]
    if rows.size == 0:
        return targets, normal.target_means[columns]
    gram = normal.gram[np.ix_(rows, rows)]
    penalty = ridge * max(float(np.mean(np.diag(gram))), np.finfo(np.float64).tiny)
    gram = gram + penalty * np.eye(rows.size)
    try:
        weights = solve(gram, targets, assume_a="pos")
    except LinAlgError:  # numerically semi-definite in float64: least squares instead
        weights = np.linalg.lstsq(gram, targets, rcond=None)[0]
    return weights, normal.target_means[columns] - normal.kernel_means[rows] @ weights


def _fit_weights(normal: _Normal, groups: IntArray, pairs: tuple[IntArray, IntArray] | None,
                 ridge: float) -> tuple[FloatArray, FloatArray]:
    """Weights (M, P) and intercepts (P,): dense for one-vs-rest, per class pair for one-vs-one."""
    everyone = np.arange(groups.size)
    if pairs is None:
        return _ridge(normal, everyone, slice(None), ridge)
    weights = np.zeros((groups.size, pairs[0].size))
    intercepts = np.zeros(pairs[0].size)
    for p, (i, j) in enumerate(zip(*pairs, strict=True)):
        rows = everyone[(groups == i) | (groups == j)]
        column, intercept = _ridge(normal, rows, np.array([p]), ridge)
        weights[rows, p] = column[:, 0]
        intercepts[p] = intercept[0]
    return weights, intercepts


def pair_weights_as_dual_coef(weights: FloatArray, groups: IntArray, classes: int) -> FloatArray:
    """One-vs-one pair weights (M, K (K - 1) / 2) of vectors sorted by class as libsvm's ``dual_coef``
    (K - 1, M): the inverse of :func:`hara.models.kernels.ovo_pair_weights` for weights that are 0
    wherever a vector's class is not in the pair.
    """
    first, second = np.triu_indices(classes, k=1)
    coef = np.zeros((classes - 1, groups.size))
    for p, (i, j) in enumerate(zip(first, second, strict=True)):
        of_first, of_second = groups == i, groups == j
        coef[j - 1, of_first] = weights[of_first, p]
        coef[i, of_second] = weights[of_second, p]
    return coef


# --------------------------------------------------------------------------------------
# The reduced model


def reduced_model(model: Recognizer, fit_inputs: ModelInputs | TrainingData, *, vectors: int,
                  ridge: float = DEFAULT_RIDGE, max_fit_samples: int | None = DEFAULT_FIT_SAMPLES,
                  seed: int = 0) -> Recognizer:
    """A model of the same type as ``model`` with ``vectors`` kernel centres, fitted to its decision values.

    Parameters
    ----------
    model : Recognizer
        A fitted ``svm``, ``svm_nogaze``, ``svm_ovr`` or ``svm_proba``.
    fit_inputs : ModelInputs or TrainingData
        The inputs whose decision values the reduced model is fitted to (the training split).
    vectors : int
        Kernel centres of the reduced model, 1 <= vectors < the model's support vectors.
    ridge : float
        Ridge penalty relative to the mean diagonal of the centred Gram matrix (default 1e-6).
    max_fit_samples : int or None
        Fit on a random subset of at most this many inputs (default 30,000); None: all.
    seed : int
        Seeds the choice of fitting samples and centres.

    Raises
    ------
    HaraInputError
        As :func:`check_reducible`; when ``fit_inputs`` does not fit the model, has fewer
        samples than ``vectors``, or ``ridge`` is not a positive number.
    """
    check_reducible(model, vectors, ridge=ridge)
    assert isinstance(model, (SvmRecognizer, SvmOvrRecognizer))  # check_reducible refuses the rest
    inputs = model.check_inputs(fit_inputs)
    values = np.asarray(SvmRecognizer._values(inputs), dtype=np.float32)
    rng = np.random.default_rng(seed)
    if max_fit_samples is not None and values.shape[0] > max_fit_samples:
        values = values[np.sort(rng.choice(values.shape[0], size=max_fit_samples, replace=False))]
    if values.shape[0] <= vectors:
        raise HaraInputError(f"Fitting {vectors} centres needs more fitting samples than centres; got "
                             f"{values.shape[0]}.")
    gamma = float(model.gamma)
    exact = _svm_arrays(model)
    expansion = KernelExpansion(exact.vectors, exact.weights, exact.intercepts, gamma)
    classes = int(model.classes_.size)
    centres, groups = _centres(exact, vectors, classes=classes, rng=rng)
    normal = _normal_equations(values, centres, expansion, gamma)
    weights, intercepts = _fit_weights(normal, groups, exact.pairs, float(ridge))
    arrays = _model_arrays(model, centres, groups, weights, intercepts, classes)
    return _like(model, arrays)


def _model_arrays(model: Recognizer, centres: NDArray[np.float32], groups: IntArray, weights: FloatArray,
                  intercepts: FloatArray, classes: int) -> dict[str, NDArray[Any]]:
    if isinstance(model, SvmOvrRecognizer):
        return {"support_vectors": centres, "weights": weights, "intercepts": intercepts}
    arrays: dict[str, NDArray[Any]] = {
        "support_vectors": centres,
        "dual_coef": pair_weights_as_dual_coef(weights, groups, classes),
        "intercept": intercepts,
        "n_support": np.bincount(groups, minlength=classes).astype(np.int64),
    }
    exact = model._get_state().arrays
    for name in ("sigmoid_a", "sigmoid_b"):  # svm_proba: the same sigmoids on the reduced decision values
        if name in exact:
            arrays[name] = exact[name]
    return arrays


def _like(model: Recognizer, arrays: dict[str, NDArray[Any]]) -> Recognizer:
    """A model of ``model``'s type and parameters, labels and inputs, with the state ``arrays``
    (restored as a model file's are, so it passes the same checks)."""
    reduced = create(model.name, **model.get_params())
    reduced.vocabulary_ = model.vocabulary_
    reduced.classes_ = model.classes_
    reduced.input_spec_ = model.input_spec_
    reduced.n_train_ = model.n_train_
    reduced.training_ = dict(model.training_)
    reduced.label_transitions_ = model.label_transitions_
    reduced._set_state(ModelState(config={"support_count": int(arrays["support_vectors"].shape[0])}, arrays=arrays),
                       source=f"the reduced {model.name!r}")
    return reduced


# --------------------------------------------------------------------------------------
# Measuring it


def batch_time_ms(model: Recognizer, inputs: ModelInputs | TrainingData, *, batch: int = BATCH_SAMPLES,
                  repeats: int = 20, threads: int = 1) -> float:
    """Median time of ``model.scores`` on a batch of ``batch`` samples, in milliseconds, on ``threads`` BLAS threads.

    The batch is the first ``batch`` samples of ``inputs`` (repeated when there are fewer).
    """
    from threadpoolctl import threadpool_limits

    checked = model.check_inputs(inputs)
    if len(checked) == 0:
        raise HaraInputError("Timing a batch needs at least one sample.")
    rows = checked.take(np.resize(np.arange(len(checked)), batch))  # type: ignore[attr-defined]
    times = []
    with threadpool_limits(limits=threads):
        model.scores(rows)  # warm-up: caches, lazy imports
        for _ in range(repeats):
            start = time.perf_counter()
            model.scores(rows)
            times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


@dataclass(frozen=True)
class Reduction:
    """A reduced model and what it costs against the exact one on held-out samples.

    Attributes
    ----------
    model : Recognizer
        The reduced model (same type as the exact one).
    exact_vectors, reduced_vectors : int
        Support vectors of the exact model, kernel centres of the reduced one.
    held_out_samples, fit_samples : int
    exact_macro_f1, reduced_macro_f1 : float
        On the held-out samples.
    label_agreement : float
        Fraction of held-out samples whose arg-max label the two models share.
    score_correlation : float
        Pearson correlation of the two models' scores over all held-out samples and classes.
    exact_batch_ms, reduced_batch_ms : float
        Median time to score :data:`BATCH_SAMPLES` samples on one thread, milliseconds.
    build_s : float
        Seconds to build the reduced model.
    """

    model: Recognizer
    exact_vectors: int
    reduced_vectors: int
    held_out_samples: int
    fit_samples: int
    exact_macro_f1: float
    reduced_macro_f1: float
    label_agreement: float
    score_correlation: float
    exact_batch_ms: float
    reduced_batch_ms: float
    build_s: float

    @property
    def f1_loss(self) -> float:
        """Exact minus reduced macro F1 (positive: the reduced model is worse)."""
        return self.exact_macro_f1 - self.reduced_macro_f1

    def lines(self) -> list[str]:
        """The report, one line per fact."""
        speedup = self.exact_batch_ms / self.reduced_batch_ms if self.reduced_batch_ms > 0 else float("inf")
        return [
            f"support vectors: {self.exact_vectors:,} exact -> {self.reduced_vectors:,} reduced (fitted to the exact "
            f"decision values of {self.fit_samples:,} training samples in {self.build_s:.1f} s)",
            f"macro F1 on {self.held_out_samples:,} held-out samples: exact {self.exact_macro_f1:.4f}, reduced "
            f"{self.reduced_macro_f1:.4f} (loss {self.f1_loss:+.4f})",
            f"arg-max labels agree on {100 * self.label_agreement:.2f} % of them; scores correlate "
            f"{self.score_correlation:.4f}",
            f"{BATCH_SAMPLES}-sample batch on one thread: exact {self.exact_batch_ms:.2f} ms, reduced "
            f"{self.reduced_batch_ms:.2f} ms (x{speedup:.1f})",
        ]

    def to_dict(self) -> dict[str, Any]:
        """The numbers as JSON data (what the reduced model's ``training_["reduced"]`` holds)."""
        return {"exact_vectors": self.exact_vectors, "reduced_vectors": self.reduced_vectors,
                "held_out_samples": self.held_out_samples, "fit_samples": self.fit_samples,
                "exact_macro_f1": self.exact_macro_f1, "reduced_macro_f1": self.reduced_macro_f1,
                "f1_loss": self.f1_loss, "label_agreement": self.label_agreement,
                "score_correlation": self.score_correlation, "exact_batch_ms": self.exact_batch_ms,
                "reduced_batch_ms": self.reduced_batch_ms, "build_s": self.build_s}


def reduce_svm(model: Recognizer, fit_data: TrainingData, held_out: TrainingData, *, vectors: int,
               ridge: float = DEFAULT_RIDGE, max_fit_samples: int | None = DEFAULT_FIT_SAMPLES, seed: int = 0,
               timing_repeats: int = 20) -> Reduction:
    """Build the reduced form of an SVM (:func:`reduced_model`) and measure it against the exact one.

    Parameters
    ----------
    model : Recognizer
        A fitted ``svm``, ``svm_nogaze``, ``svm_ovr`` or ``svm_proba``.
    fit_data : TrainingData
        The samples whose decision values are fitted (the training split).
    held_out : TrainingData
        Labeled samples for the macro F1 of both models (the validation split).
    vectors, ridge, max_fit_samples, seed
        As :func:`reduced_model`.
    timing_repeats : int
        Timed repeats of each 8-sample batch (the median is reported).

    Returns
    -------
    Reduction
        The reduced model, whose ``training_["reduced"]`` holds :meth:`Reduction.to_dict`.

    Raises
    ------
    HaraInputError
        As :func:`reduced_model`; when ``held_out`` is empty or does not fit the model.
    """
    exact_count = check_reducible(model, vectors, ridge=ridge)
    held_inputs = model.check_inputs(held_out)
    if len(held_inputs) == 0:
        raise HaraInputError("The held-out data has no samples to measure the reduced model on.")
    start = time.perf_counter()
    reduced = reduced_model(model, fit_data, vectors=vectors, ridge=ridge, max_fit_samples=max_fit_samples,
                            seed=seed)
    build_s = time.perf_counter() - start
    labels = len(model.vocabulary_)
    truth = np.asarray(held_out.label_ids, dtype=np.int64)
    exact_scores, reduced_scores = model.scores(held_inputs), reduced.scores(held_inputs)
    exact_labels, reduced_labels = np.argmax(exact_scores, axis=1), np.argmax(reduced_scores, axis=1)
    known = model.classes_
    correlation = np.corrcoef(exact_scores[:, known].ravel(), reduced_scores[:, known].ravel())[0, 1]
    fit_count = len(model.check_inputs(fit_data))
    reduction = Reduction(
        model=reduced,
        exact_vectors=exact_count,
        reduced_vectors=vectors,
        held_out_samples=len(held_inputs),
        fit_samples=fit_count if max_fit_samples is None else min(fit_count, max_fit_samples),
        exact_macro_f1=frame_metrics(truth, exact_labels, labels).macro_f1,
        reduced_macro_f1=frame_metrics(truth, reduced_labels, labels).macro_f1,
        label_agreement=float(np.mean(exact_labels == reduced_labels)),
        score_correlation=float(correlation) if np.isfinite(correlation) else 0.0,
        exact_batch_ms=batch_time_ms(model, held_inputs, repeats=timing_repeats),
        reduced_batch_ms=batch_time_ms(reduced, held_inputs, repeats=timing_repeats),
        build_s=build_s,
    )
    reduced.training_["reduced"] = reduction.to_dict()
    return reduction


__all__ = ["BATCH_SAMPLES", "REDUCIBLE_MODELS", "Reduction", "batch_time_ms", "check_reducible",
           "pair_weights_as_dual_coef", "reduce_svm", "reduced_model", "share_out"]
