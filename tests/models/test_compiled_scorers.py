"""The compiled scoring kernels (:mod:`hara.models.compiled`) against their NumPy references.

The tree walk and the one-vs-rest shaping match bit for bit; the Platt sigmoids and the
forward filter to a few units in the last place (libm's exp and log against NumPy's, sums
in another order); the SVM's kernel expansion to float32 rounding (see :func:`float32_bound`).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba.core.errors import TypingError
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

import hara.jit
import hara.smoothing
from hara.models import compiled, create
from hara.models.kernels import KernelExpansion, ovo_pair_weights, ovr_shape, reference_ovr_shape
from hara.models.svm import calibrated_probabilities, reference_calibrated_probabilities
from hara.models.trees import TreeWalk, _tree_arrays
from hara.smoothing import HmmSmoother, OnlineSmoother, forward_step, log_emissions, reference_forward_step

PROPERTY = settings(max_examples=30, deadline=None, derandomize=True)
NODE_ARRAYS = ("feature", "threshold", "missing_left", "left", "right", "is_leaf", "value")
EPS32 = float(np.finfo(np.float32).eps)


def _walk(estimator: HistGradientBoostingClassifier) -> TreeWalk:
    arrays = _tree_arrays(estimator)
    return TreeWalk({k: arrays[k] for k in NODE_ARRAYS}, arrays["roots"], arrays["tree_class"], arrays["baseline"])


def _fitted_trees(classes: int, seed: int) -> tuple[TreeWalk, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(400, 7))
    y = np.digitize(x[:, 0] + np.where(np.isnan(x[:, 1]), 1.0, x[:, 1]), np.linspace(-1, 1, classes - 1))
    x[rng.random(x.shape) < 0.15] = np.nan  # splits learn where missing values go
    with threadpool_limits(1, user_api="openmp"):
        estimator = HistGradientBoostingClassifier(max_iter=12, max_leaf_nodes=9, early_stopping=False,
                                                   random_state=seed).fit(x, y)
    return _walk(estimator), x


TREES = {classes: _fitted_trees(classes, seed=classes) for classes in (2, 5)}


def _walk_in_python(walk: TreeWalk, x: np.ndarray) -> np.ndarray:
    """Each tree walked node by node, leaf values added per class in tree order (a slow, plain reference)."""
    out = np.zeros((x.shape[0], walk.baseline.size))
    for sample, row in enumerate(x):
        for root, column in zip(walk.roots, walk.tree_class, strict=True):
            node = root
            while not walk.is_leaf[node]:
                value = row[walk.feature[node]]
                left = value <= walk.threshold[node] or (np.isnan(value) and walk.missing_left[node])
                node = walk.children[2 * node + (0 if left else 1)]
            out[sample, column] += walk.leaf_value[node]
    return out + walk.baseline


def _assert_same_sums(fast: np.ndarray, slow: np.ndarray, walk: TreeWalk) -> None:
    """The reference's one-hot product sums a class's leaf values in BLAS's order (blocked, and not
    the same for 1 row as for 8), the kernel in tree order: they agree to the rounding of T terms,
    below 1e-12 of the summed magnitudes."""
    magnitude = np.abs(walk.leaf_value).max() * walk.roots.size + np.abs(walk.baseline).max()
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12 * magnitude)


@PROPERTY
@given(classes=st.sampled_from(sorted(TREES)), seed=st.integers(0, 2**32 - 1), rows=st.integers(0, 70),
       missing=st.floats(0.0, 1.0))
def test_the_compiled_tree_walk_is_the_plain_walk_bit_for_bit(classes, seed, rows, missing):
    walk, training = TREES[classes]
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(rows, training.shape[1])) * 1.5
    # Values exactly at thresholds (<= goes left), NaN (missing_left decides) and infinities.
    thresholds = walk.threshold[np.isfinite(walk.threshold)]
    at_threshold = rng.random(x.shape) < 0.3
    x[at_threshold] = rng.choice(thresholds, size=int(at_threshold.sum()))
    x[rng.random(x.shape) < missing] = np.nan
    x[rng.random(x.shape) < 0.02] = np.inf
    fast = walk._compiled_call(x)
    np.testing.assert_array_equal(fast, _walk_in_python(walk, x))
    np.testing.assert_array_equal(walk._leaves(x), _leaves_in_python(walk, x))  # the reference's walk itself
    _assert_same_sums(fast, walk._reference_call(x), walk)
    np.testing.assert_array_equal(walk(x.astype(np.float32)), walk._compiled_call(x.astype(np.float32)))


def _leaves_in_python(walk: TreeWalk, x: np.ndarray) -> np.ndarray:
    leaves = np.empty((x.shape[0], walk.roots.size), dtype=np.intp)
    for sample, row in enumerate(x):
        for tree, root in enumerate(walk.roots):
            node = root
            while not walk.is_leaf[node]:
                value = row[walk.feature[node]]
                left = value <= walk.threshold[node] or (np.isnan(value) and walk.missing_left[node])
                node = walk.children[2 * node + (0 if left else 1)]
            leaves[sample, tree] = node
    return leaves


def test_the_tree_walk_with_many_trees_is_the_reference_to_1e_12():
    # 60 iterations of 6 classes: the one-hot product over 360 trees runs in BLAS blocks.
    rng = np.random.default_rng(3)
    x = rng.normal(size=(500, 12)).astype(np.float32)
    y = np.argmax(x[:, :6] + rng.normal(size=(500, 6)), axis=1)
    with threadpool_limits(1, user_api="openmp"):
        estimator = HistGradientBoostingClassifier(max_iter=60, max_leaf_nodes=15, early_stopping=False).fit(x, y)
    walk = _walk(estimator)
    assert walk.roots.size == 360
    for rows in (1, 8, 40, 500):
        values = x[:rows].astype(np.float64)
        _assert_same_sums(walk._compiled_call(values), walk._reference_call(values), walk)
    np.testing.assert_array_equal(walk._compiled_call(x[:8].astype(np.float64)), _walk_in_python(walk, x[:8]))
    np.testing.assert_allclose(walk(x), estimator._raw_predict(x), rtol=1e-12, atol=1e-12)


def float32_bound(x: np.ndarray, expansion: KernelExpansion) -> np.ndarray:
    """How far two float32 evaluations of the expansion may differ, per decision value, shape (S, P).

    ``4 eps32 sum_j |w_j| k_j (1 + gamma (|x|^2 + |v_j|^2))`` with the exact kernel values
    ``k_j``: a squared distance ``|x|^2 + |v|^2 - 2 x.v`` in float32 is off by about
    ``eps32 (|x|^2 + |v|^2)`` (the terms cancel), which ``exp(-gamma d)`` turns into a
    relative error of ``gamma`` times that in ``k_j`` (plus ``exp``'s own ulp), weighted by
    ``|w_j|`` in the sum, whose float32 rounding stays below ``eps32 sum |w_j| k_j``. On the
    simulated sessions each evaluation lies within 1.7 of these units of the exact value, and
    the two within 1.0 of each other (3e-5 absolute); 4 allows for two BLAS builds' orders.
    """
    x64 = x.astype(np.float64)
    v64 = expansion.vectors.astype(np.float64)
    x_norms, v_norms = (x64**2).sum(axis=1), (v64**2).sum(axis=1)
    distances = np.maximum(x_norms[:, None] + v_norms[None, :] - 2 * x64 @ v64.T, 0.0)
    kernel = np.exp(-expansion.gamma * distances)
    per_vector = kernel * (1.0 + expansion.gamma * (x_norms[:, None] + v_norms[None, :]))
    return 4 * EPS32 * (per_vector @ np.abs(expansion.weights)) + 1e-12


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), rows=st.sampled_from([1, 8, 40, 63, 64, 150]),
       vectors=st.integers(1, 400), features=st.sampled_from([3, 20, 684]), pairs=st.integers(1, 28),
       spread=st.floats(0.2, 3.0))
def test_the_compiled_kernel_expansion_is_the_reference_to_float32_rounding(seed, rows, vectors, features, pairs,
                                                                              spread):
    rng = np.random.default_rng(seed)
    gamma = 1.0 / features
    expansion = KernelExpansion(rng.normal(size=(vectors, features)) * spread, rng.normal(size=(vectors, pairs)),
                                rng.normal(size=pairs), gamma)
    x = (rng.normal(size=(rows, features)) * spread).astype(np.float32)
    x[: rows // 4] = expansion.vectors[rng.integers(0, vectors, rows // 4)]  # distance 0: the clamp at 0
    bound = float32_bound(x, expansion)
    for block in (1024, 37):  # the samples' blocks cut across the few-samples orientation
        fast, slow = expansion._compiled_call(x, block), expansion._reference_call(x, block)
        assert np.all(np.abs(fast - slow) <= bound), np.max(np.abs(fast - slow) / bound)
    np.testing.assert_array_equal(expansion(x), expansion._compiled_call(x, 1024))


@pytest.fixture(scope="module")
def svm_models(sim_split):
    train = sim_split.train
    return {name: create(name, **({"calibration_folds": 2} if name == "svm_proba" else {})).fit(train)
            for name in ("svm", "svm_nogaze", "svm_ovr", "svm_proba")}


@pytest.mark.parametrize("name", ["svm", "svm_nogaze", "svm_ovr", "svm_proba"])
def test_svm_variants_rank_the_classes_as_the_reference_does(name, svm_models, sim_split, monkeypatch):
    model = svm_models[name]
    inputs = sim_split.validation.inputs(model.input_kind.name)
    expansion = getattr(model._engine, "expansion", model._engine)  # svm_ovr's engine is the expansion
    x = inputs.as_float32().values
    bound = float32_bound(x, expansion)
    error = np.abs(expansion._compiled_call(x, 1024) - expansion._reference_call(x))
    assert np.all(error <= bound), np.max(error / bound)
    assert np.max(error) < 2e-4  # what the live-window test allows between batch sizes, for the same reason
    fast = model.scores(inputs)
    monkeypatch.setenv(hara.jit.ENVIRONMENT_VARIABLE, "0")
    slow = model.scores(inputs)
    # The shaping adds at most the sum of the pairs' errors; the sigmoids' slope is below 1/4 |a|.
    np.testing.assert_allclose(fast, slow, rtol=0, atol=2e-4)
    ranked = np.sort(slow, axis=1)
    clear = ranked[:, -1] - ranked[:, -2] > 4e-4  # closer ones are ties at float32 rounding: either may win
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(np.argmax(fast[clear], axis=1), np.argmax(slow[clear], axis=1))


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(0, 40), classes=st.integers(2, 9),
       coarse=st.booleans())
def test_ovr_shaping_is_the_reference_bit_for_bit_with_ties(seed, rows, classes, coarse):
    rng = np.random.default_rng(seed)
    first, second = np.triu_indices(classes, k=1)
    if coarse:  # zeros (a tie in a pair votes for its first class) and equal votes and confidences
        decisions = rng.choice([-1.0, -0.5, 0.0, 0.5, 1.0], size=(rows, first.size))
    else:
        decisions = rng.normal(size=(rows, first.size)) * 10.0 ** rng.uniform(-3, 3)
    out = ovr_shape(decisions, first, second, classes)
    np.testing.assert_array_equal(out, reference_ovr_shape(decisions, first, second, classes))
    if rows:
        np.testing.assert_array_equal(np.floor(out + 0.5).sum(axis=1), first.size)  # every pair casts one vote


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(0, 40), classes=st.integers(2, 9),
       scale=st.floats(0.1, 1000.0))
def test_platt_probabilities_are_the_reference_to_the_last_digits(seed, rows, classes, scale):
    rng = np.random.default_rng(seed)
    scores = rng.normal(size=(rows, classes)) * scale
    a, b = rng.normal(size=classes) * 3, rng.normal(size=classes)
    fast, slow = calibrated_probabilities(scores, a, b), reference_calibrated_probabilities(scores, a, b)
    np.testing.assert_allclose(fast, slow, rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(fast.sum(axis=1), 1.0)


def test_platt_probabilities_are_uniform_where_every_sigmoid_is_zero():
    scores = np.array([[800.0, 900.0, 1000.0], [0.0, 0.0, 0.0]])
    a, b = np.ones(3), np.zeros(3)
    fast = calibrated_probabilities(scores, a, b)
    np.testing.assert_array_equal(fast[0], np.full(3, 1 / 3))
    np.testing.assert_array_equal(fast, reference_calibrated_probabilities(scores, a, b))


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), steps=st.integers(1, 60), labels=st.integers(2, 9),
       kind=st.sampled_from(["probability", "decision"]))
def test_the_online_smoother_follows_the_reference_steps_within_1e_12(seed, steps, labels, kind):
    rng = np.random.default_rng(seed)
    runs = [rng.integers(0, labels, rng.integers(2, 40)) for _ in range(3)]
    hmm = HmmSmoother.from_runs(runs, labels, temperature=float(rng.uniform(0.5, 2.0)))
    scores = rng.dirichlet(np.ones(labels) * 0.3, steps) if kind == "probability" else rng.normal(0, 5, (steps, labels))
    online = OnlineSmoother(hmm, score_kind=kind)
    log_posterior = None
    for row in scores:
        posterior = online.step(row)
        emission = log_emissions(row[None], score_kind=kind, temperature=hmm.temperature)[0]
        log_posterior = reference_forward_step(log_posterior, emission, hmm.log_transition, hmm.log_initial)
        np.testing.assert_allclose(posterior, np.exp(log_posterior), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(online._log_posterior, log_posterior, rtol=1e-12, atol=1e-12)


def test_the_forward_step_forgets_when_nothing_is_possible():
    transition, initial = np.log(np.full((3, 3), 1 / 3)), np.log(np.full(3, 1 / 3))
    impossible = np.full(3, -np.inf)
    for past in (None, np.log([0.2, 0.3, 0.5])):
        fast = forward_step(past, impossible, transition, initial)
        np.testing.assert_array_equal(fast, reference_forward_step(past, impossible, transition, initial))
        np.testing.assert_allclose(fast, np.log(np.full(3, 1 / 3)))


# ---- the switch: HARA_COMPILED=0, and a kernel that does not compile ----


def _cases():
    """Per kernel: its name, and a call whose result the reference gives when the kernel is off."""
    rng = np.random.default_rng(7)
    walk, _ = TREES[5]
    x = rng.normal(size=(9, 7))
    x[0, :3] = np.nan
    vectors, coef = rng.normal(size=(30, 684)), rng.normal(size=(3, 30))
    weights, first, second = ovo_pair_weights(coef, [10, 12, 8, 0])
    expansion = KernelExpansion(vectors, weights, rng.normal(size=first.size), 1 / 684)
    rows = rng.normal(size=(8, 684)).astype(np.float32)
    decisions = rng.normal(size=(8, first.size))
    scores, a, b = rng.normal(size=(8, 4)), rng.normal(size=4), rng.normal(size=4)
    transition, initial = np.log(rng.dirichlet(np.ones(4), 4)), np.log(rng.dirichlet(np.ones(4)))
    past, emission = np.log(rng.dirichlet(np.ones(4))), np.log(rng.dirichlet(np.ones(4)))
    return [
        ("tree_raw_scores", lambda: walk(x), lambda: walk._reference_call(x)),
        ("rbf_decisions", lambda: expansion(rows), lambda: expansion._reference_call(rows)),
        ("ovr_scores", lambda: ovr_shape(decisions, first, second, 4),
         lambda: reference_ovr_shape(decisions, first, second, 4)),
        ("platt_probabilities", lambda: calibrated_probabilities(scores, a, b),
         lambda: reference_calibrated_probabilities(scores, a, b)),
        ("forward_step_kernel", lambda: forward_step(past, emission, transition, initial),
         lambda: reference_forward_step(past, emission, transition, initial)),
    ]


CASES = _cases()


def _home(name: str) -> object:
    """The module a kernel lives in (the forward step in smoothing, below the models)."""
    return hara.smoothing if name == "forward_step_kernel" else compiled


@pytest.mark.parametrize(("name", "call", "reference"), CASES, ids=[case[0] for case in CASES])
def test_hara_compiled_0_runs_the_reference(name, call, reference, monkeypatch):
    def refuse(*args: object) -> None:
        raise AssertionError(f"the kernel {name} ran although HARA_COMPILED=0")

    monkeypatch.setenv(hara.jit.ENVIRONMENT_VARIABLE, "0")
    monkeypatch.setattr(_home(name), name, refuse)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the switch is no failure: nothing to warn about
        np.testing.assert_array_equal(call(), reference())


@pytest.mark.parametrize(("name", "call", "reference"), CASES, ids=[case[0] for case in CASES])
def test_a_kernel_that_does_not_compile_falls_back_to_the_reference_warned_once(name, call, reference, monkeypatch):
    calls = []

    def fail(*args: object) -> None:
        calls.append(args)
        raise TypingError("Cannot determine Numba type of <class 'object'>")

    monkeypatch.setenv(hara.jit.ENVIRONMENT_VARIABLE, "1")
    monkeypatch.setattr(hara.jit, "_failed", {})  # restored after the test: no failure leaks into others
    monkeypatch.setattr(_home(name), name, fail)
    with pytest.warns(hara.jit.CompileWarning, match=f"the compiled kernel '{name}' does not compile on this machine") \
            as caught:
        first = call()
    assert "Cannot determine Numba type" in str(caught[0].message)  # the cause is named
    np.testing.assert_array_equal(first, reference())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(call(), reference())  # warned once; the kernel is not tried again
    assert len(calls) == 1
    assert name in hara.jit.failed_kernels()


def test_every_kernel_releases_the_gil_and_is_cached():
    kernels = [getattr(_home(name), name) for name in ("tree_raw_scores", "rbf_decisions", "ovr_scores",
                                                       "platt_probabilities", "forward_step_kernel")]
    for dispatcher in kernels:
        assert dispatcher.targetoptions["nogil"] is True
        assert dispatcher.targetoptions["fastmath"] is False
        assert dispatcher._cache.__class__.__name__ == "FunctionCache"
