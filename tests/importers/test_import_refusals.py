"""The importers' and exporters' other refusals, one line each, naming what was wrong."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from io_test_files import random_quaternions, write_motive_csv
from test_import_rosbag import BAG_MAP

from hara.errors import HaraInputError
from hara.exporters import export_session, write_ros2_bag
from hara.exporters.rosbag import predicted_segments
from hara.importers import (
    ClockSync,
    import_labels,
    import_motive_csv,
    import_pose_table,
    import_pupil,
    import_rosbag,
    load_bag_map,
    load_body_mapping,
    read_motive_csv,
)
from hara.importers.bodies import SourceBody, convert_up_axis, mapping_from_dict, scene_for_bodies
from hara.labels import LabelVocabulary
from hara.recording import GazeStream, Recording
from hara.scene import parse_scene
from hara_testing import make_recording

SCENE = parse_scene({"objects": {3: {"name": "cup", "size": [0.1, 0.1, 0.1]}}, "skeleton": {}}, source="s.yaml")


def _take(tmp_path, **options):
    rng = np.random.default_rng(0)
    return write_motive_csv(tmp_path / "take.csv", [("Rigid Body", "cup", "3")], np.arange(4) / 120.0,
                            rng.uniform(0, 100, (4, 1, 3)), random_quaternions(rng, (4, 1)), **options)


def test_motive_refusals(tmp_path):
    path = _take(tmp_path)
    with pytest.raises(HaraInputError, match=r"The up axis must be 'y' or 'z'. Got 'x'"):
        import_motive_csv(path, scene=SCENE, up="x")
    with pytest.raises(HaraInputError, match=r"Length units must be one of mm, cm, m. Got 'inch'"):
        import_motive_csv(path, scene=SCENE, units="inch")
    with pytest.raises(HaraInputError, match=r"The frame rate must be positive"):
        import_motive_csv(path, scene=SCENE, rate_hz=0.0)
    with pytest.raises(HaraInputError, match=r"nothing.csv: no such file"):
        read_motive_csv(tmp_path / "nothing.csv")
    text = path.read_text()
    path.write_text(text.replace("Rotation Type,Quaternion", "Rotation Type,Rodrigues"))
    with pytest.raises(HaraInputError, match=r"take.csv, line 1: unknown 'Rotation Type' 'Rodrigues'"):
        read_motive_csv(path)
    path.write_text(text.replace("Rotation Type,Quaternion", "Rotation Type,XYZ"))
    with pytest.raises(HaraInputError, match=r"take.csv, line 4, column 3: the Rigid Body 'cup' has 4 rotation "
                                             r"columns, but the header's Rotation Type 'XYZ' needs 3"):
        read_motive_csv(path)
    lines = text.splitlines()
    path.write_text("\n".join(lines[:7]) + "\n")
    with pytest.raises(HaraInputError, match=r"take.csv, line 8: the export has no frames"):
        read_motive_csv(path)
    path.write_text("\n".join(lines[:8] + ["," + lines[8].split(",", 1)[1]] + lines[9:]) + "\n")
    with pytest.raises(HaraInputError, match=r"take.csv, line 9: the Frame cell is blank"):
        read_motive_csv(path)
    for odd in ("1.5", "1e300"):
        path.write_text("\n".join(lines[:8] + [odd + "," + lines[8].split(",", 1)[1]] + lines[9:]) + "\n")
        with pytest.raises(HaraInputError, match=rf"take.csv, line 9: the Frame cell {re.escape(repr(float(odd)))} is not a frame "
                                                 r"number \(a whole number below 1e\+12\)\.$"):
            read_motive_csv(path)
    euler = _take(tmp_path, rotation_type="XYZ")
    with pytest.raises(HaraInputError, match=r"The Euler convention must be 'intrinsic' or 'extrinsic'"):
        import_motive_csv(euler, scene=SCENE, euler="sideways")


def test_body_mapping_and_scene_refusals(tmp_path):
    with pytest.raises(HaraInputError, match=r"map.yaml: no such mapping file"):
        load_body_mapping(tmp_path / "map.yaml")
    (tmp_path / "map.yaml").write_text("bodies: [unclosed\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: not valid YAML"):
        load_body_mapping(tmp_path / "map.yaml")
    (tmp_path / "map.yaml").write_text("cup: cup\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 1: a mapping file needs a 'bodies' mapping"):
        load_body_mapping(tmp_path / "map.yaml")
    (tmp_path / "map.yaml").write_text("bodies:\n  Cup: cup\n  Wand: null\n  Cup: {joint: RHand}\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 4: the key 'Cup' is given twice, on lines 2 and 4\.$"):
        load_body_mapping(tmp_path / "map.yaml")
    path = _take(tmp_path)
    with pytest.raises(HaraInputError, match=r"<mapping>: 'Elbow' is not a joint of the scene"):
        import_motive_csv(path, scene=SCENE, mapping=mapping_from_dict({"cup": {"joint": "Elbow"}}))
    with pytest.raises(HaraInputError, match=r"bones.csv: has only skeleton bones, and a scene needs at least one"):
        scene_for_bodies([SourceBody("Skeleton_Head", "1", "bone")], source="bones.csv")
    with pytest.raises(HaraInputError, match=r"The up axis must be 'y' or 'z'"):
        convert_up_axis(np.zeros((1, 7)), "w")


def _pupil_folder(tmp_path, times=(100.5, 100.6)):
    folder = tmp_path / "export"
    folder.mkdir(exist_ok=True)
    rows = [f"{t},0,0.9,0.5,0.5,x,0,0,500,10,0,-20,0,0,1,,,,,," for t in times]
    header = ("gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,base_data,gaze_point_3d_x,"
              "gaze_point_3d_y,gaze_point_3d_z,eye_center0_3d_x,eye_center0_3d_y,eye_center0_3d_z,gaze_normal0_x,"
              "gaze_normal0_y,gaze_normal0_z,eye_center1_3d_x,eye_center1_3d_y,eye_center1_3d_z,gaze_normal1_x,"
              "gaze_normal1_y,gaze_normal1_z")
    (folder / "gaze_positions.csv").write_text("\n".join([header, *rows]) + "\n")
    return folder


def _session(start_time_unix=0.0):
    frames = 240
    poses = np.tile([0, 0, 1.5, 0, 0, 0, 1.0], (frames, 1, 1))
    return Recording(SCENE, np.arange(frames) / 120.0, poses, np.full((frames, 13, 7), np.nan),
                     start_time_unix=start_time_unix)


def test_pupil_refusals(tmp_path):
    folder = _pupil_folder(tmp_path)
    sync = ClockSync(offset_s=-100.0)
    with pytest.raises(HaraInputError, match=r"The gaze direction must be 'gaze_point' or 'normals'"):
        import_pupil(folder, _session(), sync=sync, headset="cup", direction="sideways")
    with pytest.raises(HaraInputError, match=r"The confidence threshold must lie in 0..1"):
        import_pupil(folder, _session(), sync=sync, headset="cup", min_confidence=2)
    (folder / "annotations.csv").write_text("index,timestamp,label\n0,100.1,go\n1,100.2,go\n")
    with pytest.raises(HaraInputError, match=r"the sync annotation 'go' must occur once; it occurs 2 times"):
        import_pupil(folder, _session(), sync=ClockSync.parse("annotation:go=0"), headset="cup")
    (folder / "info.player.json").write_text(json.dumps({"start_time_synced_s": 0, "start_time_system_s": 1e9}))
    with pytest.raises(HaraInputError, match=r"The session's start time is unknown"):
        import_pupil(folder, _session(), sync=ClockSync(wall_clock=True), headset="cup")
    with pytest.raises(HaraInputError, match=r"The Pupil time of the sync event 'start=3' is not a number"):
        ClockSync.parse("start=3")
    (folder / "info.player.json").write_text("{}")
    with pytest.raises(HaraInputError, match=r"info.player.json: not a Pupil recording info file"):
        import_pupil(folder, _session(1e9), sync=ClockSync(wall_clock=True), headset="cup")
    (folder / "gaze_positions.csv").write_text("gaze_timestamp,confidence\n")
    with pytest.raises(HaraInputError, match=r"gaze_positions.csv, line 2: the export has no gaze samples"):
        import_pupil(folder, _session(), sync=sync, headset="cup")
    (folder / "gaze_positions.csv").write_text("gaze_timestamp,confidence\n,0.9\n")
    with pytest.raises(HaraInputError, match=r"gaze_positions.csv, line 2: the gaze_timestamp is blank"):
        import_pupil(folder, _session(), sync=sync, headset="cup")
    (folder / "gaze_positions.csv").write_text("")
    with pytest.raises(HaraInputError, match=r"gaze_positions.csv: the file is empty"):
        import_pupil(folder, _session(), sync=sync, headset="cup")
    with pytest.raises(HaraInputError, match=r"nowhere: no such file or folder"):
        import_pupil(tmp_path / "nowhere", _session(), sync=sync, headset="cup")


def test_table_refusals(tmp_path):
    def table(name, text):
        (tmp_path / name).write_text(text)
        return tmp_path / name

    good = "time_s,body,x,y,z,qx,qy,qz,qw\n0,cup,0,0,0,0,0,0,1\n"
    with pytest.raises(HaraInputError, match=r"The table layout must be 'long' or 'wide'"):
        import_pose_table(table("a.csv", good), scene=SCENE, layout="tall")
    with pytest.raises(HaraInputError, match=r"b.csv, line 1: a long table needs a body column"):
        import_pose_table(table("b.csv", "time_s,x\n0,1\n"), scene=SCENE, layout="long")
    with pytest.raises(HaraInputError, match=r"c.csv, line 1: neither a long table .* nor a wide one"):
        import_pose_table(table("c.csv", "time_s,cup.x\n0,1\n"), scene=SCENE)
    with pytest.raises(HaraInputError, match=r"d.csv, line 2: the time is blank"):
        import_pose_table(table("d.csv", good.replace("\n0,", "\n,")), scene=SCENE)
    with pytest.raises(HaraInputError, match=r"e.csv, line 2: the body name is blank"):
        import_pose_table(table("e.csv", good.replace(",cup,", ",,")), scene=SCENE)
    with pytest.raises(HaraInputError, match=r"f.csv, line 2: the kind must be object or joint. Got 'thing'"):
        import_pose_table(table("f.csv", "time_s,body,kind,x,y,z,qx,qy,qz,qw\n0,cup,thing,0,0,0,0,0,0,1\n"),
                          scene=SCENE)
    with pytest.raises(HaraInputError, match=r"g.csv, line 2, column 'valid': 'maybe' is not 0/1"):
        import_pose_table(table("g.csv", "time_s,body,x,y,z,qx,qy,qz,qw,valid\n0,cup,0,0,0,0,0,0,1,maybe\n"),
                          scene=SCENE)
    with pytest.raises(HaraInputError, match=r"h.csv, line 2: the time is blank"):
        import_pose_table(table("h.csv", "time_s,cup.x,cup.y,cup.z,cup.qx,cup.qy,cup.qz,cup.qw\n,0,0,0,0,0,0,1\n"),
                          scene=SCENE)
    with pytest.raises(HaraInputError, match=r"i.csv: the file is empty"):
        import_pose_table(table("i.csv", "\n\n"), scene=SCENE)
    with pytest.raises(HaraInputError, match=r"j.parquet: not a readable Parquet file"):
        import_pose_table(table("j.parquet", "not parquet"), scene=SCENE)
    with pytest.raises(HaraInputError, match=r"Length units must be one of mm, cm, m"):
        import_pose_table(table("k.csv", good), scene=SCENE, units="ft")
    (tmp_path / "l.csv").write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(HaraInputError, match=r"l.csv: not a text CSV file"):
        import_pose_table(tmp_path / "l.csv", scene=SCENE)
    with pytest.raises(HaraInputError, match=r"m.csv: the time axis spans 0 to 1e\+12 s; a recording spans at most 7 "
                                             r"days from its start \(a longer span is a damaged clock\)\.$"):
        import_pose_table(table("m.csv", good + "1e12,cup,0,0,0,0,0,0,1\n"), scene=SCENE)


def test_a_position_beyond_any_lab_is_refused(tmp_path):
    path = tmp_path / "far.csv"
    path.write_text("time_s,body,x,y,z,qx,qy,qz,qw\n0,cup,0,0,0,0,0,0,1\n0.01,cup,0,-1e300,0,0,0,0,1\n")
    with pytest.raises(HaraInputError, match=r"far.csv: cup's y position in frame 1 is -1e\+300, beyond 1e\+07 in any "
                                             r"unit: the data is damaged\.$"):
        import_pose_table(path, scene=SCENE)


@pytest.mark.parametrize(("last_s", "message"), [
    # a damaged stamp: 4 messages an hour apart would make 432,001 frames
    (3600.0, r"late.mcap: its \d+ mapped messages span 3600 s, 432001 frames at 120 Hz, over 1000 frames per "
             r"message: a time stamp is likely damaged"),
    # a damaged clock: the last message eight days after the first
    (8 * 86400.0, r"late.mcap: the mapped messages' time axis spans 0 to 691200 s; a recording spans at most 7 days"),
])
def test_a_bag_whose_times_are_damaged_is_refused(tmp_path, last_s, message):
    recording = make_recording(4, seed=9)
    times = recording.times_s.copy()
    times[-1] = last_s
    late = Recording(recording.scene, times, recording.object_poses, recording.joint_poses)
    bag = write_ros2_bag(late, tmp_path / "late.mcap", storage="mcap")
    (tmp_path / "map.yaml").write_text(BAG_MAP)
    with pytest.raises(HaraInputError, match=message):
        import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)


def test_label_table_refusals(tmp_path):
    session = make_recording(240).with_labels(None)
    cases = [
        ("a.csv", "end_s,label\n1,x\n", {}, r"a.csv, line 1: no start column"),
        ("b.csv", "start_s,label\n1,x\n", {}, r"b.csv, line 1: no end column"),
        ("c.csv", "start_s,end_s,label\n0,1,\n", {}, r"c.csv, line 2: the label is blank"),
        ("d.csv", "start_s,end_s,label\n", {}, r"d.csv: no segments in the file"),
        ("e.csv", "start_s,end_s,label\n0,1,x\n", {"units": "hours"}, r"Label units must be 's' or 'frames'"),
        ("f.csv", "start_s,end_s,label\n0,1,x\n0.9995,1.0,y\n", {}, r"f.csv, line 3: the segment is empty after"),
    ]
    for name, text, options, message in cases:
        (tmp_path / name).write_text(text)
        with pytest.raises(HaraInputError, match=message):
            import_labels(tmp_path / name, session, **options)
    empty = Recording(session.scene, np.zeros(0), np.zeros((0, 9, 7)), np.zeros((0, 13, 7)))
    with pytest.raises(HaraInputError, match=r"The session has no frames to label"):
        import_labels(tmp_path / "a.csv", empty)
    given = import_labels(tmp_path / "e.csv", session, vocabulary=LabelVocabulary(("x", "y"), "x"), background="y")
    assert given.recording.labels.vocabulary.background == "y"


def test_bag_map_refusals(tmp_path):
    def bag_map(text):
        (tmp_path / "map.yaml").write_text(text)
        return tmp_path / "map.yaml"

    with pytest.raises(HaraInputError, match=r"map.yaml: no such bag map file"):
        load_bag_map(tmp_path / "map.yaml")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 1: a bag map needs 'topics'"):
        load_bag_map(bag_map("world_frame: world\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 1: unknown key 'colour'"):
        load_bag_map(bag_map("colour: red\ntopics: {/a: cup}\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 1: 'time' must be one of header, log"):
        load_bag_map(bag_map("time: wall\ntopics: {/a: cup}\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: 'frames' must map child frame ids"):
        load_bag_map(bag_map("topics:\n  /tf: {frames: []}\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: name the scene object"):
        load_bag_map(bag_map("topics:\n  /a: 3\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: a field path .* or a list of 3 field paths"):
        load_bag_map(bag_map("topics:\n  /a: {object: cup, position: [a, b]}\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 3: not valid YAML"):
        load_bag_map(bag_map("topics:\n  - [unclosed\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 3: the key '/a' is given twice, on lines 2 and 3\.$"):
        load_bag_map(bag_map("topics:\n  /a: cup\n  /a: bowl\n"))
    with pytest.raises(HaraInputError, match=r"map.yaml, line 3: the key 'bowl_link' is given twice, on lines 2 and 3"):
        load_bag_map(bag_map("topics:\n  /tf: {frames: {bowl_link: bowl,\n                  bowl_link: cup}}\n"))
    rec = make_recording(24)
    bag = write_ros2_bag(rec, tmp_path / "s.mcap")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: no transform world -> elbow on '/tf'"):
        import_rosbag(bag, load_bag_map(bag_map("topics:\n  /tf: {frames: {elbow: cup}}\n")), scene=rec.scene)
    with pytest.raises(HaraInputError, match=r"nothing.bag: no such bag"):
        import_rosbag(tmp_path / "nothing.bag", load_bag_map(tmp_path / "map.yaml"), scene=rec.scene)


def test_exporter_refusals(tmp_path):
    rec = make_recording(24)
    with pytest.raises(HaraInputError, match=r"The ROS 2 storage must be 'mcap' or 'sqlite3'"):
        write_ros2_bag(rec, tmp_path / "a.mcap", storage="leveldb")
    with pytest.raises(HaraInputError, match=r"Labels go out as 'both', 'string' or 'marker'"):
        write_ros2_bag(rec, tmp_path / "b.mcap", labels_as="smoke")
    with pytest.raises(HaraInputError, match=r"Export formats are mcap, rosbag2, rosbag1, csv"):
        export_session(rec, tmp_path / "c", to="zip")
    with pytest.raises(HaraInputError, match=r"the folder .*nowhere does not exist"):
        write_ros2_bag(rec, tmp_path / "nowhere" / "d.mcap")
    empty = Recording(rec.scene, rec.times_s, np.full_like(rec.object_poses, np.nan),
                      np.full_like(rec.joint_poses, np.nan), gaze=GazeStream.empty())
    with pytest.raises(HaraInputError, match=r"The session has no tracked pose, gaze sample or label"):
        write_ros2_bag(empty, tmp_path / "e.mcap")
    with pytest.raises(HaraInputError, match=r"The predictions hold no recognition times"):
        predicted_segments(np.zeros(0), np.zeros(0, dtype=int), LabelVocabulary(), end_s=1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
