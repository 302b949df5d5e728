"""LSL (hara.capture.lsl): channel layouts, and outlets to sources through liblsl on this machine only.

liblsl reads its configuration once per process, at its first use. This module names
tests/capture/lsl_api.cfg in LSLAPICFG before pylsl is imported (queries to 127.0.0.1 only, no
multicast or broadcast groups, IPv6 off, a session of its own: see the file), is skipped when pylsl
was imported before it under another configuration, and the ``lsl`` fixture checks that liblsl
loaded that file before any stream exists. Stream names are unique per run; every wait is bounded.
"""

from __future__ import annotations

import configparser
import dataclasses
import importlib
import os
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hara.capture.lsl import (
    GAZE_CHANNELS,
    HEADSET_NAME,
    POSE_TYPES,
    PUPIL_RELAY_CHANNELS,
    GazeOutlet,
    LslGazeSource,
    LslMocapSource,
    MocapOutlet,
    lsl_clock,
    mocap_channel_labels,
    mocap_channel_map,
    mocap_poses,
    pupil_gaze_from_relay,
    pupil_relay_samples,
)
from hara.capture.pupil.world import camera_gaze_from_world
from hara.capture.recorder import GazeSamples, HeadsetTrack, MocapFrames, Recorder
from hara.errors import HaraInputError
from hara.recording_file import RecordingWriter, read_recording
from hara.scene import default_scene
from hara_testing import make_recording

CONFIG = Path(__file__).with_name("lsl_api.cfg")
if "pylsl" in sys.modules and os.environ.get("LSLAPICFG") != str(CONFIG):
    pytest.skip("pylsl was imported before this module under another liblsl configuration; these tests run only "
                "under the machine-only tests/capture/lsl_api.cfg", allow_module_level=True)
os.environ["LSLAPICFG"] = str(CONFIG)  # before pylsl is imported, so that liblsl's first use reads it
try:
    pylsl = importlib.import_module("pylsl")
except (ImportError, RuntimeError, OSError) as error:
    pytest.skip(f"pylsl cannot load liblsl: {error}", allow_module_level=True)

RUN = uuid.uuid4().hex[:8]
EYE_IN_HEADSET = (0.01, 0.07, 0.03, 0.5, -0.5, 0.5, 0.5)
WAIT_S = 5.0


def stream_name(what: str) -> str:
    return f"hara-test-{what}-{RUN}-{uuid.uuid4().hex[:6]}"


def first_use_log() -> str:
    """What liblsl writes to stderr when its configuration is loaded (empty if it was loaded before)."""
    with tempfile.TemporaryFile() as log:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(log.fileno(), 2)
        try:
            pylsl.protocol_version()  # reads the configuration; sends nothing
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        log.seek(0)
        return log.read().decode(errors="replace")


@pytest.fixture(scope="module")
def lsl() -> Any:
    """pylsl, once liblsl is known to run under tests/capture/lsl_api.cfg."""
    log = first_use_log()
    if "api_config" in log:  # this process's first use of liblsl
        assert f"Configuration loaded from {CONFIG}" in log, log
    elif os.environ.get("LSLAPICFG") != str(CONFIG):
        pytest.skip("liblsl was used in this process under another configuration")
    return pylsl


class ShiftedClock:
    """A recorder clock ``shift_s`` ahead of the monotonic clock."""

    def __init__(self, shift_s: float) -> None:
        self.shift_s = shift_s

    def __call__(self) -> float:
        return time.monotonic() + self.shift_s


def collect(poll: Callable[[], Any], count: int, timeout_s: float = WAIT_S) -> list[Any]:
    """Batches from ``poll`` until they hold ``count`` items, at most ``timeout_s``."""
    batches, total = [], 0
    deadline = time.monotonic() + timeout_s
    while total < count and time.monotonic() < deadline:
        batch = poll()
        batches.append(batch)
        total += len(batch)
        time.sleep(0.01)
    return batches


def joined_frames(batches: list[MocapFrames]) -> MocapFrames:
    fields = {f.name: [getattr(b, f.name) for b in batches] for f in dataclasses.fields(MocapFrames)}
    return MocapFrames(**{key: None if any(v is None for v in values) else np.concatenate(values)
                          for key, values in fields.items()})


def joined_gaze(batches: list[GazeSamples]) -> GazeSamples:
    fields = {f.name: [getattr(b, f.name) for b in batches] for f in dataclasses.fields(GazeSamples)}
    return GazeSamples(**{key: None if any(v is None for v in values) else np.concatenate(values)
                          for key, values in fields.items()})


def as_float32(poses: np.ndarray) -> np.ndarray:
    return poses.astype(np.float32).astype(np.float64)


def raw_outlet(lsl: Any, name: str, labels: tuple[str, ...], *, kind: str = "Gaze", text: bool = False) -> Any:
    """An outlet with the given channel labels, as another LSL app would make it."""
    info = lsl.StreamInfo(name, kind, len(labels), 0.0, lsl.cf_string if text else lsl.cf_double64, name)
    channels = info.desc().append_child("channels")
    for label in labels:
        channels.append_child("channel").append_child_value("label", label)
    return lsl.StreamOutlet(info)


# ---------------------------------------------------------------------------------------------
# The configuration


def test_the_configuration_keeps_lsl_on_this_machine(tmp_path: Path) -> None:
    config = configparser.ConfigParser(comment_prefixes=(";",))
    config.optionxform = str  # type: ignore[assignment, method-assign]
    config.read(CONFIG)
    assert config["ports"]["IPv6"] == "disable"
    assert config["multicast"]["ResolveScope"] == "machine"
    assert config["multicast"]["MachineAddresses"] == "{127.0.0.1}"
    assert config["multicast"]["ListenAddress"] == "127.0.0.1"
    assert config["lab"]["KnownPeers"] == "{127.0.0.1}"
    # liblsl parses it (a file it cannot parse leaves its site-wide defaults in force)
    child = subprocess.run([sys.executable, "-c", "import pylsl; pylsl.protocol_version()"], cwd=tmp_path,
                           env={**os.environ, "LSLAPICFG": str(CONFIG)}, capture_output=True, text=True, timeout=60)
    assert child.returncode == 0 and f"Configuration loaded from {CONFIG}" in child.stderr, child.stderr


# ---------------------------------------------------------------------------------------------
# Channel layouts (no streams)


def test_channel_labels_give_seven_per_object_joint_and_headset() -> None:
    scene = default_scene()
    labels = mocap_channel_labels(scene)
    assert labels[:7] == tuple(f"{scene.object_names[0]}_{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw"))
    assert len(labels) == 7 * (len(scene.objects) + len(scene.skeleton.joints) + 1)
    assert labels[-7] == f"{HEADSET_NAME}_x" and labels[-8] == f"{scene.skeleton.joints[-1]}_qw"
    plain = dataclasses.replace(scene, headset_id=None)
    assert len(mocap_channel_labels(plain)) == len(labels) - 7


def test_channels_map_by_xdf_metadata_before_labels_with_units() -> None:
    scene = dataclasses.replace(default_scene(), headset_id=None)
    cup = scene.index("cup")
    labels = [f"channel{i}" for i in range(14)] + ["bowl_X", "bowl_Y", "bowl_Z", "bowl_QX", "bowl_QY", "bowl_QZ",
                                                   "bowl_QW", "box_x"]
    objects = ["cup"] * 7 + ["Skeleton_Head"] * 7
    units = ["mm"] * 3 + [""] * 4 + ["meters"] * 3 + ["normalized"] * 4 + ["centimetres"] * 3
    channels = mocap_channel_map(scene, labels, objects=objects, types=list(POSE_TYPES) * 2, units=units)
    pose = np.array([100.0, 200.0, 300.0, 0.0, 0.0, 0.6, 0.8])
    samples = np.concatenate([pose, pose, pose, [1.0]]).reshape(1, -1)
    objects_out, joints_out, headset = mocap_poses(samples, channels)
    assert headset is None
    np.testing.assert_allclose(objects_out[0, cup], [0.1, 0.2, 0.3, 0.0, 0.0, 0.6, 0.8])  # mm, types A-D reordered
    np.testing.assert_allclose(objects_out[0, scene.index("bowl")], [1.0, 2.0, 3.0, 0.0, 0.0, 0.6, 0.8])  # cm
    np.testing.assert_array_equal(joints_out[0, scene.skeleton.index("Head")], pose)  # the skeleton's prefix
    assert "box" in channels.missing  # one channel of seven is no pose
    assert set(channels.missing) == set(scene.object_names + scene.skeleton.joints) - {"cup", "bowl", "Head"}
    assert np.isnan(objects_out[0, scene.index("box")]).all()


def test_untracked_poses_are_nan() -> None:
    scene = dataclasses.replace(default_scene(), headset_id=None)
    channels = mocap_channel_map(scene, mocap_channel_labels(scene))
    samples = np.tile(np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]), (3, len(channels.scale) // 7))
    samples[1, 2] = np.nan  # object 0 untracked
    samples[2, 10:14] = 0.0  # object 1: a zero quaternion
    objects, joints, _ = mocap_poses(samples, channels)
    assert np.isnan(objects[1, 0]).all() and np.isnan(objects[2, 1]).all()
    assert np.isfinite(objects[0]).all() and np.isfinite(joints).all()
    assert np.isfinite(objects[1, 1:]).all() and np.isfinite(objects[2, [0, *range(2, len(scene.objects))]]).all()


def test_channel_maps_refuse_unknown_units_and_twice_carried_components() -> None:
    scene = default_scene()
    with pytest.raises(HaraInputError, match=r"The LSL channel 'cup_x' is a position in 'inches'"):
        mocap_channel_map(scene, ["cup_x"], units=["inches"])
    with pytest.raises(HaraInputError, match=r"The LSL channels 'cup_x' and 'a' both carry 'x' of 'cup'"):
        mocap_channel_map(scene, ["cup_x", "a"], objects=["", "cup"], types=["", "PositionX"])
    twice = scene.replace_objects((dataclasses.replace(scene.objects[0], name="Head"), *scene.objects[1:]))
    with pytest.raises(HaraInputError, match=r"must have distinct names to be streamed over LSL. Got \['Head'\]"):
        mocap_channel_labels(twice)


def test_pupil_relay_samples_read_back_as_the_same_gaze() -> None:
    recording = make_recording(60)
    gaze = recording.gaze
    headset = np.tile(EYE_IN_HEADSET, (len(gaze), 1))
    camera = camera_gaze_from_world(gaze.times_s, gaze.origins, gaze.far_points, gaze.confidence, headset,
                                    EYE_IN_HEADSET, binocular=False)
    samples = pupil_relay_samples(camera)
    assert samples.shape == (len(gaze), len(PUPIL_RELAY_CHANNELS))
    back = pupil_gaze_from_relay(samples[:, ::-1], gaze.times_s, PUPIL_RELAY_CHANNELS[::-1])  # by label
    for field in ("timestamps_s", "confidence", "gaze_points_mm", "eye_centers_mm", "gaze_normals", "norm_pos"):
        np.testing.assert_array_equal(getattr(back, field), getattr(camera, field))
    with pytest.raises(HaraInputError, match=r"Pupil's LSL relay needs the channels gaze_normal1_x"):
        pupil_gaze_from_relay(samples[:, :15], gaze.times_s, PUPIL_RELAY_CHANNELS[:15])


# ---------------------------------------------------------------------------------------------
# Outlets to sources over liblsl


def test_mocap_frames_reach_a_source_mapped_by_name_on_the_recorders_clock(lsl: Any) -> None:
    recording = make_recording(240)
    scene = recording.scene
    objects, joints = recording.object_poses.copy(), recording.joint_poses.copy()
    objects[10:20, 2] = np.nan  # untracked
    objects[30, 4, 3:] = 0.0  # a zero quaternion is untracked too
    joints[50:60, 4] = np.nan
    headset = np.tile([0.1, 0.2, 1.6, 0.0, 0.0, 0.0, 1.0], (240, 1))
    kept = np.r_[0:100, 110:240]  # ten frames lost on the way
    ghost = dataclasses.replace(scene.objects[0], name="ghost", body_id=999)
    source_scene = scene.replace_objects((ghost, *reversed(scene.objects)))
    clock = ShiftedClock(1000.0)
    name = stream_name("mocap")
    with (MocapOutlet(scene, name) as outlet,
          LslMocapSource(name, source_scene, clock=clock, timeout_s=WAIT_S) as source):
        assert source.channels.missing == ("ghost",)
        assert outlet.wait_for_consumers(WAIT_S)
        stamps = lsl.local_clock() + recording.times_s[kept]
        outlet.push(stamps[:150], objects[kept[:150]], joints[kept[:150]], headset_poses=headset[kept[:150]])
        outlet.push(stamps[150:], objects[kept[150:]], joints[kept[150:]])  # the headset untracked
        frames = joined_frames(collect(source.poll, kept.size))
        offset = clock() - lsl.local_clock()
        assert source.alive
        clock.shift_s += 2 * 1.0
        assert not source.alive  # nothing for more than a second
        counters = source.counters()
    assert len(frames) == kept.size
    np.testing.assert_allclose(frames.device_times_s, stamps, rtol=0, atol=1e-9)
    np.testing.assert_allclose(frames.host_times_s, stamps + offset, rtol=0, atol=2e-3)
    assert np.all(np.diff(frames.host_times_s) > 0)
    np.testing.assert_array_equal(frames.frame_numbers, kept)
    assert counters == {"received": kept.size, "dropped": 10, "bad": 0}
    expected = as_float32(objects[kept][:, ::-1])
    expected[(expected[..., 3:] == 0).all(axis=-1)] = np.nan
    np.testing.assert_array_equal(frames.object_poses[:, 0], np.full((kept.size, 7), np.nan))  # the ghost
    np.testing.assert_array_equal(frames.object_poses[:, 1:], expected)
    assert np.isnan(frames.object_poses[kept == 30]).all(axis=-1).sum() == 2  # the ghost and the zero quaternion
    np.testing.assert_array_equal(frames.joint_poses, as_float32(joints[kept]))
    assert frames.headset_poses is not None
    np.testing.assert_array_equal(frames.headset_poses[:150], as_float32(headset[kept[:150]]))
    assert np.isnan(frames.headset_poses[150:]).all()


def test_world_gaze_reaches_a_source_unchanged(lsl: Any) -> None:
    gaze = make_recording(120).gaze
    clock = ShiftedClock(-50.0)
    name = stream_name("gaze")
    with GazeOutlet(name) as outlet, LslGazeSource(name, clock=clock, timeout_s=WAIT_S) as source:
        assert source.frame == "world" and source.channel_labels == GAZE_CHANNELS
        assert outlet.wait_for_consumers(WAIT_S)
        stamps = lsl.local_clock() + gaze.times_s
        for part in np.array_split(np.arange(len(gaze)), 3):
            outlet.push(stamps[part], gaze.origins[part], gaze.far_points[part], gaze.confidence[part])
        outlet.push(stamps[-1] + 0.001, gaze.origins[0], gaze.far_points[0], 0.5)  # one sample
        samples = joined_gaze(collect(lambda: source.poll(HeadsetTrack()), len(gaze) + 1))
        offset = clock() - lsl.local_clock()
        assert source.counters() == {"received": len(gaze) + 1, "dropped": 0, "bad": 0, "unplaced": 0}
    np.testing.assert_array_equal(samples.origins[:-1], gaze.origins)
    np.testing.assert_array_equal(samples.far_points[:-1], gaze.far_points)
    np.testing.assert_array_equal(samples.confidence, [*gaze.confidence, 0.5])
    np.testing.assert_allclose(samples.host_times_s[:-1], stamps + offset, rtol=0, atol=2e-3)
    assert np.all(np.diff(samples.host_times_s) >= 0)


def test_pupil_relay_gaze_waits_for_the_headset_and_reaches_the_world(lsl: Any) -> None:
    scene = dataclasses.replace(default_scene(), eye_in_headset=EYE_IN_HEADSET)
    rng = np.random.default_rng(4)
    count = 100
    times = np.arange(count) / 200.0
    origins = rng.uniform(-1, 1, (count, 3)) + [0.0, 0.0, 1.5]
    directions = rng.normal(size=(count, 3))
    far_points = origins + 10.0 * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    confidence = rng.uniform(0.5, 1.0, count)
    head = np.array([0.3, -0.2, 1.6, 0.0, 0.0, np.sin(0.4), np.cos(0.4)])  # the headset holds still
    camera = camera_gaze_from_world(times, origins, far_points, confidence, np.tile(head, (count, 1)), EYE_IN_HEADSET)
    clock = ShiftedClock(200.0)
    track = HeadsetTrack(keep_s=60.0, max_gap_s=5.0)
    name = stream_name("pupil")
    outlet = raw_outlet(lsl, name, PUPIL_RELAY_CHANNELS)
    with LslGazeSource(name, clock=clock, timeout_s=WAIT_S, scene=scene, wait_s=30.0) as source:
        assert source.frame == "pupil-camera"
        assert outlet.wait_for_consumers(WAIT_S)
        stamps = lsl.local_clock() + times
        host = stamps + clock() - lsl.local_clock()
        track.add(np.array([host[0] - 1.0, host[49] + 0.0025]), np.tile(head, (2, 1)))  # poses up to sample 49
        outlet.push_chunk(pupil_relay_samples(camera), timestamp=stamps.tolist())
        first = joined_gaze(collect(lambda: source.poll(track), 60, timeout_s=1.0))  # no more than 50 come
        track.add(np.array([host[-1] + 1.0]), head.reshape(1, 7))
        rest = joined_gaze(collect(lambda: source.poll(track), count - len(first)))
        assert source.counters()["unplaced"] == 0
    del outlet
    assert len(first) == 50 and len(rest) == 50
    samples = joined_gaze([first, rest])
    np.testing.assert_allclose(samples.origins, origins, rtol=0, atol=1e-9)
    np.testing.assert_allclose(samples.far_points, far_points, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(samples.confidence, confidence)
    np.testing.assert_allclose(samples.host_times_s, host, rtol=0, atol=2e-3)


def test_the_recorder_writes_what_the_lsl_streams_carry(lsl: Any, tmp_path: Path) -> None:
    recording = make_recording(120)
    gaze = recording.gaze
    mocap_name, gaze_name = stream_name("record-mocap"), stream_name("record-gaze")
    with (MocapOutlet(recording.scene, mocap_name) as mocap_outlet, GazeOutlet(gaze_name) as gaze_outlet,
          LslMocapSource(mocap_name, recording.scene, timeout_s=WAIT_S) as mocap,
          LslGazeSource(gaze_name, timeout_s=WAIT_S) as gaze_source):
        assert mocap_outlet.wait_for_consumers(WAIT_S) and gaze_outlet.wait_for_consumers(WAIT_S)
        writer = RecordingWriter(tmp_path / "lsl.h5", recording.scene, source="lsl")
        recorder = Recorder(writer, mocap, gaze_source)
        start = lsl.local_clock()
        mocap_outlet.push(start + recording.times_s, recording.object_poses, recording.joint_poses)
        gaze_outlet.push(start + gaze.times_s, gaze.origins, gaze.far_points, gaze.confidence)
        status = recorder.run(duration_s=1.5)
        writer.close()
    seen = read_recording(tmp_path / "lsl.h5")
    assert status.frames == len(seen) == len(recording) and len(seen.gaze) == len(gaze)
    np.testing.assert_array_equal(seen.object_poses, as_float32(recording.object_poses))
    np.testing.assert_allclose(np.diff(seen.times_s), np.diff(recording.times_s), rtol=0, atol=1e-3)
    np.testing.assert_allclose(seen.gaze.times_s - seen.times_s[0], gaze.times_s, rtol=0, atol=2e-3)
    np.testing.assert_array_equal(seen.gaze.far_points, as_float32(gaze.far_points))  # the file keeps float32


@pytest.mark.parametrize(("kind", "what"), [("mocap", "motion capture"), ("gaze", "gaze")])
def test_a_stream_that_does_not_exist_is_reported_within_the_timeout(lsl: Any, kind: str, what: str) -> None:
    name = stream_name("missing")
    started = time.monotonic()
    with pytest.raises(HaraInputError, match=rf"No LSL stream named '{name}' \({what}\) answered within 0.5 s"):
        if kind == "mocap":
            LslMocapSource(name, default_scene(), timeout_s=0.5)
        else:
            LslGazeSource(name, timeout_s=0.5)
    assert time.monotonic() - started < 0.5 + 1.0


def test_sources_refuse_streams_they_cannot_read(lsl: Any) -> None:
    scene = default_scene()
    gaze_name, mocap_name, relay_name, text_name = (stream_name(k) for k in ("gaze", "mocap", "relay", "text"))
    outlets = [GazeOutlet(gaze_name), MocapOutlet(scene, mocap_name), raw_outlet(lsl, relay_name, PUPIL_RELAY_CHANNELS),
               raw_outlet(lsl, text_name, ("a",), kind="Markers", text=True)]
    with pytest.raises(HaraInputError, match=rf"The LSL stream '{gaze_name}' carries none of the objects and joints "
                                             r"of scene 'thesis' \(its channels: origin_x, "):
        LslMocapSource(gaze_name, scene, timeout_s=WAIT_S)
    with pytest.raises(HaraInputError, match=rf"The LSL stream '{mocap_name}' carries neither hara's world-frame "
                                             r"gaze .* its channels: table_x, table_y, .*, \.\.\."):
        LslGazeSource(mocap_name, timeout_s=WAIT_S)
    with pytest.raises(HaraInputError, match=rf"'{relay_name}' carries Pupil's camera-frame gaze .* needs the scene"):
        LslGazeSource(relay_name, timeout_s=WAIT_S)
    with pytest.raises(HaraInputError, match=rf"The LSL stream '{text_name}' carries text"):
        LslGazeSource(text_name, timeout_s=WAIT_S)
    del outlets  # withdraws the streams


@pytest.fixture
def mocap_outlet(lsl: Any) -> Iterator[MocapOutlet]:
    with MocapOutlet(default_scene(), stream_name("refusals")) as outlet:
        yield outlet


def test_outlets_refuse_frames_that_do_not_fit(mocap_outlet: MocapOutlet) -> None:
    scene = default_scene()
    objects, joints = np.zeros((2, len(scene.objects), 7)), np.zeros((2, len(scene.skeleton.joints), 7))
    with pytest.raises(HaraInputError, match=r"The object poses must have shape \(2, 9, 7\). Got \(2, 8, 7\)"):
        mocap_outlet.push([0.0, 0.1], objects[:, 1:], joints)
    with pytest.raises(HaraInputError, match=r"The joint poses must have shape \(13, 7\). Got \(2, 13, 7\)"):
        mocap_outlet.push(0.0, objects[0], joints)
    with pytest.raises(HaraInputError, match=r"The headset poses must have shape \(2, 7\). Got \(7,\)"):
        mocap_outlet.push([0.0, 0.1], objects, joints, headset_poses=np.zeros(7))
    with pytest.raises(HaraInputError, match=r"LSL timestamps must be finite seconds, one per sample"):
        mocap_outlet.push([0.0, np.nan], objects, joints)
    mocap_outlet.close()
    with pytest.raises(HaraInputError, match=r"The LSL outlet 'hara-test-refusals-.*' is closed"):
        mocap_outlet.push([0.0, 0.1], objects, joints)
    with pytest.raises(HaraInputError, match=r"An LSL stream needs a name. Got '' instead"):
        GazeOutlet("")
    with GazeOutlet(stream_name("refusals-gaze")) as gaze_outlet:
        with pytest.raises(HaraInputError, match=r"The gaze far points must have shape \(2, 3\). Got \(2, 2\)"):
            gaze_outlet.push([0.0, 0.1], np.zeros((2, 3)), np.zeros((2, 2)), [1.0, 1.0])
        with pytest.raises(HaraInputError, match=r"The confidence must have shape \(2,\). Got \(3,\)"):
            gaze_outlet.push([0.0, 0.1], np.zeros((2, 3)), np.zeros((2, 3)), [1.0, 1.0, 1.0])


def test_without_pylsl_the_error_says_how_to_get_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pylsl", None)  # import pylsl now raises ImportError
    with pytest.raises(HaraInputError, match=r"LSL needs the pylsl package and its liblsl library \(pip install"):
        lsl_clock()
