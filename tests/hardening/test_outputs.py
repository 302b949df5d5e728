"""Outputs (issue 19, part 5): --json, report and demo folders honour --force, missing folders and folders given
as files are one-line refusals, and JSON is written atomically."""

from __future__ import annotations

import json

import pytest

from hara.cli.app import write_json
from hara.errors import HaraInputError
from hara_testing import run_cli


def refused(capsys, *args: object) -> str:  # noqa: ANN001
    code, _, err = run_cli(capsys, *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("hara: error: "), err
    return lines[0]


@pytest.mark.parametrize("command", [
    ("train", "--model", "svm", "--out", "{tmp}/model.hara-model", "--data", "{tmp}"),
    ("evaluate", "--model", "{tmp}/model.hara-model", "--data", "{tmp}"),
    ("anticipate", "--model", "{tmp}/model.hara-model", "--data", "{tmp}"),
    ("gridsearch", "--data", "{tmp}"),
    ("learning-curve", "--data", "{tmp}"),
    ("meta", "{tmp}/session.h5"),
])
def test_an_existing_json_file_is_kept_without_force(capsys, tmp_path, command):
    args = [str(a).format(tmp=tmp_path) for a in command]
    kept = tmp_path / "results.json"
    kept.write_text("keep")
    assert f"{kept}: already exists; pass --force" in refused(capsys, *args, "--json", kept)
    assert kept.read_text() == "keep"
    missing = tmp_path / "no" / "r.json"
    assert f"the folder {missing.parent} does not exist" in refused(capsys, *args, "--json", missing)
    assert "is a folder; --json needs a file name" in refused(capsys, *args, "--json", tmp_path)


def test_report_folders_keep_an_earlier_report_without_force(capsys, tmp_path):
    reports = tmp_path / "reports"
    reports.mkdir()
    (reports / "report.md").write_text("keep")
    (reports / "anticipation.md").write_text("keep")
    (reports / "gridsearch.md").write_text("keep")
    model = tmp_path / "model.hara-model"
    assert "already holds report.md; pass --force" in refused(capsys, "evaluate", "--model", model, "--report",
                                                              reports)
    assert "already holds anticipation.md" in refused(capsys, "anticipate", "--model", model, "--report", reports)
    assert "already holds gridsearch.md" in refused(capsys, "gridsearch", "--data", tmp_path, "--out", reports)
    assert (reports / "report.md").read_text() == "keep"
    assert "does not exist" in refused(capsys, "evaluate", "--model", model, "--report", tmp_path / "a" / "b")


def test_the_demo_does_not_simulate_into_a_folder_of_other_files(capsys, tmp_path):
    (tmp_path / "mine.txt").write_text("keep")
    assert "holds files of its own" in refused(capsys, "demo", "--out", tmp_path)
    assert (tmp_path / "mine.txt").read_text() == "keep"


def test_write_json_replaces_atomically_with_force_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / "r.json"
    write_json(path, {"a": 1})
    with pytest.raises(HaraInputError, match="already exists"):
        write_json(path, {"a": 2})
    write_json(path, {"a": 3}, force=True)
    assert json.loads(path.read_text()) == {"a": 3}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


@pytest.mark.parametrize(("form", "said"), [("hara-predictions", "is a hara predictions file (hara view SESSION "
                                                                 "--predictions FILE"),
                                            ("hara-features", "is a hara features file")])
def test_hara_s_other_files_given_as_a_session_say_what_they_are(capsys, tmp_path, form, said):
    import h5py

    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as root:
        root.attrs["format"] = form
    assert said in refused(capsys, "info", path)


def test_a_model_file_given_as_a_session_and_a_session_given_as_predictions_say_what_they_are(capsys, tmp_path):
    import zipfile

    from hara.predictions import read_predictions
    from hara.recording_file import write_recording
    from hara_testing import make_recording

    model = tmp_path / "m.hara-model"
    with zipfile.ZipFile(model, "w") as archive:
        archive.writestr("config.json", "{}")
    assert "is a hara model file (hara evaluate --model" in refused(capsys, "info", model)
    session = tmp_path / "s.h5"
    write_recording(session, make_recording(20))
    with pytest.raises(HaraInputError, match="is a hara session recording .*, not a hara predictions file"):
        read_predictions(session)
