"""HMM smoothing: Viterbi against brute force, transitions, the effect on flicker, and the online filter."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hara.errors import HaraInputError
from hara.evaluation.metrics import segment_metrics
from hara.smoothing import HmmSmoother, log_emissions, transition_counts, viterbi


def test_viterbi_finds_the_best_path_of_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(10):
        steps, labels = 5, 3
        emission = np.log(rng.dirichlet(np.ones(labels), steps))
        transition = np.log(rng.dirichlet(np.ones(labels), labels))
        initial = np.log(rng.dirichlet(np.ones(labels)))

        def score(path, emission=emission, transition=transition, initial=initial):
            return initial[path[0]] + emission[0, path[0]] + sum(
                transition[a, b] + emission[t + 1, b] for t, (a, b) in enumerate(zip(path[:-1], path[1:], strict=True)))

        best = max(itertools.product(range(labels), repeat=steps), key=score)
        assert tuple(viterbi(emission, transition, initial)) == best


def test_transition_counts_within_runs_only():
    counts = transition_counts([np.array([0, 0, 1]), np.array([2, 2])], 3)
    np.testing.assert_array_equal(counts, [[1, 1, 0], [0, 0, 0], [0, 0, 1]])


def test_log_emissions_of_both_score_kinds():
    probabilities = np.array([[0.7, 0.2, 0.1]])
    np.testing.assert_allclose(log_emissions(probabilities, score_kind="probability"), np.log(probabilities))
    decision = np.array([[7.3, 5.1, 2.0]])
    out = log_emissions(decision, score_kind="decision")
    np.testing.assert_allclose(np.exp(out).sum(), 1.0)
    assert np.argmax(out) == 0
    with pytest.raises(HaraInputError, match="Unknown score kind 'votes'"):
        log_emissions(decision, score_kind="votes")
    with pytest.raises(HaraInputError, match="temperature must be positive"):
        log_emissions(decision, score_kind="decision", temperature=0)


def test_smoothing_removes_flicker_and_keeps_long_segments():
    rng = np.random.default_rng(1)
    true = np.repeat([0, 1, 2, 1, 0], 40)
    training = [np.repeat(rng.integers(0, 3, 30), 30) for _ in range(5)]
    smoother = HmmSmoother.from_runs(training, 3)
    scores = np.full((true.size, 3), 0.1)
    scores[np.arange(true.size), true] = 0.8
    flicker = rng.random(true.size) < 0.15  # a wrong label now and then
    wrong = (true + 1) % 3
    scores[flicker] = 0.1
    scores[flicker, wrong[flicker]] = 0.8
    raw = np.argmax(scores, axis=1)
    smoothed = smoother.smooth(scores, score_kind="probability")
    assert np.mean(smoothed == true) > np.mean(raw == true)
    assert segment_metrics([true], [smoothed], background_id=0).edit > segment_metrics([true], [raw], background_id=0).edit
    runs = [np.arange(0, 100), np.arange(100, 200)]
    np.testing.assert_array_equal(smoother.smooth_runs(scores, runs, score_kind="probability")[:100],
                                  smoother.smooth(scores[:100], score_kind="probability"))


def test_smoother_needs_runs():
    with pytest.raises(HaraInputError, match="needs training labels"):
        HmmSmoother.from_runs([], 3)


# ---- the online smoother: the forward filter of the same HMM ----


def _reference_forward(emission, transition, initial):
    """The textbook forward algorithm in probabilities, normalized at each step (a slow, plain reference)."""
    e, a, pi = np.exp(emission), np.exp(transition), np.exp(initial)
    out = np.zeros_like(e)
    alpha = pi * e[0]
    out[0] = alpha / alpha.sum()
    for t in range(1, e.shape[0]):
        alpha = (out[t - 1] @ a) * e[t]
        out[t] = alpha / alpha.sum()
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(1, 60), labels=st.integers(2, 9),
       kind=st.sampled_from(["probability", "decision"]))
def test_online_posteriors_are_the_offline_forward_pass(seed, steps, labels, kind):
    rng = np.random.default_rng(seed)
    runs = [rng.integers(0, labels, rng.integers(2, 40)) for _ in range(3)]
    hmm = HmmSmoother.from_runs(runs, labels, temperature=float(rng.uniform(0.5, 2.0)))
    scores = rng.dirichlet(np.ones(labels), steps) if kind == "probability" else rng.normal(0, 3, (steps, labels))
    offline = hmm.filter(scores, score_kind=kind)
    online = hmm.online(score_kind=kind)
    stepped = np.array([online.step(row) for row in scores])
    np.testing.assert_array_equal(stepped, offline)  # the same arithmetic, step for step
    np.testing.assert_allclose(online.posterior, offline[-1])
    emission = log_emissions(scores, score_kind=kind, temperature=hmm.temperature)
    np.testing.assert_allclose(offline, _reference_forward(emission, hmm.log_transition, hmm.log_initial),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(offline.sum(axis=1), 1.0)
    online.reset()
    np.testing.assert_array_equal(online.update(scores), offline)


def test_the_online_smoother_holds_a_label_through_a_blip_and_refuses_bad_rows():
    hmm = HmmSmoother.from_runs([np.repeat([0, 1], 200)], 2)
    scores = np.tile([0.8, 0.2], (20, 1))
    scores[10] = [0.3, 0.7]  # one frame looks like label 1
    online = hmm.online(score_kind="probability")
    labels = np.argmax(online.update(scores), axis=1)
    assert labels.tolist() == [0] * 20
    with pytest.raises(HaraInputError, match="The smoother needs 2 scores per sample. Got shape \\(3,\\) instead"):
        online.step([0.1, 0.2, 0.7])
    with pytest.raises(HaraInputError, match="Unknown score kind 'logits'"):
        hmm.online(score_kind="logits")


def test_counts_of_the_wrong_shape_are_refused():
    with pytest.raises(HaraInputError, match=r"Label transition counts must be \(L, L\) and start counts \(L,\)"):
        HmmSmoother.from_counts(np.ones((3, 2)), np.ones(3))
    with pytest.raises(HaraInputError, match="non-negative"):
        HmmSmoother.from_counts(-np.ones((2, 2)), np.ones(2))
