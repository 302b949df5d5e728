"""`hara import ...` as a user meets it: reports on stdout, one-line errors naming file and line, exit 2."""

from __future__ import annotations

import re

import numpy as np
import pytest
from io_test_files import lab_scene_yaml, random_quaternions, write_motive_csv

from hara.cli import main
from hara.recording_file import read_recording, write_recording
from hara_testing import make_recording


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def take(tmp_path):
    rng = np.random.default_rng(8)
    times = np.arange(240) / 120.0
    bodies = [("Rigid Body", "cup", "3"), ("Rigid Body", "bowl", "4")]
    return write_motive_csv(tmp_path / "take.csv", bodies, times, rng.uniform(-900, 900, (240, 2, 3)),
                            random_quaternions(rng, (240, 2)))


def test_motive_import_prints_its_assumptions_and_writes_the_session(tmp_path, capsys, take):
    (tmp_path / "lab.yaml").write_text(lab_scene_yaml())
    status, out, err = run(capsys, "import", "motive-csv", take, "--scene", tmp_path / "lab.yaml",
                           "--out", tmp_path / "s.h5")
    assert status == 0, err
    assert "motive-csv: " in out and "240 frames at 120 Hz" in out
    assert "assumed  up axis: y up, rotated to hara's z up" in out and "override with --up" in out
    assert "mapped   cup -> object cup (by id 3)" in out and "wrote" in out
    rec = read_recording(tmp_path / "s.h5")
    assert len(rec) == 240 and rec.source == "import" and "import.motive_csv" in rec.metadata
    status, _, err = run(capsys, "import", "motive-csv", take, "--out", tmp_path / "s.h5")
    assert status == 2 and "s.h5: already exists; pass --force" in err


def test_without_a_scene_one_is_made_and_can_be_saved(tmp_path, capsys, take):
    status, out, err = run(capsys, "import", "motive-csv", take, "--out", tmp_path / "s.h5",
                           "--save-scene", tmp_path / "scene.yaml")
    assert status == 0, err
    assert "no scene given: made one of the file's 2 rigid bodies" in out
    status, out, err = run(capsys, "scene", "check", tmp_path / "scene.yaml")
    assert status == 0 and "cup" in out and "bowl" in out


@pytest.mark.parametrize(("edit", "message"), [
    (lambda lines: lines[:-1] + [lines[-1][:30]], r"take.csv, line 247: the last row has \d+ of 16 cells"),
    (lambda lines: lines[:3] + lines[4:], r"take.csv, line 4: expected Motive's 'Name' header row"),
    (lambda lines: lines[:3] + [lines[3].replace("bowl", "teapot"), lines[4].replace(",4", ",44")] + lines[5:],
     r"take.csv, line 4, column 10: the rigid body 'teapot' matches no object"),
])
def test_malformed_motive_files_exit_2_naming_the_line(tmp_path, capsys, take, edit, message):
    (tmp_path / "lab.yaml").write_text(lab_scene_yaml())
    lines = take.read_text().splitlines()
    take.write_text("\n".join(edit(lines)))
    status, out, err = run(capsys, "import", "motive-csv", take, "--scene", tmp_path / "lab.yaml",
                           "--out", tmp_path / "s.h5")
    assert status == 2 and out == ""
    assert err.startswith("hara: error: ") and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not (tmp_path / "s.h5").exists()


def test_label_row_outside_the_recording_exits_2(tmp_path, capsys):
    session = tmp_path / "s.h5"
    write_recording(session, make_recording(240).with_labels(None))  # 2 s
    (tmp_path / "l.csv").write_text("start_s,end_s,label\n0,1,a\n1.5,2.5,b\n")
    status, _, err = run(capsys, "import", "labels", tmp_path / "l.csv", "--into", session, "--force")
    assert status == 2 and "l.csv, line 3: the segment 1.5 to 2.5 s lies outside the recording" in err
    status, _, err = run(capsys, "import", "labels", tmp_path / "l.csv", "--into", session)
    assert status == 2 and "give --out NEW_SESSION to write a new file, or --force" in err
    (tmp_path / "l.csv").write_text("start_s,end_s,label\n0,1,a\n1.5,2.0,b\n")
    status, out, err = run(capsys, "import", "labels", tmp_path / "l.csv", "--into", session, "--force")
    assert status == 0, err
    assert read_recording(session).labels.vocabulary.names == ("null", "a", "b")
    assert "'null' was added at id 0" in out


def test_pupil_import_keeps_the_session_when_it_fails(tmp_path, capsys, take):
    (tmp_path / "lab.yaml").write_text(lab_scene_yaml(headset=10, stand_in={"Head": 10}))
    session = tmp_path / "s.h5"
    assert run(capsys, "import", "motive-csv", take, "--scene", tmp_path / "lab.yaml", "--out", session)[0] == 0
    before = session.read_bytes()
    export = tmp_path / "export"
    export.mkdir()
    (export / "gaze_positions.csv").write_text("gaze_timestamp,confidence\n1.0,0.9\n1.1")
    status, _, err = run(capsys, "import", "pupil", export, "--into", session, "--force", "--clock-offset", "0")
    assert status == 2 and "gaze_positions.csv, line 3: 1 cells where the header has 2; the file is truncated" in err
    assert session.read_bytes() == before
    (export / "gaze_positions.csv").write_text("gaze_timestamp,confidence\n1.0,0.9\n")
    status, _, err = run(capsys, "import", "pupil", export, "--into", session, "--force")
    assert status == 2 and "exactly one way" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export", "lab.yaml", "s.h5", "take.csv"]


def test_table_and_rosbag_commands(tmp_path, capsys):
    (tmp_path / "t.csv").write_text("time_s,body,x,y,z,qx,qy,qz,qw\n0,cup,1,2,0.5,0,0,0,1\n0.01,cup,1,2,0.6,0,0,0,1\n")
    status, out, err = run(capsys, "import", "table", tmp_path / "t.csv", "--out", tmp_path / "t.h5")
    assert status == 0, err
    assert "assumed  layout: long" in out
    np.testing.assert_allclose(read_recording(tmp_path / "t.h5").object_poses[1, 0, :3], [1, 2, 0.6])
    status, out, err = run(capsys, "export", tmp_path / "t.h5", "--to", "mcap", "--out", tmp_path / "t.mcap")
    assert status == 0, err
    status, out, err = run(capsys, "import", "rosbag", tmp_path / "t.mcap", "--topics")
    assert status == 0 and "/hara/objects/cup/pose" in out and "geometry_msgs/msg/PoseStamped" in out
    status, _, err = run(capsys, "import", "rosbag", tmp_path / "t.mcap", "--out", tmp_path / "b.h5")
    assert status == 2 and "give --scene and --out, and --map unless hara exported the bag" in err
    # hara's own export comes back without a hand-written bag map: its pose topics, matched by name.
    exported = read_recording(tmp_path / "t.h5")
    (tmp_path / "t-scene.yaml").write_text(exported.scene.to_yaml())
    status, out, err = run(capsys, "import", "rosbag", tmp_path / "t.mcap", "--scene", tmp_path / "t-scene.yaml",
                           "--out", tmp_path / "b.h5")
    assert status == 0, err
    back = read_recording(tmp_path / "b.h5")
    np.testing.assert_allclose(back.object_poses[:, 0, :3], exported.object_poses[:, 0, :3], atol=1e-6)
    other = tmp_path / "other-scene.yaml"
    other.write_text(exported.scene.to_yaml().replace("cup", "kettle"))
    status, _, err = run(capsys, "import", "rosbag", tmp_path / "t.mcap", "--scene", other, "--out",
                         tmp_path / "c.h5")
    assert status == 2 and "not a bag hara exported" in err and "--map" in err
