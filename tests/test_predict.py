"""`hara predict`: predictions for sessions with or without labels, smoothed with the model's own HMM."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.features import uniform_sample_times
from hara.models import create, load_model
from hara.predictions import read_predictions
from hara.recognition import predict_recording, recognize, smoother_for, smoother_for_model
from hara.recording_file import read_recording
from hara_testing import run_cli


@pytest.fixture(scope="module")
def model_file(sim_split, tmp_path_factory) -> Path:  # noqa: ANN001
    path = tmp_path_factory.mktemp("predict") / "hgb.hara-model"
    create("hgb", max_iter=8, max_leaf_nodes=8).fit(sim_split.train).save(path)
    return path


@pytest.fixture
def unlabeled(sim_dir, tmp_path) -> Path:  # noqa: ANN001
    path = tmp_path / "unlabeled.h5"
    shutil.copy(sim_dir / "session_001.h5", path)
    with h5py.File(path, "r+") as root:  # as an imported session without labels
        root["labels/label_ids"].resize((0,))
        root["labels/boundaries_s"].resize((0,))
    assert read_recording(path).labels is None
    return path


def test_the_model_file_carries_the_training_data_s_label_transitions(model_file, sim_split):
    model = load_model(model_file)
    expected = smoother_for(sim_split.train)
    got = smoother_for_model(model)
    np.testing.assert_allclose(got.log_transition, expected.log_transition)
    np.testing.assert_allclose(got.log_initial, expected.log_initial)


def test_predict_writes_what_recognize_gives_online_and_view_shows_it(capsys, model_file, unlabeled, tmp_path):
    code, out, err = run_cli(capsys, "predict", "--model", model_file, unlabeled, "--out", tmp_path / "p")
    assert code == 0, err
    path = tmp_path / "p" / "unlabeled.predictions.h5"
    assert f"wrote {path}" in out and "online smoothing" in out
    predictions = read_predictions(path)
    model, recording = load_model(model_file), read_recording(unlabeled)
    times = uniform_sample_times(recording, 10.0)
    expected = recognize(model, recording, times, smoother=smoother_for_model(model).online(score_kind="probability"))
    rec = predictions.recognition
    np.testing.assert_array_equal(rec.times_s, times)
    np.testing.assert_array_equal(rec.scores, expected.scores)
    np.testing.assert_array_equal(rec.label_ids, expected.label_ids)
    np.testing.assert_array_equal(rec.posteriors, expected.posteriors)
    assert predictions.anticipation is None and predictions.metadata["smooth"] == "online"
    code, _, err = run_cli(capsys, "view", unlabeled, "--predictions", path, "--save", tmp_path / "v.rrd")
    assert code == 0, err
    assert (tmp_path / "v.rrd").stat().st_size > 1000


def test_predictions_are_refused_with_another_session(capsys, model_file, unlabeled, sim_dir, tmp_path):
    assert run_cli(capsys, "predict", "--model", model_file, unlabeled, "--out", tmp_path)[0] == 0
    code, _, err = run_cli(capsys, "snapshot", sim_dir / "session_000.h5", "--time", 10, "--predictions",
                           tmp_path / "unlabeled.predictions.h5", "--out", tmp_path / "s.png")
    assert code == 2 and "the predictions were made for another session" in err and not (tmp_path / "s.png").exists()


def test_viterbi_none_and_anticipation(model_file, unlabeled):
    from hara.anticipation import Anticipator

    model, recording = load_model(model_file), read_recording(unlabeled)
    raw = predict_recording(model, recording, smooth="none")
    np.testing.assert_array_equal(raw.recognition.label_ids, np.argmax(raw.recognition.scores, axis=1))
    viterbi = predict_recording(model, recording, smooth="viterbi", rate_hz=5.0)
    hmm = smoother_for_model(model)
    np.testing.assert_array_equal(viterbi.recognition.label_ids,
                                  hmm.smooth(viterbi.recognition.scores, score_kind="probability"))
    short = recording.window(0.0, 12.0)
    ahead = predict_recording(model, short, anticipator=Anticipator(model), every_s=2.0)
    assert ahead.anticipation is not None and len(ahead.anticipation) == 6
    assert ahead.anticipation.label_ids[:, 0].min() >= 0 and ahead.metadata["anticipation_scorer"] == "hgb"


def test_bad_requests_are_refused_in_one_line(capsys, model_file, unlabeled, tmp_path):
    target = tmp_path / "unlabeled.predictions.h5"
    target.write_bytes(b"keep")
    code, _, err = run_cli(capsys, "predict", "--model", model_file, unlabeled, "--out", tmp_path)
    assert code == 2 and "already exists; pass --force" in err and target.read_bytes() == b"keep"
    code, _, err = run_cli(capsys, "predict", "--model", model_file, unlabeled, "--out", target)
    assert code == 2 and "is a file" in err
    model = load_model(model_file)
    model.label_transitions_ = None
    with pytest.raises(HaraInputError, match="carries no label transitions to smooth with"):
        predict_recording(model, read_recording(unlabeled))
    with pytest.raises(HaraInputError, match="Unknown smoothing 'kalman'"):
        predict_recording(model, read_recording(unlabeled), smooth="kalman")


def test_anticipation_with_a_lab_s_labels_says_which_have_no_sampler_and_uses_the_map(capsys, unlabeled, tmp_path):
    from hara.data.datasets import Dataset, SessionInfo
    from hara.features import SvmFeatures
    from hara.labels import LabelVocabulary

    vocabulary = LabelVocabulary(("idle", "approach", "put_down", "wipe"), "idle")
    rng = np.random.default_rng(0)
    data = Dataset(vocabulary=vocabulary, sessions=(SessionInfo("s"),), session_ids=np.zeros(120, dtype=np.int64),
                   times_s=np.arange(120) / 10, label_ids=rng.integers(0, 4, size=120),
                   computed={"svm684": SvmFeatures.from_values(rng.normal(size=(120, 684)))})
    model_path = tmp_path / "lab.hara-model"
    create("hgb", max_iter=3, max_leaf_nodes=4).fit(data).save(model_path)
    short = tmp_path / "short.h5"
    from hara.recording_file import write_recording

    write_recording(short, read_recording(unlabeled).window(0.0, 6.0))
    mapping = tmp_path / "samplers.yaml"
    mapping.write_text("samplers:\n  approach: reaching\n  put_down: placing\n")
    code, out, err = run_cli(capsys, "predict", "--model", model_path, short, "--out", tmp_path / "p", "--anticipate",
                             "--every", "2", "--sampler-map", mapping)
    assert code == 0, err
    assert "no sampler makes futures of wipe, so they are never anticipated" in err
    ahead = read_predictions(tmp_path / "p" / "short.predictions.h5").anticipation
    assert ahead is not None and len(ahead) == 3
    named = {vocabulary.names[i] for i in ahead.label_ids[ahead.label_ids >= 0]}
    assert named <= {"idle", "approach", "put_down"} and "idle" in named
    code, _, err = run_cli(capsys, "predict", "--model", model_path, short, "--out", tmp_path / "q",
                           "--sampler-map", mapping)
    assert code == 2 and "--sampler-map is for anticipation; add --anticipate" in err
    mapping.write_text("samplers:\n  reach: reaching\n")
    code, _, err = run_cli(capsys, "predict", "--model", model_path, short, "--out", tmp_path / "q", "--anticipate",
                           "--sampler-map", mapping)
    assert code == 2 and "the model has no label 'reach'" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(capsys, "anticipate", "--model", model_path, "--data", short, "--sampler-map", mapping)
    assert code == 2 and "the model has no label 'reach'" in err and len(err.strip().splitlines()) == 1
