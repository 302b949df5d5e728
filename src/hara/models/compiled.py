"""The recognizers' scoring as compiled kernels (:func:`hara.jit.kernel`: numba, ``nogil``, cached).

An anticipation step scores 8-40 feature rows each time; these kernels do it without the
GIL (so a live loop's threads score in parallel) and without the Python overhead of many
small NumPy calls. Each has a NumPy reference next to its call site, the readable definition
that ``tests/models/test_compiled_scorers.py`` compares it against, and which runs instead
when the kernels are off (``HARA_COMPILED=0``) or do not compile (:func:`hara.jit.compiled_or_reference`).

* :func:`tree_raw_scores` — the ``hgb`` trees (:class:`hara.models.trees.TreeWalk`): one
  walk per (sample, tree), leaf values summed per class in tree order. The leaves are the
  reference's exactly; the sums agree to 1e-12 relative, not bit for bit: the reference's
  one-hot matrix product adds a class's leaf values in BLAS's order (blocked, and not the
  same for 1 row as for 8 rows), which no loop reproduces on every machine.
* :func:`rbf_decisions` — the SVMs' kernel expansion (:class:`hara.models.kernels.KernelExpansion`),
  with the reference's float32 arithmetic in the same order; both matrix products stay BLAS
  (``np.dot`` inside the kernel): a loop over the support vectors with float32 dot products
  was 9 times slower (without ``fastmath`` a reduction does not vectorize), and so the
  kernel is about as fast as the reference, whose time is the same BLAS product; what it
  gains is the GIL released for the whole call. The kernel's ``exp`` is libm's (the
  reference's NumPy's), and BLAS is SciPy's OpenBLAS (the reference's NumPy's), so values
  agree to float32 rounding, not bit for bit.
* :func:`ovr_scores`, :func:`platt_probabilities` — one-vs-rest shaping of one-vs-one
  decisions and the Platt sigmoids (:func:`hara.models.kernels.ovr_shape`,
  :func:`hara.models.svm.calibrated_probabilities`); the shaping matches bit for bit.

The HMM's forward step is :func:`hara.smoothing.forward_step_kernel` (smoothing lies below the models).
"""

from __future__ import annotations

import math

import numpy as np

# numba's np.dot calls SciPy's build of OpenBLAS (not NumPy's), and would load it only at the
# first compilation; loaded with the kernels, a threadpoolctl limit entered after the models
# are imported (hara.evaluation.anticipation.limited_threads) covers it too. Without a limit,
# two threads of each OpenBLAS busy-wait against other work on a 2-core machine.
import scipy.linalg.cython_blas  # noqa: F401

from hara.jit import kernel

#: Below this many samples the kernel product runs along the support vectors' rows (as the reference).
FEW_SAMPLES = 64


@kernel
def _tree_step(x, sample, node, feature, threshold, nan_right, children):  # type: ignore[no-untyped-def]
    """The child that ``x[sample]`` goes to from ``node``; a leaf leads to itself.

    Right where the value is ``>`` the threshold, or NaN at a node that sends missing values
    right (``nan_right``); computed without a branch, so the processor never mispredicts
    half of the steps (the walks' directions look random to it).
    """
    value = x[sample, feature[node]]
    return children[2 * node + (np.intp(value > threshold[node]) | (np.intp(value != value) & nan_right[node]))]


@kernel
def tree_raw_scores(x, feature, threshold, nan_right, children, leaf_value, roots, tree_class, tree_depth,
                    baseline):  # type: ignore[no-untyped-def]
    """Summed leaf values per class plus the baseline, shape (S, K), float64.

    ``x`` (S, D) float64; the node table as :class:`hara.models.trees.TreeWalk` holds it:
    ``children`` (2 N,) the left then the right child of each node (a leaf's are itself, its
    threshold infinite), ``nan_right`` (N,) 1 where a NaN goes right, ``tree_depth`` (T,)
    each tree's deepest leaf. A sample goes left where its value is ``<=`` the threshold.

    Every walk takes its tree's full depth in steps (a leaf steps onto itself), four samples
    side by side: four independent chains of loads keep the processor busy where one walk
    would wait on each load, about 2.5 times faster than walking one sample to its leaf.
    """
    samples = x.shape[0]
    out = np.zeros((samples, baseline.size))
    fours = samples - samples % 4
    # Trees outside, samples inside: one tree's nodes stay in the L1 cache for all samples,
    # and each (sample, class) sum adds its trees in tree order.
    for tree in range(roots.size):
        root, column, depth = roots[tree], tree_class[tree], tree_depth[tree]
        for first in range(0, fours, 4):
            node0 = node1 = node2 = node3 = root
            for _ in range(depth):
                node0 = _tree_step(x, first, node0, feature, threshold, nan_right, children)
                node1 = _tree_step(x, first + 1, node1, feature, threshold, nan_right, children)
                node2 = _tree_step(x, first + 2, node2, feature, threshold, nan_right, children)
                node3 = _tree_step(x, first + 3, node3, feature, threshold, nan_right, children)
            out[first, column] += leaf_value[node0]
            out[first + 1, column] += leaf_value[node1]
            out[first + 2, column] += leaf_value[node2]
            out[first + 3, column] += leaf_value[node3]
        for sample in range(fours, samples):
            node = root
            for _ in range(depth):
                node = _tree_step(x, sample, node, feature, threshold, nan_right, children)
            out[sample, column] += leaf_value[node]
    for sample in range(samples):
        for column in range(baseline.size):
            out[sample, column] += baseline[column]
    return out


@kernel
def _squared_norms32(x):  # type: ignore[no-untyped-def]
    """``|x|^2`` of each row (float32 values summed in float64), rounded to float32, shape (S,)."""
    out = np.empty(x.shape[0], dtype=np.float32)
    for row in range(x.shape[0]):
        total = 0.0
        for column in range(x.shape[1]):
            value = np.float64(x[row, column])
            total += value * value
        out[row] = np.float32(total)
    return out


@kernel
def _rbf_in_place(products, x_norms, v_norms, scale, transposed):  # type: ignore[no-untyped-def]
    """``exp(scale * max(|x|^2 + |v|^2 - 2 x.v, 0))`` in place over ``products`` of x.v, float32.

    ``products`` is (S, V), or (V, S) when ``transposed``; the sums run in the reference's
    order, ``(-2 x.v + |x|^2) + |v|^2``.
    """
    minus_two = np.float32(-2.0)
    zero = np.float32(0.0)
    for a in range(products.shape[0]):
        for b in range(products.shape[1]):
            x_norm, v_norm = (x_norms[b], v_norms[a]) if transposed else (x_norms[a], v_norms[b])
            distance = products[a, b] * minus_two + x_norm + v_norm
            if distance < zero:
                distance = zero
            products[a, b] = math.exp(distance * scale)


@kernel
def rbf_decisions(x, vectors, vector_norms, weights32, intercepts, gamma):  # type: ignore[no-untyped-def]
    """Decision values ``exp(-gamma |x - v|^2) @ weights + intercepts``, shape (S, P), float64.

    ``x`` (S, D) and ``vectors`` (V, D) C-ordered float32; ``vector_norms`` (V,) ``|v|^2``
    (float64); ``weights32`` (V, P) float32; ``intercepts`` (P,) float64. The squared
    distances are ``|x|^2 + |v|^2 - 2 x.v`` in float32, as
    :func:`hara.models.kernels.squared_distances` computes them.
    """
    samples = x.shape[0]
    x_norms = _squared_norms32(x)
    v_norms = vector_norms.astype(np.float32)
    scale = np.float32(-gamma)
    if samples < FEW_SAMPLES:
        kernel_t = np.dot(vectors, np.ascontiguousarray(x.T))  # (V, S): along the stored rows of v
        _rbf_in_place(kernel_t, x_norms, v_norms, scale, True)
        decisions = np.dot(kernel_t.T, weights32)
    else:
        kernel_values = np.dot(x, vectors.T)  # (S, V)
        _rbf_in_place(kernel_values, x_norms, v_norms, scale, False)
        decisions = np.dot(kernel_values, weights32)
    out = np.empty((samples, weights32.shape[1]))
    for sample in range(samples):
        for column in range(weights32.shape[1]):
            out[sample, column] = np.float64(decisions[sample, column]) + intercepts[column]
    return out


@kernel
def ovr_scores(decisions, first, second, classes):  # type: ignore[no-untyped-def]
    """One-vs-one decisions (S, P) as one-vs-rest scores (S, K): votes plus a confidence in (-1/3, 1/3)."""
    samples = decisions.shape[0]
    votes = np.zeros((samples, classes))
    confidence = np.zeros((samples, classes))
    for sample in range(samples):
        for pair in range(first.size):
            value = decisions[sample, pair]
            if value >= 0:  # libsvm: a value >= 0 votes for the pair's first class
                votes[sample, first[pair]] += 1.0
            else:
                votes[sample, second[pair]] += 1.0
            confidence[sample, first[pair]] += value
            confidence[sample, second[pair]] -= value
    out = np.empty((samples, classes))
    for sample in range(samples):
        for k in range(classes):
            spread = confidence[sample, k]
            out[sample, k] = votes[sample, k] + spread / (3.0 * (abs(spread) + 1.0))
    return out


@kernel
def platt_probabilities(scores, a, b):  # type: ignore[no-untyped-def]
    """Per-class sigmoids ``1 / (1 + exp(a f + b))`` normalized per row, shape (S, K) (uniform where all are 0)."""
    samples, classes = scores.shape
    out = np.empty((samples, classes))
    for sample in range(samples):
        total = 0.0
        for k in range(classes):
            value = 1.0 / (1.0 + math.exp(scores[sample, k] * a[k] + b[k]))
            out[sample, k] = value
            total += value
        for k in range(classes):
            out[sample, k] = out[sample, k] / total if total != 0 else 1.0 / classes
    return out
