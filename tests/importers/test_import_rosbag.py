"""ROS bags into sessions: tf, PoseStamped and messages whose definitions the bag carries."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hara.errors import HaraInputError
from hara.exporters import write_ros1_bag, write_ros2_bag
from hara.importers import import_rosbag, load_bag_map
from hara.importers.rosbag import bag_topics
from hara.recording import Recording
from hara_testing import make_recording

BAG_MAP = """\
world_frame: world
rate_hz: 120
topics:
  /tf:
    frames:
      cup: cup
      bowl: {object: bowl}
  /hara/joints/Head/pose: {joint: Head}
  /hara/joints/RHand/pose: RHand
"""


@pytest.fixture(scope="module")
def recording():
    rec = make_recording(60, seed=9)
    objects = rec.object_poses.copy()
    objects[20:25, rec.scene.index("cup")] = np.nan
    return Recording(rec.scene, rec.times_s, objects, rec.joint_poses, start_time_unix=rec.start_time_unix,
                     source="test")


@pytest.mark.parametrize("kind", ["mcap", "sqlite3", "ros1"])
def test_exported_bags_import_back_to_the_same_poses(tmp_path, recording, kind):
    if kind == "ros1":
        bag = write_ros1_bag(recording, tmp_path / "s.bag")
    else:
        bag = write_ros2_bag(recording, tmp_path / ("s.mcap" if kind == "mcap" else "s_bag"), storage=kind)
        if kind == "sqlite3":
            bag = bag / "s_bag.db3"  # a bare .db3 reads too
    (tmp_path / "map.yaml").write_text(BAG_MAP)
    result = import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)
    rec = result.recording
    assert len(rec) == 60 and rec.start_time_unix == pytest.approx(recording.start_time_unix)
    np.testing.assert_allclose(rec.times_s, recording.times_s, atol=1e-9)
    scene = recording.scene
    for name in ("cup", "bowl"):
        got, want = rec.object_poses[:, scene.index(name)], recording.object_poses[:, scene.index(name)]
        finite = np.isfinite(want).all(axis=1)
        assert (np.isfinite(got).all(axis=1) == finite).all()
        np.testing.assert_allclose(got[finite], want[finite], atol=1e-6)
    for joint in ("Head", "RHand"):
        index = scene.skeleton.joints.index(joint)
        np.testing.assert_allclose(rec.joint_poses[:, index], recording.joint_poses[:, index], atol=1e-6)
    assert np.isnan(rec.object_poses[:, scene.index("box")]).all()
    assert "object box" in result.report.untracked
    assert any("tf world -> scrubber" in d for d in result.report.dropped)
    assert result.report.assumption("frame rate").value == "120 Hz"
    # The cup's 5 untracked frames are a gap the default resampling (2.5 frames) leaves: said, with the setting.
    gaps = [n for n in result.report.notes if "left untracked" in n]
    assert len(gaps) == 1 and gaps[0].startswith("1 gap over 21 ms left untracked (median 50 ms")
    assert "cup 1" in gaps[0] and "max_gap_s: in the bag map 0.05 would bridge 90 % of them" in gaps[0]


def _custom_bag(tmp_path, *, ros1=False):
    definition = "std_msgs/Header header\ngeometry_msgs/Point p\nfloat64 qx\nfloat64 qy\nfloat64 qz\nfloat64 qw\n"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(definition, "lab_msgs/msg/Tracker"))
    Tracker = store.types["lab_msgs/msg/Tracker"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Point = store.types["geometry_msgs/msg/Point"]
    times_ns = 1_700_000_000 * 10**9 + np.arange(30) * 10_000_000
    path = tmp_path / ("lab.bag" if ros1 else "lab")
    writer = Writer1(path) if ros1 else Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        connection = writer.add_connection("/lab/tracker", "lab_msgs/msg/Tracker", typestore=store)
        for i, t_ns in enumerate(times_ns.tolist()):
            stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
            header = Header(seq=i, stamp=stamp, frame_id="world") if ros1 else Header(stamp=stamp, frame_id="world")
            angle = 0.01 * i
            message = Tracker(header=header, p=Point(x=0.1 * i, y=1.0, z=0.5), qx=0.0, qy=0.0,
                              qz=float(np.sin(angle / 2)), qw=float(np.cos(angle / 2)))
            raw = store.serialize_ros1(message, Tracker.__msgtype__) if ros1 else store.serialize_cdr(
                message, Tracker.__msgtype__)
            writer.write(connection, t_ns, raw)
    return path if ros1 else next(path.glob("*.mcap"))


@pytest.mark.parametrize("ros1", [False, True])
def test_a_message_type_defined_only_in_the_bag(tmp_path, recording, ros1):
    bag = _custom_bag(tmp_path, ros1=ros1)
    assert bag_topics(bag)["/lab/tracker"] == ("lab_msgs/msg/Tracker", 30)
    (tmp_path / "map.yaml").write_text(
        "topics:\n  /lab/tracker:\n    object: box\n    position: p\n    orientation: [qx, qy, qz, qw]\n"
        "    stamp: header.stamp\n")
    result = import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)
    rec = result.recording
    box = rec.object_poses[:, recording.scene.index("box")]
    assert len(rec) == 30 and result.report.frame_rate_hz == pytest.approx(100, rel=1e-6)
    np.testing.assert_allclose(box[:, 0], 0.1 * np.arange(30), atol=1e-6)
    np.testing.assert_allclose(box[7, 3:], [0, 0, np.sin(0.035), np.cos(0.035)], atol=1e-6)
    assert result.report.assumption("frame rate").guessed


def test_bag_map_problems_name_the_line(tmp_path, recording):
    bag = _custom_bag(tmp_path)
    cases = [
        ("topics:\n  /lab/tracker: box\n  /lab/missing: cup\n", r"map.yaml, line 3: the topic '/lab/missing' is not in"),
        ("topics:\n  /lab/tracker: box\n", r"map.yaml, line 2: the topic '/lab/tracker' carries lab_msgs/msg/Tracker; "
                                           r"say which fields"),
        ("topics:\n  /lab/tracker:\n    object: box\n    position: pos\n    orientation: [qx, qy, qz, qw]\n",
         r"map.yaml, line 2: 'pos' is not a field of lab_msgs/msg/Tracker"),
        ("topics:\n  /lab/tracker:\n    object: teapot\n    position: p\n    orientation: [qx, qy, qz, qw]\n",
         r"map.yaml, line 2: 'teapot' is not an object of the scene"),
        ("topics:\n  /lab/tracker: {frames: {a: cup}}\n", r"map.yaml, line 2: 'frames' needs a tf topic"),
    ]
    for text, message in cases:
        (tmp_path / "map.yaml").write_text(text)
        with pytest.raises(HaraInputError, match=message):
            import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)
    (tmp_path / "map.yaml").write_text("time: header\nrate_hz: -3\ntopics:\n  /lab/tracker: box\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: 'rate_hz' must be a positive number"):
        load_bag_map(tmp_path / "map.yaml")
    (tmp_path / "map.yaml").write_text("topics:\n  /lab/tracker:\n    object: box\n    colour: red\n")
    with pytest.raises(HaraInputError, match=r"map.yaml, line 2: unknown key 'colour'"):
        load_bag_map(tmp_path / "map.yaml")
    (tmp_path / "junk.mcap").write_bytes(b"not a bag at all")
    (tmp_path / "map.yaml").write_text("topics:\n  /lab/tracker: box\n")
    with pytest.raises(HaraInputError, match=r"junk.mcap: not a readable ROS bag"):
        import_rosbag(tmp_path / "junk.mcap", load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)


def test_the_gap_note_suggests_a_setting_only_for_short_gaps():
    from hara.importers.report import gap_note

    steady = np.arange(0, 10, 0.01)
    assert gap_note([("a", steady)], 0.025, option="max_gap_s:") is None
    dropped = np.delete(steady, np.r_[100:110, 300:305, 500:502])  # gaps of 0.11, 0.06 and 0.03 s
    note = gap_note([("a", dropped), ("b", steady)], 0.025, option="max_gap_s:")
    assert note is not None and note.startswith("3 gaps over 25 ms left untracked") and "a 3" in note
    assert note.endswith("max_gap_s: 0.11 would bridge 90 % of them")
    lost = np.concatenate([steady[:100], steady[400:]])  # one 3 s loss
    assert "real losses of tracking" in gap_note([("a", lost)], 0.025, option="max_gap_s:")


def _bridge_bag(tmp_path, *, cup_twice: bool = False):
    """A NatNet-bridge-style bag: each message an array of rigid bodies with names, ids and a tracking flag."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg("string name\nint32 id\nbool tracking_valid\ngeometry_msgs/Pose pose\n",
                                      "lab_msgs/msg/RigidBody"))
    store.register(get_types_from_msg("std_msgs/Header header\nlab_msgs/RigidBody[] bodies\n",
                                      "lab_msgs/msg/RigidBodyArray"))
    Body, Array = store.types["lab_msgs/msg/RigidBody"], store.types["lab_msgs/msg/RigidBodyArray"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Pose, Point, Quaternion = (store.types[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point", "Quaternion"))
    times_ns = 1_700_000_000 * 10**9 + np.arange(40) * 10_000_000
    path = tmp_path / "bridge"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/natnet/rigid_bodies", "lab_msgs/msg/RigidBodyArray", typestore=store)
        for i, t_ns in enumerate(times_ns.tolist()):
            bodies = [Body(name=name, id=k + 1, tracking_valid=not (name == "HandRight" and 10 <= i < 14),
                           pose=Pose(position=Point(x=0.01 * i + k, y=0.5, z=1.0),
                                     orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
                      for k, name in enumerate(("Cup", "HandRight", "Bowl"))]
            if i % 7 == 3:
                bodies = bodies[::-1]  # the bridge does not keep the order: names, not places, say which is which
            if cup_twice and i % 5 == 0:  # a second "Cup" (another body of the same name) after the first
                bodies.append(Body(name="Cup", id=9, tracking_valid=True,
                                   pose=Pose(position=Point(x=99.0, y=0.5, z=1.0),
                                             orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))))
            header = Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="world")
            writer.write(connection, t_ns, store.serialize_cdr(Array(header=header, bodies=bodies),
                                                              Array.__msgtype__))
    return next(path.glob("*.mcap"))


def test_a_bridge_bag_feeds_many_bodies_from_one_array_topic_by_name_with_the_tracking_flag(tmp_path, recording):
    bag = _bridge_bag(tmp_path)
    (tmp_path / "map.yaml").write_text(
        "topics:\n  /natnet/rigid_bodies:\n    array: bodies\n    valid: tracking_valid\n"
        "    bodies:\n      HandRight: {joint: RHand}\n      Cup: cup\n      '#2': bowl\n")
    result = import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)
    rec, scene = result.recording, recording.scene
    assert len(rec) == 40
    cup = rec.object_poses[:, scene.index("cup")]
    np.testing.assert_allclose(cup[:, 0], 0.01 * np.arange(40), atol=1e-6)  # by name, whatever the order
    hand = rec.joint_poses[:, scene.skeleton.joints.index("RHand")]
    np.testing.assert_allclose(hand[np.r_[0:10, 15:40], 0], 0.01 * np.r_[0:10, 15:40] + 1.0, atol=1e-6)
    # The four frames the flag calls untracked: bridged only where the resampling allows (2.5 frames): not here.
    assert np.isnan(hand[11:13]).all()
    assert any("4 array elements said they were not tracked" in n for n in result.report.notes)
    # By index: the third element, which is Bowl except where the bridge reversed the order.
    bowl = rec.object_poses[:, scene.index("bowl")]
    reversed_rows = [i for i in range(40) if i % 7 == 3]
    assert np.allclose(bowl[[i for i in range(40) if i not in reversed_rows], 0],
                       [0.01 * i + 2 for i in range(40) if i not in reversed_rows], atol=1e-6)


def test_array_topic_problems_name_the_line(tmp_path, recording):
    bag = _bridge_bag(tmp_path)
    cases = [
        ("topics:\n  /natnet/rigid_bodies:\n    array: bodies\n", r"line 2: an array topic needs 'bodies'"),
        ("topics:\n  /natnet/rigid_bodies:\n    array: bodies\n    bodies: {'#x': cup}\n",
         r"line 4: '#x': an index is '#' and a number"),
        ("topics:\n  /natnet/rigid_bodies:\n    array: bodies\n    bodies:\n      Kettle: cup\n",
         r"line 5: no element 'Kettle' \(name\) in 'bodies'"),
        ("topics:\n  /natnet/rigid_bodies:\n    array: items\n    bodies: {Cup: cup}\n",
         r"line 2: 'items' is not a field of lab_msgs/msg/RigidBodyArray"),
        ("topics:\n  /natnet/rigid_bodies:\n    array: bodies\n    match: label\n    bodies: {Cup: cup}\n",
         r"line 2: the elements of 'bodies' in lab_msgs/msg/RigidBodyArray have no field 'label'"),
        ("topics:\n  /natnet/rigid_bodies:\n    array: bodies\n    colour: red\n    bodies: {Cup: cup}\n",
         r"line 2: unknown key 'colour' for an array topic"),
    ]
    for text, message in cases:
        (tmp_path / "map.yaml").write_text(text)
        with pytest.raises(HaraInputError, match=message):
            import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)


def test_a_message_carrying_a_body_twice_keeps_the_first_and_the_report_counts_it(tmp_path, recording):
    bag = _bridge_bag(tmp_path, cup_twice=True)
    (tmp_path / "map.yaml").write_text("topics:\n  /natnet/rigid_bodies:\n    array: bodies\n    bodies: {Cup: cup}\n")
    result = import_rosbag(bag, load_bag_map(tmp_path / "map.yaml"), scene=recording.scene)
    cup = result.recording.object_poses[:, recording.scene.index("cup")]
    np.testing.assert_allclose(cup[:, 0], 0.01 * np.arange(40), atol=1e-6)  # never the second one (x = 99)
    assert ("8 messages on /natnet/rigid_bodies carried 'Cup' more than once; the first element of each was kept"
            in result.report.notes)
