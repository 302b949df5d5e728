"""Exported ROS 2 (MCAP, sqlite3) and ROS 1 bags read back with rosbags and mcap give the same poses."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from hara.cli import main
from hara.errors import HaraInputError
from hara.exporters import write_ros1_bag, write_ros2_bag
from hara.exporters.ros_messages import joint_frame, object_frame, ros_name
from hara.labels import Segments
from hara.recording import Recording
from hara.recording_file import write_recording
from hara_testing import make_recording


@pytest.fixture(scope="module")
def recording():
    rec = make_recording(120, seed=4)  # 1 s at 120 Hz, gaze, three label segments
    objects = rec.object_poses.copy()
    objects[10:20, rec.scene.index("cup")] = np.nan  # the cup is lost for 10 frames
    joints = rec.joint_poses.copy()
    joints[:, 0] = np.nan  # the hip is never tracked
    return Recording(rec.scene, rec.times_s, objects, joints, gaze=rec.gaze, labels=rec.labels,
                     start_time_unix=rec.start_time_unix, source="test")


def _read_back(path):
    """topic -> list of (time_ns, message), and topic -> type."""
    out, types = {}, {}
    with AnyReader([path]) as reader:
        for connection, time_ns, raw in reader.messages():
            out.setdefault(connection.topic, []).append((time_ns, reader.deserialize(raw, connection.msgtype)))
            types[connection.topic] = connection.msgtype
    return out, types


def _check_poses(recording, messages):
    times_ns = int(round(recording.start_time_unix * 1e9)) + np.round(recording.times_s * 1e9).astype(np.int64)
    cup = recording.scene.index("cup")
    topic = f"/hara/objects/{ros_name('cup')}/pose"
    got = messages[topic]
    tracked = np.flatnonzero(np.isfinite(recording.object_poses[:, cup]).all(axis=1))
    assert len(got) == tracked.size == 110
    for (time_ns, msg), frame in zip(got, tracked, strict=True):
        assert time_ns == times_ns[frame]
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == times_ns[frame]
        p, q = msg.pose.position, msg.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z, q.x, q.y, q.z, q.w], recording.object_poses[frame, cup])
    assert f"/hara/joints/{ros_name('Hip')}/pose" not in messages
    head = recording.scene.skeleton.joints.index("Head")
    assert len(messages["/hara/joints/Head/pose"]) == 120
    tf = messages["/tf"]
    assert len(tf) == 120
    by_child = {t.child_frame_id: t for t in tf[15][1].transforms}
    assert object_frame("cup") not in by_child and joint_frame("Hip") not in by_child
    t = by_child[joint_frame("Head")].transform
    np.testing.assert_array_equal([t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y,
                                   t.rotation.z, t.rotation.w], recording.joint_poses[15, head])
    assert {t.header.frame_id for t in tf[15][1].transforms} == {"world"}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_ros2_bag_reads_back_with_rosbags(tmp_path, recording, storage):
    path = tmp_path / ("session.mcap" if storage == "mcap" else "session_bag")
    write_ros2_bag(recording, path, storage=storage)
    messages, types = _read_back(path)
    _check_poses(recording, messages)
    assert types["/tf"] == "tf2_msgs/msg/TFMessage" and types["/hara/markers"] == "visualization_msgs/msg/MarkerArray"
    assert [m.data for _, m in messages["/hara/label"]] == ["null", "reaching", "placing"]
    markers = messages["/hara/markers"][0][1].markers
    assert [m.header.frame_id for m in markers] == [object_frame(n) for n in recording.scene.object_names]
    assert all(m.frame_locked for m in markers)
    assert markers[recording.scene.index("cup")].type == 3  # a cylinder
    assert len(messages["/hara/gaze"]) == int(recording.gaze.valid().sum())
    text = messages["/hara/label_marker"][1][1]
    assert text.text == "reaching" and text.header.frame_id == joint_frame("Head")


def test_mcap_file_reads_back_with_the_mcap_package(tmp_path, recording):
    path = write_ros2_bag(recording, tmp_path / "session.mcap")
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        channels = {c.id: c.topic for c in summary.channels.values()}
        counts = {channels[i]: n for i, n in summary.statistics.channel_message_counts.items()}
        schemas = {summary.schemas[c.schema_id].name for c in summary.channels.values()}
        seen = {}
        for _, channel, message in reader.iter_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            assert message.log_time >= int(recording.start_time_unix * 1e9)
    assert counts["/tf"] == 120 and counts["/hara/objects/cup/pose"] == 110 and counts["/hara/label"] == 3
    assert seen == counts
    assert {"tf2_msgs/msg/TFMessage", "geometry_msgs/msg/PoseStamped", "std_msgs/msg/String"} <= schemas
    assert all(c.message_encoding == "cdr" for c in summary.channels.values())


def test_ros1_bag_reads_back_with_rosbags(tmp_path, recording):
    path = write_ros1_bag(recording, tmp_path / "session.bag")
    messages, types = _read_back(path)
    _check_poses(recording, messages)
    assert types["/tf"] == "tf2_msgs/msg/TFMessage"
    with AnyReader([path]) as reader:
        tf = next(c for c in reader.connections if c.topic == "/tf")
        assert tf.digest == "94810edda583a504dfda3829e70d7eec"  # ROS 1's md5sum of tf2_msgs/TFMessage


def test_predictions_and_label_options(tmp_path, recording):
    predictions = Segments.from_labels([0.0, 0.5, 1.0], ["reaching", "placing"])
    path = write_ros2_bag(recording, tmp_path / "p.mcap", predictions=predictions, labels_as="string")
    messages, _ = _read_back(path)
    assert [m.data for _, m in messages["/hara/prediction"]] == ["reaching", "placing"]
    assert "/hara/label_marker" not in messages and "/hara/prediction_marker" not in messages
    assert [t for t, _ in messages["/hara/prediction"]][1] == int(round(recording.start_time_unix * 1e9)) + 500_000_000


def test_refusals(tmp_path, recording):
    path = write_ros2_bag(recording, tmp_path / "s.mcap")
    with pytest.raises(HaraInputError, match=r"s.mcap: already exists; pass --force"):
        write_ros2_bag(recording, path)
    write_ros2_bag(recording, path, force=True)
    with pytest.raises(HaraInputError, match=r"must end in .mcap"):
        write_ros2_bag(recording, tmp_path / "s.db")
    with pytest.raises(HaraInputError, match=r"must end in .bag"):
        write_ros1_bag(recording, tmp_path / "s.bag1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.mcap"]  # no temporary files left behind


def test_cli_export(tmp_path, recording, capsys):
    session = tmp_path / "s.h5"
    write_recording(session, recording)
    (tmp_path / "pred.csv").write_text("start_s,end_s,label\n0,1,pouring\n")
    status = main(["export", str(session), "--to", "mcap", "--out", str(tmp_path / "s.mcap"),
                   "--predictions", str(tmp_path / "pred.csv")])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "wrote" in out and (tmp_path / "s.mcap").is_file()
    status = main(["export", str(session), "--to", "mcap", "--out", str(tmp_path / "s.mcap")])
    _, err = capsys.readouterr()
    assert status == 2 and "s.mcap: already exists" in err
    (tmp_path / "bad.csv").write_text("start_s,end_s,label\n0,1,juggling\n")
    status = main(["export", str(session), "--to", "rosbag1", "--out", str(tmp_path / "s.bag"),
                   "--predictions", str(tmp_path / "bad.csv")])
    _, err = capsys.readouterr()
    assert status == 2 and "bad.csv, row 2: unknown label 'juggling'" in err


def test_cli_export_with_a_predictions_file(tmp_path, recording, capsys):
    from hara.labels import LabelVocabulary
    from hara.predictions import Predictions, Recognition, write_predictions

    session = tmp_path / "s.h5"
    write_recording(session, recording)
    times = np.arange(10) / 10.0
    ids = np.array([0, 0, 1, 1, 1, 3, 3, 0, 0, 0])
    scores = np.eye(8)[ids]
    write_predictions(tmp_path / "p.h5", Predictions(LabelVocabulary(), "svm", recognition=Recognition(times, scores,
                                                                                                        ids)))
    status = main(["export", str(session), "--to", "mcap", "--out", str(tmp_path / "s.mcap"),
                   "--predictions", str(tmp_path / "p.h5"), "--labels-as", "string"])
    assert status == 0, capsys.readouterr().err
    messages, _ = _read_back(tmp_path / "s.mcap")
    got = [(t, m.data) for t, m in messages["/hara/prediction"]]
    start_ns = int(round(recording.start_time_unix * 1e9))
    assert [d for _, d in got] == ["null", "reaching", "pouring", "null"]
    assert [t - start_ns for t, _ in got] == [0, 200_000_000, 500_000_000, 700_000_000]
