"""NatNet between hara scenes and the wire: the scene mapping, the stand-in Motive and the client.

Every socket binds to 127.0.0.1 on ephemeral ports and sends only there; every wait is bounded.
"""

from __future__ import annotations

import dataclasses
import socket
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hara.capture.natnet import (
    Connect,
    EchoRequest,
    EchoResponse,
    FrameOfData,
    ModelDefinitions,
    NatNetDecodeError,
    Request,
    RequestModelDefinitions,
    Response,
    RigidBodyArrays,
    ServerInfo,
    UnrecognizedRequest,
    decode,
    encode,
)
from hara.capture.natnet.client import NatNetClient
from hara.capture.natnet.scene_frames import (
    FrameMaker,
    RecordingFeed,
    SceneMapping,
    body_poses,
    frame_from_poses,
    joint_parents,
    model_definitions_for,
    poses_from_frame,
)
from hara.capture.natnet.server import NatNetServer
from hara.errors import HaraInputError
from hara.recording import Recording
from hara.scene import Scene, Skeleton, default_scene
from hara_testing import make_recording

LOCAL = "127.0.0.1"
VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)]


def as_sent(poses: np.ndarray) -> np.ndarray:
    """Poses as they travel: float32, NaN rows where any value is NaN."""
    sent = poses.astype(np.float32).astype(np.float64)
    sent[~np.isfinite(poses).all(axis=-1)] = np.nan
    return sent


def with_gaps(recording: Recording) -> Recording:
    """The recording with some objects and joints untracked."""
    objects, joints = recording.object_poses.copy(), recording.joint_poses.copy()
    objects[::7, 2] = np.nan
    objects[10:30, 5, 3] = np.nan
    joints[::11, 8] = np.nan
    return dataclasses.replace(recording, object_poses=objects, joint_poses=joints)


def poses_array(poses: list) -> np.ndarray:
    return np.array([p[0] for p in poses])


def wait_until(condition: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


def slow_poses_from_frame(frame: FrameOfData, scene: Scene, definitions: ModelDefinitions) -> tuple:
    """The reference: one object and one joint at a time."""

    def pose_of(bodies, wanted) -> np.ndarray:
        for k, body_id in enumerate(bodies.ids):
            if body_id == wanted and bodies.tracking_valid[k]:
                return np.concatenate([bodies.positions[k], bodies.orientations[k]]).astype(np.float64)
        return np.full(7, np.nan)

    by_name = {body.name: body.id for body in definitions.rigid_bodies}
    claimed = {by_name[o.name] for o in scene.objects if o.name in by_name}
    objects = []
    for obj in scene.objects:
        wanted = by_name.get(obj.name, -1 if obj.body_id in claimed else obj.body_id)
        objects.append(pose_of(frame.rigid_bodies, wanted) if wanted >= 0 else np.full(7, np.nan))
    skeleton = definitions.skeletons[0] if definitions.skeletons else None
    joints = []
    for joint in scene.skeleton.joints:
        if joint in scene.skeleton.rigid_bodies:
            joints.append(pose_of(frame.rigid_bodies, scene.skeleton.rigid_bodies[joint]))
            continue
        pose = np.full(7, np.nan)
        for bone in skeleton.bones if skeleton is not None else ():
            if bone.name.removeprefix(skeleton.name + "_") == joint:
                for data in frame.skeletons:
                    if data.id == skeleton.id:
                        low = dataclasses.replace(data.bones, ids=data.bones.ids & 0xFFFF)
                        pose = pose_of(low, bone.id)
        joints.append(pose)
    return np.array(objects).reshape(-1, 7), np.array(joints).reshape(-1, 7)


# --------------------------------------------------------------------------------------
# The scene mapping


def test_model_definitions_of_the_thesis_scene() -> None:
    scene = default_scene()
    definitions = model_definitions_for(scene)
    bodies = [(b.name, b.id, b.parent_id) for b in definitions.rigid_bodies]
    assert bodies == [(o.name, o.body_id, -1) for o in scene.objects] + [("headset", 10, -1)]
    (skeleton,) = definitions.skeletons
    assert (skeleton.name, skeleton.id) == ("Skeleton", 1)
    parents = {b.name: b.parent_id for b in skeleton.bones}
    ids = {b.name: b.id for b in skeleton.bones}
    assert [b.name for b in skeleton.bones] == list(scene.skeleton.joints)
    assert [b.id for b in skeleton.bones] == list(range(1, 14))
    assert parents["Hip"] == 0 and parents["Ab"] == ids["Hip"] and parents["Head"] == ids["Neck"]
    assert parents["LShoulder"] == parents["RShoulder"] == ids["Chest"]
    assert parents["RHand"] == ids["RFArm"] and parents["LUArm"] == ids["LShoulder"]


def test_joint_parents_chain_joints_the_template_does_not_name() -> None:
    assert joint_parents(("Hip", "Ab", "Tail", "Head")) == (0, 1, 2, 3)
    assert joint_parents(("Head", "Neck")) == (0, 1)  # Neck listed after Head: no cycle
    assert joint_parents(("LHand", "RHand")) == (0, 1)


def test_an_untracked_body_is_sent_invalid_at_the_origin() -> None:
    scene = default_scene()
    objects = np.tile([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0], (9, 1))
    objects[4] = np.nan
    joints = np.tile([1.0, 2.0, 3.0, 0.5, 0.5, 0.5, 0.5], (13, 1))
    joints[2, 5] = np.nan
    frame = frame_from_poses(7, 0.5, objects, joints, scene)
    assert frame.frame_number == 7 and frame.timestamp_s == 0.5
    bodies = frame.rigid_bodies
    assert bodies.tracking_valid.tolist() == [True] * 4 + [False] + [True] * 4 + [False]  # headset: no poses
    assert bodies.positions[4].tolist() == [0, 0, 0] and bodies.orientations[4].tolist() == [0, 0, 0, 1]
    bones = frame.skeletons[0].bones
    assert bones.ids.tolist() == [(1 << 16) | b for b in range(1, 14)]
    assert not bones.tracking_valid[2] and bones.orientations[2].tolist() == [0, 0, 0, 1]
    poses = body_poses(bodies, [3, 99, -1, 10, 5])
    np.testing.assert_array_equal(poses[0], as_sent(objects)[2])
    assert np.isnan(poses[1:]).all()  # absent, none, the untracked headset, the untracked scrubber


def stand_in_scene() -> Scene:
    scene = default_scene()
    skeleton = dataclasses.replace(scene.skeleton, rigid_bodies={"LHand": 20, "RHand": 21})
    return dataclasses.replace(scene, skeleton=skeleton)


def test_stand_in_joints_are_rigid_bodies() -> None:
    definitions = model_definitions_for(stand_in_scene())
    assert [(b.name, b.id) for b in definitions.rigid_bodies][-3:] == [("LHand", 20), ("RHand", 21), ("headset", 10)]
    bones = [b.name for b in definitions.skeletons[0].bones]
    assert "LHand" not in bones and "RHand" not in bones and len(bones) == 11


pose_rows = st.integers(0, 2**32 - 1).map(lambda seed: np.random.default_rng(seed))


@settings(max_examples=40, deadline=None)
@given(rng=pose_rows, version=st.sampled_from(VERSIONS), stand_ins=st.booleans())
def test_poses_round_trip_through_the_wire(rng: np.random.Generator, version: tuple, stand_ins: bool) -> None:
    scene = stand_in_scene() if stand_ins else default_scene()
    objects = rng.uniform(-3, 3, (9, 7))
    joints = rng.uniform(-3, 3, (13, 7))
    objects[rng.random(9) < 0.3, rng.integers(7)] = np.nan
    joints[rng.random(13) < 0.3] = np.nan
    definitions = model_definitions_for(scene)
    packet = encode(frame_from_poses(1, 0.0, objects, joints, scene), version)
    frame = decode(packet, version)
    got_objects, got_joints = poses_from_frame(frame, scene, decode(encode(definitions, version), version))
    np.testing.assert_array_equal(got_objects, as_sent(objects))
    np.testing.assert_array_equal(got_joints, as_sent(joints))
    reference = slow_poses_from_frame(frame, scene, definitions)
    np.testing.assert_array_equal(got_objects, reference[0])
    np.testing.assert_array_equal(got_joints, reference[1])


def test_a_batch_of_frames_of_mixed_layouts_reads_as_each_frame_alone() -> None:
    scene, rng = default_scene(), np.random.default_rng(11)
    definitions = model_definitions_for(scene)
    frames = []
    for number in range(1, 25):
        objects, joints = rng.uniform(-2, 2, (9, 7)), rng.uniform(-2, 2, (13, 7))
        objects[rng.random(9) < 0.2] = np.nan
        frame = frame_from_poses(number, number / 120, objects, joints, scene, headset_pose=rng.uniform(-1, 1, 7))
        bodies = frame.rigid_bodies
        if number % 3 == 1:  # a body missing and the others in another order: another layout
            keep = rng.permutation(len(bodies))[1:]
            bodies = RigidBodyArrays(bodies.ids[keep], bodies.positions[keep], bodies.orientations[keep],
                                     bodies.mean_errors[keep], bodies.tracking_valid[keep])
        skeletons = () if number % 4 == 2 else frame.skeletons  # the skeleton not in every frame
        frames.append(dataclasses.replace(frame, rigid_bodies=bodies, skeletons=skeletons))
    mapping = SceneMapping.from_definitions(scene, definitions)
    got_objects, got_joints, got_headset = mapping.poses_of_frames(frames, headset_id=scene.headset_id)
    for row, frame in enumerate(frames):
        expected_objects, expected_joints = slow_poses_from_frame(frame, scene, definitions)
        np.testing.assert_array_equal(got_objects[row], expected_objects)
        np.testing.assert_array_equal(got_joints[row], expected_joints)
        np.testing.assert_array_equal(got_headset[row], body_poses(frame.rigid_bodies, [scene.headset_id])[0])
    assert np.isnan(got_joints[1]).all() and np.isfinite(got_joints[0]).all()
    assert np.isnan(mapping.poses_of_frames(frames[:2])[2]).all()  # no headset asked for
    assert [part.shape for part in mapping.poses_of_frames([])] == [(0, 9, 7), (0, 13, 7), (0, 7)]


def test_a_frame_maker_makes_the_frames_of_frame_from_poses() -> None:
    scene, rng = default_scene(), np.random.default_rng(5)
    maker = FrameMaker(scene)
    for number in range(1, 6):
        objects, joints, headset = rng.uniform(-2, 2, (9, 7)), rng.uniform(-2, 2, (13, 7)), rng.uniform(-1, 1, 7)
        objects[rng.random(9) < 0.3, 2] = np.nan
        made = maker.frame(number, number / 120, objects, joints, headset if number % 2 else None)
        assert made == frame_from_poses(number, number / 120, objects, joints, scene,
                                        headset_pose=headset if number % 2 else None)
        assert np.array_equal(made.rigid_bodies.tracking_valid[:9], np.isfinite(objects).all(axis=1))


def renamed(scene: Scene, offset: int) -> Scene:
    """The scene with every object's rigid-body id moved by ``offset``."""
    objects = [dataclasses.replace(o, body_id=o.body_id + offset) for o in scene.objects]
    return dataclasses.replace(scene.replace_objects(objects), headset_id=None)


def test_objects_map_by_name_when_ids_differ() -> None:
    server_scene, rng = default_scene(), np.random.default_rng(3)
    objects, joints = rng.uniform(-1, 1, (9, 7)), rng.uniform(-1, 1, (13, 7))
    frame = frame_from_poses(1, 0.0, objects, joints, server_scene)
    client_scene = renamed(server_scene, 100)
    got, _ = poses_from_frame(frame, client_scene, model_definitions_for(server_scene))
    np.testing.assert_array_equal(got, as_sent(objects))
    # Without definitions only ids count, and none match.
    assert np.isnan(poses_from_frame(frame, client_scene, None)[0]).all()


def test_a_name_claims_its_body_before_an_id_does() -> None:
    scene = default_scene()
    definitions = ModelDefinitions(
        (dataclasses.replace(model_definitions_for(scene).rigid_bodies[0], name="cup"),)  # id 1 is called "cup"
    )
    mapping = SceneMapping.from_definitions(scene, definitions)
    assert mapping.object_ids[:3].tolist() == [-1, 2, 1]  # table (id 1) lost its body to cup


def test_bone_names_may_carry_the_skeleton_name() -> None:
    scene = default_scene()
    definitions = model_definitions_for(scene)
    skeleton = definitions.skeletons[0]
    prefixed = dataclasses.replace(
        skeleton, bones=tuple(dataclasses.replace(b, name=f"Skeleton_{b.name}") for b in skeleton.bones)
    )
    mapping = SceneMapping.from_definitions(scene, ModelDefinitions((*definitions.rigid_bodies, prefixed)))
    assert mapping.skeleton_id == 1 and mapping.joint_bone_ids.tolist() == list(range(1, 14))


def test_recording_feed_numbers_and_loops() -> None:
    recording = make_recording(5)
    feed = RecordingFeed(recording)
    assert feed.frame_count == 5 and feed.frame_rate_hz == pytest.approx(120.0)
    assert [f.frame_number for f in feed] == [1, 2, 3, 4, 5]
    assert feed.frame_at(4).timestamp_s == recording.times_s[4]
    with pytest.raises(IndexError, match="frames 0 to 4"):
        feed.frame_at(5)
    looping = RecordingFeed(recording, loop=True)
    assert looping.frame_count is None
    assert looping.frame_at(6).frame_number == 7
    assert looping.frame_at(6).timestamp_s == pytest.approx(recording.times_s[1] + recording.duration_s)
    assert looping.frame_at(6).rigid_bodies == feed.frame_at(1).rigid_bodies
    headset = np.tile([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0], (5, 1))
    assert body_poses(RecordingFeed(recording, headset_poses=headset).frame_at(0).rigid_bodies, [10])[0, 2] == 3.0


def test_scene_frames_refuse_bad_input() -> None:
    recording = make_recording(5)
    with pytest.raises(HaraInputError, match="at least one frame"):
        RecordingFeed(recording.window(0.0, 0.0), loop=True)
    with pytest.raises(HaraInputError, match=r"headset poses must have shape \(5, 7\)"):
        RecordingFeed(recording, headset_poses=np.zeros((4, 7)))
    with pytest.raises(HaraInputError, match=r"object poses must have shape \(9, 7\)"):
        frame_from_poses(1, 0.0, np.zeros((8, 7)), np.zeros((13, 7)), recording.scene)
    clash = dataclasses.replace(recording.scene, skeleton=Skeleton(rigid_bodies={"LHand": 3}))
    with pytest.raises(HaraInputError, match=r"distinct rigid-body ids .* Got \[3\]"):
        model_definitions_for(clash)


# --------------------------------------------------------------------------------------
# The stand-in Motive and the client over loopback


@pytest.fixture
def recording() -> Recording:
    return with_gaps(make_recording(240))


def serve(feed, **options) -> NatNetServer:
    options = {"command_port": 0, "data_port": 0, "speed": 10.0, "wait_for_client": True} | options
    return NatNetServer(feed, **options).start()


def client_of(server: NatNetServer, **options) -> NatNetClient:
    return NatNetClient(LOCAL, command_port=server.command_port, data_port=server.data_port, **options).start()


@pytest.fixture
def running(recording: Recording) -> Iterator[tuple[NatNetServer, NatNetClient, list[str]]]:
    events: list[str] = []
    server = serve(RecordingFeed(recording))
    client = client_of(server, on_event=events.append)
    yield server, client, events
    client.stop()
    server.stop()


def test_every_frame_arrives_with_the_recorded_poses(running, recording: Recording) -> None:
    server, client, events = running
    assert client.wait_ready(2.0)
    assert server.wait(5.0) and wait_until(lambda: client.frames_received == len(recording))
    received = client.poll()
    assert [r.frame.frame_number for r in received] == list(range(1, 241))
    assert client.frames_dropped == 0 and client.packets_bad == 0 and server.frames_sent == 240
    assert client.stream_version[:2] == (4, 1) and client.frame_rate_hz == pytest.approx(120.0)
    assert client.server_info.app_name == "hara stand-in Motive"
    mapping = SceneMapping.from_definitions(recording.scene, client.definitions)
    poses = [mapping.poses(r.frame) for r in received]
    np.testing.assert_array_equal(np.array([p[0] for p in poses]), as_sent(recording.object_poses))
    np.testing.assert_array_equal(np.array([p[1] for p in poses]), as_sent(recording.joint_poses))
    by_name = SceneMapping.from_definitions(renamed(recording.scene, 50), client.definitions)  # other ids
    np.testing.assert_array_equal(np.array([by_name.poses(r.frame)[0] for r in received]), poses_array(poses))
    assert [r.frame.timestamp_s for r in received] == recording.times_s.tolist()
    arrivals = np.array([r.host_time_s for r in received])
    assert np.all(np.diff(arrivals) >= 0) and arrivals[-1] - arrivals[0] > 0.1  # 240 frames at 1200 Hz
    assert client.last_frame_s == arrivals[-1]
    assert any("connected to hara stand-in Motive" in e for e in events)


def test_a_client_asking_for_3_0_gets_3_0(recording: Recording) -> None:
    with serve(RecordingFeed(recording)) as server, client_of(server, version=(3, 0)) as client:
        assert wait_until(lambda: client.frames_received >= 20)
        assert client.server_info.natnet_version == (3, 0, 0, 0) and client.stream_version[:2] == (3, 0)
        assert client.packets_bad == 0 and client.frames_dropped == 0


class RawPeer:
    """A bare UDP socket on 127.0.0.1 that speaks to a server's command port."""

    def __init__(self, server: NatNetServer) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOCAL, 0))
        self.sock.settimeout(2.0)
        self.server = (LOCAL, server.command_port)

    def send(self, message, version=(4, 1)) -> None:
        self.sock.sendto(encode(message, version), self.server)

    def receive(self, kind: type, version=(4, 1)):
        """The next message of ``kind`` (frames in between are skipped), and its packet."""
        for _ in range(2000):
            packet = self.sock.recv(65536)
            message = decode(packet, version) if packet[0] != 7 or kind is FrameOfData else None
            if isinstance(message, kind):
                return message, packet
        raise AssertionError(f"no {kind.__name__} came")


def test_the_stream_is_encoded_in_the_version_asked_for(recording: Recording) -> None:
    with serve(RecordingFeed(recording, loop=True)) as server:
        peer = RawPeer(server)
        peer.send(Connect("test", natnet_version=(3, 0, 0, 0)))  # the 3.x connect: no options
        info, _ = peer.receive(ServerInfo)
        assert info.natnet_version == (3, 0, 0, 0) and info.data_port == server.data_port and not info.is_multicast
        frame, packet = peer.receive(FrameOfData, (3, 0))
        assert encode(frame, (3, 0)) == packet
        with pytest.raises(NatNetDecodeError):
            decode(packet, (4, 1))  # 4.1 reads section byte counts that 3.0 does not carry
        other = RawPeer(server)
        other.send(Connect(""))  # PacketClient's connect: all zeros, no version asked
        assert other.receive(ServerInfo)[0].natnet_version == (4, 1, 0, 0)
        peer.sock.close()
        other.sock.close()


def test_the_server_answers_requests(recording: Recording) -> None:
    feed = RecordingFeed(recording, loop=True)
    with serve(feed) as server:
        peer = RawPeer(server)
        peer.send(Connect("test", natnet_version=(4, 1, 0, 0), bitstream_version=(4, 1, 0, 0)))
        peer.receive(ServerInfo)
        peer.send(RequestModelDefinitions())
        assert peer.receive(ModelDefinitions)[0] == feed.definitions
        peer.send(Request("FrameRate"))
        assert peer.receive(Response)[0].as_float32() == pytest.approx(120.0)
        peer.send(Request("Bitstream"))
        assert peer.receive(Response)[0].text == "Bitstream,4.1.0.0"
        peer.send(EchoRequest(12345))
        echo, _ = peer.receive(EchoResponse)
        assert echo.request_ticks == 12345 and echo.server_received_ticks > 0
        peer.send(Request("NoSuchCommand"))
        peer.receive(UnrecognizedRequest)
        peer.send(Request("Bitstream,3.1"))
        assert peer.receive(Response)[0].as_int32() == 0
        switched, _ = peer.receive(FrameOfData, (3, 1))
        assert switched.bitstream_version_changed
        assert not peer.receive(FrameOfData, (3, 1))[0].bitstream_version_changed
        peer.sock.sendto(b"\x07\x00\xff\xff garbage", peer.server)
        assert wait_until(lambda: server.packets_bad == 1)
        assert server.clients == (peer.sock.getsockname(),)
        peer.sock.close()


def test_the_client_reconnects_when_motive_restarts(recording: Recording) -> None:
    events: list[str] = []
    feed = RecordingFeed(recording, loop=True)
    server = serve(feed, speed=1.0)
    client = client_of(server, on_event=events.append, reconnect_after_s=0.5)
    try:
        assert wait_until(lambda: client.frames_received >= 20)
        before = client.frames_received
        ports = {"command_port": server.command_port, "data_port": server.data_port}
        server.stop()
        time.sleep(1.0)
        client.poll()
        assert client.reconnects == 0 and any("no frames" in e for e in events)
        server = serve(feed, speed=1.0, **ports)
        assert wait_until(lambda: client.reconnects >= 1 and client.frames_received >= before + 20, timeout_s=4.0)
        after = client.poll()
        assert after and after[-1].frame.frame_number < 100  # the new Motive counts from 1 again
        assert client.frames_dropped == 0 and sum("reconnected" in e for e in events) == 1
        assert client.definitions_received >= 2
    finally:
        client.stop()
        server.stop()


def test_garbage_is_counted_and_skipped(recording: Recording) -> None:
    events: list[str] = []
    with serve(RecordingFeed(recording, loop=True), speed=1.0) as server:
        with client_of(server, on_event=events.append) as client:
            assert wait_until(lambda: client.frames_received >= 5)
            rng = np.random.default_rng(0)
            good = encode(RecordingFeed(recording).frame_at(0), (4, 1))
            junk = [bytes(rng.integers(0, 256, int(n), dtype=np.uint8)) for n in rng.integers(0, 200, 30)]
            junk += [good[: int(n)] for n in rng.integers(4, len(good) - 1, 10)]  # truncated frames
            junk = [j for j in junk if len(j) < 4 or _undecodable(j)]
            sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            for k, packet in enumerate(junk):
                sender.sendto(packet, client.data_address if k % 2 else client.command_address)
            sender.close()
            received = client.frames_received
            assert wait_until(lambda: client.packets_bad == len(junk) and client.frames_received > received + 20)
            assert client.last_error is None
            assert 1 <= sum("malformed" in e for e in events) <= 2


def _undecodable(packet: bytes) -> bool:
    try:
        decode(packet, (4, 1))
    except NatNetDecodeError:
        return True
    return False


class SkippingFeed:
    """A feed whose frame numbers skip one number after every tenth frame, and whose frame 50 says the models changed."""

    def __init__(self, feed: RecordingFeed) -> None:
        self.inner, self.frame_rate_hz, self.definitions = feed, feed.frame_rate_hz, feed.definitions
        self.frame_count = feed.frame_count

    def frame_at(self, index: int) -> FrameOfData:
        frame = self.inner.frame_at(index)
        return dataclasses.replace(frame, frame_number=index + 1 + index // 10, params=2 if index == 50 else 0)


def test_gaps_in_frame_numbers_count_as_dropped_frames(recording: Recording) -> None:
    with serve(SkippingFeed(RecordingFeed(recording))) as server, client_of(server) as client:
        assert server.wait(5.0) and wait_until(lambda: client.frames_received == 240)
        assert client.frames_dropped == 23  # one after each of frames 10, 20, ..., 230
        assert wait_until(lambda: client.definitions_received >= 2)  # frame 50 said the models changed


def test_a_full_queue_drops_the_oldest(recording: Recording) -> None:
    with serve(RecordingFeed(recording)) as server, client_of(server, queue_size=10) as client:
        assert server.wait(5.0) and wait_until(lambda: client.frames_received == 240)
        assert client.frames_discarded == 230
        assert [r.frame.frame_number for r in client.poll()] == list(range(231, 241))
        assert client.poll() == []


def test_the_client_switches_a_4x_server_that_kept_its_version(recording: Recording) -> None:
    """A Motive that names 4.1 in its server info is asked for 3.1, agrees, and streams 3.1."""
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind((LOCAL, 0))
    fake.settimeout(0.2)
    with NatNetClient(LOCAL, command_port=fake.getsockname()[1], version=(3, 1)) as client:
        requests, frames = [], [RecordingFeed(recording).frame_at(i) for i in range(3)]
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and client.frames_received < 3:
            try:
                packet, address = fake.recvfrom(65536)
            except TimeoutError:
                continue
            message = decode(packet, (4, 1))
            if isinstance(message, Connect):
                fake.sendto(
                    encode(ServerInfo("Motive", app_version=(3, 1, 0, 0), natnet_version=(4, 1, 0, 0)), (4, 1)), address
                )
            elif isinstance(message, Request):
                requests.append(message.command)
                answer = Response.from_int32(0) if message.command.startswith("Bitstream") else UnrecognizedRequest()
                fake.sendto(encode(answer, (4, 1)), address)
                if message.command == "Bitstream,3.1":
                    assert wait_until(lambda: client.stream_version[:2] == (3, 1), 1.0)
                    for frame in frames:
                        fake.sendto(encode(frame, (3, 1)), address)
        fake.close()
        assert "Bitstream,3.1" in requests and client.frames_received == 3 and client.packets_bad == 0


def test_bad_settings_are_refused() -> None:
    feed = RecordingFeed(make_recording(5))
    with pytest.raises(HaraInputError, match="speed must be a finite number >= 0"):
        NatNetServer(feed, speed=-1.0)
    with pytest.raises(HaraInputError, match="command_port must be 0 to 65535"):
        NatNetServer(feed, command_port=70000)
    with pytest.raises(HaraInputError, match="streams NatNet 3.0, 3.1, 4.0, 4.1, 4.2"):
        NatNetServer(feed, version=(4, 3))
    with pytest.raises(HaraInputError, match="Multicast needs both a group and the address"):
        NatNetServer(feed, multicast_group="239.255.42.99")
    with pytest.raises(HaraInputError, match="224.0.0.0-239.255.255.255"):
        NatNetServer(feed, multicast_group="10.0.0.1", multicast_interface=LOCAL)
    with pytest.raises(HaraInputError, match="hara speaks NatNet 3.0 to 4.x"):
        NatNetClient(version=(2, 9))
    with pytest.raises(HaraInputError, match="queue_size must be at least 1"):
        NatNetClient(queue_size=0)
    with pytest.raises(HaraInputError, match="reconnect_after_s must be a positive"):
        NatNetClient(reconnect_after_s=0.0)
    with pytest.raises(HaraInputError, match=r"gather_s must lie in 0 s up to reconnect_after_s \(2 s\). Got 2.5"):
        NatNetClient(gather_s=2.5)
    with pytest.raises(HaraInputError, match="224.0.0.0-239.255.255.255"):
        NatNetClient(multicast_group="127.0.0.1")
    with pytest.raises(HaraInputError, match="224.0.0.0-239.255.255.255"):
        NatNetServer(feed, multicast_group="not an address", multicast_interface=LOCAL)


def test_client_start_failures_are_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without touching a network: the name lookup and the bind fail by substitution."""
    client = NatNetClient(LOCAL)
    with monkeypatch.context() as patch:
        patch.setattr(socket, "gethostbyname", lambda name: (_ for _ in ()).throw(OSError("no such host")))
        with pytest.raises(HaraInputError, match="'127.0.0.1' does not resolve: no such host"):
            client.start()
    with monkeypatch.context() as patch:
        patch.setattr(NatNetClient, "_socket", staticmethod(lambda *a, **k: (_ for _ in ()).throw(OSError("busy"))))
        with pytest.raises(HaraInputError, match="cannot open its sockets on 127.0.0.1: busy"):
            client.start()
    with client:
        with pytest.raises(HaraInputError, match="already running"):
            client.start()


def test_a_port_in_use_is_reported_and_a_server_restarts_cleanly() -> None:
    feed = RecordingFeed(make_recording(5))
    server = NatNetServer(feed, command_port=0, data_port=0).start()
    ports = {"command_port": server.command_port, "data_port": server.data_port}
    with pytest.raises(HaraInputError, match=f"cannot bind its command port 127.0.0.1:{ports['command_port']}"):
        NatNetServer(feed, **ports).start()
    with pytest.raises(HaraInputError, match="already running"):
        server.start()
    server.stop()
    server.stop()
    again = NatNetServer(feed, **ports).start()
    assert (again.command_port, again.data_port) == tuple(ports.values())
    assert again.wait(2.0) and again.frames_sent == 5
    again.stop()
