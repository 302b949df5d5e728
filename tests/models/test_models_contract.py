"""The contract every registered model keeps (issue 19, item 7), in the manner of scikit-learn's estimator checks.

A new model is covered by its entry in SMALL (the test below fails for a registered model without one):
fit, scores of the right shape and kind, save, load, the same scores after loading, refusal of
inputs of another kind, refusal of a damaged file.
"""

from __future__ import annotations

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.features import SvmFeatures
from hara.models import available, create, load_model
from hara.predictions import SCORE_KINDS

_HGB = {"max_iter": 4, "max_leaf_nodes": 6}
_LSTM = {"max_epochs": 1, "progress_bar": False, "device": "cpu", "threads": 1, "seed": 0}
#: Small settings of every registered model (quick to fit on a few hundred samples).
SMALL: dict[str, dict[str, object]] = {
    "svm": {}, "svm_ovr": {}, "svm_proba": {}, "svm_nogaze": {},
    "hgb": _HGB, "hgb_relations": _HGB, "baseline": _HGB,
    "lstm": _LSTM, "lstm_improved": _LSTM, "lstm_structural": _LSTM, "lstm_structural_improved": _LSTM,
}


def test_every_registered_model_is_in_the_contract():
    # Other tests register their own small models (named test_*) in the same process.
    assert sorted(n for n in available() if not n.startswith("test_")) == sorted(SMALL)


@pytest.fixture(scope="module")
def data(sim_split):
    rng = np.random.default_rng(0)
    train = sim_split.train.subset(np.sort(rng.choice(len(sim_split.train), 400, replace=False)))
    test = sim_split.validation.subset(np.arange(min(60, len(sim_split.validation))))
    return train, test


@pytest.mark.parametrize("name", sorted(SMALL))
def test_the_model_contract(name, data, tmp_path):
    train, test = data
    model = create(name, **SMALL[name]).fit(train)
    scores = model.scores(test)
    assert scores.shape == (len(test), len(train.vocabulary)) and np.all(np.isfinite(scores))
    assert model.score_kind in SCORE_KINDS
    if model.score_kind == "probability":
        assert np.all((scores >= 0) & (scores <= 1)) and np.allclose(scores.sum(axis=1), 1.0, atol=1e-6)
    np.testing.assert_array_equal(model.predict(test), np.argmax(scores, axis=1))
    path = tmp_path / f"{name}.hara-model"
    model.save(path)
    with pytest.raises(HaraInputError, match="already exists"):
        model.save(path)
    loaded = load_model(path)
    assert loaded.name == name and tuple(loaded.vocabulary_.names) == tuple(train.vocabulary.names)
    np.testing.assert_allclose(loaded.scores(test), scores, rtol=1e-6, atol=1e-9)
    other = SvmFeatures.from_values(np.zeros((2, 432), dtype=np.float32), gaze=False)
    if model.input_kind.name == "svm432":
        other = SvmFeatures.from_values(np.zeros((2, 684), dtype=np.float32))
    with pytest.raises(HaraInputError):
        loaded.scores(other)
    data_bytes = path.read_bytes()
    (tmp_path / "cut.hara-model").write_bytes(data_bytes[: len(data_bytes) // 2])
    with pytest.raises(HaraInputError):
        load_model(tmp_path / "cut.hara-model")
    flipped = bytearray(data_bytes)
    for at in range(len(flipped) // 3, len(flipped) // 3 + 64):
        flipped[at] ^= 0xFF
    (tmp_path / "flipped.hara-model").write_bytes(bytes(flipped))
    with pytest.raises(HaraInputError):
        load_model(tmp_path / "flipped.hara-model")
