"""The `hara` command as a user meets it: exit status, stdout and stderr."""

import json
import subprocess
import sys

import numpy as np
import pytest

from hara import __version__
from hara.cli import app, main
from hara.recording import GazeStream, Recording
from hara.recording_file import write_recording
from hara_testing import make_recording


def run(capsys, *args):
    status = main(list(args))
    out, err = capsys.readouterr()
    return status, out, err


def test_version_and_help(capsys):
    status, out, _ = run(capsys, "--version")
    assert status == 0 and __version__ in out
    status, out, _ = run(capsys, "--help")
    assert status == 0 and "info" in out


def _all_commands(group, prefix=()):
    for name, command in group.commands.items():
        yield (*prefix, name)
        if hasattr(command, "commands"):
            yield from _all_commands(command, (*prefix, name))


@pytest.mark.parametrize("command", list(_all_commands(app)))
def test_every_command_has_help(capsys, command):
    status, out, _ = run(capsys, *command, "--help")
    assert status == 0
    assert "Usage: hara " + " ".join(command) in out


def test_info_json_reports_the_values_put_in(tmp_path, capsys):
    rec = make_recording(600)  # 5 s at 120 Hz
    poses = rec.object_poses.copy()
    poses[:150, rec.scene.index("cup")] = np.nan  # cup tracked 75 % of the time
    gaze = rec.gaze
    confidence = np.where(gaze.times_s < 2.5, gaze.confidence, 0.0)  # gaze valid in the first half only
    rec = Recording(rec.scene, rec.times_s, poses, rec.joint_poses,
                    gaze=GazeStream(gaze.times_s, gaze.origins, gaze.far_points, confidence), labels=rec.labels,
                    source="test")
    path = tmp_path / "s.h5"
    write_recording(path, rec)
    status, out, err = run(capsys, "info", str(path), "--json")
    assert status == 0, err
    report = json.loads(out)
    assert report["frames"] == 600
    assert report["duration_s"] == pytest.approx(5.0)
    assert report["frame_rate_hz"] == pytest.approx(120.0)
    assert report["objects"]["cup"]["tracked_fraction"] == pytest.approx(0.75)
    assert report["objects"]["table"]["tracked_fraction"] == pytest.approx(1.0)
    assert report["gaze_valid_fraction"] == pytest.approx(0.5, abs=0.01)
    labels = report["labels"]
    assert set(labels) == {"null", "reaching", "placing", "pouring", "drinking", "opening", "closing", "scrubbing"}
    assert labels["reaching"] == {
        "segments": 1, "segment_fraction": pytest.approx(1 / 3), "time_fraction": pytest.approx(1 / 3),
        "mean_duration_s": pytest.approx(5 / 3),
    }
    assert labels["pouring"]["segments"] == 0


def test_info_prints_tables(tmp_path, capsys):
    path = tmp_path / "s.h5"
    write_recording(path, make_recording())
    status, out, _ = run(capsys, "info", str(path))
    assert status == 0
    assert "120.0 Hz" in out and "reaching" in out and "% time" in out


def _bad_files(tmp_path):
    good = tmp_path / "good.h5"
    write_recording(good, make_recording())
    notes = tmp_path / "notes.h5"
    notes.write_text("hello")
    cut = tmp_path / "cut.h5"
    cut.write_bytes(good.read_bytes()[:3000])
    import h5py

    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    future = tmp_path / "future.h5"
    future.write_bytes(good.read_bytes())
    with h5py.File(future, "r+") as f:
        f.attrs["format_version"] = 9
    return {
        "missing": (tmp_path / "missing.h5", "no such file"),
        "not hdf5": (notes, "not an HDF5 file"),
        "truncated": (cut, "truncated"),
        "other layout": (other, "not a hara recording"),
        "version": (future, "format version 9 is not supported"),
    }


@pytest.mark.parametrize("case", ["missing", "not hdf5", "truncated", "other layout", "version"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    path, message = _bad_files(tmp_path)[case]
    status, out, err = run(capsys, "info", str(path))
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("hara: error: ") and str(path) in err and message in err


def test_debug_shows_the_traceback(tmp_path, capsys):
    status, _, err = run(capsys, "info", str(tmp_path / "missing.h5"), "--debug")
    assert status == 2 and "Traceback" in err and "no such file" in err


def test_unknown_scene_property_is_exit_2(tmp_path, capsys):
    path = tmp_path / "scene.yaml"
    path.write_text("objects:\n  1: {name: cup, size: [0.1, 0.1, 0.1], properties: [edible]}\n")
    status, _, err = run(capsys, "scene", "check", str(path))
    assert status == 2 and "Unknown property 'edible' of object 'cup'" in err and str(path) in err
    status, out, _ = run(capsys, "scene", "check", str(tmp_path.parent / "nothing.yaml"))
    assert status == 2


def test_labels_export_and_import(tmp_path, capsys):
    session = tmp_path / "s.h5"
    write_recording(session, make_recording())
    csv = tmp_path / "labels.csv"
    status, _, err = run(capsys, "labels", "export", str(session), "--out", str(csv))
    assert status == 0, err
    assert csv.read_text().splitlines()[1].endswith(",null")
    status, _, err = run(capsys, "labels", "export", str(session), "--out", str(csv))
    assert status == 2 and "already exists; pass --force" in err
    csv.write_text("start_s,end_s,label\n0,1,approach\n1,2,stir\n")
    status, _, err = run(capsys, "labels", "import", str(session), str(csv), "--labels", "idle,approach,stir")
    assert status == 2 and "already has labels" in err
    status, out, err = run(capsys, "labels", "import", str(session), str(csv), "--labels", "idle,approach,stir", "--force")
    assert status == 0, err
    status, out, _ = run(capsys, "info", str(session), "--json")
    assert json.loads(out)["labels"]["stir"]["segments"] == 1


def test_console_script_runs(tmp_path):
    result = subprocess.run([sys.executable, "-m", "hara", "info", str(tmp_path / "x.h5")],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip() == f"hara: error: {tmp_path / 'x.h5'}: no such file."
