"""Motive CSV exports: real files checked against their own cells, synthetic files for every rule."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from io_test_files import TEST_DATA, random_quaternions, real, write_motive_csv
from scipy.spatial.transform import Rotation

from hara.errors import HaraInputError
from hara.importers import import_motive_csv, load_body_mapping, read_motive_csv
from hara.importers.bodies import convert_up_axis
from hara.scene import parse_scene

POOL = "optitrack_motive_csv_pool_experiment"
POOL_BODIES = ["Right Hand", "Right Forearm", "Right Upper Arm", "Cue Stick", "Cue Ball 1"]


def _cells(path, line):
    with open(path, newline="", encoding="utf-8") as handle:
        for number, row in enumerate(csv.reader(handle), start=1):
            if number == line:
                return row
    raise AssertionError(f"{path} has no line {line}")


def _z_up_from_y_up(position_mm, quaternion):
    """Slow reference: the rotation C = +90 deg about x applied to the world and the body frame."""
    turn = Rotation.from_euler("x", 90, degrees=True)
    position = turn.apply(np.asarray(position_mm) / 1000.0)
    rotation = turn * Rotation.from_quat(quaternion) * turn.inv()
    return position, rotation


# --------------------------------------------------------------------------------------
# Real exports


def test_pool_take_decodes_the_files_own_cells():
    path = real(POOL, "optitrack_2019-12-02_original_motive_format.csv")
    take = read_motive_csv(path)
    assert len(take) == 3856 and take.export_frame_rate_hz == 120.0
    assert [b.name for b in take.bodies] == POOL_BODIES
    assert all(b.type == "Rigid Body" for b in take.bodies) and not take.markers
    assert take.length_unit == "mm" and take.rotation_type == "Quaternion"
    row = _cells(path, 100)  # frame 92
    assert take.frame_numbers[92] == int(row[0]) == 92
    assert take.times_s[92] == pytest.approx(float(row[1]))
    cue = take.body("Cue Stick")  # columns 24..30 (1-based): rotation X Y Z W, position X Y Z
    np.testing.assert_array_equal(take.rotations[92, cue], [float(c) for c in row[23:27]])
    np.testing.assert_array_equal(take.positions[92, cue], [float(c) for c in row[27:30]])
    assert take.times_s[-1] == pytest.approx(32.125)


def test_pool_import_converts_mm_and_y_up_to_metres_and_z_up():
    path = real(POOL, "optitrack_2019-12-02_original_motive_format.csv")
    result = import_motive_csv(path)
    rec, report = result.recording, result.report
    assert len(rec) == 3856 and rec.frame_rate_hz == pytest.approx(120.0)
    assert rec.scene.object_names == tuple(POOL_BODIES)
    assert report.assumption("length units").value == "millimetres"
    assert "header" in report.assumption("length units").basis
    assert report.assumption("frame rate").value == "120 Hz"
    assert "z up" in report.assumption("up axis").value
    assert any("no scene given" in note for note in report.notes)
    row = _cells(path, 8)  # frame 0
    quaternion, position = [float(c) for c in row[2:6]], [float(c) for c in row[6:9]]
    want_position, want_rotation = _z_up_from_y_up(position, quaternion)
    np.testing.assert_allclose(rec.object_poses[0, 0, :3], want_position, atol=1e-12)
    got = Rotation.from_quat(rec.object_poses[0, 0, 3:])
    assert (got.inv() * want_rotation).magnitude() < 1e-9
    assert rec.start_time_unix > 1.5e9  # 2019-12-02 15:00:20.782


def test_spreadsheet_resaved_take_reads_the_same_as_the_original():
    original = read_motive_csv(real(POOL, "optitrack_2019-12-02_original_motive_format.csv"))
    resaved = read_motive_csv(real(POOL, "optitrack_2019-12-02_HEAD_resaved.csv"))
    assert resaved.header["Export Frame Rate"] == "120" and original.header["Export Frame Rate"] == "120.000000"
    assert [b.name for b in resaved.bodies] == [b.name for b in original.bodies]
    np.testing.assert_array_equal(resaved.times_s, original.times_s)
    np.testing.assert_array_equal(resaved.rotations, original.rotations)
    # Someone also edited five positions before re-saving (x = 0, z = 100, 200, ...): exactly those differ.
    differ = np.argwhere(resaved.positions != original.positions)
    assert differ.tolist() == [[20, 0, 0], [20, 0, 2], [34, 1, 0], [34, 1, 2], [50, 2, 0], [50, 2, 2],
                               [66, 3, 0], [66, 3, 2], [81, 4, 0], [81, 4, 2]]
    edited = resaved.positions[[20, 34, 50, 66, 81], [0, 1, 2, 3, 4]]
    np.testing.assert_array_equal(edited[:, [0, 2]], [[0, 100], [0, 200], [0, 300], [0, 400], [0, 500]])


def test_older_pool_take():
    path = real(POOL, "optitrack_2019-11-22.csv")
    take = read_motive_csv(path)
    assert len(take) == 1451 and [b.name for b in take.bodies] == ["Cue Ball"]
    row = _cells(path, 1458)  # the last frame
    assert take.frame_numbers[-1] == 1450
    np.testing.assert_array_equal(take.positions[-1, 0], [float(c) for c in row[6:9]])


@pytest.mark.parametrize("folder", ["real", "copy"])
def test_markers_only_export_reads_its_gaps_but_is_not_a_session(folder):
    if folder == "real":
        path = real("optitrack_motive_csv_ha5dzs", "test_markers_enabled.csv")
        frames = 1353
    else:
        path = TEST_DATA / "ha5dzs_motive" / "test_markers_enabled_first120.csv"
        frames = 120
    take = read_motive_csv(path)
    assert len(take) == frames and take.export_frame_rate_hz == 360.0 and not take.bodies
    assert len(take.markers) == 18 and take.markers[0].name == "Unlabeled 1036"
    row = _cells(path, 8)
    np.testing.assert_array_equal(take.marker_positions[0, 0], [float(c) for c in row[2:5]])
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))[7:]
    blank = sum(1 for r in rows for c in r[2:56] if c == "") + sum(56 - len(r) for r in rows)
    assert np.isnan(take.marker_positions).sum() == blank > 0
    with pytest.raises(HaraInputError, match=r"test_markers_enabled.*line 7: .*no rigid bodies.*18 markers, positions only"):
        import_motive_csv(path)


@pytest.mark.parametrize("folder", ["real", "copy"])
def test_export_without_columns(folder):
    if folder == "real":
        path = real("optitrack_motive_csv_ha5dzs", "test_default.csv")
    else:
        path = TEST_DATA / "ha5dzs_motive" / "test_default.csv"
    take = read_motive_csv(path)
    assert len(take) == 1353 and take.export_frame_rate_hz == 360.0 and not take.bodies and not take.markers
    assert take.times_s[1] == pytest.approx(0.003)  # Motive rounds the Time column to the millisecond
    with pytest.raises(HaraInputError, match=r"test_default.csv, line 7: .*only Frame and Time"):
        import_motive_csv(path)


# --------------------------------------------------------------------------------------
# Synthetic exports: every rule


@pytest.fixture
def two_bodies(tmp_path):
    rng = np.random.default_rng(3)
    times = np.arange(12) / 120.0
    positions = rng.uniform(-1500, 1500, (12, 2, 3))
    rotations = random_quaternions(rng, (12, 2))
    bodies = [("Rigid Body", "cup", "3"), ("Rigid Body", "Bowl Big", "4")]
    return tmp_path, bodies, times, positions, rotations


SCENE = parse_scene({
    "name": "lab",
    "objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]}, 4: {"name": "bowl", "size": [0.2, 0.2, 0.06]},
                7: {"name": "box", "size": [0.2, 0.15, 0.13]}},
    "skeleton": {"rigid_bodies": {"LHand": 11}},
}, source="lab.yaml")


def test_rigid_bodies_map_by_id_and_name_and_untracked_objects_are_nan(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    result = import_motive_csv(path, scene=SCENE)
    rec = result.recording
    assert dict(result.report.mapped) == {"cup": "object cup (by id 3)", "Bowl Big": "object bowl (by id 4)"}
    assert "object box" in result.report.untracked
    assert np.isnan(rec.object_poses[:, SCENE.index("box")]).all()
    expected = convert_up_axis(np.concatenate([positions / 1000, rotations], axis=2), "y")
    np.testing.assert_allclose(rec.object_poses[:, :2], expected, atol=2e-6)  # 6 decimals in the file


def test_up_z_keeps_the_axes_and_metres_are_read_from_the_header(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions / 1000, rotations, length_units="Meters")
    rec = import_motive_csv(path, scene=SCENE, up="z").recording
    np.testing.assert_allclose(rec.object_poses[:, 0, :3], positions[:, 0] / 1000, atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(rec.object_poses[:, 0, 3:] * rotations[:, 0], axis=1)), 1, atol=1e-6)


def test_units_are_guessed_and_said_when_the_header_names_none_and_can_be_overridden(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations, length_units=None)
    report = import_motive_csv(path, scene=SCENE).report
    units = report.assumption("length units")
    assert units.guessed and units.value == "millimetres" and "guessed" in units.basis
    assert "guessed  length units: millimetres" in report.format()
    rec = import_motive_csv(path, scene=SCENE, units="cm", up="z").recording
    np.testing.assert_allclose(rec.object_poses[0, 0, :3], positions[0, 0] / 100, atol=1e-9)


def test_frame_rate_falls_back_to_the_capture_rate_and_can_be_given(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations, export_rate=None)
    report = import_motive_csv(path, scene=SCENE).report
    assert report.frame_rate_hz == 120.0 and "Capture Frame Rate" in report.assumption("frame rate").basis
    result = import_motive_csv(path, scene=SCENE, rate_hz=60.0)
    np.testing.assert_allclose(result.recording.times_s, np.arange(12) / 60.0)
    assert result.report.assumption("frame rate").basis == "given (the header says 120 Hz)"


@pytest.mark.parametrize("order", ["XYZ", "ZYX", "YXZ"])
def test_euler_exports_become_the_same_quaternions(tmp_path, order):
    rng = np.random.default_rng(5)
    times = np.arange(6) / 120.0
    truth = Rotation.from_quat(random_quaternions(rng, (6,)))
    angles_in_order = truth.as_euler(order, degrees=True)  # intrinsic, in the order's sequence
    columns = np.empty_like(angles_in_order)
    for i, axis in enumerate(order):
        columns[:, "XYZ".index(axis)] = angles_in_order[:, i]  # Motive writes X, Y, Z columns
    path = write_motive_csv(tmp_path / "euler.csv", [("Rigid Body", "cup", "3")], times,
                            rng.uniform(0, 100, (6, 1, 3)), columns[:, None], rotation_type=order)
    result = import_motive_csv(path, scene=SCENE, up="z")
    got = Rotation.from_quat(result.recording.object_poses[:, 0, 3:])
    assert np.all((got.inv() * truth).magnitude() < 1e-5)
    assert f"order {order}, intrinsic" in result.report.assumption("rotations").value


def test_blank_cells_are_gaps(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    positions = positions.copy()
    positions[4:7, 1, 0] = np.nan  # one blank cell per frame is enough to lose the pose
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    result = import_motive_csv(path, scene=SCENE)
    poses = result.recording.object_poses[:, SCENE.index("bowl")]
    assert np.isnan(poses[4:7]).all() and np.isfinite(poses[[3, 7]]).all()
    assert "Bowl Big: 3 of 12 frames blank (NaN)" in result.report.notes


def test_skeleton_bones_map_to_joints_and_stand_in_rigid_bodies_by_id(tmp_path):
    rng = np.random.default_rng(7)
    bodies = [("Bone", "Skeleton 001_Head", "1"), ("Bone", "Skeleton 001_RHand", "2"),
              ("Rigid Body", "left glove", "11"), ("Rigid Body", "cup", "3")]
    times = np.arange(5) / 120.0
    path = write_motive_csv(tmp_path / "skel.csv", bodies, times, rng.uniform(0, 900, (5, 4, 3)),
                            random_quaternions(rng, (5, 4)))
    result = import_motive_csv(path, scene=SCENE)
    mapped = dict(result.report.mapped)
    assert mapped["Skeleton 001_Head"] == "joint Head (by bone name)"
    assert mapped["left glove"] == "joint LHand (by id 11 (stand-in rigid body))"
    joints = SCENE.skeleton.joints
    assert np.isfinite(result.recording.joint_poses[:, [joints.index(j) for j in ("Head", "RHand", "LHand")]]).all()
    assert np.isnan(result.recording.joint_poses[:, joints.index("Hip")]).all()


def test_a_mapping_file_maps_differing_names_and_drops_with_null(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    bodies = [("Rigid Body", "Mug", "GUID-A"), ("Rigid Body", "Wand", "GUID-B")]
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    (tmp_path / "map.yaml").write_text("bodies:\n  GUID-A: cup\n  Wand: null\n")
    result = import_motive_csv(path, scene=SCENE, mapping=load_body_mapping(tmp_path / "map.yaml"))
    assert dict(result.report.mapped) == {"Mug": "object cup (by mapping file)"}
    assert result.report.dropped == ("rigid body 'Wand' (null in the mapping file)",)


def test_unknown_body_is_refused_naming_file_line_and_column(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    bodies = [("Rigid Body", "cup", "GUID"), ("Rigid Body", "Calibration Wand", "GUID2")]
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    with pytest.raises(HaraInputError, match=r"take.csv, line 4, column 10: the rigid body 'Calibration Wand' "
                                             r"matches no object.*--drop-unmapped"):
        import_motive_csv(path, scene=SCENE)
    result = import_motive_csv(path, scene=SCENE, drop_unmapped=True)
    assert "rigid body 'Calibration Wand' (matches no object or joint of the scene)" in result.report.dropped


def test_mapping_file_errors_name_the_mapping_line(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    (tmp_path / "map.yaml").write_text("bodies:\n  cup: cup\n  Bowl Big: bowl\n  Cup Lid: box\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 4: the body 'Cup Lid' is not in .*take.csv"):
        import_motive_csv(path, scene=SCENE, mapping=load_body_mapping(tmp_path / "map.yaml"))
    (tmp_path / "map.yaml").write_text("bodies:\n  cup: cup\n  Bowl Big: teapot\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 3: 'teapot' is neither an object nor a joint"):
        import_motive_csv(path, scene=SCENE, mapping=load_body_mapping(tmp_path / "map.yaml"))
    (tmp_path / "map.yaml").write_text("bodies:\n  cup: [1, 2]\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: a body must map to"):
        load_body_mapping(tmp_path / "map.yaml")


def test_two_bodies_on_one_object_are_refused(two_bodies):
    tmp_path, _, times, positions, rotations = two_bodies
    bodies = [("Rigid Body", "cup", "3"), ("Rigid Body", "Cup", "9")]
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    with pytest.raises(HaraInputError, match=r"line 4, column 10: .*'Cup' and the rigid body 'cup' both map"):
        import_motive_csv(path, scene=SCENE)


# --------------------------------------------------------------------------------------
# Malformed files


def _lines(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    return path, path.read_text().splitlines()


def test_truncated_file_is_refused_with_its_last_line(two_bodies):
    path, lines = _lines(two_bodies)
    path.write_text("\n".join(lines)[:-25])  # cut inside the last row, no final line break
    with pytest.raises(HaraInputError, match=r"take.csv, line 19: the last row has \d+ of 16 cells.*truncated"):
        read_motive_csv(path)


def test_file_ending_early_is_refused_through_the_frame_count(two_bodies):
    path, lines = _lines(two_bodies)
    path.write_text("\n".join(lines[:-4]) + "\n")
    with pytest.raises(HaraInputError, match=r"take.csv, line 15: .*after 8 frames.*'Total Exported Frames' 12"):
        read_motive_csv(path)


def test_missing_header_row_is_refused_naming_the_line(two_bodies):
    path, lines = _lines(two_bodies)
    path.write_text("\n".join(lines[:3] + lines[4:]) + "\n")  # no Name row
    with pytest.raises(HaraInputError, match=r"take.csv, line 4: expected Motive's 'Name' header row"):
        read_motive_csv(path)
    path.write_text("\n".join(lines[1:]) + "\n")
    with pytest.raises(HaraInputError, match=r"take.csv, line 1: not a Motive CSV export"):
        read_motive_csv(path)
    path.write_text("\n".join(lines[:6] + lines[7:]) + "\n")  # no column titles
    with pytest.raises(HaraInputError, match=r"take.csv, line 7: expected the column titles"):
        read_motive_csv(path)


def test_a_cell_that_is_not_a_number_is_refused_with_line_and_column(two_bodies):
    path, lines = _lines(two_bodies)
    cells = lines[10].split(",")
    cells[4] = "0,5".replace(",", ";")
    lines[10] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(HaraInputError, match=r"take.csv, line 11, column 5 \(Z\): '0;5' is not a number"):
        read_motive_csv(path)


def test_frame_times_that_go_back_are_refused(two_bodies):
    path, lines = _lines(two_bodies)
    cells = lines[12].split(",")
    cells[1] = "0.0"
    lines[12] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(HaraInputError, match=r"take.csv, line 13: frame times must increase"):
        read_motive_csv(path)


def test_a_missing_blank_row_and_short_rows_are_tolerated(two_bodies):
    tmp_path, bodies, times, positions, rotations = two_bodies
    positions = positions.copy()
    positions[5, 1, 2] = np.nan  # the last cell of row 5 is blank ...
    path = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations, blank_row_after_header=False)
    lines = path.read_text().splitlines()
    lines[6 + 5] = lines[6 + 5].rstrip(",")  # ... and a spreadsheet dropped it
    path.write_text("\n".join(lines) + "\n")
    take = read_motive_csv(path)
    assert take.short_rows == 1 and np.isnan(take.positions[5, 1, 2]) and len(take) == 12


def test_motive_2_columns_beside_the_pose_are_left_out(tmp_path):
    """Mean Marker Error per rigid body and Rigid Body Marker columns (with Marker Quality)."""
    header = ("Format Version,1.23,Take Name,t,Capture Frame Rate,100,Export Frame Rate,100,Total Exported Frames,2,"
              "Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global")
    types = ",Type," + ",".join(["Rigid Body"] * 8 + ["Rigid Body Marker"] * 4)
    names = ",Name," + ",".join(["cup"] * 8 + ["cup:Marker1"] * 4)
    ids = ",ID," + ",".join(["3"] * 8 + ["3:1"] * 4)
    kinds = ",," + ",".join(["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"] + ["Position"] * 3
                            + ["Marker Quality"])
    titles = "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,"
    rows = ["0,0.00,0,0,0,1,0.1,0.2,0.3,0.0001,0.11,0.2,0.3,1", "1,0.01,0,0,0,1,0.1,0.2,0.4,0.0002,0.11,0.2,0.4,1"]
    path = tmp_path / "m2.csv"
    path.write_text("\n".join([header, "", types, names, ids, kinds, titles, *rows]) + "\n")
    take = read_motive_csv(path)
    assert [b.name for b in take.bodies] == ["cup"] and [m.name for m in take.markers] == ["cup:Marker1"]
    result = import_motive_csv(path, scene=SCENE, up="z")
    np.testing.assert_allclose(result.recording.object_poses[1, 0], [0.1, 0.2, 0.4, 0, 0, 0, 1])
    assert "1 markers (hara imports rigid bodies and bones, not single markers)" in result.report.dropped
