"""Pupil Capture: the message codec (round trips, refusals, fuzzing), camera <-> world gaze against a slow
reference, and the client against the stand-in over loopback (clock offset, gaze, faults, restarts).

Every socket binds and connects to 127.0.0.1 only, on ports the OS picks; every wait is bounded.
"""

from __future__ import annotations

import dataclasses
import socket
import threading
import time
from collections.abc import Callable, Iterator

import msgpack
import numpy as np
import pytest
import zmq
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from hara.capture.pupil import (
    BINOCULAR_TOPIC,
    EYE0_TOPIC,
    EYE1_TOPIC,
    BaseDatum,
    GazeDatum,
    GazeFeed,
    PupilClient,
    PupilDecodeError,
    PupilEvent,
    PupilServer,
    camera_gaze_from_world,
    datums_from_pupil_gaze,
    decode_message,
    encode_gaze,
    headset_poses_at,
    headset_track,
    pupil_gaze_from_datums,
    world_gaze_rays,
    world_gaze_stream,
)
from hara.capture.pupil.protocol import gaze_payload, parse_port_reply, parse_time_reply
from hara.errors import HaraInputError
from hara.importers.pupil_export import PupilGaze
from hara.recording import Recording
from hara.sim import simulate_session

HOST = "127.0.0.1"
PUPIL_OFFSET_S = 1234.5
EYE_IN_HEADSET = (0.01, 0.07, 0.03, 0.5, -0.5, 0.5, 0.5)


def wait_until(condition: Callable[[], bool], timeout_s: float, step_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step_s)
    return condition()


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((HOST, 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def session() -> Recording:
    """2 s of a simulated session whose scene has a headset: the Head joint stands in for its rigid body."""
    recording = simulate_session(duration_s=10.0, seed=1)
    scene = recording.scene
    assert scene.headset_id is not None and not scene.skeleton.rigid_bodies  # the simulator tracks no headset
    skeleton = dataclasses.replace(scene.skeleton, rigid_bodies={"Head": scene.headset_id})
    scene = dataclasses.replace(scene, skeleton=skeleton, eye_in_headset=EYE_IN_HEADSET)
    return dataclasses.replace(recording, scene=scene).window(1.5, 3.5)  # a blink at 1.8-2.0 s


def datum(topic: str = BINOCULAR_TOPIC, timestamp_s: float = 1236.25, confidence: float = 0.9) -> GazeDatum:
    eyes = {BINOCULAR_TOPIC: (0, 1), EYE0_TOPIC: (0,), EYE1_TOPIC: (1,)}[topic]
    centers = ((20.0, 15.0, -20.0) if 0 in eyes else None, (-40.0, 15.0, -20.0) if 1 in eyes else None)
    normals = ((0.1, 0.2, 0.97) if 0 in eyes else None, (0.12, 0.2, 0.97) if 1 in eyes else None)
    return GazeDatum(topic, timestamp_s, confidence, (0.4, 0.6), (30.0, 100.0, 800.0), centers, normals,
                     tuple(BaseDatum(eye, timestamp_s - 0.001 * eye, confidence) for eye in eyes))


# --------------------------------------------------------------------------------------
# The message codec


finite = st.floats(-1e6, 1e6, allow_nan=False)
vectors = st.tuples(finite, finite, finite)


@st.composite
def gaze_datums(draw: st.DrawFn) -> GazeDatum:
    topic = draw(st.sampled_from([BINOCULAR_TOPIC, EYE0_TOPIC, EYE1_TOPIC]))
    eyes = {BINOCULAR_TOPIC: (0, 1), EYE0_TOPIC: (0,), EYE1_TOPIC: (1,)}[topic]
    centers = tuple(draw(vectors) if eye in eyes else None for eye in (0, 1))
    normals = tuple(draw(vectors) if eye in eyes else None for eye in (0, 1))
    bases = tuple(BaseDatum(eye, draw(finite), draw(st.floats(0, 1))) for eye in eyes)
    return GazeDatum(topic, draw(finite), draw(st.floats(0, 1)), (draw(finite), draw(finite)), draw(vectors),
                     (centers[0], centers[1]), (normals[0], normals[1]), bases)


@given(gaze_datums())
@settings(max_examples=200, deadline=None)
def test_encode_then_decode_gives_the_datum_back(value: GazeDatum) -> None:
    frames = encode_gaze(value)
    assert frames[0] == value.topic.encode()
    assert decode_message(frames) == value
    assert decode_message([*frames, b"raw image bytes"]) == value  # extra frames are Pupil's raw data


def test_the_payload_is_pupil_captures() -> None:
    payload = msgpack.unpackb(encode_gaze(datum())[1], raw=False)
    assert payload["topic"] == "gaze.3d.01."
    assert set(payload) == {"topic", "timestamp", "confidence", "norm_pos", "gaze_point_3d", "eye_centers_3d",
                            "gaze_normals_3d", "base_data"}
    assert payload["eye_centers_3d"] == {"0": [20.0, 15.0, -20.0], "1": [-40.0, 15.0, -20.0]}
    assert payload["base_data"][1]["topic"] == "pupil.1.3d" and payload["base_data"][1]["id"] == 1
    mono = msgpack.unpackb(encode_gaze(datum(EYE1_TOPIC))[1], raw=False)
    assert mono["eye_center_3d"] == [-40.0, 15.0, -20.0] and "eye_centers_3d" not in mono


def test_older_integer_eye_keys_and_missing_base_data_decode() -> None:
    payload = gaze_payload(datum())
    payload["eye_centers_3d"] = {0: [1.0, 2.0, 3.0], 1: [4.0, 5.0, 6.0]}
    payload["gaze_normals_3d"] = {0: [0.0, 0.0, 1.0], 1: [0, 0, 1]}
    del payload["base_data"]
    decoded = decode_message([b"gaze.3d.01.", msgpack.packb(payload)])
    assert decoded is not None
    assert decoded.eye_centers_3d_mm == ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert decoded.gaze_normals_3d[1] == (0.0, 0.0, 1.0) and decoded.base_data == ()


@pytest.mark.parametrize("topic", ["gaze.2d.01.", "pupil.0.3d", "notify.recording.started", "gaze"])
def test_other_topics_are_none(topic: str) -> None:
    assert decode_message([topic.encode(), b"\xc1 not even read"]) is None


def _payload_with(**changes: object) -> bytes:
    payload = gaze_payload(datum())
    for key, value in changes.items():
        if value is _MISSING:
            del payload[key]
        else:
            payload[key] = value
    return msgpack.packb(payload)


_MISSING = object()


@pytest.mark.parametrize(("frames", "match"), [
    ([b"gaze.3d.01."], "a topic frame and a payload frame; got 1"),
    ([], "got 0 frame"),
    ([b"gaze.3d.\xff", b"x"], "topic is not UTF-8"),
    ([b"gaze.3d.2.", b"x"], "Unknown 3D gaze topic 'gaze.3d.2.'"),
    ([b"gaze.3d.01.", b"\xc1"], "payload is not msgpack"),
    ([b"gaze.3d.01.", msgpack.packb({"a": 1}) + b"\x00"], "payload is not msgpack"),
    ([b"gaze.3d.01.", msgpack.packb([1, 2])], "must be a msgpack map. Got list"),
    ([b"gaze.3d.01.", _payload_with(topic="gaze.3d.0.")], "differs from the frame's"),
    ([b"gaze.3d.01.", _payload_with(timestamp=_MISSING)], "lacks the field 'timestamp'"),
    ([b"gaze.3d.01.", _payload_with(timestamp="now")], "'timestamp' of 'gaze.3d.01.' must be a number. Got str"),
    ([b"gaze.3d.01.", _payload_with(timestamp=True)], "must be a number. Got bool"),
    ([b"gaze.3d.01.", _payload_with(timestamp=float("nan"))], "must be a finite number"),
    ([b"gaze.3d.01.", _payload_with(confidence=1.5)], "confidence of 'gaze.3d.01.' must lie in 0..1"),
    ([b"gaze.3d.01.", _payload_with(gaze_point_3d=[1.0, 2.0])], "'gaze_point_3d' .* must be 3 numbers"),
    ([b"gaze.3d.01.", _payload_with(norm_pos={"x": 1})], "'norm_pos' .* must be 2 numbers"),
    ([b"gaze.3d.01.", _payload_with(eye_centers_3d=[1, 2, 3])], "must map eye ids to vectors"),
    ([b"gaze.3d.01.", _payload_with(gaze_normals_3d={"0": [0, 0, 1]})], "'gaze_normals_3d' .* lacks eye 1"),
    ([b"gaze.3d.01.", _payload_with(eye_centers_3d=_MISSING)], "lacks the field 'eye_centers_3d'"),
    ([b"gaze.3d.01.", _payload_with(base_data=5)], "'base_data' .* must be a list"),
    ([b"gaze.3d.01.", _payload_with(base_data=[[1]])], "'base_data' entry .* must be a map"),
    ([b"gaze.3d.01.", _payload_with(base_data=[{"id": 2, "timestamp": 1, "confidence": 1}])], "'id' 0 or 1"),
    ([b"gaze.3d.01.", _payload_with(base_data=[{"id": 0, "confidence": 1}])], "lacks the field 'timestamp'"),
    ([b"gaze.3d.0.", msgpack.packb({**gaze_payload(datum(EYE0_TOPIC)), "gaze_normal_3d": None})],
     "'gaze_normal_3d' of 'gaze.3d.0.' must be 3 numbers. Got None"),
])
def test_malformed_messages_are_refused(frames: list[bytes], match: str) -> None:
    with pytest.raises(PupilDecodeError, match=match) as caught:
        decode_message(frames)
    assert isinstance(caught.value, HaraInputError)


@given(st.lists(st.binary(max_size=200), max_size=4), st.sampled_from([b"", b"gaze.3d.01.", b"gaze.3d.0."]))
@settings(max_examples=400, deadline=None)
def test_arbitrary_bytes_give_a_datum_none_or_a_decode_error(frames: list[bytes], prefix: bytes) -> None:
    if frames:
        frames[0] = prefix + frames[0]
    try:
        result = decode_message(frames)
    except PupilDecodeError:
        return
    assert result is None or isinstance(result, GazeDatum)


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4) | st.integers(0, 3), inner,
                                                                 max_size=4),
    max_leaves=12,
)


@given(gaze_datums(), st.data())
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_mutated_payloads_give_a_datum_or_a_decode_error(value: GazeDatum, data: st.DataObject) -> None:
    payload = gaze_payload(value)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(sorted(payload)))
        action = data.draw(st.sampled_from(["delete", "replace", "nest"]))
        if action == "delete":
            payload.pop(key, None)
        elif action == "replace":
            payload[key] = data.draw(msgpack_values)
        elif isinstance(payload.get(key), list | dict) and payload[key]:
            inner = payload[key]
            slot = data.draw(st.sampled_from(sorted(inner, key=str) if isinstance(inner, dict) else range(len(inner))))
            inner[slot] = data.draw(msgpack_values)
    raw = msgpack.packb(payload, use_bin_type=True)
    cut = data.draw(st.integers(0, len(raw)))
    for body in (raw, raw[:cut]):
        try:
            result = decode_message([value.topic.encode(), body])
        except PupilDecodeError:
            continue
        assert isinstance(result, GazeDatum)


def test_remote_replies_are_read_and_refused() -> None:
    assert parse_port_reply(b"50021") == 50021
    assert parse_time_reply(b"1234.5678") == 1234.5678
    with pytest.raises(PupilDecodeError, match="where a port number was expected"):
        parse_port_reply(b"Unknown command.")
    with pytest.raises(PupilDecodeError, match="outside 1..65535"):
        parse_port_reply(b"70000")
    with pytest.raises(PupilDecodeError, match="where its clock was expected"):
        parse_time_reply(b"\xff")
    with pytest.raises(PupilDecodeError, match="not a finite number"):
        parse_time_reply(b"inf")


# --------------------------------------------------------------------------------------
# Camera frame <-> world frame


def reference_world_rays(gaze_points_mm: np.ndarray, centers_mm: np.ndarray, headset: np.ndarray,
                         calibration: np.ndarray, far_m: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Slow, one sample at a time: ray from the mean eye centre towards the gaze point, then headset * calibration."""
    origins, fars = [], []
    to_headset = Rotation.from_quat(calibration[3:])
    for point, eyes, pose in zip(gaze_points_mm, centers_mm, headset, strict=True):
        used = [c for c in eyes if np.isfinite(c).all()]
        origin = np.mean(used, axis=0) / 1000.0
        direction = (point / 1000.0 - origin) / np.linalg.norm(point / 1000.0 - origin)
        far = origin + far_m * direction
        to_world = Rotation.from_quat(pose[3:])
        origins.append(to_world.apply(to_headset.apply(origin) + calibration[:3]) + pose[:3])
        fars.append(to_world.apply(to_headset.apply(far) + calibration[:3]) + pose[:3])
    return np.array(origins), np.array(fars)


@pytest.mark.parametrize("binocular", [True, False])
def test_world_gaze_goes_to_the_camera_and_back(binocular: bool) -> None:
    rng = np.random.default_rng(4)
    count = 50
    headset = np.concatenate([rng.uniform(-2, 2, (count, 3)), Rotation.random(count, random_state=5).as_quat()], 1)
    calibration = np.array(EYE_IN_HEADSET)
    origins = headset[:, :3] + rng.uniform(-0.1, 0.1, (count, 3))
    directions = rng.normal(size=(count, 3))
    far_points = origins + 10.0 * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    times = np.sort(rng.uniform(0, 1, count))
    camera = camera_gaze_from_world(times, origins, far_points, rng.uniform(0, 1, count), headset, calibration,
                                    binocular=binocular)
    assert np.isfinite(camera.eye_centers_mm[:, 1]).all() == binocular
    assert (camera.eyes_used == (3 if binocular else 1)).all()
    back_origins, back_far = world_gaze_rays(camera, headset, calibration)
    np.testing.assert_allclose(back_origins, origins, atol=1e-9)
    np.testing.assert_allclose(back_far, far_points, atol=1e-9)
    ref_origins, ref_far = reference_world_rays(camera.gaze_points_mm, camera.eye_centers_mm, headset, calibration)
    np.testing.assert_allclose(back_origins, ref_origins, atol=1e-9)
    np.testing.assert_allclose(back_far, ref_far, atol=1e-9)
    stream = world_gaze_stream(camera, headset, calibration)
    np.testing.assert_array_equal(stream.times_s, times)
    np.testing.assert_allclose(stream.far_points, far_points, atol=1e-9)
    # through datums and the wire, and back to arrays
    datums = [decode_message(encode_gaze(d)) for d in datums_from_pupil_gaze(camera, pupil_clock_offset_s=7.0)]
    again = pupil_gaze_from_datums([d for d in datums if d is not None])
    np.testing.assert_allclose(again.timestamps_s, times + 7.0, atol=1e-12)
    np.testing.assert_allclose(world_gaze_rays(again, headset, calibration)[1], far_points, atol=1e-9)


def test_samples_without_a_ray_or_headset_pose_make_no_datum() -> None:
    headset = np.tile([0.0, 0, 0, 0, 0, 0, 1], (3, 1))
    headset[1] = np.nan
    origins = np.array([[0.0, 0, 0], [0, 0, 0], [np.nan] * 3])
    camera = camera_gaze_from_world([0.0, 0.1, 0.2], origins, origins + [0, 0, 10], [1, 1, 0], headset,
                                    EYE_IN_HEADSET)
    assert camera.eyes_used.tolist() == [3, 0, 0]
    datums = datums_from_pupil_gaze(camera)
    assert [d.timestamp_s for d in datums] == [0.0] and datums[0].topic == BINOCULAR_TOPIC
    assert np.isnan(world_gaze_rays(camera, headset, EYE_IN_HEADSET)[0][1:]).all()


def test_the_feed_uses_the_headset_of_the_scene(session: Recording) -> None:
    feed = GazeFeed.from_recording(session)
    assert feed.headset == "Head"
    track = headset_track(session)
    assert track is not None and track[0] == "Head"
    poses = headset_poses_at(session, track[1], feed.gaze.timestamps_s)
    origins, far_points = world_gaze_rays(feed.gaze, poses, session.scene.eye_in_headset)
    tracked = np.isfinite(poses).all(axis=1)  # gaze after the window's last frame has no headset pose
    assert tracked.mean() > 0.95 and np.isnan(origins[~tracked]).all()
    np.testing.assert_allclose(origins[tracked], session.gaze.origins[tracked], atol=1e-9)
    np.testing.assert_allclose(far_points[tracked], session.gaze.far_points[tracked], atol=1e-9)
    assert sum(len(batch) for batch in feed.batches()) == len(session.gaze)
    with pytest.raises(HaraInputError, match="The headset 'Hat' is neither a joint"):
        GazeFeed.from_recording(session, headset="Hat")


def test_a_scene_without_a_tracked_headset_publishes_world_gaze_as_camera_gaze(session: Recording) -> None:
    scene = dataclasses.replace(session.scene, skeleton=dataclasses.replace(session.scene.skeleton, rigid_bodies={}))
    recording = dataclasses.replace(session, scene=scene)
    feed = GazeFeed.from_recording(recording, binocular=False)
    assert feed.headset is None and headset_track(recording) is None
    identity = np.tile([0.0, 0, 0, 0, 0, 0, 1], (len(feed), 1))
    np.testing.assert_allclose(world_gaze_rays(feed.gaze, identity, scene.eye_in_headset)[1],
                               recording.gaze.far_points, atol=1e-9)


# --------------------------------------------------------------------------------------
# Client and stand-in over loopback


def collect(client: PupilClient, duration_s: float) -> list[GazeDatum]:
    out: list[GazeDatum] = []
    deadline = time.monotonic() + duration_s
    while time.monotonic() < deadline:
        out.extend(client.poll())
        time.sleep(0.02)
    return out + client.poll()


def test_the_client_receives_the_sessions_gaze_on_its_clock(session: Recording) -> None:
    events: list[PupilEvent] = []
    feed = GazeFeed.from_recording(session)
    with PupilServer(feed, port=0, pupil_clock_offset_s=PUPIL_OFFSET_S) as server, \
            PupilClient(port=server.port, min_confidence=0.0, on_event=events.append) as client:
        assert client.connected and client.offset is not None
        assert abs(client.offset.offset_s - server.clock_offset_s) < 0.005
        received = collect(client, session.duration_s + 0.3)
        deadline = time.monotonic() + 15.0  # a busy machine plays late; the playback still ends
        while not server.finished and time.monotonic() < deadline:
            received += collect(client, 0.2)
        received += collect(client, 0.3)
        assert server.finished
        stats = client.stats()
    assert [e.kind for e in events][:1] == ["connected"] and "clock offset" in events[0].message
    assert stats.bad_messages == 0 and stats.dropped == 0 and stats.received == len(received)
    pupil_times = np.array([d.timestamp_s for d in received])
    session_times = pupil_times - PUPIL_OFFSET_S
    index = np.searchsorted(session.gaze.times_s, session_times - 1e-9)
    np.testing.assert_allclose(session.gaze.times_s[index], session_times, atol=1e-9)
    # all but the few published before the subscription took effect, in order, none lost
    published = [d.timestamp_s for d in datums_from_pupil_gaze(feed.gaze, pupil_clock_offset_s=PUPIL_OFFSET_S)]
    assert len(published) > 0.9 * len(session.gaze) and server.published == len(published)
    assert len(received) >= len(published) - 40 and pupil_times.tolist() == published[-len(received):]
    host_times = np.array([d.host_time_s for d in received])
    np.testing.assert_allclose(host_times - (server.started_at_s - server.session_start_s), session_times, atol=0.005)
    track = headset_track(session)
    assert track is not None
    poses = headset_poses_at(session, track[1], session_times)
    origins, far_points = world_gaze_rays(pupil_gaze_from_datums(received, times_s=session_times), poses,
                                          session.scene.eye_in_headset)
    np.testing.assert_allclose(origins, session.gaze.origins[index], atol=1e-6)
    np.testing.assert_allclose(far_points, session.gaze.far_points[index], atol=1e-6)
    assert {d.topic for d in received} == {BINOCULAR_TOPIC}


def test_the_confidence_threshold_filters_and_counts(session: Recording) -> None:
    feed = GazeFeed.from_recording(session)
    with PupilServer(feed, port=0, speed=4.0) as server, \
            PupilClient(port=server.port, min_confidence=0.6, queue_size=5) as client:
        assert wait_until(lambda: server.finished, 3.0)
        played_s = client.clock() - server.started_at_s
        time.sleep(0.1)
        kept = client.poll()
        stats = client.stats()
        assert client.resync() is not None
    span_s = feed.gaze.timestamps_s[-1] - feed.gaze.timestamps_s[0]
    assert played_s >= span_s / 4.0 - 0.02  # paced at 4x real time, not faster
    assert all(d.confidence >= 0.6 for d in kept) and len(kept) == 5  # the queue keeps the newest 5
    low = int(np.sum(session.gaze.confidence < 0.6))
    assert low > 0 and 0 < stats.below_confidence <= low
    assert stats.received - stats.below_confidence == stats.dropped + len(kept)
    confident = [d for d in datums_from_pupil_gaze(feed.gaze) if d.confidence >= 0.6]
    # At 4x, Pupil's clock runs at the host's rate: a datum is stamped with the Pupil time it was due at.
    due = [server.session_start_s + (d.timestamp_s - server.session_start_s) / 4.0 + 1234.5 for d in confident[-5:]]
    np.testing.assert_allclose([d.timestamp_s for d in kept], due, rtol=0, atol=1e-9)


class FakeRemote:
    """A Pupil Remote that names a test PUB socket as its SUB port (the junk source)."""

    def __init__(self, context: zmq.Context, pub_port: int) -> None:
        self.rep = context.socket(zmq.REP)
        self.rep.setsockopt(zmq.LINGER, 0)
        self.port = self.rep.bind_to_random_port(f"tcp://{HOST}")
        self.pub_port = pub_port
        self.done = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        deadline = time.monotonic() + 20.0
        while not self.done.is_set() and time.monotonic() < deadline:
            if self.rep.poll(50):
                command = self.rep.recv_string()
                reply = {"SUB_PORT": str(self.pub_port), "t": repr(time.monotonic() + 100.0)}.get(command, "?")
                self.rep.send_string(reply)
        self.rep.close(linger=0)

    def stop(self) -> None:
        self.done.set()
        self.thread.join(5.0)


def test_junk_on_the_gaze_socket_is_counted_and_survived() -> None:
    context = zmq.Context()
    pub = context.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    remote = FakeRemote(context, pub.bind_to_random_port(f"tcp://{HOST}"))
    events: list[PupilEvent] = []
    rng = np.random.default_rng(0)
    junk = [[b"gaze.3d.01."], [b"gaze.3d.01.", b"\xc1"], [b"gaze.3d.\xff\xfe", b"x"], [b"gaze.3d.7.", b"{}"],
            [b"gaze.3d.01.", msgpack.packb([1, 2, 3])], [b"gaze.3d.01.", msgpack.packb({"topic": "gaze.3d.01."})],
            *[[b"gaze.3d.0.", rng.bytes(int(n))] for n in rng.integers(0, 64, 20)]]
    try:
        with PupilClient(port=remote.port, min_confidence=0.0, on_event=events.append) as client:
            assert client.connected and client.offset is not None
            assert abs(client.offset.offset_s + 100.0) < 0.005
            assert wait_until(lambda: (pub.send_multipart(encode_gaze(datum())), client.received > 0)[1], 3.0)
            before = client.received
            for frames in junk:
                pub.send_multipart(frames)
            for k in range(10):
                pub.send_multipart(encode_gaze(datum(EYE0_TOPIC, timestamp_s=2000.0 + k)))
            assert wait_until(lambda: client.received >= before + 10, 3.0)
            assert client.bad_messages == len(junk) and client.alive
            assert wait_until(lambda: reported_bad(events) == len(junk), 2.5)
            received = client.poll()
    finally:
        remote.stop()
        pub.close(linger=0)
        context.term()
    tail = [d for d in received if d.topic == EYE0_TOPIC]
    assert [d.timestamp_s for d in tail] == [2000.0 + k for k in range(10)]
    assert tail[0].host_time_s == pytest.approx(1900.0, abs=0.005)
    warnings = [e for e in events if e.kind == "bad_messages"]
    assert 1 <= len(warnings) <= 2 and "bad Pupil message(s) skipped; the last: " in warnings[0].message
    assert all(later.time_s - earlier.time_s >= 1.0 for earlier, later in zip(warnings[:-1], warnings[1:], strict=True))


def reported_bad(events: list[PupilEvent]) -> int:
    """The bad messages the warnings so far have reported (each says how many since the last one)."""
    return sum(int(e.message.split()[0]) for e in events if e.kind == "bad_messages")


def test_the_client_survives_a_restart_of_pupil_capture(session: Recording) -> None:
    events: list[PupilEvent] = []
    server = PupilServer(GazeFeed.from_recording(session), port=0)
    server.start()
    port = server.port
    try:
        with PupilClient(port=port, min_confidence=0.0, stale_after_s=0.4, retry_interval_s=0.1,
                         request_timeout_s=0.2, on_event=events.append) as client:
            assert wait_until(lambda: client.alive, 2.0)
            server.stop()
            assert wait_until(lambda: not client.alive, 2.0)
            client.poll()
            server.start()
            assert server.port == port
            assert wait_until(lambda: client.alive, 4.0)
            # The restarted Pupil Capture's clock is another; the client measures it again.
            assert wait_until(lambda: client.offset is not None
                              and abs(client.offset.offset_s - server.clock_offset_s) < 0.005, 4.0)
            after = collect(client, 0.3)  # everything since the restart: none of it with the old offset
            assert after and client.reconnects >= 1
    finally:
        server.stop()
    host_times = np.array([d.host_time_s for d in after])
    expected = np.array([d.timestamp_s for d in after]) + server.clock_offset_s
    np.testing.assert_allclose(host_times, expected, atol=0.005)
    kinds = [e.kind for e in events]
    assert kinds[0] == "connected" and "stalled" in kinds and kinds.count("connected") + kinds.count("restarted") >= 2


def test_a_client_without_pupil_capture_does_not_hang() -> None:
    client = PupilClient(port=free_port(), request_timeout_s=0.2, round_trips=3)
    started = time.monotonic()
    client.start()
    assert time.monotonic() - started < 0.2 * 4 + 1.0
    assert not client.connected and not client.alive and client.offset is None
    assert client.poll() == [] and client.resync(timeout_s=0.1) is None
    started = time.monotonic()
    client.stop()
    assert time.monotonic() - started < 1.5


def test_the_stand_in_answers_pupil_remote(session: Recording) -> None:
    context = zmq.Context()
    with PupilServer(GazeFeed.from_recording(session), port=0, speed=0) as server:
        req = context.socket(zmq.REQ)
        req.setsockopt(zmq.LINGER, 0)
        req.setsockopt(zmq.RCVTIMEO, 2000)
        req.connect(f"tcp://{HOST}:{server.port}")

        def ask(*frames: str) -> str:
            req.send_multipart([f.encode() for f in frames])
            return req.recv_string()

        try:
            assert int(ask("SUB_PORT")) == server.sub_port and int(ask("PUB_PORT")) == server.pub_port
            assert "hara" in ask("v")
            assert [ask(c) for c in ("R", "R my_session", "r", "C", "c")] == ["OK"] * 5
            assert ask("hello") == "Unknown command."
            assert ask("notify.recording.should_start", "payload") == "Message forwarded."
            assert wait_until(lambda: server.finished, 3.0)  # Remote answers while the samples go out
            assert ask("T 10.0") == "Timesync successful."
            assert float(ask("t")) == pytest.approx(10.0, abs=1e-9)  # speed 0: the clock stands between samples
            assert ask("T soon") == "'soon' cannot be converted to float."
            assert server.published + server.skipped == len(session.gaze)
        finally:
            req.close(linger=0)
    context.term()


def test_the_stand_in_refuses_bad_settings_and_a_busy_port(session: Recording) -> None:
    feed = GazeFeed.from_recording(session)
    with pytest.raises(HaraInputError, match="port must lie in 0..65535"):
        PupilServer(feed, port=70000)
    with pytest.raises(HaraInputError, match="speed must be 0"):
        PupilServer(feed, speed=-1.0)
    with PupilServer(feed, port=0) as first:
        with pytest.raises(HaraInputError, match=f"cannot bind tcp://127.0.0.1:{first.port}"):
            PupilServer(feed, port=first.port).start()
        with pytest.raises(HaraInputError, match="already running"):
            first.start()


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"port": 0}, "port must lie in 1..65535"),
    ({"min_confidence": 1.5}, "confidence threshold must lie in 0..1"),
    ({"topics": "gaze.3d."}, "topics must be a non-empty list"),
    ({"queue_size": 0}, "queue size and the round trips must be at least 1"),
    ({"stale_after_s": 0.0}, "timeouts and intervals must be positive"),
    ({"gather_s": -0.1}, r"gather_s must lie in 0 s up to stale_after_s \(1 s\). Got -0.1"),
])
def test_the_client_refuses_bad_settings(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(HaraInputError, match=match):
        PupilClient(**kwargs)  # type: ignore[arg-type]


def test_a_failing_event_callback_does_not_stop_the_stream(session: Recording) -> None:
    def explode(event: PupilEvent) -> None:
        raise RuntimeError(f"callback broke on {event.kind}")

    with PupilServer(GazeFeed.from_recording(session), port=0) as server, \
            PupilClient(port=server.port, min_confidence=0.0, on_event=explode) as client:
        assert wait_until(lambda: client.received > 10, 2.0)
        assert isinstance(client.last_error, RuntimeError) and "connected" in str(client.last_error)
        assert client.alive


class BrokenSource:
    def batches(self) -> Iterator[PupilGaze]:
        raise OSError("the session file went away")
        yield  # a generator


def test_a_failing_gaze_source_ends_the_run_and_is_kept() -> None:
    server = PupilServer(BrokenSource(), port=0)
    try:
        server.start()
        assert wait_until(lambda: not server.running, 2.0)
        assert isinstance(server.last_error, OSError) and "went away" in str(server.last_error)
    finally:
        server.stop()
