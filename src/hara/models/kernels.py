"""RBF kernel expansions evaluated with matrix products (the SVMs' prediction path).

An SVM's decision values are ``K(X, V) @ W + b`` with ``K(x, v) = exp(-gamma |x - v|^2)``
over its support vectors ``V``: for the one-vs-one SVC, ``W`` has one column per class
pair; for the one-vs-rest wrapper, one per class. Computing ``|x - v|^2`` as
``|x|^2 + |v|^2 - 2 x.v`` puts the work in one BLAS matrix product per block of samples,
several times faster than libsvm's sample-by-sample loop, and it needs nothing but arrays,
so a model file holds no code.

:meth:`KernelExpansion.__call__` and :func:`ovr_shape` run compiled kernels
(:mod:`hara.models.compiled`) with the same arithmetic, and their NumPy definitions
(:meth:`KernelExpansion._reference_call`, :func:`reference_ovr_shape`) where kernels are off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.jit import compiled_or_reference
from hara.models import compiled

FloatArray = NDArray[np.float64]

#: Samples per block: bounds the kernel block to about BLOCK x support vectors x 4 bytes.
BLOCK_SAMPLES = 1024
#: Below this many samples the kernel product runs along the support vectors' rows.
_FEW_SAMPLES = 64


def squared_distances(x: npt.ArrayLike, v: npt.ArrayLike, *, v_norms: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
    """Squared Euclidean distances between rows, shape (S, V), float32, never negative.

    Parameters
    ----------
    x : array_like, shape (S, D)
    v : array_like, shape (V, D)
    v_norms : ndarray, shape (V,), optional
        ``|v|^2`` if already known.
    """
    x32 = np.asarray(x, dtype=np.float32)
    v32 = np.asarray(v, dtype=np.float32)
    x_norms = np.einsum("ij,ij->i", x32, x32, dtype=np.float64)
    if v_norms is None:
        v_norms = np.einsum("ij,ij->i", v32, v32, dtype=np.float64)
    # (V, D) @ (D, S), transposed back: with few samples (an anticipation step's) this runs the
    # product along the stored rows of v, nearly twice as fast as x @ v.T on this machine.
    out = (v32 @ np.ascontiguousarray(x32.T)).T if x32.shape[0] < _FEW_SAMPLES else x32 @ v32.T
    out *= -2.0
    out += x_norms.astype(np.float32)[:, None]
    out += v_norms.astype(np.float32)[None, :]
    np.maximum(out, 0.0, out=out)
    return out


def rbf_kernel(x: npt.ArrayLike, v: npt.ArrayLike, gamma: float) -> NDArray[np.float32]:
    """``exp(-gamma |x - v|^2)`` for all row pairs, shape (S, V), float32."""
    distances = squared_distances(x, v)
    distances *= -gamma
    return np.exp(distances, out=distances)


@dataclass(frozen=True)
class KernelExpansion:
    """Decision values ``exp(-gamma |x - v|^2) @ weights + intercepts``.

    Attributes
    ----------
    vectors : ndarray of float32, shape (V, D)
    weights : ndarray, shape (V, P)
    intercepts : ndarray, shape (P,)
    gamma : float
    """

    vectors: NDArray[np.float32]
    weights: FloatArray
    intercepts: FloatArray
    gamma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "vectors", np.ascontiguousarray(self.vectors, dtype=np.float32))
        object.__setattr__(self, "weights", np.asarray(self.weights, dtype=np.float64))
        object.__setattr__(self, "intercepts", np.asarray(self.intercepts, dtype=np.float64))
        object.__setattr__(self, "_norms", np.einsum("ij,ij->i", self.vectors, self.vectors, dtype=np.float64))
        object.__setattr__(self, "_weights32", self.weights.astype(np.float32))

    def __call__(self, x: npt.ArrayLike, *, block: int = BLOCK_SAMPLES) -> FloatArray:
        """Decision values of samples ``x`` (S, D), shape (S, P).

        The compiled expansion (:func:`hara.models.compiled.rbf_decisions`), or
        :meth:`_reference_call` where kernels are off; both in float32 up to the last
        product, so they agree to float32 rounding (see ``tests/models/test_compiled_scorers.py``).
        """
        samples = np.asarray(x, dtype=np.float32)
        return compiled_or_reference("rbf_decisions", lambda: self._compiled_call(samples, block),
                                     lambda: self._reference_call(samples, block))

    def _compiled_call(self, samples: NDArray[np.float32], block: int) -> FloatArray:
        norms: FloatArray = object.__getattribute__(self, "_norms")
        weights32: NDArray[np.float32] = object.__getattribute__(self, "_weights32")
        out = np.empty((samples.shape[0], self.weights.shape[1]))
        for start in range(0, samples.shape[0], block):
            rows = np.ascontiguousarray(samples[start:start + block], dtype=np.float32)
            out[start:start + rows.shape[0]] = compiled.rbf_decisions(rows, self.vectors, norms, weights32,
                                                                      self.intercepts, float(self.gamma))
        return out

    def _reference_call(self, samples: NDArray[np.float32], block: int = BLOCK_SAMPLES) -> FloatArray:
        """The NumPy expansion, block by block: the definition the kernel is tested against."""
        out = np.empty((samples.shape[0], self.weights.shape[1]))
        norms: FloatArray = object.__getattribute__(self, "_norms")
        weights32: NDArray[np.float32] = object.__getattribute__(self, "_weights32")
        for start in range(0, samples.shape[0], block):
            kernel = squared_distances(samples[start:start + block], self.vectors, v_norms=norms)
            kernel *= -self.gamma
            np.exp(kernel, out=kernel)
            out[start:start + block] = kernel @ weights32
        out += self.intercepts
        return out


def ovo_pair_weights(
    dual_coef: npt.ArrayLike, n_support: npt.ArrayLike
) -> tuple[FloatArray, NDArray[np.int64], NDArray[np.int64]]:
    """libsvm's one-vs-one coefficients as one weight column per class pair.

    libsvm stores, for the K classes' support vectors in class order, ``dual_coef``
    (K - 1, V): the coefficient of a vector of class i in the classifier (i, j) sits in
    row ``j - 1`` if ``j > i`` else row ``j``.

    Returns
    -------
    weights : ndarray, shape (V, K (K - 1) / 2)
        Column p for the pair p = (i, j), i < j, in libsvm's order (0,1), (0,2), ..., (1,2), ...
    first, second : ndarray of int64, shape (K (K - 1) / 2,)
        The classes i and j of each pair.
    """
    coef = np.asarray(dual_coef, dtype=np.float64)
    counts = np.asarray(n_support, dtype=np.int64)
    classes = counts.size
    starts = np.concatenate([[0], np.cumsum(counts)])
    first, second = np.triu_indices(classes, k=1)
    weights = np.zeros((coef.shape[1], first.size))
    for p, (i, j) in enumerate(zip(first, second, strict=True)):
        weights[starts[i]:starts[i + 1], p] = coef[j - 1, starts[i]:starts[i + 1]]
        weights[starts[j]:starts[j + 1], p] = coef[i, starts[j]:starts[j + 1]]
    return weights, first.astype(np.int64), second.astype(np.int64)


def ovr_shape(pair_decisions: npt.ArrayLike, first: npt.ArrayLike, second: npt.ArrayLike, classes: int) -> FloatArray:
    """One-vs-one decision values (S, P) as one-vs-rest scores (S, K), as scikit-learn's SVC does.

    Per class: the number of pairs it wins plus its summed confidence squashed into
    (-1/3, 1/3), so that the confidence breaks ties between equal vote counts but never
    outweighs a vote. Compiled (:func:`hara.models.compiled.ovr_scores`), bit for bit
    :func:`reference_ovr_shape`.
    """
    decisions = np.ascontiguousarray(pair_decisions, dtype=np.float64)
    first_ids = np.asarray(first, dtype=np.int64)
    second_ids = np.asarray(second, dtype=np.int64)

    def run_compiled() -> FloatArray:
        out: FloatArray = compiled.ovr_scores(decisions, first_ids, second_ids, int(classes))
        return out

    return compiled_or_reference("ovr_scores", run_compiled,
                                 lambda: reference_ovr_shape(decisions, first_ids, second_ids, classes))


def reference_ovr_shape(pair_decisions: npt.ArrayLike, first: npt.ArrayLike, second: npt.ArrayLike,
                        classes: int) -> FloatArray:
    """:func:`ovr_shape` in NumPy, pair by pair: the definition the kernel is tested against."""
    decisions = np.asarray(pair_decisions, dtype=np.float64)
    votes = np.zeros((decisions.shape[0], classes))
    confidence = np.zeros_like(votes)
    for p, (i, j) in enumerate(zip(np.asarray(first), np.asarray(second), strict=True)):
        wins_first = decisions[:, p] >= 0  # libsvm: a value >= 0 votes for the pair's first class
        votes[:, i] += wins_first
        votes[:, j] += ~wins_first
        confidence[:, i] += decisions[:, p]
        confidence[:, j] -= decisions[:, p]
    return votes + confidence / (3.0 * (np.abs(confidence) + 1.0))
