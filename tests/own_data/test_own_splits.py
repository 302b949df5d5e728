"""A lab's own takes: --train / --test, hara meta and --split actor, split warnings, background trimming."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from own_lab import VOCABULARY, write_takes

from hara.data.checks import describe_split, split_line, split_warnings
from hara.data.datasets import build_split, find_sessions
from hara.errors import HaraInputError
from hara.recording_file import read_recording, read_recording_metadata, write_metadata
from hara_testing import run_cli


@pytest.fixture(scope="module")
def takes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four takes with the hands as stand-ins; only take3 ends with a pour."""
    folder = tmp_path_factory.mktemp("own") / "takes"
    write_takes(folder, stand_ins=True, final_pour_in=(3,))
    return folder


@pytest.fixture
def copy(takes: Path, tmp_path: Path) -> Path:
    """A copy of the takes a test may change (metadata), with the module's feature cache."""
    target = tmp_path / "takes"
    shutil.copytree(takes, target)
    return target


def cache(folder: Path) -> list[object]:
    return ["--cache-dir", folder.parent / "cache"]


def test_find_sessions_takes_globs_folders_and_files_once(takes):
    by_glob = find_sessions([str(takes / "take[01].h5")])
    assert [p.name for p in by_glob] == ["take0.h5", "take1.h5"]
    mixed = find_sessions([takes / "take1.h5", str(takes / "*.h5"), takes])
    assert [p.name for p in mixed] == ["take1.h5", "take0.h5", "take2.h5", "take3.h5"]
    with pytest.raises(HaraInputError, match=r"take9\*\.h5: no files match this pattern"):
        find_sessions([str(takes / "take9*.h5")])


def test_files_split_trains_on_the_named_takes_and_tests_on_the_others(takes):
    split = build_split(takes, test=[takes / "take3.h5"], cache_dir=takes.parent / "cache")
    assert split.how["split"] == "files" and split.how["trim_background"] is True
    assert [Path(p).name for p in split.how["train_paths"]] == ["take0.h5", "take1.h5", "take2.h5"]
    assert [Path(p).name for p in split.how["test_paths"]] == ["take3.h5"]
    assert {split.train.sessions[i].name for i in np.unique(split.train.session_ids)} == {"take0", "take1", "take2"}
    assert {split.validation.sessions[i].name for i in np.unique(split.validation.session_ids)} == {"take3"}
    # every sample of take3 tests, none trains
    whole = build_split(takes / "take3.h5", split="time", train_fraction=0.5, cache_dir=takes.parent / "cache")
    assert len(split.validation) == len(whole.train) + len(whole.validation)
    described = describe_split(split)
    assert described["train"]["samples"] == len(split.train) and described["test"]["sessions"] == ["take3"]
    assert split_line(described) == (f"split: files (--train / --test files); train 3 sessions / {len(split.train)} "
                                     f"samples, test 1 sessions / {len(split.validation)} samples; leading and "
                                     "trailing background trimmed")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"train": ["take0.h5"], "test": ["take0.h5"]}, r"take0.h5: is in both --train and --test"),
    ({"train": ["take0.h5"], "split": "session"}, r"leave out --split and --validation"),
    ({"train": ["take0.h5"], "validation": ["take1"]}, r"leave out --split and --validation"),
    ({"train": ["take0.h5"], "test": ["take1.h5"], "data": "."}, r"Give --data or both --train and --test"),
    ({"test": ["take0.h5"]}, r"--test needs --train or --data"),
    ({"train": ["*.h5"], "data": "."}, r"No session is left for --test"),
])
def test_files_split_refusals(takes, kwargs, message, monkeypatch):
    monkeypatch.chdir(takes)
    with pytest.raises(HaraInputError, match=message):
        build_split(cache_dir=takes.parent / "cache", **kwargs)


def test_warnings_name_labels_training_never_saw_and_labels_it_lacks(takes):
    timed = build_split(takes, cache_dir=takes.parent / "cache")  # pour is only at the end of take3
    assert split_warnings(timed) == [
        f"the test split holds labels that training never saw: pour ({timed.validation.label_counts()[3]} samples); "
        "no model can predict them (choose the split with --train / --test, or --split session)."]
    held = build_split(takes, train=[takes / "take3.h5"], cache_dir=takes.parent / "cache")
    assert split_warnings(held) == []
    no_pour = build_split([takes / "take0.h5", takes / "take1.h5"], test=[takes / "take1.h5"],
                          cache_dir=takes.parent / "cache")
    assert split_warnings(no_pour) == ["training has no samples of the labels pour of the vocabulary."]


def test_train_and_evaluate_with_train_and_test_report_the_split(takes, capsys, tmp_path):
    model = tmp_path / "svm.hara-model"
    code, out, err = run_cli(capsys, "train", "--model", "svm", "--train", str(takes / "take[012].h5"), "--test",
                             takes / "take3.h5", "--out", model, "--json", tmp_path / "train.json", *cache(takes))
    assert code == 0, err
    trained = json.loads((tmp_path / "train.json").read_text())
    assert trained["split"]["split"] == "files" and trained["split"]["test"]["sessions"] == ["take3"]
    assert trained["split"]["train"]["sessions"] == ["take0", "take1", "take2"]
    assert trained["split"]["trim_background"] is True and trained["n_train"] == trained["split"]["train"]["samples"]
    assert "split: files (--train / --test files); train 3 sessions" in out
    # evaluate takes the model's files when none are given, and says so in text, JSON and the report
    code, out, err = run_cli(capsys, "evaluate", "--model", model, "--json", tmp_path / "eval.json",
                             "--report", tmp_path / "report", *cache(takes))
    assert code == 0, err
    evaluated = json.loads((tmp_path / "eval.json").read_text())
    assert evaluated["split"]["test"] == trained["split"]["test"]
    assert evaluated["recognition"]["svm"]["n_val"] == trained["split"]["test"]["samples"]
    assert "split: files" in out
    report = (tmp_path / "report" / "report.md").read_text()
    assert "Data: split: files (--train / --test files); train 3 sessions" in report
    assert "Inputs (test): svm684" in report and "no gaze" in report
    assert "Warning: the data has no gaze: svm and svm_nogaze see the same data" in report


def test_train_with_only_test_trains_on_the_rest_of_data(takes, capsys, tmp_path):
    code, out, err = run_cli(capsys, "train", "--model", "svm", "--data", takes, "--test", takes / "take0.h5",
                             "--out", tmp_path / "m.hara-model", "--json", "-", *cache(takes))
    assert code == 0, err
    payload = json.loads(out[out.index("{"):])
    assert payload["split"]["train"]["sessions"] == ["take1", "take2", "take3"]
    assert payload["split"]["test"]["sessions"] == ["take0"]


@pytest.mark.parametrize(("args", "message"), [
    (["--train", "take0.h5", "--test", "take0.h5"], "is in both --train and --test"),
    (["--train", "take0.h5", "--split", "session", "--data", "."], "leave out --split and --validation"),
    (["--train", "nothing*.h5", "--data", "."], "nothing*.h5: no files match this pattern."),
    ([], "Name the sessions: --data FOLDER"),
])
def test_train_refuses_bad_splits_in_one_line(takes, capsys, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(takes)
    code, _, err = run_cli(capsys, "train", "--model", "svm", *args, "--out", tmp_path / "m.hara-model", "--no-cache")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("hara: error: ") and message in err


def test_time_split_warns_on_a_test_label_training_never_saw(takes, capsys, tmp_path):
    code, _, err = run_cli(capsys, "train", "--model", "svm", "--data", takes, "--out", tmp_path / "m.hara-model",
                           *cache(takes))
    assert code == 0
    lines = [line for line in err.splitlines() if line.startswith("hara: warning: ")]
    assert lines[0].startswith("hara: warning: the test split holds labels that training never saw: pour (")


def test_meta_sets_and_unsets_metadata_and_split_actor_uses_it(copy, capsys, tmp_path):
    files = sorted(copy.glob("*.h5"))
    code, out, err = run_cli(capsys, "meta", *files[:2], "--set", "actor=S1", "take=1")
    assert code == 0, err
    assert out.splitlines() == [f"{files[0]}: actor=S1, take=1", f"{files[1]}: actor=S1, take=1"]
    code, out, err = run_cli(capsys, "meta", *files[2:], "--set", "actor=S2", "--set", "room=lab 2")
    assert code == 0, err
    code, out, err = run_cli(capsys, "meta", files[0], "--unset", "take")
    assert code == 0 and out.strip() == f"{files[0]}: actor=S1"
    assert read_recording_metadata(files[3]) == {"actor": "S2", "room": "lab 2"}
    before = read_recording(files[3])
    code, out, err = run_cli(capsys, "meta", files[3], "--json", "-")
    assert json.loads(out[out.index("{"):]) == {"metadata": {str(files[3]): {"actor": "S2", "room": "lab 2"}}}
    after = read_recording(files[3])
    assert np.array_equal(before.object_poses, after.object_poses, equal_nan=True)
    assert after.labels is not None and after.labels.vocabulary == VOCABULARY
    model = tmp_path / "m.hara-model"
    code, out, err = run_cli(capsys, "train", "--model", "svm", "--data", copy, "--split", "actor", "--out", model,
                             "--json", tmp_path / "t.json", "--no-cache")
    assert code == 0, err
    how = json.loads((tmp_path / "t.json").read_text())["split"]
    assert how["validation_actors"] == ["S2"] and how["test"]["sessions"] == ["take2", "take3"]


@pytest.mark.parametrize(("args", "message"), [
    (["--set", "actor"], "--set takes KEY=VALUE (e.g. actor=S1 take=3). Got 'actor' instead."),
    (["--set", "=S1"], "--set takes KEY=VALUE"),
    (["take=3"], "take=3: no such session file; to set metadata write --set take=3."),
    (["--set", "actor=S1", "--unset", "actor"], "--set and --unset both name 'actor'"),
])
def test_meta_refusals(copy, capsys, args, message):
    code, _, err = run_cli(capsys, "meta", copy / "take0.h5", *args)
    assert code == 2 and err.count("\n") == 1 and message in err
    assert read_recording_metadata(copy / "take0.h5") == {}


def test_meta_refuses_a_missing_session(copy, capsys):
    code, _, err = run_cli(capsys, "meta", copy / "none.h5", "--set", "actor=S1")
    assert code == 2 and err.strip() == f"hara: error: {copy / 'none.h5'}: no such session file."


def test_write_metadata_refuses_non_text(copy):
    with pytest.raises(HaraInputError, match=r"metadata takes non-empty text keys and text values. Got 'take': 3"):
        write_metadata(copy / "take0.h5", {"take": 3})  # type: ignore[dict-item]


def test_no_trim_background_keeps_the_ends_and_says_so(takes, capsys, tmp_path):
    trimmed = build_split(takes, cache_dir=takes.parent / "cache")
    kept = build_split(takes, trim=False, cache_dir=takes.parent / "cache")
    assert kept.how["trim_background"] is False
    idle = VOCABULARY.background_id
    assert kept.train.label_counts()[idle] > trimmed.train.label_counts()[idle]
    # each take starts with idle; untrimmed, its first sample is at 0 s
    assert kept.train.times_s.min() == 0.0 and trimmed.train.times_s.min() > 1.0
    model = tmp_path / "m.hara-model"
    code, out, err = run_cli(capsys, "train", "--model", "svm", "--data", takes, "--no-trim-background", "--out",
                             model, "--json", tmp_path / "t.json", *cache(takes))
    assert code == 0, err
    assert "background kept (not trimmed)" in out
    assert json.loads((tmp_path / "t.json").read_text())["split"]["trim_background"] is False
    # evaluate keeps the model's choice unless told otherwise
    code, out, err = run_cli(capsys, "evaluate", "--model", model, "--data", takes, "--json", tmp_path / "e.json",
                             *cache(takes))
    assert code == 0 and json.loads((tmp_path / "e.json").read_text())["split"]["trim_background"] is False
    code, out, err = run_cli(capsys, "evaluate", "--model", model, "--data", takes, "--trim-background",
                             "--json", tmp_path / "e.json", "--force", *cache(takes))
    assert code == 0 and "leading and trailing background trimmed" in out


def test_gridsearch_and_anticipate_take_train_and_test(takes, capsys, tmp_path):
    split = ["--train", str(takes / "take[12].h5"), "--test", takes / "take0.h5", *cache(takes)]
    code, out, err = run_cli(capsys, "gridsearch", *split, "--c-exp", 2, 3, "--gamma-exp", -8, -8, "--jobs", 1,
                             "--out", tmp_path / "grid", "--json", tmp_path / "grid.json")
    assert code == 0, err
    grid = json.loads((tmp_path / "grid.json").read_text())
    assert grid["split"]["train"]["sessions"] == ["take1", "take2"] and grid["inputs"]["kind"] == "svm684"
    assert grid["gridsearch"]["samples"] == grid["split"]["train"]["samples"]
    assert "Data: split: files (--train / --test files); train 2 sessions" in (tmp_path / "grid" / "gridsearch.md").read_text()
    model = tmp_path / "m.hara-model"
    code, _, err = run_cli(capsys, "train", "--model", "svm", *split, "--out", model)
    assert code == 0, err
    code, out, err = run_cli(capsys, "anticipate", "--model", model, "--direct", "none", "--no-data-driven",
                             "--json", tmp_path / "a.json", "--report", tmp_path / "a", *cache(takes))
    assert code == 0, err
    anticipated = json.loads((tmp_path / "a.json").read_text())
    assert anticipated["split"]["test"]["sessions"] == ["take0"] and anticipated["split"]["split"] == "files"
    assert anticipated["inputs"][0]["role"] == "test" and anticipated["inputs"][0]["gaze"] is False
    assert "split: files (--train / --test files); train 2 sessions" in out
    assert "Data: split: files" in (tmp_path / "a" / "anticipation.md").read_text()


def test_evaluate_with_data_tests_on_the_sessions_the_model_did_not_train_on(takes, capsys, tmp_path):
    model = tmp_path / "m.hara-model"
    code, _, err = run_cli(capsys, "train", "--model", "svm", "--data", takes, "--test", takes / "take3.h5",
                           "--out", model, *cache(takes))
    assert code == 0, err
    code, _, err = run_cli(capsys, "evaluate", "--model", model, "--data", takes, "--json", tmp_path / "e.json",
                           *cache(takes))
    assert code == 0, err
    how = json.loads((tmp_path / "e.json").read_text())["split"]
    assert how["split"] == "files" and how["test"]["sessions"] == ["take3"]
    assert how["train"]["sessions"] == ["take0", "take1", "take2"]


def test_globs_put_the_feature_cache_in_their_folder(copy, capsys, tmp_path):
    code, _, err = run_cli(capsys, "train", "--model", "svm", "--train", str(copy / "take[01].h5"), "--test",
                           str(copy / "take2.h5"), "--out", tmp_path / "m.hara-model")
    assert code == 0, err
    assert sorted(p.name.split("-")[0] for p in (copy / ".hara-cache").glob("*.npz")) == ["take0", "take1", "take2"]
