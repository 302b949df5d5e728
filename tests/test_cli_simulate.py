"""`hara simulate` as a user runs it."""

import json

import numpy as np

from hara.cli import main
from hara.recording_file import read_recording


def test_simulate_writes_labeled_sessions(tmp_path, capsys):
    out = tmp_path / "sim"
    status = main(["simulate", "--minutes", "0.5", "--sessions", "2", "--seed", "4", "--out", str(out)])
    _, err = capsys.readouterr()
    assert status == 0, err
    files = sorted(out.glob("*.h5"))
    assert [f.name for f in files] == ["session_000.h5", "session_001.h5"]
    first = read_recording(files[0])
    assert first.source == "simulator"
    assert abs(first.frame_rate_hz - 120.0) < 1e-6
    assert abs(first.duration_s - 15.0) < 0.1
    assert first.labels is not None and len(first.labels) > 2
    assert main(["info", "--json", str(files[1])]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == len(read_recording(files[1]))
    # the same seed gives the same file content; an existing file is not overwritten
    status = main(["simulate", "--minutes", "0.5", "--sessions", "2", "--seed", "4", "--out", str(out)])
    assert status == 2
    assert "session_000.h5: already exists; pass --force" in capsys.readouterr().err
    assert main(["simulate", "--minutes", "0.5", "--sessions", "2", "--seed", "4", "--out", str(out), "--force"]) == 0
    again = read_recording(files[0])
    np.testing.assert_array_equal(again.object_poses, first.object_poses)


def test_invalid_scenario_names_the_key_and_allowed_values(tmp_path, capsys):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("gaze:\n  leed_s: 0.5\n")
    status = main(["simulate", "--minutes", "0.5", "--out", str(tmp_path / "o"), "--scenario", str(scenario)])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1
    assert "scenario.yaml" in err and "'leed_s'" in err and "lead_s" in err
    assert not (tmp_path / "o").exists()


def test_simulate_writes_chunk_by_chunk_what_simulate_session_gives(tmp_path, capsys):
    from hara.sim import simulate_session

    out = tmp_path / "sim"
    assert main(["simulate", "--minutes", "0.4", "--seed", "2", "--out", str(out)]) == 0
    assert "session_000.h5 (0.4 min, 2880 frames)" in capsys.readouterr().out
    written = read_recording(out / "session_000.h5")
    expected = simulate_session(duration_s=24.0, seed=2)
    as_stored = np.float32  # the file stores poses as float32
    np.testing.assert_array_equal(written.times_s, expected.times_s)
    np.testing.assert_array_equal(written.object_poses, expected.object_poses.astype(as_stored))
    np.testing.assert_array_equal(written.joint_poses, expected.joint_poses.astype(as_stored))
    np.testing.assert_array_equal(written.gaze.times_s, expected.gaze.times_s)
    np.testing.assert_array_equal(written.gaze.far_points, expected.gaze.far_points.astype(as_stored))
    assert written.labels is not None and expected.labels is not None
    np.testing.assert_array_equal(written.labels.boundaries_s, expected.labels.boundaries_s)
    np.testing.assert_array_equal(written.labels.label_ids, expected.labels.label_ids)
    assert written.metadata == expected.metadata
