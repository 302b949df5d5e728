"""The SVM family against scikit-learn's own predictions, and their model files."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.calibration import CalibratedClassifierCV
from sklearn.multiclass import OneVsRestClassifier
from sklearn.svm import SVC
from sklearn.svm._base import _ovr_decision_function

from hara.errors import HaraInputError
from hara.models import create, load_model, read_model_file, write_model_file
from hara.models.kernels import KernelExpansion, ovo_pair_weights, ovr_shape, rbf_kernel, squared_distances

GAMMA = 2.0**-8


@pytest.fixture(scope="module")
def svm_data(sim_split):
    train, validation = sim_split.train, sim_split.validation
    return train, validation, train.inputs("svm684").values, train.label_ids, validation.inputs("svm684").values


def test_squared_distances_and_kernel_match_brute_force():
    rng = np.random.default_rng(0)
    x, v = rng.normal(size=(7, 20)) * 3, rng.normal(size=(5, 20)) * 3
    brute = ((x[:, None, :] - v[None, :, :]) ** 2).sum(axis=2)
    np.testing.assert_allclose(squared_distances(x, v), brute, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(rbf_kernel(x, v, 0.05), np.exp(-0.05 * brute), rtol=1e-5)
    assert np.all(squared_distances(x, x) >= 0)


def test_ovr_shape_matches_scikit_learn():
    rng = np.random.default_rng(1)
    classes = 5
    decisions = rng.normal(size=(50, classes * (classes - 1) // 2))
    decisions[0, 0] = 0.0  # a tie votes for the first class of the pair
    first, second = np.triu_indices(classes, k=1)
    np.testing.assert_allclose(ovr_shape(decisions, first, second, classes),
                               _ovr_decision_function(decisions < 0, -decisions, classes))


def test_svm_scores_are_scikit_learns_decision_function(svm_data):
    train, validation, x, y, x_val = svm_data
    model = create("svm").fit(train)
    reference = SVC(C=8.0, gamma=GAMMA, class_weight="balanced").fit(x, y)
    np.testing.assert_allclose(model.scores(validation)[:, model.classes_], reference.decision_function(x_val),
                               atol=1e-3)
    # Arg-max of the scores; differs from libsvm's vote only where votes tie.
    assert np.mean(model.classes_[np.argmax(reference.decision_function(x_val), 1)]
                   == model.predict(validation)) == 1.0
    assert np.mean(reference.predict(x_val) == model.predict(validation)) > 0.97
    assert model.support_count_ == reference.support_vectors_.shape[0]


def test_kernel_expansion_of_one_vs_one_coefficients(svm_data):
    _, _, x, y, x_val = svm_data
    reference = SVC(C=2.0, gamma=GAMMA, decision_function_shape="ovo").fit(x, y)
    weights, _, _ = ovo_pair_weights(reference._dual_coef_, reference._n_support)
    expansion = KernelExpansion(reference.support_vectors_, weights, reference._intercept_, GAMMA)
    np.testing.assert_allclose(expansion(x_val, block=37), reference.decision_function(x_val), atol=1e-3)


def test_svm_ovr_scores_are_the_binary_decision_values(svm_data):
    train, validation, x, y, x_val = svm_data
    model = create("svm_ovr").fit(train)
    reference = OneVsRestClassifier(SVC(C=8.0, gamma=GAMMA, class_weight="balanced")).fit(x, y)
    np.testing.assert_allclose(model.scores(validation)[:, model.classes_], reference.decision_function(x_val),
                               atol=1e-3)


def test_svm_proba_is_calibrated_classifier_cv(svm_data):
    train, validation, x, y, x_val = svm_data
    model = create("svm_proba", calibration_folds=3).fit(train)
    reference = CalibratedClassifierCV(SVC(C=8.0, gamma=GAMMA, class_weight="balanced"), method="sigmoid",
                                       ensemble=False, cv=3).fit(x, y)
    scores = model.scores(validation)
    np.testing.assert_allclose(scores[:, model.classes_], reference.predict_proba(x_val), atol=1e-4)
    np.testing.assert_allclose(scores.sum(axis=1), 1.0)
    assert model.score_kind == "probability"


def test_svm_nogaze_reads_the_432_vector(svm_data):
    train, validation, *_ = svm_data
    model = create("svm_nogaze").fit(train)
    assert model.input_spec_.schema is not None and len(model.input_spec_.schema) == 432
    reference = SVC(C=8.0, gamma=GAMMA, class_weight="balanced").fit(train.inputs("svm432").values, train.label_ids)
    np.testing.assert_allclose(model.scores(validation)[:, model.classes_],
                               reference.decision_function(validation.inputs("svm432").values), atol=1e-3)
    with pytest.raises(HaraInputError, match="reads 'svm432' inputs; these are 'svm684'"):
        model.scores(validation.inputs("svm684"))


@pytest.mark.parametrize("name", ["svm", "svm_ovr", "svm_proba", "svm_nogaze"])
def test_model_files_give_identical_scores(name, svm_data, tmp_path):
    train, validation, *_ = svm_data
    params = {"calibration_folds": 2} if name == "svm_proba" else {}
    model = create(name, C=4.0, **params).fit(train)
    path = tmp_path / f"{name}.hara-model"
    model.save(path)
    back = load_model(path)
    assert type(back) is type(model) and back.C == 4.0
    np.testing.assert_array_equal(back.scores(validation), model.scores(validation))


def test_inconsistent_svm_arrays_are_refused(svm_data, tmp_path):
    train, *_ = svm_data
    path = tmp_path / "svm.hara-model"
    create("svm").fit(train).save(path)
    contents = read_model_file(path)
    for change, message in [
        (lambda a: a.update(support_vectors=a["support_vectors"][:, :100]), "support vectors have 100 features"),
        (lambda a: a.update(n_support=a["n_support"] + 1), "do not fit the support counts"),
        (lambda a: a.update(dual_coef=a["dual_coef"][:2]), "coefficients .* do not fit"),
        (lambda a: a.pop("intercept"), "lacks the array 'intercept'"),
        (lambda a: a.update(intercept=np.full_like(a["intercept"], np.nan)), "NaN or infinite"),
    ]:
        arrays = dict(contents.arrays)
        change(arrays)
        broken = tmp_path / "broken.hara-model"
        write_model_file(broken, type(contents)(config=contents.config, arrays=arrays), force=True)
        with pytest.raises(HaraInputError, match=f"^{broken}: .*{message}"):
            load_model(broken)


def test_svm_parameters_are_validated(svm_data):
    train, *_ = svm_data
    with pytest.raises(HaraInputError, match="C must be a positive number. Got -1"):
        create("svm", C=-1).fit(train)
    with pytest.raises(HaraInputError, match="class_weight must be 'balanced' or None"):
        create("svm", class_weight="even").fit(train)
    with pytest.raises(HaraInputError, match="Unknown SVM solver 'thunder'"):
        create("svm", solver="thunder").fit(train)
    with pytest.raises(HaraInputError, match="calibration_folds must be a whole number >= 2"):
        create("svm_proba", calibration_folds=1).fit(train)


def test_the_kernel_product_gives_the_same_decisions_for_few_and_many_samples():
    import hara.models.kernels as kernels

    rng = np.random.default_rng(4)
    expansion = kernels.KernelExpansion(rng.normal(size=(300, 20)), rng.normal(size=(300, 3)), rng.normal(size=3), 0.05)
    x = rng.normal(size=(100, 20)).astype(np.float32)
    few = np.concatenate([expansion(x[i:i + 8]) for i in range(0, 100, 8)])  # below kernels._FEW_SAMPLES
    many = expansion(x)
    assert 8 < kernels._FEW_SAMPLES < 100
    np.testing.assert_allclose(few, many, rtol=1e-5, atol=1e-5)
    exact = np.exp(-0.05 * ((x[:, None, :].astype(np.float64) - expansion.vectors[None]) ** 2).sum(-1))
    np.testing.assert_allclose(many, exact @ expansion.weights + expansion.intercepts, rtol=1e-4, atol=1e-4)
