"""Pupil Player exports: real files decoded, gaze carried into the world, clocks aligned."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest
from io_test_files import TEST_DATA, real
from scipy.spatial.transform import Rotation

from hara.errors import HaraInputError
from hara.importers import ClockSync, import_pupil, read_pupil_gaze_csv
from hara.importers.pupil_export import gaze_rays_in_camera
from hara.recording import GazeStream, Recording
from hara.scene import parse_scene

TUTORIAL = ("pupil_labs_tutorials", "data")
HEADER = ("gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,base_data,gaze_point_3d_x,gaze_point_3d_y,"
          "gaze_point_3d_z,eye_center0_3d_x,eye_center0_3d_y,eye_center0_3d_z,gaze_normal0_x,gaze_normal0_y,"
          "gaze_normal0_z,eye_center1_3d_x,eye_center1_3d_y,eye_center1_3d_z,gaze_normal1_x,gaze_normal1_y,"
          "gaze_normal1_z")


def _rows(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return [r for r in csv.reader(handle) if r]


# --------------------------------------------------------------------------------------
# Real exports


@pytest.mark.parametrize("where", ["real", "copy"])
def test_binocular_tutorial_export(where):
    if where == "real":
        path = real(*TUTORIAL, "gaze_positions.csv")
        count = 9302
    else:
        path = TEST_DATA / "pupil_tutorials" / "gaze_positions_first240.csv"
        count = 240
    gaze = read_pupil_gaze_csv(path)
    rows = _rows(path)
    assert len(gaze) == count == len(rows) - 1
    first = rows[1]
    assert gaze.timestamps_s[0] == float(first[0]) and gaze.world_index[0] == int(first[1])
    assert gaze.confidence[0] == float(first[2])
    np.testing.assert_array_equal(gaze.gaze_points_mm[0], [float(c) for c in first[6:9]])
    np.testing.assert_array_equal(gaze.eye_centers_mm[0], [[float(c) for c in first[9:12]],
                                                           [float(c) for c in first[15:18]]])
    np.testing.assert_array_equal(gaze.gaze_normals[0, 1], [float(c) for c in first[18:21]])
    if where == "real":
        assert gaze.timestamps_s[-1] - gaze.timestamps_s[0] == pytest.approx(39.198164)
        assert gaze.sample_rate_hz == pytest.approx(237.3, abs=0.1)
        assert np.bincount(gaze.eyes_used, minlength=4).tolist() == [0, 1647, 0, 7655]
    origins, far = gaze_rays_in_camera(gaze)
    midpoint = gaze.eye_centers_mm[0].mean(axis=0) / 1000
    np.testing.assert_allclose(origins[0], midpoint)
    towards = gaze.gaze_points_mm[0] / 1000 - midpoint
    np.testing.assert_allclose(far[0], midpoint + 10 * towards / np.linalg.norm(towards))


def test_monocular_export_with_mixed_detectors():
    folder = real("pupil_export_seniorcapstone")
    gaze = read_pupil_gaze_csv(folder)
    rows = _rows(folder / "gaze_positions.csv")
    assert len(gaze) == 2968 == len(rows) - 1
    assert np.bincount(gaze.eyes_used, minlength=4).tolist() == [0, 2968, 0, 0]
    assert np.isnan(gaze.eye_centers_mm[:, 1]).all()
    np.testing.assert_array_equal(gaze.eye_centers_mm[5, 0], [float(c) for c in rows[6][9:12]])
    assert gaze.timestamps_s[0] == pytest.approx(10088.191325)
    assert gaze.sample_rate_hz == pytest.approx(118.4, abs=0.1)


@pytest.mark.parametrize(("name", "count"), [("Saccade_gaze_positions.csv", 2218),
                                             ("SmoothPursuit_gaze_positions.csv", 2774),
                                             ("VOR_gaze_positions.csv", 2226),
                                             ("smooth-pursuit-gaze_positions.csv", 1719)])
def test_bonnenlab_exports_including_one_that_starts_with_an_empty_line(name, count):
    path = real("bonnenlab_eye_movement", name)
    gaze = read_pupil_gaze_csv(path)
    rows = _rows(path)
    assert len(gaze) == count == len(rows) - 1
    assert gaze.timestamps_s[0] == float(rows[1][0])
    assert gaze.sample_rate_hz == pytest.approx(248, abs=1)


def test_second_tutorial_export():
    gaze = read_pupil_gaze_csv(real(*TUTORIAL, "10_merge_fixation_and_blink_ids_into_gaze_dataframe"))
    assert len(gaze) == 2054 and gaze.timestamps_s[0] == pytest.approx(329367.897894)
    assert np.bincount(gaze.eyes_used, minlength=4).tolist() == [0, 294, 171, 1589]


# --------------------------------------------------------------------------------------
# Into a session: headset frame, calibration, clocks

SCENE = parse_scene({
    "name": "lab",
    "objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]}},
    "skeleton": {"rigid_bodies": {"Head": 10}},
    "gaze": {"headset": 10, "eye_in_headset": [0.01, 0.02, 0.03, 0.0, 0.0, 0.3826834, 0.9238795]},
}, source="lab.yaml")


def _session(frames=240, *, start_time_unix=1_700_000_000.0):
    times = np.arange(frames) / 120.0
    angle = np.linspace(0, 1.0, frames)
    head = np.zeros((frames, 7))
    head[:, :3] = np.stack([1 + 0.1 * angle, 2 - 0.2 * angle, 1.6 + 0 * angle], axis=1)
    head[:, 3:] = Rotation.from_euler("z", angle[:, None]).as_quat()
    joints = np.full((frames, len(SCENE.skeleton.joints), 7), np.nan)
    joints[:, SCENE.skeleton.joints.index("Head")] = head
    objects = np.zeros((frames, 1, 7))
    objects[..., 6] = 1
    return Recording(SCENE, times, objects, joints, start_time_unix=start_time_unix, source="test")


def _export(folder, rows, *, trailing_newline=True):
    folder.mkdir(exist_ok=True)
    lines = [HEADER] + [",".join(r) for r in rows]
    (folder / "gaze_positions.csv").write_text("\n".join(lines) + ("\n" if trailing_newline else ""))
    return folder


def _row(t, confidence, point, c0=None, n0=None, c1=None, n1=None):
    def cells(v):
        return [repr(float(x)) for x in v] if v is not None else ["", "", ""]
    return [repr(float(t)), "0", repr(float(confidence)), "0.5", "0.5", f"{t}-0"] + cells(point) + cells(c0) \
        + cells(n0) \
        + cells(c1) + cells(n1)


def test_gaze_goes_through_the_headset_and_the_calibration(tmp_path):
    rng = np.random.default_rng(1)
    times = 500.0 + np.sort(rng.uniform(0.1, 1.9, 40))
    c0, c1 = rng.normal(0, 20, (40, 3)) + [30, 0, -20], rng.normal(0, 20, (40, 3)) + [-30, 0, -20]
    n0 = rng.normal(size=(40, 3)) + [0, 0, 4]
    n0 /= np.linalg.norm(n0, axis=1, keepdims=True)
    points = rng.normal(0, 100, (40, 3)) + [0, 0, 600]
    rows = [_row(t, 0.9, p, a, n, b, n) for t, p, a, n, b in zip(times, points, c0, n0, c1, strict=True)]
    folder = _export(tmp_path / "export", rows)
    result = import_pupil(folder, _session(), sync=ClockSync(offset_s=-500.0))
    gaze = result.recording.gaze
    np.testing.assert_allclose(gaze.times_s, times - 500.0)
    # slow reference: interpolate the head by hand, compose with scipy
    session = _session()
    calibration = np.array(SCENE.eye_in_headset)
    for i in (0, 17, 39):
        t = times[i] - 500.0
        k = int(np.floor(t * 120))
        w = t * 120 - k
        head = session.joint_poses[[k, k + 1], 4]
        position = (1 - w) * head[0, :3] + w * head[1, :3]
        rotation = Rotation.from_quat(head[:, 3:])[0] * Rotation.from_rotvec(
            w * (Rotation.from_quat(head[0, 3:]).inv() * Rotation.from_quat(head[1, 3:])).as_rotvec())
        origin_cam = (c0[i] + c1[i]) / 2000
        direction = points[i] / 1000 - origin_cam
        far_cam = origin_cam + 10 * direction / np.linalg.norm(direction)
        for cam, got in ((origin_cam, gaze.origins[i]), (far_cam, gaze.far_points[i])):
            in_headset = calibration[:3] + Rotation.from_quat(calibration[3:]).apply(cam)
            np.testing.assert_allclose(got, position + rotation.apply(in_headset), atol=1e-9)
    assert result.report.assumption("headset").value.startswith("joint Head")
    assert "stand" in result.report.assumption("headset").basis


def test_confidence_threshold_keeps_low_samples_as_dropouts(tmp_path):
    rows = [_row(0.5 + i / 100, c, [0, 0, 500], [10, 0, -20], [0, 0, 1]) for i, c in enumerate([0.9, 0.3, 0.7])]
    folder = _export(tmp_path / "export", rows)
    result = import_pupil(folder, _session(), sync=ClockSync(offset_s=0.0))
    gaze = result.recording.gaze
    assert len(gaze) == 3 and np.isnan(gaze.origins[1]).all() and np.isfinite(gaze.origins[[0, 2]]).all()
    assert gaze.confidence.tolist() == [0.9, 0.3, 0.7]
    assert "1 samples below confidence 0.6 kept as dropouts (NaN rays)" in result.report.notes
    loose = import_pupil(folder, _session(), sync=ClockSync(offset_s=0.0), min_confidence=0.2).recording.gaze
    assert np.isfinite(loose.origins).all()


def test_sync_event_annotation_and_wall_clock(tmp_path):
    rows = [_row(100.5 + i / 100, 0.9, [0, 0, 500], [10, 0, -20], [0, 0, 1]) for i in range(5)]
    folder = _export(tmp_path / "export", rows)
    by_event = import_pupil(folder, _session(), sync=ClockSync.parse("100.0=0.25"))
    np.testing.assert_allclose(by_event.recording.gaze.times_s[0], 0.75)
    (folder / "annotations.csv").write_text("index,timestamp,label,duration\n0,100.2,start,0\n")
    by_annotation = import_pupil(folder, _session(), sync=ClockSync.parse("annotation:start=0.0"))
    np.testing.assert_allclose(by_annotation.recording.gaze.times_s[0], 0.3)
    recording = tmp_path / "rec"
    (recording / "exports" / "000").mkdir(parents=True)
    _export(recording / "exports" / "000", rows)
    (recording / "info.player.json").write_text(json.dumps(
        {"start_time_synced_s": 100.0, "start_time_system_s": 1_700_000_000.0, "duration_s": 3.0}))
    by_wall = import_pupil(recording / "exports" / "000", _session(start_time_unix=1_699_999_999.9),
                           sync=ClockSync(wall_clock=True))
    np.testing.assert_allclose(by_wall.recording.gaze.times_s[0], 0.6, atol=1e-6)
    assert "wall clocks" in by_wall.report.assumption("clock").basis


def test_clock_and_headset_problems_are_refused(tmp_path):
    rows = [_row(100.5, 0.9, [0, 0, 500], [10, 0, -20], [0, 0, 1])]
    folder = _export(tmp_path / "export", rows)
    with pytest.raises(HaraInputError, match=r"exactly one way.*--clock-offset"):
        import_pupil(folder, _session(), sync=ClockSync())
    with pytest.raises(HaraInputError, match=r"outside the session.*check the clock offset"):
        import_pupil(folder, _session(), sync=ClockSync(offset_s=0.0))
    with pytest.raises(HaraInputError, match=r"The headset 'Hat' is neither a joint"):
        import_pupil(folder, _session(), sync=ClockSync(offset_s=-100.0), headset="Hat")
    with pytest.raises(HaraInputError, match=r"no info.player.json here or above"):
        import_pupil(folder, _session(), sync=ClockSync(wall_clock=True))
    with pytest.raises(HaraInputError, match=r"no annotations.csv or annotation.pldata"):
        import_pupil(folder, _session(), sync=ClockSync.parse("annotation:go=1"))
    with pytest.raises(HaraInputError, match=r"A sync event is PUPIL_TIME=SESSION_TIME"):
        ClockSync.parse("100")
    session = _session()
    with_gaze = Recording(SCENE, session.times_s, session.object_poses, session.joint_poses,
                          gaze=GazeStream(np.zeros(1), np.zeros((1, 3)), np.ones((1, 3)), np.ones(1)))
    with pytest.raises(HaraInputError, match=r"already has 1 gaze samples; pass --replace-gaze"):
        import_pupil(folder, with_gaze, sync=ClockSync(offset_s=-100.0))
    no_headset = parse_scene({"objects": {3: {"name": "cup", "size": [0.1, 0.1, 0.1]}}}, source="plain.yaml")
    plain = Recording(no_headset, session.times_s, session.object_poses,
                      np.full((240, 13, 7), np.nan))
    with pytest.raises(HaraInputError, match=r"does not say where the headset is.*--headset"):
        import_pupil(folder, plain, sync=ClockSync(offset_s=-100.0))


def test_gaze_where_the_headset_is_untracked_becomes_dropouts(tmp_path):
    session = _session()
    joints = session.joint_poses.copy()
    joints[60:120, 4] = np.nan
    session = Recording(SCENE, session.times_s, session.object_poses, joints)
    rows = [_row(t, 0.9, [0, 0, 500], [10, 0, -20], [0, 0, 1]) for t in (0.2, 0.75, 1.5)]
    result = import_pupil(_export(tmp_path / "export", rows), session, sync=ClockSync(offset_s=0.0))
    valid = np.isfinite(result.recording.gaze.origins).all(axis=1)
    assert valid.tolist() == [True, False, True]
    assert "1 samples where the headset was not tracked kept as dropouts" in result.report.notes


# --------------------------------------------------------------------------------------
# Malformed exports


def test_malformed_exports_are_refused_with_the_line(tmp_path):
    good = [_row(0.5 + i / 100, 0.9, [0, 0, 500], [10, 0, -20], [0, 0, 1]) for i in range(4)]
    folder = _export(tmp_path / "a", good)
    text = (folder / "gaze_positions.csv").read_text()
    (folder / "gaze_positions.csv").write_text(text[: len(text) - 30])
    with pytest.raises(HaraInputError, match=r"gaze_positions.csv, line 5: \d+ cells where the header has 21; "
                                             r"the file is truncated"):
        read_pupil_gaze_csv(folder)
    (folder / "gaze_positions.csv").write_text(text.replace("gaze_timestamp,", "time,", 1))
    with pytest.raises(HaraInputError, match=r"gaze_positions.csv, line 1: not a Pupil gaze export; .*gaze_timestamp"):
        read_pupil_gaze_csv(folder)
    bad = [list(r) for r in good]
    bad[2][2] = "high"
    _export(folder, bad)
    with pytest.raises(HaraInputError, match=r"gaze_positions.csv, line 4, column 3 \(confidence\): 'high' is not"):
        read_pupil_gaze_csv(folder)
    with pytest.raises(HaraInputError, match=r"no gaze_positions.csv in this folder"):
        read_pupil_gaze_csv(tmp_path)


def test_a_world_index_too_large_for_an_integer_reads_as_none(tmp_path):
    rows = [f"{100.0 + k / 200},{index},0.9,0.5,0.5,x,0,0,500,10,0,-20,0,0,1,,,,,," for k, index in
            enumerate(["3", "1e308", "nan", "-1e30"])]
    path = tmp_path / "gaze_positions.csv"
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "invalid value encountered in cast"
        gaze = read_pupil_gaze_csv(path)
    assert gaze.world_index.tolist() == [3, -1, -1, -1]


def test_a_gaze_normal_whose_length_overflows_gives_no_ray_not_a_zero_one(tmp_path):
    rows = [f"100.0,0,0.9,0.5,0.5,x,0,0,500,10,0,-20,{normal},0,1,,,,,," for normal in ("0", "1e308")]
    path = tmp_path / "gaze_positions.csv"
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    gaze = read_pupil_gaze_csv(path)
    gaze.gaze_points_mm[:] = np.nan  # rays along the normals
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "overflow encountered in multiply"
        origins, far = gaze_rays_in_camera(gaze)
    assert np.isfinite(far[0]).all() and np.isnan(far[1]).all()
    np.testing.assert_allclose(far[0] - origins[0], [0.0, 0.0, far[0, 2] - origins[0, 2]])
