"""`hara import xdf`: LabRecorder files of hara's own LSL streams, of OptiTrack's and Pupil's, and refusals.

The XDF files are written here (xdf_files.write_xdf) and read by pyxdf itself.
"""

from __future__ import annotations

import gzip
import importlib
import os
import re
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from xdf_files import Stream, write_xdf

from hara.capture.lsl import GAZE_CHANNELS, POSE_COMPONENTS, POSE_TYPES, PUPIL_RELAY_CHANNELS, mocap_channel_labels
from hara.cli import main
from hara.errors import HaraInputError
from hara.importers.bodies import mapping_from_dict
from hara.importers.xdf import import_xdf, read_xdf_streams
from hara.recording_file import read_recording
from hara.scene import parse_scene

SCENE_DATA = {
    "objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]}, 4: {"name": "bowl", "size": [0.2, 0.2, 0.07]}},
    "skeleton": {"rigid_bodies": {"Head": 10, "RHand": 11}},
    "gaze": {"headset": 10, "eye_in_headset": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]},
}
SCENE = parse_scene(SCENE_DATA, source="lab.yaml")
RATE = 120.0


def _hara_channels(scene):
    """The channel metadata of hara's MocapOutlet (capture/lsl/streams.py) for ``scene``."""
    labels = mocap_channel_labels(scene)
    return [{"label": label, "object": label.rsplit("_", 1)[0], "type": POSE_TYPES[i % 7],
             "unit": "meters" if i % 7 < 3 else "normalized"} for i, label in enumerate(labels)]


def _poses(rng, frames, bodies):
    poses = np.empty((frames, bodies, 7))
    poses[..., :3] = rng.uniform(-2, 2, (frames, bodies, 3))
    poses[..., 3:] = Rotation.random(frames * bodies, random_state=rng).as_quat().reshape(frames, bodies, 4)
    return poses.astype(np.float32)


def _world_gaze_stream(rng, count, start, *, offset_s=0.0):
    times = np.sort(start + rng.uniform(0, 1.9, count))
    samples = np.concatenate([rng.uniform(-1, 1, (count, 6)), rng.uniform(0, 1, (count, 1))], axis=1)
    channels = [{"label": label, "type": "Confidence" if label == "confidence" else "PositionX"}
                for label in GAZE_CHANNELS]
    offsets = [(start + k, offset_s) for k in range(3)] if offset_s else []
    return Stream("hara-gaze", "Gaze", channels, samples, times, channel_format="double64", clock_offsets=offsets)


def _hara_file(tmp_path, *, frames=240, start=5000.0, gaze_offset_s=0.25, extra=()):
    """An XDF as LabRecorder writes it from `hara serve ... --lsl`: hara-mocap (float32) and hara-gaze."""
    rng = np.random.default_rng(3)
    bodies = len(SCENE.objects) + len(SCENE.skeleton.joints) + 1
    poses = _poses(rng, frames, bodies)
    poses[10:20, 0] = np.nan  # the cup untracked for 10 frames
    poses[30, 1, 3:] = 0.0  # a zero quaternion: untracked
    times = start + np.arange(frames) / RATE
    mocap = Stream("hara-mocap", "MoCap", _hara_channels(SCENE), poses.reshape(frames, -1), times, rate_hz=RATE,
                   clock_offsets=[(start, 0.0), (start + 1, 0.0)])
    gaze = _world_gaze_stream(rng, 300, start, offset_s=gaze_offset_s)
    path = write_xdf(tmp_path / "hara.xdf", [mocap, gaze, *extra])
    return path, poses, times, gaze


def test_a_file_of_haras_own_streams_imports_back_exactly(tmp_path):
    path, poses, times, gaze = _hara_file(tmp_path)
    result = import_xdf(path, scene=SCENE)
    rec, report = result.recording, result.report
    assert len(rec) == 240 and rec.source == "import" and "import.xdf" in rec.metadata
    np.testing.assert_array_equal(rec.times_s, times - times[0])
    expected = poses.astype(np.float64)
    expected[10:20, 0] = np.nan
    expected[30, 1] = np.nan
    np.testing.assert_array_equal(rec.object_poses, expected[:, :2])
    np.testing.assert_array_equal(rec.joint_poses, expected[:, 2:15])
    # pyxdf's clock sync added the gaze stream's 0.25 s offset; t = 0 is the first frame
    np.testing.assert_allclose(rec.gaze.times_s, gaze.times_s + 0.25 - times[0], atol=1e-9)
    np.testing.assert_array_equal(rec.gaze.origins, gaze.samples[:, 0:3])
    np.testing.assert_array_equal(rec.gaze.far_points, gaze.samples[:, 3:6])
    np.testing.assert_array_equal(rec.gaze.confidence, gaze.samples[:, 6])
    assert report.frames == 240 and report.frame_rate_hz == RATE
    assert ("cup", "object cup (by name)") in report.mapped and ("Head", "joint Head (by name)") in report.mapped
    assert any("headset" in item and "places the gaze" in item for item in report.dropped)
    assert "pyxdf's clock synchronization" in report.assumption("clock").value


def test_a_signalling_nan_in_a_float32_stream_is_a_missing_value_without_a_warning(tmp_path):
    rng = np.random.default_rng(3)
    bodies = len(SCENE.objects) + len(SCENE.skeleton.joints) + 1
    poses = _poses(rng, 20, bodies)
    poses.view(np.uint32)[5, 0, 0] = 0x7F800001  # a signalling NaN: what damaged bytes can make
    times = 100.0 + np.arange(20) / RATE
    mocap = Stream("hara-mocap", "MoCap", _hara_channels(SCENE), poses.reshape(20, -1), times, rate_hz=RATE)
    path = write_xdf(tmp_path / "snan.xdf", [mocap])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # casting it to float64 raised "invalid value encountered in cast"
        recording = import_xdf(path, scene=SCENE, gaze="none").recording
    assert np.isnan(recording.object_poses[5, 0]).all() and np.isfinite(recording.object_poses[4, 0]).all()


def test_the_cli_writes_the_session_float32_exact(tmp_path, capsys):
    markers = Stream("Markers", "Markers", [{"label": "m"}], np.array([["start"], ["pour"], ["end"]]),
                     5000.0 + np.arange(3), channel_format="string")
    path, poses, times, _ = _hara_file(tmp_path, extra=[markers])
    (tmp_path / "lab.yaml").write_text(SCENE.to_yaml())
    status = main(["import", "xdf", str(path), "--scene", str(tmp_path / "lab.yaml"), "--out", str(tmp_path / "s.h5")])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "xdf: " in out and "240 frames at 120 Hz" in out and "stream 'Markers' (Markers) (not imported)" in out
    assert "assumed  clock: pyxdf's clock synchronization" in out and "wrote" in out
    rec = read_recording(tmp_path / "s.h5")
    np.testing.assert_array_equal(rec.object_poses[:9, 1], poses[:9, 1].astype(np.float64))
    np.testing.assert_array_equal(rec.joint_poses[:, SCENE.skeleton.joints.index("RHand")],
                                  poses[:, 2 + SCENE.skeleton.joints.index("RHand")].astype(np.float64))
    assert len(rec.gaze) == 300


def _optitrack_channels(bodies):
    """The OptiTrack LSL app's layout: 7 channels per rigid body, names in the labels, millimetres."""
    return [{"label": f"{body}_{component.upper()}", "unit": "millimeters" if k < 3 else ""}
            for body in bodies for k, component in enumerate(POSE_COMPONENTS)]


def test_optitrack_and_pupil_relay_streams_map_by_labels_and_gaze_goes_through_the_headset(tmp_path):
    frames, start = 120, 77.0
    times = start + np.arange(frames) / RATE
    head_mm = np.array([1000.0, 2000.0, 1500.0])
    poses = np.zeros((frames, 3, 7))
    poses[:, 0, :3] = [100.0, 200.0, 800.0]
    poses[:, 1, :3] = np.linspace(0, 120, frames)[:, None] + [300.0, 0.0, 750.0]
    poses[:, 2, :3] = head_mm
    poses[..., 6] = 1.0
    mocap = Stream("OptiTrack", "MoCap", _optitrack_channels(["Cup", "HandRight", "Headset"]),
                   poses.reshape(frames, -1), times, rate_hz=RATE)
    count = 50
    relay = np.full((count, len(PUPIL_RELAY_CHANNELS)), np.nan)
    column = {label: i for i, label in enumerate(PUPIL_RELAY_CHANNELS)}
    relay[:, column["confidence"]] = 0.9
    for name, value in (("gaze_point_3d", (0, 0, 500)), ("eye_center0_3d", (-30, 0, 0)),
                        ("eye_center1_3d", (30, 0, 0)), ("gaze_normal0", (0, 0, 1)), ("gaze_normal1", (0, 0, 1))):
        for axis, v in zip("xyz", value, strict=True):
            relay[:, column[f"{name}_{axis}"]] = v
    gaze_times = start + 0.1 + np.arange(count) / 60.0
    pupil = Stream("pupil_capture", "Gaze", [{"label": label} for label in PUPIL_RELAY_CHANNELS], relay, gaze_times,
                   channel_format="double64")
    path = write_xdf(tmp_path / "lab.xdf", [pupil, mocap])
    mapping = mapping_from_dict({"HandRight": "RHand", "Headset": "Head"})
    result = import_xdf(path, scene=SCENE, mapping=mapping)
    rec = result.recording
    np.testing.assert_allclose(rec.object_poses[:, 0, :3], np.tile([0.1, 0.2, 0.8], (frames, 1)))
    assert np.isnan(rec.object_poses[:, 1]).all()  # the bowl: nothing tracks it
    np.testing.assert_allclose(rec.joint_poses[:, SCENE.skeleton.joints.index("RHand"), :3], poses[:, 1, :3] / 1000)
    np.testing.assert_allclose(rec.gaze.times_s, gaze_times - start, atol=1e-12)
    np.testing.assert_allclose(rec.gaze.origins, np.tile(head_mm / 1000, (count, 1)), atol=1e-9)
    np.testing.assert_allclose(rec.gaze.far_points, np.tile(head_mm / 1000 + [0, 0, 10], (count, 1)), atol=1e-9)
    assert "joint Head" in result.report.assumption("headset").value
    assert "untracked (NaN): object bowl" in result.report.format()


def test_streams_are_read_by_pyxdf_with_their_metadata(tmp_path):
    path, _, _, _ = _hara_file(tmp_path)
    (mocap, gaze), warnings = read_xdf_streams(path)
    assert warnings == ()
    assert (mocap.name, mocap.type, mocap.samples.shape, mocap.nominal_rate_hz) == ("hara-mocap", "MoCap",
                                                                                     (240, 16 * 7), RATE)
    assert mocap.labels[:2] == ("cup_x", "cup_y") and mocap.types[6] == "OrientationA" and mocap.units[0] == "meters"
    assert gaze.labels == GAZE_CHANNELS


def _cli(capsys, tmp_path, path, *extra):
    (tmp_path / "lab.yaml").write_text(SCENE.to_yaml())
    status = main(["import", "xdf", str(path), "--scene", str(tmp_path / "lab.yaml"), "--out",
                   str(tmp_path / "out.h5"), *extra])
    _, err = capsys.readouterr()
    return status, err


def _mocap(times, *, channels=None, count=None, samples=None):
    channels = channels if channels is not None else _optitrack_channels(["cup"])
    values = samples if samples is not None else np.tile([0, 0, 0, 0, 0, 0, 1.0], (len(times), 1))
    return Stream("OptiTrack", "MoCap", channels, values, np.asarray(times, dtype=float), rate_hz=RATE,
                  channel_count=count)


def _gaze_going_back():
    stream = _world_gaze_stream(np.random.default_rng(0), 3, 0.0)
    stream.times_s = np.array([0.05, 0.02, 0.08])
    return stream


REFUSALS = [
    ("not xdf", None, (), r"is not an XDF file"),
    ("no mocap", lambda: [_world_gaze_stream(np.random.default_rng(0), 5, 0.0)], (),
     r"has no motion-capture stream \(type 'MoCap'\); its streams: 'hara-gaze' \(Gaze\)"),
    ("unknown name", lambda: [_mocap(np.arange(4) / RATE)], ("--mocap", "Motive"),
     r"has no stream named 'Motive'; its streams: 'OptiTrack' \(MoCap\)"),
    ("channel count", lambda: [_mocap(np.arange(4) / RATE, count=8, samples=np.zeros((4, 8)))], (),
     r"has 8 channels but its metadata \(desc/channels\) describes 7"),
    ("nan time", lambda: [_mocap([0.0, np.nan, 0.2])], (), r"has a timestamp that is not a number, at sample 1"),
    ("decreasing", lambda: [_mocap([0.0, 0.2, 0.1])], (), r"stream 'OptiTrack', frame 2: frame times must increase"),
    ("empty", lambda: [_mocap([], samples=np.zeros((0, 7)))], (), r"the stream 'OptiTrack' \(MoCap\) holds no samples"),
    ("incomplete body", lambda: [_mocap(np.arange(3) / RATE, channels=_optitrack_channels(["cup"])[:6],
                                        samples=np.zeros((3, 6)))], (), r"carries body 'cup' without its qw channels"),
    ("empty gaze", lambda: [_mocap([0.0, 0.1]), Stream("eyes", "Gaze", [{"label": c} for c in GAZE_CHANNELS],
                                                        np.zeros((0, 7)), np.zeros(0), channel_format="double64")], (),
     r"the stream 'eyes' \(Gaze\) holds no samples. Pass --gaze none to import the motion capture only"),
    ("unmapped body", lambda: [_mocap([0.0, 0.1], channels=_optitrack_channels(["Wand"]))], (),
     r"the rigid body 'Wand' matches no object or joint of the scene .* --drop-unmapped"),
    ("text stream", lambda: [_mocap([0.0]), Stream("Markers", "MoCap", [{"label": "m"}], np.array([["a"]]),
                                                    np.array([0.0]), channel_format="string")], ("--mocap", "Markers"),
     r"the stream 'Markers' \(MoCap\) carries text; hara reads numeric streams"),
    ("two mocap", lambda: [_mocap([0.0]), _mocap([0.0])], (), r"holds 2 MoCap streams .* name one with --mocap"),
    ("unknown gaze", lambda: [_mocap([0.0, 0.1]), Stream("eyes", "Gaze", [{"label": "pupil"}], np.zeros((2, 1)),
                                                          np.array([0.0, 0.1]))], (),
     r"carries neither hara's world-frame gaze .* Pass --gaze none"),
    ("gaze back", lambda: [_mocap([0.0, 0.1]), _gaze_going_back()], (),
     r"the timestamps of the stream 'hara-gaze' \(Gaze\) go back at sample 1"),
    ("far position", lambda: [_mocap([0.0, 0.1], samples=np.array([[0, 0, 0, 0, 0, 0, 1.0], [0, 1e30, 0, 0, 0, 0, 1]]))],  # mm: 1e+27 m
     (), r"stream 'OptiTrack': cup's y position in frame 1 is 1e\+27, beyond 1e\+07 in any unit: the data is damaged"),
]


@pytest.mark.parametrize(("case", "streams", "extra", "message"), REFUSALS, ids=[r[0] for r in REFUSALS])
def test_refusals_are_one_line_with_exit_2(tmp_path, capsys, case, streams, extra, message):
    path = tmp_path / "take.xdf"
    if streams is None:
        path.write_bytes(b"PK\x03\x04 a zip, not xdf")
    else:
        write_xdf(path, streams())
    status, err = _cli(capsys, tmp_path, path, *extra)
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert not (tmp_path / "out.h5").exists()


def test_a_file_header_that_is_not_xml_is_refused_in_one_line(tmp_path, capsys):
    path = write_xdf(tmp_path / "take.xdf", [_mocap([0.0, 0.1])])
    data = path.read_bytes()
    assert data.count(b"<info>") >= 1
    path.write_bytes(data.replace(b"<info>", b"<in\xffo>", 1))  # the file header first: pyxdf's ParseError
    status, err = _cli(capsys, tmp_path, path)
    assert status == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(r"take.xdf: pyxdf cannot read this XDF file \(.*not well-formed", err), err


def test_gaze_none_imports_the_motion_capture_only_and_relay_gaze_needs_a_headset(tmp_path):
    path, _, _, _ = _hara_file(tmp_path)
    result = import_xdf(path, scene=SCENE, gaze="none")
    assert len(result.recording.gaze) == 0 and "gaze: none (--gaze none)" in result.report.notes
    plain = parse_scene({"objects": {3: {"name": "cup", "size": [0.1, 0.1, 0.1]}}}, source="plain.yaml")
    relay = Stream("pupil_capture", "Gaze", [{"label": label} for label in PUPIL_RELAY_CHANNELS],
                   np.zeros((2, len(PUPIL_RELAY_CHANNELS))), np.array([0.0, 0.01]), channel_format="double64")
    write_xdf(tmp_path / "relay.xdf", [_mocap([0.0, 0.01]), relay])
    with pytest.raises(HaraInputError, match=r"Pupil's camera-frame gaze, and nothing tracks the headset"):
        import_xdf(tmp_path / "relay.xdf", scene=plain)
    # a body 'headset' in the stream (as hara's outlets send it) places the relay's gaze
    for name, value in (("eye_center0_3d", (10.0, 0, 0)), ("eye_center1_3d", (10.0, 0, 0)),
                        ("gaze_point_3d", (10.0, 0, 500))):
        relay.samples[:, [PUPIL_RELAY_CHANNELS.index(f"{name}_{a}") for a in "xyz"]] = value
    relay.samples[:, PUPIL_RELAY_CHANNELS.index("confidence")] = 1.0
    cup_and_headset_mm = np.tile([0, 0, 0, 0, 0, 0, 1.0, 500.0, 0, 1500, 0, 0, 0, 1], (2, 1))
    mocap = _mocap([0.0, 0.01], channels=_optitrack_channels(["cup", "headset"]), samples=cup_and_headset_mm)
    write_xdf(tmp_path / "relay.xdf", [mocap, relay])
    placed = import_xdf(tmp_path / "relay.xdf", scene=plain)
    np.testing.assert_allclose(placed.recording.gaze.origins, [[0.51, 0.0, 1.5]] * 2, atol=1e-12)
    np.testing.assert_allclose(placed.recording.gaze.far_points, [[0.51, 0.0, 11.5]] * 2, atol=1e-12)
    assert "the mocap stream's body 'headset'" in placed.report.assumption("headset").value


def test_a_cut_off_file_imports_what_pyxdf_read_and_says_so_in_the_report(tmp_path, capsys):
    times = np.arange(300) / RATE
    whole = write_xdf(tmp_path / "whole.xdf", [_mocap(times, samples=np.tile([0, 0, 0, 0, 0, 0, 1.0], (300, 1)))])
    cut = tmp_path / "cut.xdf"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    status, err = _cli(capsys, tmp_path, cut)
    assert status == 0 and err == ""  # pyxdf's log lines go into the report, not to stderr
    result = import_xdf(cut, scene=SCENE)
    assert 0 < len(result.recording) < 300
    np.testing.assert_array_equal(result.recording.times_s, times[:len(result.recording)])
    assert any(note.startswith("pyxdf: found likely XDF file corruption") for note in result.report.notes)


LSL_CONFIG = Path(__file__).parents[1] / "capture" / "lsl_api.cfg"


@pytest.fixture
def lsl_outlets():
    """hara's LSL outlet classes, with liblsl kept on this machine (tests/capture/lsl_api.cfg, as test_lsl.py)."""
    if "pylsl" in sys.modules and os.environ.get("LSLAPICFG") != str(LSL_CONFIG):
        pytest.skip("pylsl was imported under another liblsl configuration")
    os.environ["LSLAPICFG"] = str(LSL_CONFIG)
    try:
        importlib.import_module("pylsl")
    except (ImportError, RuntimeError, OSError) as error:
        pytest.skip(f"pylsl cannot load liblsl: {error}")
    from hara.capture.lsl import GazeOutlet, MocapOutlet

    return MocapOutlet, GazeOutlet


class _Pushed:
    """Stands in for a pylsl outlet: keeps what hara's outlet pushes (what LabRecorder's inlet receives)."""

    def __init__(self):
        self.samples, self.times = [], []

    def push_chunk(self, samples, timestamp):
        self.samples.append(np.array(samples))
        self.times.extend(timestamp)


def test_what_hara_serve_streams_over_lsl_imports_back_float32_exact(tmp_path, lsl_outlets):
    mocap_outlet_class, gaze_outlet_class = lsl_outlets
    rng = np.random.default_rng(9)
    frames = 120
    objects = _poses(rng, frames, len(SCENE.objects)).astype(np.float64) + 1e-9  # not float32 values yet
    joints = _poses(rng, frames, len(SCENE.skeleton.joints)).astype(np.float64)
    headset = _poses(rng, frames, 1)[:, 0].astype(np.float64)
    times = 800.0 + np.arange(frames) / RATE
    streams = []
    with mocap_outlet_class(SCENE, "hara-mocap-xdf") as mocap, gaze_outlet_class("hara-gaze-xdf") as gaze:
        for outlet, push in ((mocap, lambda: mocap.push(times, objects, joints, headset_poses=headset)),
                             (gaze, lambda: gaze.push(times[::2], objects[::2, 0, :3], objects[::2, 1, :3],
                                                      np.full(frames // 2, 0.8)))):
            header = outlet._outlet.get_info().as_xml()  # the header LabRecorder writes (its inlet's info)
            pushed = _Pushed()
            outlet._outlet = pushed
            push()
            info = ET.fromstring(header)
            streams.append(Stream(info.findtext("name"), info.findtext("type"), [], np.concatenate(pushed.samples),
                                  np.array(pushed.times), channel_format=info.findtext("channel_format"),
                                  header_xml=header))
    path = write_xdf(tmp_path / "served.xdf", streams)
    rec = import_xdf(path, scene=SCENE).recording
    np.testing.assert_array_equal(rec.object_poses, objects.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(rec.joint_poses, joints.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(rec.times_s, times - times[0])
    np.testing.assert_array_equal(rec.gaze.origins, objects[::2, 0, :3])
    np.testing.assert_array_equal(rec.gaze.times_s, times[::2] - times[0])


def test_drop_unmapped_leaves_out_bodies_the_scene_does_not_have(tmp_path):
    samples = np.tile([0.1, 0.2, 0.3, 0, 0, 0, 1.0, 9.0, 9.0, 9.0, 0, 0, 0, 1.0], (3, 1))
    path = write_xdf(tmp_path / "wand.xdf", [_mocap(np.arange(3) / RATE, channels=_optitrack_channels(["cup", "Wand"]),
                                                    samples=samples)])
    result = import_xdf(path, scene=SCENE, drop_unmapped=True)
    np.testing.assert_allclose(result.recording.object_poses[:, 0, :3], [[1e-4, 2e-4, 3e-4]] * 3)  # mm
    assert "rigid body 'Wand' (matches no object or joint of the scene)" in result.report.dropped


def test_a_compressed_xdfz_file_imports_like_the_plain_one(tmp_path):
    path, poses, times, _ = _hara_file(tmp_path)
    packed = tmp_path / "hara.xdfz"
    packed.write_bytes(gzip.compress(path.read_bytes()))
    plain, compressed = import_xdf(path, scene=SCENE).recording, import_xdf(packed, scene=SCENE).recording
    np.testing.assert_array_equal(compressed.object_poses, plain.object_poses)
    np.testing.assert_array_equal(compressed.gaze.times_s, plain.gaze.times_s)
    (tmp_path / "broken.xdfz").write_bytes(gzip.compress(b"XDF:")[:12])
    with pytest.raises(HaraInputError, match=r"broken.xdfz: pyxdf cannot read this XDF file"):
        import_xdf(tmp_path / "broken.xdfz", scene=SCENE)
