"""Pupil Capture raw recordings: .pldata msgpack streams, timestamps, 3D gaze and calibrations."""

from __future__ import annotations

import json
import shutil

import msgpack
import numpy as np
import pytest
from io_test_files import real

from hara.errors import HaraInputError
from hara.importers import ClockSync, import_pupil, read_pldata, read_recording_gaze
from hara.importers.pupil_raw import read_recording_info
from hara.recording import Recording
from hara.scene import parse_scene

VEDB = ("pupil_raw_recording_vedb", "v2.0")


def _raw_pairs(path):
    with open(path, "rb") as handle:
        return list(msgpack.Unpacker(handle, raw=False, use_list=False))


def test_pupil_pldata_matches_its_timestamp_file_and_payloads():
    folder = real(*VEDB)
    topics, data, stamps = read_pldata(folder / "pupil.pldata")
    assert len(data) == 5170 == stamps.size
    np.testing.assert_array_equal(stamps, np.load(folder / "pupil_timestamps.npy"))
    assert set(topics) == {"pupil.0", "pupil.1"}
    assert [d["timestamp"] for d in data] == stamps.tolist()
    first = msgpack.unpackb(_raw_pairs(folder / "pupil.pldata")[0][1], raw=False)
    assert data[0]["sphere"]["center"] == list(first["sphere"]["center"])
    assert data[0]["method"] == "3d c++" and data[0]["id"] == 1


@pytest.mark.parametrize(("name", "count", "topic"), [
    ("odometry.pldata", 4220, "odometry"),
    ("world.pldata", 504, "world"),
    ("notify.pldata", 3, "notify.calibration.successful"),
])
def test_other_streams_of_the_recording(name, count, topic):
    folder = real(*VEDB)
    topics, data, stamps = read_pldata(folder / name)
    assert len(data) == count == stamps.size and topic in topics
    np.testing.assert_array_equal(stamps, np.load(folder / name.replace(".pldata", "_timestamps.npy")))


def test_two_d_gaze_mapping_with_nested_base_data():
    folder = real(*VEDB, "offline_data", "gaze-mappings")
    (path,) = folder.glob("2D_Gaze_Mapper-*.pldata")
    _, data, stamps = read_pldata(path)
    assert len(data) == 5125 == stamps.size
    assert data[0]["topic"] == "gaze.2d.01." and "gaze_point_3d" not in data[0]
    base = data[0]["base_data"]  # msgpack extension type 13: nested pupil data, decoded
    assert [b["topic"] for b in base] == ["pupil.0.2d", "pupil.1.2d"]


def test_recording_without_3d_gaze_maps_pupil_data_through_the_3d_calibration():
    folder = real(*VEDB)
    info = read_recording_info(folder)
    assert info.start_time_synced_s == 2294.807856069 and info.start_time_system_s == 1570725800.220913
    raw = read_recording_gaze(folder, eye=0)
    _, data, stamps = read_pldata(folder / "pupil.pldata")
    eye0 = [i for i, d in enumerate(data) if d["id"] == 0 and "sphere" in d]
    assert len(raw.gaze) == len(eye0) == 2585
    assert "3D_Calibration" in raw.how and "monocular" in raw.how
    assert any("2D_Gaze_Mapper" in s and "5125" in s for s in raw.skipped)
    calibration = msgpack.unpackb(next((folder / "calibrations").glob("3D_*.plcal")).read_bytes(), raw=False)
    matrix = np.array(calibration["data"]["calib_params"]["right_model"]["eye_camera_to_world_matrix"])
    first = data[eye0[0]]
    expected = matrix[:3, :3] @ np.array(first["sphere"]["center"]) + matrix[:3, 3]
    np.testing.assert_allclose(raw.gaze.eye_centers_mm[0, 0], expected)
    np.testing.assert_allclose(raw.gaze.gaze_normals[0, 0], matrix[:3, :3] @ np.array(first["circle_3d"]["normal"]))
    assert raw.gaze.timestamps_s[0] == stamps[eye0[0]]
    other = read_recording_gaze(folder, eye=1)
    assert len(other.gaze) == sum(1 for d in data if d["id"] == 1 and "sphere" in d)


# --------------------------------------------------------------------------------------
# A recording with gaze.pldata (written as Pupil Capture writes it)


def _write_pldata(path, topic_data):
    with open(path, "wb") as handle:
        for topic, datum in topic_data:
            handle.write(msgpack.packb((topic, msgpack.packb(datum, use_bin_type=True)), use_bin_type=True))
    np.save(path.with_name(path.stem + "_timestamps.npy"), np.array([d["timestamp"] for _, d in topic_data]))


def _gaze_recording(folder):
    folder.mkdir()
    (folder / "info.player.json").write_text(json.dumps(
        {"start_time_synced_s": 50.0, "start_time_system_s": 1_700_000_000.0, "duration_s": 2.0,
         "recording_name": "synthetic", "recording_software_version": "3.5"}))
    binocular = {"topic": "gaze.3d.01.", "timestamp": 50.5, "confidence": 0.95, "norm_pos": [0.5, 0.5],
                 "gaze_point_3d": [10.0, -20.0, 600.0],
                 "eye_centers_3d": {0: [30.0, 10.0, -20.0], 1: [-30.0, 10.0, -20.0]},
                 "gaze_normals_3d": {0: [0.0, 0.0, 1.0], 1: [0.0, 0.1, 0.995]}}
    monocular = {"topic": "gaze.3d.1.", "timestamp": 50.51, "confidence": 0.8, "norm_pos": [0.4, 0.6],
                 "gaze_point_3d": [0.0, 0.0, 500.0], "eye_center_3d": [-31.0, 9.0, -21.0],
                 "gaze_normal_3d": [0.0, 0.0, 1.0], "base_data": [{"id": 1, "topic": "pupil.1.3d"}]}
    _write_pldata(folder / "gaze.pldata", [("gaze.3d.01.", binocular), ("gaze.3d.1.", monocular)])
    return folder


def test_gaze_pldata_binocular_and_monocular(tmp_path):
    folder = _gaze_recording(tmp_path / "rec")
    raw = read_recording_gaze(folder)
    assert raw.how == "3D gaze of gaze.pldata"
    gaze = raw.gaze
    np.testing.assert_array_equal(gaze.eye_centers_mm[0], [[30, 10, -20], [-30, 10, -20]])
    assert gaze.eyes_used.tolist() == [3, 2]
    np.testing.assert_array_equal(gaze.eye_centers_mm[1, 1], [-31, 9, -21])
    scene = parse_scene({"objects": {1: {"name": "hat", "size": [0.2, 0.2, 0.1]}}}, source="s.yaml")
    session = Recording(scene, np.arange(120) / 120.0, np.tile([0, 0, 1.5, 0, 0, 0, 1.0], (120, 1, 1)),
                        np.full((120, 13, 7), np.nan), start_time_unix=1_700_000_000.0)
    result = import_pupil(folder, session, sync=ClockSync(wall_clock=True), headset="hat")
    np.testing.assert_allclose(result.recording.gaze.times_s, [0.5, 0.51], atol=1e-6)
    np.testing.assert_allclose(result.recording.gaze.origins[0], [0, 0.01, 1.5 - 0.02])
    assert result.report.importer == "pupil-raw"


def test_malformed_pldata_is_refused(tmp_path):
    folder = _gaze_recording(tmp_path / "rec")
    np.save(folder / "gaze_timestamps.npy", np.zeros(3))
    with pytest.raises(HaraInputError, match=r"gaze_timestamps.npy: 3 timestamps for the 2 data of gaze.pldata"):
        read_pldata(folder / "gaze.pldata")
    (folder / "gaze.pldata").write_bytes(msgpack.packb(12) + b"\xc1\xc1")
    with pytest.raises(HaraInputError, match=r"gaze.pldata, datum 1: not a Pupil .pldata stream"):
        read_pldata(folder / "gaze.pldata")


@pytest.mark.parametrize(("change", "message"), [
    ({"base_data": [{"id": 3, "topic": "pupil.3.3d"}]}, r"its base datum names eye 3; Pupil's eyes are 0 and 1"),
    ({"confidence": [0.8]}, r"float\(\) argument must be"),
    ({"eye_center_3d": ["x", 9.0, -21.0]}, r"could not convert string to float"),
])
def test_a_damaged_gaze_datum_is_refused_with_its_number(tmp_path, change, message):
    folder = tmp_path / "rec"
    folder.mkdir()
    (folder / "info.player.json").write_text(json.dumps({"start_time_synced_s": 50.0,
                                                         "start_time_system_s": 1_700_000_000.0}))
    monocular = {"topic": "gaze.3d.1.", "timestamp": 50.51, "confidence": 0.8, "norm_pos": [0.4, 0.6],
                 "gaze_point_3d": [0.0, 0.0, 500.0], "eye_center_3d": [-31.0, 9.0, -21.0],
                 "gaze_normal_3d": [0.0, 0.0, 1.0], "base_data": [{"id": 1, "topic": "pupil.1.3d"}]}
    _write_pldata(folder / "gaze.pldata", [("gaze.3d.1.", monocular), ("gaze.3d.1.", {**monocular, **change})])
    with pytest.raises(HaraInputError, match=r"gaze.pldata: gaze datum 1 is not gaze data as Pupil Capture writes it "
                                             r"\(.*" + message):
        read_recording_gaze(folder)


def test_recording_with_only_2d_gaze_and_no_calibration_is_refused(tmp_path):
    folder = real(*VEDB)
    copy = tmp_path / "rec"
    copy.mkdir()
    for name in ("info.player.json", "pupil.pldata", "pupil_timestamps.npy"):
        shutil.copy(folder / name, copy / name)
    with pytest.raises(HaraInputError, match=r"rec: the recording has no 3D gaze .*no 3D calibration"):
        read_recording_gaze(copy)
