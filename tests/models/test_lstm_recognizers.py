"""The LSTM recognizers behind the recognizer interface: fit, scores, files, registry."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the LSTM recognizers need torch")

from lstm_fixtures import ArrayData, gappy_recording, separable_data  # noqa: E402
from numpy.testing import assert_allclose, assert_array_equal  # noqa: E402

from hara.errors import HaraInputError  # noqa: E402
from hara.labels import LabelVocabulary  # noqa: E402
from hara.models import available, create, load_model  # noqa: E402
from hara.models.lstm import LstmRecognizer  # noqa: E402
from hara.models.lstm_structural import StructuralLstmRecognizer  # noqa: E402
from hara.models.torch_training import IMPROVED_CONFIG  # noqa: E402

NAMES = ("lstm", "lstm_improved", "lstm_structural", "lstm_structural_improved")
FAST = {"max_epochs": 2, "progress_bar": False, "device": "cpu", "threads": 1}
ONE = {**FAST, "max_epochs": 1}


@pytest.fixture(scope="module")
def data():
    from hara.sim import simulate_session

    return separable_data(gappy_recording(simulate_session(duration_s=12.0, seed=4)), samples=500)


@pytest.fixture(scope="module")
def fitted(data):
    return {name: create(name, seed=1, **FAST).fit(data) for name in NAMES}


def test_registered_by_name_with_both_configurations():
    assert set(NAMES) <= set(available())
    assert create("lstm").input_kind.name == "sequence" == create("lstm_structural").input_kind.name
    assert create("lstm")._resolved_config().name == "thesis"
    assert create("lstm", config="improved")._resolved_config().name == "improved"
    assert create("lstm_structural_improved")._resolved_config().name == "improved"
    assert isinstance(create("lstm_structural_improved"), StructuralLstmRecognizer)


@pytest.mark.parametrize("name", NAMES)
def test_fit_scores_and_model_file(name, data, fitted, tmp_path):
    model = fitted[name]
    scores = model.scores(data)
    assert scores.shape == (len(data), len(data.vocabulary))
    assert_allclose(scores.sum(axis=1), 1.0, rtol=1e-9)
    assert np.all(scores[:, 3:] == 0)  # labels never trained on score 0
    assert_array_equal(model.predict(data), scores.argmax(axis=1))
    history = model.training_["history"]
    assert len(history["val_loss"]) == model.training_["epochs"] <= 2
    assert model.training_["n_fit"] + model.training_["n_early_stopping"] == len(data)
    path = tmp_path / "model.hara-model"
    model.save(path)
    loaded = load_model(path)
    assert type(loaded) is type(model)
    assert_array_equal(loaded.scores(data), scores)
    assert loaded.history_.val_loss == history["val_loss"]


def test_networks_learn_a_separable_problem(data):
    for name in ("lstm_improved", "lstm_structural_improved"):
        config = {**IMPROVED_CONFIG.to_dict(), "batch_size": 32}
        model = create(name, config=config, seed=0, max_epochs=4, progress_bar=False, device="cpu",
                       threads=1).fit(data)
        accuracy = np.mean(model.predict(data) == data.label_ids)
        assert accuracy > 0.8, name


def test_output_follows_the_vocabulary_not_eight_classes(data):
    vocabulary = LabelVocabulary(("idle", "left", "middle", "right", "up"), background="idle")
    labels = data.label_ids + 1  # ids 1..3 of 5 labels
    model = create("lstm_structural", seed=0, **ONE).fit(ArrayData(data.inputs("sequence"), labels, vocabulary))
    assert model.network_.dense.out_features == 3
    assert model.scores(ArrayData(data.inputs("sequence"), labels, vocabulary)).shape == (len(data), 5)


def test_same_seed_same_model(data):
    inputs = data.inputs("sequence")
    small = ArrayData(inputs.take(np.arange(200)), data.label_ids[:200], data.vocabulary)
    first = create("lstm_structural_improved", seed=5, **ONE).fit(small)
    second = create("lstm_structural_improved", seed=5, **ONE).fit(small)
    assert_array_equal(first.scores(small), second.scores(small))
    other = create("lstm_structural_improved", seed=6, **ONE).fit(small)
    assert not np.array_equal(first.scores(small), other.scores(small))


def test_stop_on_validation_uses_the_given_data(data):
    inputs = data.inputs("sequence")
    train = ArrayData(inputs.take(np.arange(400)), data.label_ids[:400], data.vocabulary)
    val = ArrayData(inputs.take(np.arange(400, 500)), data.label_ids[400:], data.vocabulary)
    model = create("lstm", seed=0, stop_on="validation", **FAST).fit(train, validation=val)
    assert model.training_["n_fit"] == 400 and model.training_["n_early_stopping"] == 100
    with pytest.raises(HaraInputError, match="stop_on='validation' needs validation data"):
        create("lstm", stop_on="validation", **FAST).fit(train)


def test_progress_callback_and_learning_curves(data, tmp_path):
    calls = []
    png = tmp_path / "curves.png"
    create("lstm", seed=0, curves=str(png), **FAST).fit(data, progress=lambda done, total: calls.append((done, total)))
    assert [done for done, _ in calls] == list(range(1, len(calls) + 1)) and calls[0][1] == 2
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(("params", "match"), [
    ({"config": "best"}, "Unknown LSTM configuration 'best'"),
    ({"seed": 1.5}, "The seed of 'lstm' must be a whole number. Got 1.5 instead"),
    ({"stop_on": "never"}, "stop_on of 'lstm' must be one of holdout, validation. Got 'never' instead"),
    ({"config": {"batch_size": -2}}, "batch_size must be a whole number >= 1, not -2"),
    ({"config": {"members": 0}}, "members must be a whole number >= 1, not 0"),
])
def test_bad_parameters_are_refused(params, match, data):
    with pytest.raises(HaraInputError, match=match):
        LstmRecognizer(**params).fit(data)


def test_tampered_or_mismatched_weights_are_refused(fitted, tmp_path):
    path = tmp_path / "model.hara-model"
    fitted["lstm"].save(path)
    # Rewrite the file with another model's weights and valid checksums: refused on shape.
    from hara.models.container import read_model_file, write_model_file

    contents = read_model_file(path)
    contents.blobs["weights"] = read_weights(fitted["lstm_improved"], tmp_path)
    write_model_file(path, contents, force=True)
    with pytest.raises(HaraInputError, match="the network weights do not fit the network"):
        load_model(path)
    contents.blobs.pop("weights")
    write_model_file(path, contents, force=True)
    with pytest.raises(HaraInputError, match="lacks the network weights"):
        load_model(path)


def read_weights(model, tmp_path):
    path = tmp_path / "other.hara-model"
    model.save(path, force=True)
    with zipfile.ZipFile(path) as archive:
        config = json.loads(archive.read("config.json"))
        assert config["state"]["lstm_config"]["name"] == "improved"
        return archive.read("blobs/weights")


def test_inputs_of_another_scene_are_refused(fitted, data):
    import dataclasses

    inputs = data.inputs("sequence")
    other = dataclasses.replace(inputs, object_names=("a",) * len(inputs.object_names))
    with pytest.raises(HaraInputError, match="trained on a scene with the objects"):
        fitted["lstm_structural"].scores(other)


def test_history_survives_a_replaced_training_dict(fitted, data, tmp_path):
    model = fitted["lstm_structural"]
    model.training_ = {"data": ["elsewhere"]}  # as `hara train` does after fit
    path = tmp_path / "model.hara-model"
    model.save(path)
    loaded = load_model(path)
    assert loaded.history_.val_loss == model.history_.val_loss and loaded.history_.epochs >= 1
    assert loaded.plot_learning_curves(tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


def test_trains_on_a_dataset_of_session_files(sim_dir):
    """End to end through the recognition datasets: hara train's path for an LSTM."""
    from hara.data.datasets import build_split

    split = build_split(sim_dir)
    model = create("lstm_structural_improved", seed=0, **ONE).fit(split.train, validation=split.validation)
    scores = model.scores(split.validation)
    assert scores.shape == (len(split.validation), len(split.validation.vocabulary))
    assert model.training_["n_fit"] + model.training_["n_early_stopping"] == len(split.train)


def test_an_ensemble_averages_its_members(data, tmp_path):
    from hara.models.lstm import EnsembleNetwork

    inputs = data.inputs("sequence")
    small = ArrayData(inputs.take(np.arange(300)), data.label_ids[:300], data.vocabulary)
    config = {**IMPROVED_CONFIG.to_dict(), "members": 2}
    calls = []
    png = tmp_path / "curves.png"
    model = create("lstm_structural", config=config, seed=4, curves=str(png), **FAST).fit(
        small, progress=lambda done, total: calls.append((done, total)))
    assert isinstance(model.network_, EnsembleNetwork) and len(model.network_.members) == 2
    runs = model.training_["members"]
    assert [run["seed"] for run in runs] == [4, 5]
    assert all(run["n_fit"] + run["n_early_stopping"] == 300 for run in runs)
    assert runs[0]["n_fit"] == model.training_["n_fit"]
    # Progress counts the epochs of both members and ends where it is done.
    assert [done for done, _ in calls] == list(range(1, len(calls) + 1)) and calls[0][1] == 4
    assert calls[-1][0] == sum(run["epochs"] for run in runs) == calls[-1][1]
    assert png.read_bytes()[:4] == b"\x89PNG"
    # The first member is the network one member alone would train; scores average the members'.
    single = create("lstm_structural", config={**config, "members": 1}, seed=4, **FAST).fit(small)
    sequences = _tensors(small)
    with torch.no_grad():
        first = torch.softmax(model.network_.members[0](sequences).double(), dim=1).numpy()
        second = torch.softmax(model.network_.members[1](sequences).double(), dim=1).numpy()
    classes = np.searchsorted(np.arange(len(data.vocabulary)), model.classes_)
    assert_allclose(single.scores(small)[:, classes], first, rtol=1e-5, atol=1e-6)
    assert not np.allclose(first, second)
    assert_allclose(model.scores(small)[:, classes], (first + second) / 2, rtol=1e-5, atol=1e-6)
    path = tmp_path / "ensemble.hara-model"
    model.save(path)
    loaded = load_model(path)
    assert_array_equal(loaded.scores(small), model.scores(small))
    assert [h.epochs for h in loaded.member_histories_] == [run["epochs"] for run in runs]


def _tensors(data):
    from hara.models.lstm_inputs import sequence_tensors

    return sequence_tensors(data.inputs("sequence"))


def test_a_model_file_with_a_bad_member_count_is_refused(data, tmp_path):
    from hara.models.container import read_model_file, write_model_file

    inputs = data.inputs("sequence")
    small = ArrayData(inputs.take(np.arange(200)), data.label_ids[:200], data.vocabulary)
    path = tmp_path / "model.hara-model"
    create("lstm", seed=0, **ONE).fit(small).save(path)
    contents = read_model_file(path)
    contents.config["state"]["architecture"]["members"] = 0
    write_model_file(path, contents, force=True)
    with pytest.raises(HaraInputError, match="member count must be a whole number >= 1, not 0"):
        load_model(path)
