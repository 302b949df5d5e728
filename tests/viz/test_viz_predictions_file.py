"""The predictions file: round trip, validation of every part, refusal to overwrite."""

from __future__ import annotations

import dataclasses
import json

import h5py
import numpy as np
import pytest
from viz_fixtures import make_predictions

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary
from hara.predictions import (
    AnticipationSeries,
    Predictions,
    Recognition,
    read_predictions,
    write_predictions,
)
from hara_testing import make_recording


@pytest.fixture
def predictions():
    return make_predictions(make_recording(240))


def test_round_trip_keeps_every_dataset(tmp_path, predictions):
    path = tmp_path / "p.h5"
    write_predictions(path, predictions)
    back = read_predictions(path)
    assert back.vocabulary == predictions.vocabulary and back.model == "test-model"
    assert back.object_names == predictions.object_names and back.joint_names == predictions.joint_names
    assert back.score_kind == "probability" and back.session == "test"
    np.testing.assert_array_equal(back.recognition.times_s, predictions.recognition.times_s)
    np.testing.assert_array_equal(back.recognition.scores, predictions.recognition.scores)  # float64: exact
    np.testing.assert_array_equal(back.recognition.label_ids, predictions.recognition.label_ids)
    assert back.recognition.posteriors is None
    a, b = predictions.anticipation, back.anticipation
    for name in ("times_s", "step_times_s", "label_ids", "object_index", "joint_index"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    np.testing.assert_allclose(b.scores, a.scores, rtol=1e-6)
    np.testing.assert_allclose(b.trajectories, a.trajectories, atol=1e-6)
    with h5py.File(path) as root:
        assert root.attrs["format"] == "hara-predictions" and root.attrs["format_version"] == 1
        assert json.loads(root.attrs["vocabulary"])[3] == "pouring"
        assert root["anticipation/trajectories"].shape == (2, 3, 11, 3)
        assert root["recognition/scores"].dtype == np.float64


def test_posteriors_round_trip_and_old_float32_scores_read(tmp_path, predictions):
    rec = predictions.recognition
    posteriors = np.full(rec.scores.shape, 1.0 / rec.scores.shape[1])
    posteriors[:, 0] += 0.5
    posteriors /= posteriors.sum(axis=1, keepdims=True)
    smoothed = dataclasses.replace(rec, posteriors=posteriors, label_ids=np.zeros(len(rec), dtype=np.int64))
    write_predictions(tmp_path / "p.h5", dataclasses.replace(predictions, recognition=smoothed))
    back = read_predictions(tmp_path / "p.h5").recognition
    np.testing.assert_array_equal(back.posteriors, posteriors)
    np.testing.assert_allclose(back.confidence, posteriors[:, 0])
    with h5py.File(tmp_path / "p.h5", "r+") as root:  # as hara wrote scores before 2026-12-18
        scores = root["recognition/scores"][()]
        del root["recognition/scores"]
        root["recognition/scores"] = scores.astype(np.float32)
    np.testing.assert_allclose(read_predictions(tmp_path / "p.h5").recognition.scores, rec.scores, rtol=1e-6)
    with pytest.raises(HaraInputError, match="posteriors must be probabilities whose rows sum to 1"):
        dataclasses.replace(rec, posteriors=posteriors * 2)
    with pytest.raises(HaraInputError, match=r"posteriors must have the scores' shape \(20, 8\)"):
        dataclasses.replace(rec, posteriors=posteriors[:, :3])


def test_recognition_only_and_poses_with_quaternions(tmp_path, predictions):
    only = dataclasses.replace(predictions, anticipation=None)
    write_predictions(tmp_path / "r.h5", only)
    assert read_predictions(tmp_path / "r.h5").anticipation is None
    a = predictions.anticipation
    poses = np.concatenate([a.trajectories, np.tile([0.0, 0.0, 0.0, 1.0], (*a.trajectories.shape[:3], 1))], axis=-1)
    with_poses = dataclasses.replace(predictions, anticipation=dataclasses.replace(a, trajectories=poses))
    write_predictions(tmp_path / "a.h5", with_poses)
    back = read_predictions(tmp_path / "a.h5").anticipation
    assert back.trajectories.shape[-1] == 7
    np.testing.assert_allclose(back.positions, a.positions, atol=1e-6)


def test_never_overwrites_without_force(tmp_path, predictions):
    path = tmp_path / "p.h5"
    path.write_bytes(b"old")
    with pytest.raises(HaraInputError, match="already exists; pass --force"):
        write_predictions(path, predictions)
    assert path.read_bytes() == b"old"
    write_predictions(path, predictions, force=True)
    assert read_predictions(path).model == "test-model"
    with pytest.raises(HaraInputError, match="does not exist"):
        write_predictions(tmp_path / "no" / "p.h5", predictions)


def test_reader_names_the_file_and_the_problem(tmp_path, predictions):
    with pytest.raises(HaraInputError, match=r"missing\.h5: no such predictions file"):
        read_predictions(tmp_path / "missing.h5")
    text = tmp_path / "text.h5"
    text.write_text("hello")
    with pytest.raises(HaraInputError, match=r"text\.h5: not an HDF5 file"):
        read_predictions(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as root:
        root.attrs["format"] = "hara-recording"
    with pytest.raises(HaraInputError, match=r"other\.h5: is a hara session recording .*, not a hara predictions file"):
        read_predictions(other)
    path = tmp_path / "p.h5"
    write_predictions(path, predictions)
    with h5py.File(path, "r+") as root:
        root.attrs["format_version"] = 2
    with pytest.raises(HaraInputError, match="version 2 is not supported"):
        read_predictions(path)
    write_predictions(path, predictions, force=True)
    with h5py.File(path, "r+") as root:
        del root["recognition/scores"]
    with pytest.raises(HaraInputError, match=r"p\.h5: the dataset /recognition/scores is missing"):
        read_predictions(path)
    write_predictions(path, predictions, force=True)
    with h5py.File(path, "r+") as root:
        data = root["recognition/label_ids"][()]
        del root["recognition/label_ids"]
        root["recognition/label_ids"] = data + 20
    with pytest.raises(HaraInputError, match=r"p\.h5: Recognition label_ids must lie in 0\.\.7"):
        read_predictions(path)
    empty = tmp_path / "empty.h5"
    write_predictions(empty, dataclasses.replace(predictions, recognition=None, anticipation=None))
    with pytest.raises(HaraInputError, match="holds neither /recognition nor /anticipation"):
        read_predictions(empty)


def test_a_group_for_a_dataset_or_a_missing_vocabulary_is_refused(tmp_path, predictions):
    path = tmp_path / "p.h5"
    write_predictions(path, predictions)
    with h5py.File(path, "r+") as root:
        del root["recognition/times_s"]
        root.create_group("recognition/times_s")
    with pytest.raises(HaraInputError, match=r"p\.h5: the dataset /recognition/times_s holds a group; a predictions "
                                             r"file stores real numbers there\.$"):
        read_predictions(path)
    write_predictions(path, predictions, force=True)
    with h5py.File(path, "r+") as root:
        del root.attrs["vocabulary"]
    with pytest.raises(HaraInputError, match=r"p\.h5: the attribute 'vocabulary' of / is missing\.$"):
        read_predictions(path)


@pytest.mark.parametrize(("dataset", "value", "message"), [
    ("recognition/times_s", np.arange(20) + 0.5j, r"holds complex128 values"),
    ("recognition/scores", np.array([b"text"] * 20), r"holds \|S4 values"),
])
def test_datasets_that_are_not_real_numbers_are_refused(tmp_path, predictions, dataset, value, message):
    path = tmp_path / "p.h5"
    write_predictions(path, predictions)
    with h5py.File(path, "r+") as root:
        del root[dataset]
        root[dataset] = value
    with pytest.raises(HaraInputError, match=rf"p\.h5: the dataset /{dataset} {message}; a predictions file stores "
                                             r"real numbers there\.$"):
        read_predictions(path)


@pytest.mark.parametrize(("name", "text", "message"), [
    ("metadata_json", "3", r"the attribute 'metadata_json' of / is not a JSON object\.$"),
    ("vocabulary", '{"a": 1}', r"the attribute 'vocabulary' of / is not a JSON list\.$"),
    ("metadata_json", "[" * 100 + "]" * 100, r"the attribute 'metadata_json' of / nests deeper than 64 levels\.$"),
    ("vocabulary", "[null", r"the attribute 'vocabulary' of / is not JSON \("),
])
def test_json_attributes_of_the_wrong_kind_are_refused(tmp_path, predictions, name, text, message):
    path = tmp_path / "p.h5"
    write_predictions(path, predictions)
    with h5py.File(path, "r+") as root:
        root.attrs[name] = text
    with pytest.raises(HaraInputError, match=r"p\.h5: " + message):
        read_predictions(path)


def test_recognition_validation():
    with pytest.raises(HaraInputError, match=r"scores must have shape \(3, L\)"):
        Recognition(np.arange(3.0), np.zeros((2, 8)), np.zeros(3, dtype=int))
    with pytest.raises(HaraInputError, match="strictly increasing"):
        Recognition(np.array([0.0, 0.0, 1.0]), np.zeros((3, 8)), np.zeros(3, dtype=int))
    with pytest.raises(HaraInputError, match="must be finite numbers"):
        Recognition(np.arange(2.0), np.full((2, 8), np.nan), np.zeros(2, dtype=int))
    with pytest.raises(HaraInputError, match="label_ids must be 2 integers"):
        Recognition(np.arange(2.0), np.zeros((2, 8)), np.zeros(2))
    with pytest.raises(HaraInputError, match="one column per label"):
        Predictions(LabelVocabulary(), "m", recognition=Recognition(np.arange(2.0), np.zeros((2, 5)), np.zeros(2, int)))
    with pytest.raises(HaraInputError, match="score kind must be one of probability, decision"):
        Predictions(LabelVocabulary(), "m", score_kind="logits")


def _anticipation(**changes):
    fields = dict(
        times_s=np.array([0.0, 1.0]),
        step_times_s=np.linspace(0, 1, 5),
        label_ids=np.array([[3, 2], [1, -1]]),
        scores=np.array([[0.8, 0.4], [0.5, np.nan]]),
        object_index=np.array([[2, 2], [-1, -1]]),
        joint_index=np.array([[-1, -1], [12, -1]]),
        trajectories=np.zeros((2, 2, 5, 3)),
    )
    fields.update(changes)
    return AnticipationSeries(**fields)


def test_anticipation_validation():
    antic = _anticipation()
    assert antic.top_k == 2 and len(antic) == 2
    with pytest.raises(HaraInputError, match=r"trajectories must have shape \(2, 2, 5, 3 or 7\)"):
        _anticipation(trajectories=np.zeros((2, 2, 4, 3)))
    with pytest.raises(HaraInputError, match="sorted by score, best first"):
        _anticipation(scores=np.array([[0.4, 0.8], [0.5, np.nan]]))
    with pytest.raises(HaraInputError, match="sorted by score"):  # an empty slot before a filled one
        _anticipation(label_ids=np.array([[-1, 2], [1, -1]]), scores=np.array([[np.nan, 0.4], [0.5, np.nan]]))
    with pytest.raises(HaraInputError, match="filled slots must be finite"):
        _anticipation(scores=np.array([[0.8, np.nan], [0.5, np.nan]]))
    with pytest.raises(HaraInputError, match="not both"):
        _anticipation(joint_index=np.array([[8, -1], [12, -1]]))
    with pytest.raises(HaraInputError, match=r"object_index must be integers of shape \(2, 2\)"):
        _anticipation(object_index=np.zeros((2, 3), dtype=int))
    with pytest.raises(HaraInputError, match="step_times_s must be finite and strictly increasing"):
        _anticipation(step_times_s=np.array([0.0, 0.5, 0.5, 0.7, 1.0]))
    scene = make_recording(10).scene
    with pytest.raises(HaraInputError, match=r"object_index must lie in 0\.\.1"):
        Predictions(LabelVocabulary(), "m", anticipation=antic, object_names=("a", "b"),
                    joint_names=scene.skeleton.joints)
    with pytest.raises(HaraInputError, match="joint_index must be -1: the predictions name no joints"):
        Predictions(LabelVocabulary(), "m", anticipation=antic, object_names=scene.object_names)
    with pytest.raises(HaraInputError, match=r"label_ids must lie in 0\.\.1"):
        Predictions(LabelVocabulary(("a", "b"), "a"), "m", anticipation=antic, object_names=scene.object_names,
                    joint_names=scene.skeleton.joints)


def test_windows_lookups_and_scene_check(predictions):
    recognition = predictions.recognition
    assert recognition.label_ids_at(-1.0) == -1
    assert recognition.label_ids_at(0.15) == recognition.label_ids[1]
    np.testing.assert_array_equal(recognition.label_ids_at([0.0, 0.29]), recognition.label_ids[[0, 2]])
    part = predictions.window(0.5, 1.5)
    assert np.all((part.recognition.times_s >= 0.5) & (part.recognition.times_s < 1.5))
    assert list(part.anticipation.times_s) == [1.0]
    antic = predictions.anticipation
    assert antic.index_at(0.5) == 0 and antic.index_at(1.2) == 1 and antic.index_at(-0.1) is None
    assert antic.index_at(3.5) is None  # older than the trajectories are long
    assert antic.index_at(1.9, max_age_s=0.5) is None
    predictions.check_scene(predictions.object_names, predictions.joint_names, source="x")
    with pytest.raises(HaraInputError, match=r"x: the predictions were made for the joints"):
        predictions.check_scene(predictions.object_names, ("Head",), source="x")
