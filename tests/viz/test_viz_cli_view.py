"""`hara view` and `hara snapshot` as a user meets them: exit status, stdout, stderr, files."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread
from viz_fixtures import make_predictions, rrd_row_counts

import hara.cli.view  # noqa: F401  (adds the commands to the app, as hara.cli does)
from hara.cli import main
from hara.predictions import write_predictions
from hara.recording_file import write_recording
from hara_testing import make_recording


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    recording = make_recording(240)
    session = folder / "s.h5"
    write_recording(session, recording)
    predictions = folder / "p.h5"
    write_predictions(predictions, make_predictions(recording))
    return folder, session, predictions


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_view_without_a_display_saves_next_to_the_session(capsys, files, no_display):
    folder, session, _ = files
    status, out, err = run(capsys, "view", session)
    assert status == 0, err
    assert f"saved {folder / 's.rrd'}" in out and "no display" in out and "rerun " in out
    counts = rrd_row_counts(folder / "s.rrd")
    assert counts[("/world/skeleton", "LineStrips3D:strips")] == 240
    status, _, err = run(capsys, "view", session)
    assert status == 2 and "s.rrd: already exists; pass --force to overwrite it." in err
    assert run(capsys, "view", session, "--force")[0] == 0


def test_view_save_with_predictions_and_heatmaps(capsys, files):
    folder, session, predictions = files
    out_file = folder / "with.rrd"
    status, out, err = run(capsys, "view", session, "--predictions", predictions, "--save", out_file, "--heatmaps",
                           "--rate", "30")
    assert status == 0, err
    assert "--save was given" in out
    counts = rrd_row_counts(out_file)
    assert counts[("/world/skeleton", "LineStrips3D:strips")] == 60  # 2 s at 30 Hz
    assert counts[("/world/gaze", "LineStrips3D:strips")] == 400  # every raw gaze sample
    assert counts[("/scores/pouring", "Scalars:scalars")] == 20
    assert counts[("/world/anticipation/0", "LineStrips3D:strips")] == 2
    assert counts[("/world/objects/table/heatmap", "Boxes3D:colors")] == 20


def test_view_errors_are_one_line_with_status_2(capsys, files):
    folder, session, _ = files
    status, _, err = run(capsys, "view", folder / "nope.h5", "--save", folder / "x.rrd")
    assert status == 2 and err.startswith("hara: error: ") and "nope.h5: no such file" in err
    status, _, err = run(capsys, "view", session, "--predictions", session, "--save", folder / "y.rrd")
    assert status == 2 and "s.h5: is a hara session recording" in err and "not a hara predictions file" in err
    assert len(err.strip().splitlines()) == 1
    status, _, err = run(capsys, "view", session, "--save", folder / "y.txt")
    assert status == 2 and "must end in .rrd" in err


def test_snapshot_writes_a_1200_by_900_png(capsys, files):
    folder, session, predictions = files
    out_file = folder / "frame.png"
    status, out, err = run(capsys, "snapshot", session, "--time", "1.0", "--out", out_file,
                           "--predictions", predictions, "--window", "0.8")
    assert status == 0, err
    assert out.strip() == f"wrote {out_file}"
    image = imread(out_file)
    assert image.shape[:2] == (900, 1200) and np.asarray(image).std() > 0.05
    status, _, err = run(capsys, "snapshot", session, "--time", "1.0", "--out", out_file)
    assert status == 2 and "frame.png: already exists; pass --force" in err
    status, _, err = run(capsys, "snapshot", session, "--time", "1.0", "--out", out_file, "--force", "--size", "400x300")
    assert status == 0 and imread(out_file).shape[:2] == (300, 400)


def test_snapshot_time_outside_gives_the_valid_range(capsys, files):
    folder, session, _ = files
    status, _, err = run(capsys, "snapshot", session, "--time", "5", "--out", folder / "late.png")
    assert status == 2
    assert "The time 5 s lies outside" in err and "s.h5: its frames span 0.000 s to 1.992 s" in err
    assert not (folder / "late.png").exists()
    status, _, err = run(capsys, "snapshot", session, "--time", "1", "--out", folder / "z.png", "--size", "huge")
    assert status == 2 and "WIDTHxHEIGHT" in err


def test_view_with_a_display_opens_the_viewer(capsys, files, monkeypatch):
    _, session, predictions = files
    import hara.viz.rerun_session as rerun_session

    opened = {}

    def fake_spawn(recording, *, predictions, heatmaps, max_rate_hz, recording_name):
        opened.update(frames=len(recording), predictions=predictions is not None, name=recording_name)

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(rerun_session, "spawn_session_viewer", fake_spawn)
    status, out, err = run(capsys, "view", session, "--predictions", predictions)
    assert status == 0, err
    assert opened == {"frames": 240, "predictions": True, "name": "s.h5"}
    assert "opened the Rerun viewer" in out and "saved" not in out
