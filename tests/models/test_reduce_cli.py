"""`hara reduce` as a user meets it: exit status, stdout and stderr."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from hara.models import create, load_model
from hara_testing import run_cli


@pytest.fixture(scope="module")
def model_files(sim_split, tmp_path_factory):
    folder = tmp_path_factory.mktemp("reduce_cli")
    svm = create("svm").fit(sim_split.train)
    svm.save(folder / "svm.hara-model")
    create("hgb", max_iter=4, max_leaf_nodes=6).fit(sim_split.train.subset(np.arange(300))).save(
        folder / "hgb.hara-model")
    return folder, svm


def test_reduce_writes_a_smaller_model_of_the_same_type(model_files, sim_dir, capsys):
    folder, svm = model_files
    out, report = folder / "reduced.hara-model", folder / "reduce.json"
    code, stdout, stderr = run_cli(capsys, "reduce", folder / "svm.hara-model", "--vectors", 120, "--data", sim_dir,
                                   "--out", out, "--json", report)
    assert code == 0, stderr
    assert f"support vectors: {svm.support_count_:,} exact -> 120 reduced" in stdout
    assert "macro F1 on" in stdout and "held-out samples: exact" in stdout and "(loss " in stdout
    assert "arg-max labels agree on" in stdout and "8-sample batch on one thread: exact" in stdout
    assert f"wrote {out}" in stdout
    reduced = load_model(out)
    assert reduced.name == "svm" and reduced.support_count_ == 120
    payload = json.loads(report.read_text())
    assert payload["reduction"]["reduced_vectors"] == 120 == reduced.training_["reduced"]["reduced_vectors"]
    assert payload["reduction"]["exact_vectors"] == svm.support_count_
    assert payload["reduction"]["label_agreement"] > 0.65  # observed 0.717 with 120 of 983 vectors


def test_reduce_refuses_in_one_line(model_files, sim_dir, capsys):
    folder, svm = model_files
    model = folder / "svm.hara-model"
    cases = [
        ((folder / "hgb.hara-model", "--vectors", 10), "The model 'hgb' is not an SVM"),
        ((model, "--vectors", 0), rf"from 1 to {svm.support_count_ - 1} \(fewer than the model's"),
        ((model, "--vectors", svm.support_count_), f"Got {svm.support_count_} instead"),
        ((model, "--vectors", 10, "--ridge", -1), "The ridge penalty must be a positive number"),
        ((folder / "missing.hara-model", "--vectors", 10), "no such model file"),
    ]
    for args, message in cases:
        code, stdout, stderr = run_cli(capsys, "reduce", *args, "--data", sim_dir, "--out", folder / "never.hara-model")
        assert code == 2, (args, stderr)
        assert stderr.count("\n") == 1 and stderr.startswith("hara: error: ")
        assert re.search(message, stderr), stderr
    assert not (folder / "never.hara-model").exists()
    existing = folder / "existing.hara-model"
    existing.write_text("")
    code, _, stderr = run_cli(capsys, "reduce", model, "--vectors", 10, "--data", sim_dir, "--out", existing)
    assert code == 2 and "already exists; pass --force to overwrite it" in stderr and stderr.count("\n") == 1
