"""What the models need: hands as rigid bodies without stand-ins refused, mostly missing inputs warned, no gaze said."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from own_lab import own_take, write_takes

from hara.data.checks import STAND_IN_FIX, check_model_inputs, gaze_missing, valid_fraction
from hara.data.datasets import build_split, load_sessions
from hara.errors import HaraInputError
from hara.recording_file import write_recording
from hara_testing import make_recording, run_cli


def refusal(kind: str, model: str, role: str) -> str:
    return (f"hara: error: Every {kind} input of {model} is missing in the {role} data (the SVM vector picks its "
            f"objects by the hands and the gaze, and the data tracks neither): {STAND_IN_FIX}.")


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """bare/: hands as plain objects, no skeleton, no gaze; good/: the hands as stand-ins; lost/: the
    stand-in scene with the hands never tracked; sparse/: the hands tracked in the first 10 % of each take."""
    root = tmp_path_factory.mktemp("lab")
    write_takes(root / "bare", stand_ins=False, takes=3)
    write_takes(root / "good", stand_ins=True, takes=3)
    write_takes(root / "lost", stand_ins=True, takes=3, hands_tracked=0.0)
    write_takes(root / "sparse", stand_ins=True, takes=3, hands_tracked=0.1)
    return root


def args(lab: Path, folder: str) -> list[object]:
    return ["--data", lab / folder, "--cache-dir", lab / "cache"]


@pytest.fixture(scope="module")
def good_model(lab: Path) -> Path:
    from hara.cli import main

    model = lab / "svm.hara-model"
    assert main(["train", "--model", "svm", *map(str, args(lab, "good")), "--out", str(model)]) == 0
    return model


@pytest.mark.parametrize(("model", "kind"), [("svm", "svm684"), ("svm_nogaze", "svm432"), ("hgb", "svm684")])
def test_train_refuses_hands_without_stand_ins(lab, capsys, tmp_path, model, kind):
    code, out, err = run_cli(capsys, "train", "--model", model, *args(lab, "bare"), "--out", tmp_path / "m.hara-model")
    assert code == 2 and "Traceback" not in err
    assert err.splitlines()[-1] == refusal(kind=kind, model=model, role="training")
    assert not (tmp_path / "m.hara-model").exists()


def test_gridsearch_and_learning_curve_refuse_hands_without_stand_ins(lab, capsys):
    code, _, err = run_cli(capsys, "gridsearch", *args(lab, "bare"), "--c-exp", 0, 0, "--gamma-exp", -8, -8)
    assert code == 2 and err.splitlines()[-1] == refusal(kind="svm684", model="svm", role="training")
    code, _, err = run_cli(capsys, "learning-curve", *args(lab, "bare"), "--model", "svm_nogaze")
    assert code == 2 and err.splitlines()[-1] == refusal(kind="svm432", model="svm_nogaze", role="training")


def test_evaluate_and_anticipate_refuse_data_whose_hands_are_never_tracked(lab, good_model, capsys):
    lost = ["--data", lab / "lost", "--cache-dir", lab / "cache"]
    code, _, err = run_cli(capsys, "evaluate", "--model", good_model, *lost)
    assert code == 2 and err.splitlines()[-1] == refusal("svm684", "svm", "test")
    code, _, err = run_cli(capsys, "anticipate", "--model", good_model, *lost, "--direct", "none")
    assert code == 2
    assert err.splitlines()[-1] == refusal("svm684", "svm", "test").replace("hara: error: ",
                                                                           f"hara: error: {good_model}: ")


def test_evaluate_and_anticipate_warn_when_only_the_test_data_lost_the_hands(lab, good_model, capsys, tmp_path):
    split = ["--train", lab / "good" / "take0.h5", "--test", str(lab / "lost" / "*.h5"), "--cache-dir", lab / "cache"]
    code, _, err = run_cli(capsys, "evaluate", "--model", good_model, *split, "--json", tmp_path / "e.json")
    assert code == 0, err
    samples = json.loads((tmp_path / "e.json").read_text())["split"]["test"]["samples"]
    warning = (f"hara: warning: every svm684 input of svm is missing in the test data ({samples} samples), though not "
               "elsewhere: the hands (and gaze) were not tracked there; its scores show the model without inputs.")
    assert warning in err.splitlines()
    code, _, err = run_cli(capsys, "anticipate", "--model", good_model, *split, "--direct", "none",
                           "--no-data-driven")
    assert code == 0, err
    assert any(line.startswith("hara: warning: every svm684 input of svm is missing in the test data (")
               for line in err.splitlines())


def test_stand_ins_train_and_say_the_data_has_no_gaze(lab, good_model, capsys, tmp_path):
    code, out, err = run_cli(capsys, "train", "--model", "svm_nogaze", *args(lab, "good"), "--out",
                             tmp_path / "m.hara-model", "--json", tmp_path / "t.json")
    assert code == 0, err
    assert ("hara: warning: the data has no gaze: svm and svm_nogaze see the same data (the gaze columns of the 684 "
            "vector are all missing).") in err.splitlines()
    inputs = json.loads((tmp_path / "t.json").read_text())["inputs"]
    assert inputs["kind"] == "svm432" and inputs["gaze"] is False and 0.5 < inputs["valid_fraction"] < 1.0


def test_mostly_missing_inputs_are_warned_in_one_line(lab, capsys, tmp_path):
    code, out, err = run_cli(capsys, "train", "--model", "svm", *args(lab, "sparse"), "--out",
                             tmp_path / "m.hara-model", "--json", tmp_path / "t.json")
    assert code == 0, err
    fraction = json.loads((tmp_path / "t.json").read_text())["inputs"]["valid_fraction"]
    assert 0.0 < fraction < 0.2
    warning = (f"hara: warning: {1 - fraction:.0%} of the svm684 input values of svm are missing in the training "
               f"data; if the hands are rigid bodies, {STAND_IN_FIX}.")
    assert warning in err.splitlines()


def test_check_model_inputs_thresholds(lab):
    sparse = build_split(lab / "sparse", cache_dir=lab / "cache").train
    good = build_split(lab / "good", cache_dir=lab / "cache").train
    assert check_model_inputs(good, kind="svm684", model="svm") == []
    assert len(check_model_inputs(sparse, kind="svm684", model="svm")) == 1
    with pytest.raises(HaraInputError, match=r"Every svm684 input of svm is missing in the test data"):
        check_model_inputs(build_split(lab / "lost", cache_dir=lab / "cache").validation, kind="svm684", model="svm",
                           role="test")


def test_valid_fraction_of_sequences_counts_objects_joints_and_gaze(lab):
    data = build_split(lab / "good", cache_dir=lab / "cache").train
    sequences = data.inputs("sequence")
    # 3 objects and 2 hand joints tracked in every step, the gaze never: 5 of 6 items
    assert valid_fraction(sequences) == pytest.approx(5 / 6)
    bare = build_split(lab / "bare", cache_dir=lab / "cache").train.inputs("sequence")
    # 5 objects (the hands among them) tracked, the 2 joints and the gaze not: 5 of 8
    assert valid_fraction(bare) == pytest.approx(5 / 8)
    vectors = data.inputs("svm684")
    assert valid_fraction(vectors) == pytest.approx(float(np.mean(vectors.valid)))


def test_gaze_missing_tells_data_with_gaze_from_data_without(lab, tmp_path):
    write_recording(tmp_path / "gaze.h5", make_recording(frames=600))
    with_gaze = load_sessions([tmp_path / "gaze.h5"], trim=False)
    assert not gaze_missing(with_gaze)
    write_recording(tmp_path / "own.h5", own_take(seed=5, stand_ins=True))
    assert gaze_missing(load_sessions([tmp_path / "own.h5"]))


def test_valid_fraction_of_other_vectors_and_of_inputs_without_a_mask(lab):
    data = build_split(lab / "good", cache_dir=lab / "cache").train
    relations = data.inputs("relations")
    assert valid_fraction(relations) == pytest.approx(float(np.mean(relations.valid))) and valid_fraction(relations) > 0.5
    assert valid_fraction(object()) == 1.0  # type: ignore[arg-type]
