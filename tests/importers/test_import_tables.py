"""Generic pose tables: long and wide, CSV and Parquet."""

from __future__ import annotations

import warnings

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from io_test_files import random_quaternions

from hara.errors import HaraInputError
from hara.importers import import_pose_table
from hara.importers.bodies import convert_up_axis, normalize_quaternions
from hara.scene import parse_scene

SCENE = parse_scene({"name": "lab", "objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]},
                                                4: {"name": "bowl", "size": [0.2, 0.2, 0.06]}}}, source="lab.yaml")


@pytest.fixture
def poses():
    rng = np.random.default_rng(2)
    times = np.arange(8) / 100.0
    values = np.concatenate([rng.uniform(-1, 1, (8, 2, 3)), random_quaternions(rng, (8, 2))], axis=2)
    return times, values


def _long_csv(path, times, values, names=("cup", "bowl"), *, valid=None):
    lines = ["time_s,body,x,y,z,qx,qy,qz,qw" + (",valid" if valid is not None else "")]
    for i, t in enumerate(times):
        for b, name in enumerate(names):
            cells = ",".join(repr(float(v)) for v in values[i, b])
            flag = f",{int(valid[i, b])}" if valid is not None else ""
            lines.append(f"{float(t)!r},{name},{cells}{flag}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _wide_columns(times, values, names=("cup", "bowl"), sep="."):
    columns = {"time_s": times}
    for b, name in enumerate(names):
        for k, field in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw")):
            columns[f"{name}{sep}{field}"] = values[:, b, k]
    return columns


def test_long_csv_with_a_valid_column(tmp_path, poses):
    times, values = poses
    valid = np.ones((8, 2), dtype=bool)
    valid[3, 1] = False
    result = import_pose_table(_long_csv(tmp_path / "long.csv", times, values, valid=valid), scene=SCENE)
    rec = result.recording
    np.testing.assert_allclose(rec.times_s, times)
    np.testing.assert_allclose(rec.object_poses[:, 0], values[:, 0], atol=1e-12)
    assert np.isnan(rec.object_poses[3, 1]).all() and np.isfinite(rec.object_poses[4, 1]).all()
    assert result.report.assumption("layout").value == "long"
    assert result.report.assumption("length units").value == "metres"
    assert result.report.frame_rate_hz == pytest.approx(100.0)


@pytest.mark.parametrize("sep", [".", "_", ":"])
def test_wide_csv(tmp_path, poses, sep):
    times, values = poses
    columns = _wide_columns(times, values, sep=sep)
    lines = [",".join(columns)] + [",".join(repr(float(columns[c][i])) for c in columns) for i in range(8)]
    (tmp_path / "wide.csv").write_text("\n".join(lines) + "\n")
    result = import_pose_table(tmp_path / "wide.csv", scene=SCENE)
    np.testing.assert_allclose(result.recording.object_poses, values, atol=1e-12)
    assert result.report.assumption("layout").value == "wide"


def test_parquet_long_and_wide(tmp_path, poses):
    times, values = poses
    pq.write_table(pa.table(_wide_columns(times, values)), tmp_path / "wide.parquet")
    wide = import_pose_table(tmp_path / "wide.parquet", scene=SCENE).recording
    np.testing.assert_allclose(wide.object_poses, values)
    rows = {"time_s": np.repeat(times, 2), "body": ["cup", "bowl"] * 8}
    for k, field in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw")):
        rows[field] = values[:, :, k].reshape(-1)
    pq.write_table(pa.table(rows), tmp_path / "long.parquet")
    long = import_pose_table(tmp_path / "long.parquet", scene=SCENE).recording
    np.testing.assert_allclose(long.object_poses, values)


def test_millimetres_y_up_and_a_generated_scene(tmp_path, poses):
    times, values = poses
    in_mm = values.copy()
    in_mm[..., :3] *= 1000
    path = _long_csv(tmp_path / "long.csv", times, in_mm, names=("Mug", "Plate"))
    result = import_pose_table(path, units="mm", up="y")
    assert result.recording.scene.object_names == ("Mug", "Plate")
    expected = convert_up_axis(values, "y")
    np.testing.assert_allclose(result.recording.object_poses, expected, atol=1e-9)
    guessed = import_pose_table(path).report.assumption("length units")
    assert guessed.guessed and guessed.value == "millimetres"


def test_malformed_tables_name_the_file_and_line(tmp_path, poses):
    times, values = poses
    path = _long_csv(tmp_path / "long.csv", times, values)
    lines = path.read_text().splitlines()
    (tmp_path / "cut.csv").write_text("\n".join(lines)[:-20])
    with pytest.raises(HaraInputError, match=r"cut.csv, line 17: \d cells where the header has 9; the file is trunc"):
        import_pose_table(tmp_path / "cut.csv", scene=SCENE)
    (tmp_path / "twice.csv").write_text("\n".join(lines + [lines[3]]) + "\n")
    with pytest.raises(HaraInputError, match=r"twice.csv, line 18: a second row for 'cup' at 0.01 s"):
        import_pose_table(tmp_path / "twice.csv", scene=SCENE)
    (tmp_path / "stranger.csv").write_text("\n".join(lines[:5] + [lines[5].replace("cup", "teapot")]) + "\n")
    with pytest.raises(HaraInputError, match=r"stranger.csv, line 6: the body 'teapot' matches no object"):
        import_pose_table(tmp_path / "stranger.csv", scene=SCENE)
    (tmp_path / "word.csv").write_text("\n".join(lines[:4] + [lines[4].replace(",0.", ",zero", 1)]) + "\n")
    with pytest.raises(HaraInputError, match=r"word.csv, line 5, column 'x': 'zero\d*' is not a number"):
        import_pose_table(tmp_path / "word.csv", scene=SCENE)
    (tmp_path / "notime.csv").write_text("\n".join(["when," + lines[0].split(",", 1)[1]] + lines[1:]) + "\n")
    with pytest.raises(HaraInputError, match=r"notime.csv, line 1: no time column"):
        import_pose_table(tmp_path / "notime.csv", scene=SCENE)
    (tmp_path / "noqw.csv").write_text("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")
    with pytest.raises(HaraInputError, match=r"noqw.csv, line 1: a long table needs .*'qw' is missing"):
        import_pose_table(tmp_path / "noqw.csv", scene=SCENE)


def test_a_quaternion_whose_norm_overflows_is_untracked_not_zero():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "overflow encountered in multiply"
        unit, deviation = normalize_quaternions([[1e308, 0.0, 0.0, 1e308], [0.0, 0.0, 0.0, 2.0]])
    assert np.isnan(unit[0]).all() and unit[1].tolist() == [0.0, 0.0, 0.0, 1.0]
    assert deviation == 1.0
