"""`hara train`, `evaluate`, `gridsearch`, `learning-curve` and `demo` on small simulated sessions."""

from __future__ import annotations

import json
import re
import zipfile

import numpy as np
import pytest

import hara.cli.recognition  # noqa: F401  (adds the commands to the app, as hara.cli does)
from hara.cli import main
from hara.predictions import read_predictions
from hara_testing import run_cli


@pytest.fixture(scope="module")
def trained(sim_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    path = folder / "svm.hara-model"
    assert main(["train", "--model", "svm", "--data", str(sim_dir), "--out", str(path), "--param", "C=4"]) == 0
    return path


def test_train_writes_a_model_file(trained, sim_dir, capsys, tmp_path):
    from hara.models import load_model

    model = load_model(trained)
    assert model.name == "svm" and model.C == 4
    assert model.training_["split"]["split"] == "time"
    code, out, err = run_cli(capsys, "train", "--model", "svm", "--data", sim_dir, "--out", trained)
    assert code == 2 and "already exists; pass --force" in err
    code, out, err = run_cli(capsys, "train", "--model", "svm", "--data", sim_dir, "--out", tmp_path / "m",
                          "--param", "C")
    assert code == 2 and "--param takes KEY=VALUE" in err
    code, _, err = run_cli(capsys, "train", "--model", "nope", "--data", sim_dir, "--out", tmp_path / "m")
    assert code == 2 and err.count("\n") == 1 and "Unknown model 'nope'" in err


def test_evaluate_prints_tables_and_writes_report_json_predictions(trained, sim_dir, capsys, tmp_path):
    report = tmp_path / "report"
    predictions = tmp_path / "predictions"
    code, out, err = run_cli(capsys, "evaluate", "--model", trained, "--data", sim_dir, "--report", report,
                          "--json", tmp_path / "eval.json", "--predictions", predictions)
    assert code == 0, err
    assert "| svm |" in out and "HMM" in out
    results = json.loads((tmp_path / "eval.json").read_text())["recognition"]["svm"]
    assert 0 < results["macro_f1"] <= 1 and set(results["per_class_f1"]) >= {"null", "reaching"}
    assert results["n_val"] > 0 and "smoothed" in results and "f1@50" in results["segments"]
    assert {p.name for p in report.iterdir()} == {"report.md", "confusion_svm.png", "timeline_svm.png"}
    files = sorted(predictions.iterdir())
    assert [f.name for f in files] == ["session_000.predictions.h5", "session_001.predictions.h5"]
    loaded = read_predictions(files[0])
    assert loaded.model == "svm" and loaded.recognition is not None and loaded.score_kind == "decision"
    assert loaded.recognition.scores.shape[1] == 8


def test_evaluate_one_session_writes_one_predictions_file(trained, sim_dir, capsys, tmp_path):
    target = tmp_path / "one.h5"
    code, out, err = run_cli(capsys, "evaluate", "--model", trained, "--data", sim_dir, "--split", "session",
                          "--validation", "session_001", "--predictions", target, "--no-smoothing")
    assert code == 0, err
    assert read_predictions(target).recognition is not None
    assert "HMM" not in out


def test_evaluate_refuses_a_tampered_model_file(trained, sim_dir, capsys, tmp_path):
    broken = tmp_path / "broken.hara-model"
    with zipfile.ZipFile(trained) as source, zipfile.ZipFile(broken, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "arrays/intercept.npy":
                data = data[:-8] + np.float64(1e6).tobytes()
            target.writestr(info, data)
    code, _, err = run_cli(capsys, "evaluate", "--model", broken, "--data", sim_dir)
    assert code == 2
    assert err.strip() == (f"hara: error: {broken}: the model file was modified after it was written: "
                           "'arrays/intercept.npy' does not match its checksum.")


def test_evaluate_refuses_data_with_other_labels(trained, tmp_path, capsys, recording):
    import dataclasses

    from hara.labels import LabelVocabulary, Segments
    from hara.recording_file import write_recording

    vocabulary = LabelVocabulary(("idle", "wave", "point"), "idle")
    end = float(recording.times_s[-1])
    labels = Segments.from_labels([0.0, end / 3, 2 * end / 3, end], ["wave", "point", "wave"], vocabulary)
    data = tmp_path / "other"
    data.mkdir()
    for index in range(2):
        write_recording(data / f"s{index}.h5", dataclasses.replace(recording, labels=labels))
    code, _, err = run_cli(capsys, "evaluate", "--model", trained, "--data", data)
    assert code == 2
    assert "The model was trained with the labels ['null', 'reaching'" in err and "['idle', 'wave', 'point']" in err


def test_gridsearch_and_learning_curve_commands(sim_dir, capsys, tmp_path):
    code, out, err = run_cli(capsys, "gridsearch", "--data", sim_dir, "--c-exp", 1, 2, "--gamma-exp", -9, -8,
                          "--max-samples", 500, "--out", tmp_path / "grid", "--json", tmp_path / "grid.json")
    assert code == 0, err
    assert "best: C = 2^" in out
    assert (tmp_path / "grid" / "gridsearch.png").stat().st_size > 1000
    grid = json.loads((tmp_path / "grid.json").read_text())["gridsearch"]
    assert grid["samples"] == 500 and np.array(grid["mean_f1"]).shape == (2, 2)
    code, _, err = run_cli(capsys, "gridsearch", "--data", sim_dir, "--c-exp", 3, 1)
    assert code == 2 and "FIRST <= LAST" in err
    code, out, err = run_cli(capsys, "learning-curve", "--data", sim_dir, "--fractions", "0.2,1", "--repeats", "2,1",
                          "--out", tmp_path / "curve", "--json", tmp_path / "curve.json")
    assert code == 0, err
    assert json.loads((tmp_path / "curve.json").read_text())["learning_curve"]["repeats"] == [2, 1]
    assert (tmp_path / "curve" / "learning_curve.png").exists()


@pytest.mark.slow
def test_demo_writes_results_and_report(capsys, tmp_path):
    out_dir = tmp_path / "demo"
    code, out, err = run_cli(capsys, "demo", "--out", out_dir, "--minutes", 2, "--sessions", 2, "--models", "svm,svm_nogaze")
    assert code == 0, err
    results = json.loads((out_dir / "results.json").read_text())
    for name in ("svm", "svm_nogaze"):
        entry = results["recognition"][name]
        for key in ("macro_f1", "per_class_f1", "accuracy", "n_train", "n_val", "fit_s", "predict_s"):
            assert key in entry
        assert entry["n_train"] > entry["n_val"] > 0
    assert "| svm_nogaze |" in out
    report = (out_dir / "report.md").read_text()
    assert "confusion_svm.png" in report and (out_dir / "timeline_svm_nogaze.png").exists()
    anticipation = results["anticipation"]
    assert set(anticipation) == {"persistence (the true label now)", "persistence (the label svm recognizes now)",
                                 "svm", "svm_nogaze", "svm + data-driven sampler", "direct hgb"}
    truth = anticipation["persistence (the true label now)"]
    assert truth["labels_possible"] == 1.0 and truth["change_top3_accuracy"] == 0.0  # it never anticipates a change
    assert truth["change_samples"] > 0 and truth["anticipated_starts"] == 0.0
    for entry in anticipation.values():
        assert 0.0 <= entry["top3_accuracy"] <= 1.0 and 0.0 <= entry["top1_macro_f1"] <= 1.0
        assert 0.0 <= entry["change_top3_accuracy"] <= 1.0 and 0.0 <= entry["change_top1_macro_f1"] <= 1.0
        assert set(entry["per_class_f1"]) == set(results["recognition"]["svm"]["per_class_f1"])
        assert entry["latency_ms"]["p50"] <= entry["latency_ms"]["p95"] <= entry["latency_ms"]["p99"]
    assert "Anticipation 1 s ahead" in out and "| direct hgb |" in out and "| persistence (the true label now) |" in out
    assert "anticipation.md" in report and (out_dir / "anticipation_confusion_svm.png").exists()
    # It ends with a few seconds of a demo session replayed live over 127.0.0.1, and their latency line.
    assert re.search(r"^live replay of \S+\.h5 at 5x through tcp://127\.0\.0\.1:\d+ \(svm\): \d+ recognition "
                     r"messages in [\d.]+ s .* latency p50 [\d.]+ ms, p99 [\d.]+ ms$", out.strip(), re.M)
