"""`--to csv`: a folder of tables that the table importer reads back to the same session."""

from __future__ import annotations

import numpy as np
import pytest

from hara.cli import main
from hara.errors import HaraInputError
from hara.exporters import write_csv_folder
from hara.importers import import_pose_table
from hara.labels import Segments, read_labels_csv
from hara.recording import Recording
from hara.recording_file import write_recording
from hara.scene import load_scene
from hara_testing import make_recording


@pytest.fixture
def recording():
    rec = make_recording(60, seed=2)
    joints = rec.joint_poses.copy()
    joints[5:9, 3] = np.nan
    return Recording(rec.scene, rec.times_s, rec.object_poses, joints, gaze=rec.gaze, labels=rec.labels,
                     source="test")


def test_csv_folder_round_trips_through_the_table_importer(tmp_path, recording):
    predictions = Segments.from_labels([0.0, 0.25, 0.5], ["pouring", "drinking"])
    folder = write_csv_folder(recording, tmp_path / "out", predictions=predictions)
    assert sorted(p.name for p in folder.iterdir()) == ["gaze.csv", "labels.csv", "poses.csv", "predictions.csv",
                                                         "scene.yaml"]
    scene = load_scene(folder / "scene.yaml")
    assert scene == recording.scene
    back = import_pose_table(folder / "poses.csv", scene=scene, units="m").recording
    np.testing.assert_allclose(back.times_s, recording.times_s, atol=1e-9)
    np.testing.assert_allclose(back.object_poses, recording.object_poses, atol=1e-8)
    np.testing.assert_allclose(back.joint_poses, recording.joint_poses, atol=1e-8)  # NaN where NaN
    labels = read_labels_csv(folder / "labels.csv", duration_s=recording.duration_s)
    np.testing.assert_allclose(labels.boundaries_s, recording.labels.boundaries_s, atol=1e-6)
    gaze = np.loadtxt(folder / "gaze.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(gaze[:, 4:7], recording.gaze.far_points, rtol=1e-8)
    assert (folder / "predictions.csv").read_text().splitlines()[1] == "0.000000,0.250000,pouring"


def test_csv_folder_refuses_to_overwrite_without_force(tmp_path, recording, capsys):
    write_csv_folder(recording, tmp_path / "out")
    with pytest.raises(HaraInputError, match=r"out: already exists; pass --force"):
        write_csv_folder(recording, tmp_path / "out")
    write_csv_folder(recording.with_labels(None), tmp_path / "out", force=True)
    assert not (tmp_path / "out" / "labels.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    session = tmp_path / "s.h5"
    write_recording(session, recording)
    assert main(["export", str(session), "--to", "csv", "--out", str(tmp_path / "csv")]) == 0
    assert (tmp_path / "csv" / "poses.csv").is_file()
    assert main(["export", str(tmp_path / "missing.h5"), "--to", "csv", "--out", str(tmp_path / "x")]) == 2
    assert "missing.h5: no such file" in capsys.readouterr().err


def test_the_csv_folder_gets_the_usual_permissions(tmp_path, recording):
    import os

    umask = os.umask(0o022)
    try:
        out = write_csv_folder(recording, tmp_path / "tables")
    finally:
        os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o755
