"""`hara anticipate` end to end on small simulated sessions, and its refusals."""

from __future__ import annotations

import json

import pytest

from hara.cli import main
from hara.predictions import read_predictions
from hara_testing import run_cli


@pytest.fixture(scope="module")
def models(sim_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("anticipation-models")
    svm, hgb = folder / "svm.hara-model", folder / "hgb.hara-model"
    assert main(["train", "--model", "svm", "--data", str(sim_dir), "--out", str(svm)]) == 0
    assert main(["train", "--model", "hgb", "--data", str(sim_dir), "--out", str(hgb), "--param", "max_iter=15",
                 "--param", "max_leaf_nodes=8"]) == 0
    return svm, hgb


@pytest.mark.slow
def test_anticipate_prints_the_table_and_writes_json_report_and_predictions(models, sim_dir, capsys, tmp_path):
    svm, hgb = models
    code, out, err = run_cli(capsys, "anticipate", "--model", svm, "--model", hgb, "--data", sim_dir,
                          "--json", tmp_path / "a.json", "--report", tmp_path / "report",
                          "--predictions", tmp_path / "predictions", "--direct", "hgb")
    assert code == 0, err
    assert "| svm |" in out and "| direct hgb |" in out and "| hgb x direct hgb prior |" in out
    results = json.loads((tmp_path / "a.json").read_text())["anticipation"]
    assert set(results) == {"persistence (the true label now)", "persistence (the label svm recognizes now)", "svm",
                            "hgb", "svm + data-driven sampler", "direct hgb", "hgb x direct hgb prior"}
    assert "| persistence (the label svm recognizes now) |" in out and "changes (" in out
    for entry in results.values():
        assert 0.0 <= entry["top3_accuracy"] <= 1.0 and 0.0 <= entry["top1_macro_f1"] <= 1.0
        assert set(entry["latency_ms"]) >= {"p50", "p95", "p99"}
        assert entry["latency_ms"]["p50"] <= entry["latency_ms"]["p95"] <= entry["latency_ms"]["p99"]
        assert set(entry["per_class_f1"]) >= {"null", "reaching", "placing"}
    assert results["svm"]["n_samples"] == results["direct hgb"]["n_samples"] > 0
    assert results["direct hgb"]["fit_s"] > 0
    names = {p.name for p in (tmp_path / "report").iterdir()}
    assert "anticipation.md" in names and "anticipation_confusion_svm.png" in names
    assert "anticipation_confusion_direct_hgb.png" in names
    files = sorted((tmp_path / "predictions").iterdir())
    assert [f.name for f in files] == ["session_000.anticipation.h5", "session_001.anticipation.h5"]
    loaded = read_predictions(files[0])
    assert loaded.model == "svm" and loaded.anticipation is not None and loaded.anticipation.top_k == 3
    assert loaded.anticipation.trajectories.shape[2:] == (11, 7)
    # The snapshot draws them.
    time_s = float(loaded.anticipation.times_s[len(loaded.anticipation) // 2])
    code, out, err = run_cli(capsys, "snapshot", sim_dir / "session_000.h5", "--time", time_s, "--predictions", files[0],
                          "--out", tmp_path / "moment.png")
    assert code == 0, err
    assert (tmp_path / "moment.png").stat().st_size > 10_000


def test_anticipate_refuses_bad_input_with_one_line(models, sim_dir, capsys, tmp_path):
    svm, hgb = models
    code, _, err = run_cli(capsys, "anticipate", "--model", tmp_path / "missing.hara-model", "--data", sim_dir)
    assert code == 2 and err.count("\n") == 1 and "missing.hara-model" in err
    code, _, err = run_cli(capsys, "anticipate", "--model", svm, "--model", svm, "--data", sim_dir)
    assert code == 2 and "same model" in err
    code, _, err = run_cli(capsys, "anticipate", "--model", svm, "--data", sim_dir, "--direct", "nope")
    assert code == 2 and "Unknown model 'nope'" in err
    code, _, err = run_cli(capsys, "anticipate", "--model", svm, "--data", sim_dir, "--horizon", "0")
    assert code == 2 and "--horizon" in err
    (tmp_path / "file").write_text("")
    code, _, err = run_cli(capsys, "anticipate", "--model", svm, "--data", sim_dir, "--no-data-driven", "--direct",
                        "none", "--predictions", tmp_path / "file")
    assert code == 2 and "is a file" in err and "--predictions" in err
