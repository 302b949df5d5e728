"""Reduced-set SVMs (issue 24, point 3): fewer centres, the exact model's decisions, the same model file."""

from __future__ import annotations

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.features import SvmFeatures
from hara.models import create, load_model
from hara.models.kernels import KernelExpansion, ovo_pair_weights, rbf_kernel
from hara.models.reduced_svm import (
    _fit_weights,
    _normal_equations,
    check_reducible,
    pair_weights_as_dual_coef,
    reduce_svm,
    reduced_model,
    share_out,
)

GAMMA = 2.0**-8


@pytest.fixture(scope="module")
def svm_model(sim_split):
    return create("svm").fit(sim_split.train)


@pytest.fixture(scope="module")
def half(svm_model, sim_split):
    return reduce_svm(svm_model, sim_split.train, sim_split.validation, vectors=svm_model.support_count_ // 2,
                      timing_repeats=3)


@pytest.fixture(scope="module")
def small_data(sim_split):
    rng = np.random.default_rng(0)
    train = sim_split.train.subset(np.sort(rng.choice(len(sim_split.train), 500, replace=False)))
    return train, sim_split.validation


def test_share_out_is_proportional_capped_and_complete():
    counts = np.array([100, 0, 10, 1, 50])
    shares = share_out(counts, 40)
    assert shares.sum() == 40 and shares[1] == 0 and np.all(shares[[0, 2, 3, 4]] >= 1)
    assert np.all(shares <= counts)
    # One each, then 36 in proportion to the rooms 99, 9, 0, 49 (22.7, 2.06, 0, 11.2), largest remainder first.
    np.testing.assert_array_equal(shares, [24, 0, 3, 1, 12])
    np.testing.assert_array_equal(share_out(counts, 2), [1, 0, 0, 0, 1])  # too few: the largest groups
    np.testing.assert_array_equal(share_out(counts, 4), [1, 0, 1, 1, 1])
    np.testing.assert_array_equal(share_out(counts, 160), [99, 0, 10, 1, 50])


def test_pair_weights_as_dual_coef_inverts_ovo_pair_weights():
    rng = np.random.default_rng(1)
    counts = np.array([3, 1, 4, 2])
    coef = rng.normal(size=(counts.size - 1, counts.sum()))
    weights, _, _ = ovo_pair_weights(coef, counts)
    groups = np.repeat(np.arange(counts.size), counts)
    np.testing.assert_array_equal(pair_weights_as_dual_coef(weights, groups, counts.size), coef)


def test_blocked_normal_equations_give_the_direct_ridge_solution():
    rng = np.random.default_rng(2)
    values = (rng.normal(size=(53, 12)) * 4).astype(np.float32)
    exact = KernelExpansion(values[:20], rng.normal(size=(20, 3)), rng.normal(size=3), GAMMA)
    centres, ridge = values[20:26], 1e-3
    normal = _normal_equations(values, centres, exact, GAMMA, block=7)
    weights, intercepts = _fit_weights(normal, np.zeros(6, dtype=np.int64), None, ridge)
    # The slow reference: the whole kernel matrix, centred, and the ridge solution written out.
    kernel = rbf_kernel(values, centres, GAMMA).astype(np.float64)
    targets = exact(values)
    centred_kernel, centred_targets = kernel - kernel.mean(axis=0), targets - targets.mean(axis=0)
    gram = centred_kernel.T @ centred_kernel
    reference = np.linalg.solve(gram + ridge * np.mean(np.diag(gram)) * np.eye(6), centred_kernel.T @ centred_targets)
    np.testing.assert_allclose(weights, reference, rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(intercepts, targets.mean(axis=0) - kernel.mean(axis=0) @ reference, atol=1e-4)


def test_half_the_vectors_keep_the_exact_models_labels(half, svm_model, sim_split):
    reduced = half.model
    assert type(reduced) is type(svm_model) and reduced.name == "svm"
    assert reduced.support_count_ == svm_model.support_count_ // 2 == half.reduced_vectors
    assert half.exact_vectors == svm_model.support_count_
    validation = sim_split.validation
    exact_labels, reduced_labels = svm_model.predict(validation), reduced.predict(validation)
    agreement = float(np.mean(exact_labels == reduced_labels))
    assert agreement == pytest.approx(half.label_agreement)
    assert agreement >= 0.85  # observed 0.894 on these 350 samples
    exact_scores, reduced_scores = svm_model.scores(validation), reduced.scores(validation)
    assert reduced_scores.shape == exact_scores.shape
    known = svm_model.classes_
    correlation = np.corrcoef(exact_scores[:, known].ravel(), reduced_scores[:, known].ravel())[0, 1]
    assert correlation == pytest.approx(half.score_correlation) and correlation >= 0.97  # observed 0.985
    assert half.f1_loss == pytest.approx(half.exact_macro_f1 - half.reduced_macro_f1)
    assert 0 < half.reduced_macro_f1 <= 1 and half.exact_batch_ms > 0 and half.reduced_batch_ms > 0
    assert half.fit_samples == len(sim_split.train) and half.held_out_samples == len(validation)
    assert reduced.training_["reduced"] == half.to_dict()
    text = "\n".join(half.lines())
    assert f"{half.exact_vectors:,} exact -> {half.reduced_vectors:,} reduced" in text
    assert "8-sample batch on one thread" in text and f"loss {half.f1_loss:+.4f}" in text


def test_the_reduced_model_round_trips_through_its_file(half, sim_split, tmp_path):
    path = tmp_path / "reduced.hara-model"
    half.model.save(path)
    loaded = load_model(path)
    assert loaded.name == "svm" and loaded.support_count_ == half.reduced_vectors
    np.testing.assert_array_equal(loaded.scores(sim_split.validation), half.model.scores(sim_split.validation))
    assert loaded.training_["reduced"]["reduced_vectors"] == half.reduced_vectors


@pytest.mark.parametrize(("name", "params", "agreement"), [
    ("svm_nogaze", {}, 0.85),   # observed 0.917 (500 training samples)
    ("svm_ovr", {}, 0.85),      # observed 0.911
    ("svm_proba", {"calibration_folds": 2}, 0.78),  # observed 0.840
])
def test_every_variant_reduces_to_its_own_type(name, params, agreement, small_data, tmp_path):
    train, validation = small_data
    exact = create(name, **params).fit(train)
    reduced = reduced_model(exact, train, vectors=exact.support_count_ // 2)
    assert type(reduced) is type(exact) and reduced.support_count_ == exact.support_count_ // 2
    scores = reduced.scores(validation)
    assert scores.shape == exact.scores(validation).shape
    if name == "svm_proba":
        assert reduced.score_kind == "probability"
        np.testing.assert_allclose(scores.sum(axis=1), 1.0)
        assert np.all((scores >= 0) & (scores <= 1))
    assert np.mean(reduced.predict(validation) == exact.predict(validation)) >= agreement
    path = tmp_path / f"{name}.hara-model"
    reduced.save(path)
    np.testing.assert_array_equal(load_model(path).scores(validation), scores)


def test_refusals(svm_model, sim_split):
    train, validation = sim_split.train, sim_split.validation
    count = svm_model.support_count_
    with pytest.raises(HaraInputError, match="The model 'hgb' is not an SVM; only svm, svm_nogaze"):
        check_reducible(create("hgb"), 10)
    with pytest.raises(HaraInputError, match="The model 'svm' is not fitted yet"):
        check_reducible(create("svm"), 10)
    for bad in (0, -3, count, count + 1, True, 2.5):
        with pytest.raises(HaraInputError, match=rf"from 1 to {count - 1} \(fewer than the model's {count} support"):
            reduced_model(svm_model, train, vectors=bad)  # type: ignore[arg-type]
    with pytest.raises(HaraInputError, match="The ridge penalty must be a positive number. Got 0"):
        reduced_model(svm_model, train, vectors=10, ridge=0)
    with pytest.raises(HaraInputError, match="Fitting 10 centres needs more fitting samples than centres; got 10"):
        reduced_model(svm_model, train, vectors=10, max_fit_samples=10)
    with pytest.raises(HaraInputError, match="has no samples to measure"):
        reduce_svm(svm_model, train, validation.subset(np.zeros(0, dtype=np.int64)), vectors=10)
    other = SvmFeatures.from_values(np.zeros((20, 432), dtype=np.float32), gaze=False)
    with pytest.raises(HaraInputError, match="The model 'svm'"):
        reduced_model(svm_model, other, vectors=10)
