"""``hgb``: the NumPy tree walk against scikit-learn's predictor, and refusal of broken trees."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import HistGradientBoostingClassifier as _Hgb
from threadpoolctl import threadpool_limits

from hara.data.datasets import Dataset, SessionInfo
from hara.errors import HaraInputError
from hara.features import SvmFeatures
from hara.labels import LabelVocabulary
from hara.models import create, load_model, read_model_file, write_model_file
from hara.models.trees import _tree_arrays, tree_raw_predictions

SMALL = {"max_iter": 8, "max_leaf_nodes": 8, "threads": 1}


class HistGradientBoostingClassifier(_Hgb):
    """The reference, on one OpenMP thread (quicker on a busy test machine)."""

    def fit(self, x, y):
        with threadpool_limits(1, user_api="openmp"):
            return super().fit(x, y)


def test_tree_walk_matches_scikit_learn_with_missing_values():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 6))
    y = (x[:, 0] + np.where(np.isnan(x[:, 1]), 1.0, x[:, 1]) > 0).astype(int) + (x[:, 2] > 1)
    x[rng.random(x.shape) < 0.1] = np.nan  # missing values go where each split learned
    estimator = HistGradientBoostingClassifier(max_iter=15, max_leaf_nodes=7, early_stopping=False).fit(x, y)
    arrays = _tree_arrays(estimator)
    nodes = {k: arrays[k] for k in ("feature", "threshold", "missing_left", "left", "right", "is_leaf", "value")}
    raw = tree_raw_predictions(x, nodes, arrays["roots"], arrays["tree_class"], arrays["baseline"])
    np.testing.assert_allclose(raw, estimator._raw_predict(x), atol=1e-10)


def test_binary_trees_match_scikit_learn():
    rng = np.random.default_rng(1)
    values = rng.normal(size=(300, 684)).astype(np.float32)
    labels = (values[:, 0] > 0).astype(np.int64)
    data = Dataset(vocabulary=LabelVocabulary(("rest", "work"), "rest"), sessions=(SessionInfo("s"),),
                   session_ids=np.zeros(300, dtype=np.int64), times_s=np.arange(300) / 10, label_ids=labels,
                   computed={"svm684": SvmFeatures.from_values(values)})
    model = create("hgb", **SMALL).fit(data)
    reference = HistGradientBoostingClassifier(max_iter=8, max_leaf_nodes=8, max_features=0.5, early_stopping=False,
                                               random_state=0).fit(values, labels)
    np.testing.assert_allclose(model.scores(data), reference.predict_proba(values), atol=1e-10)


def test_hgb_probabilities_and_file(sim_split, tmp_path):
    train, validation = sim_split.train, sim_split.validation
    model = create("hgb", **SMALL).fit(train)
    reference = HistGradientBoostingClassifier(max_iter=8, max_leaf_nodes=8, max_features=0.5, early_stopping=False,
                                               random_state=0).fit(train.inputs("svm684").values, train.label_ids)
    scores = model.scores(validation)
    np.testing.assert_allclose(scores[:, model.classes_], reference.predict_proba(validation.inputs("svm684").values),
                               atol=1e-10)
    assert model.n_trees_ == 8 * model.classes_.size
    path = tmp_path / "hgb.hara-model"
    model.save(path)
    np.testing.assert_array_equal(load_model(path).scores(validation), scores)


def test_broken_trees_are_refused(sim_split, tmp_path):
    path = tmp_path / "hgb.hara-model"
    create("hgb", **SMALL).fit(sim_split.train).save(path)
    contents = read_model_file(path)

    def backwards(a):
        left = a["left"].copy()
        inner = np.flatnonzero(~a["is_leaf"])
        left[inner[1]] = inner[0]  # a loop: the walk would never end
        a["left"] = left

    for change, message in [
        (backwards, "link outside their tree or backwards"),
        (lambda a: a.update(feature=np.where(a["is_leaf"], 0, 700)), "splits on a feature outside the model's 684"),
        (lambda a: a.update(tree_class=a["tree_class"] + 10), "do not fit the model's"),
        (lambda a: a.update(value=a["value"][:-1]), "node arrays differ in length"),
        (lambda a: a.update(roots=a["roots"] - 1), "root lies outside"),
    ]:
        arrays = dict(contents.arrays)
        change(arrays)
        broken = tmp_path / "broken.hara-model"
        write_model_file(broken, type(contents)(config=contents.config, arrays=arrays), force=True)
        with pytest.raises(HaraInputError, match=message):
            load_model(broken)


def test_hgb_parameters_are_validated(sim_split):
    with pytest.raises(HaraInputError, match="max_iter of 'hgb' must be a whole number >= 1"):
        create("hgb", max_iter=0).fit(sim_split.train)
    with pytest.raises(HaraInputError, match=r"learning_rate of 'hgb' must lie in \(0, 1\]"):
        create("hgb", learning_rate=2.0).fit(sim_split.train)
    with pytest.raises(HaraInputError, match="threads of 'hgb' must be a whole number >= 1 or None"):
        create("hgb", threads=0).fit(sim_split.train)
