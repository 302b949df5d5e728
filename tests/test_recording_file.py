import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.recording_file import RecordingWriter, read_recording, write_labels, write_recording
from hara.scene import default_scene


def test_round_trip_keeps_every_stream(tmp_path, recording):
    path = tmp_path / "s.h5"
    write_recording(path, recording)
    back = read_recording(path)
    np.testing.assert_array_equal(back.times_s, recording.times_s)
    np.testing.assert_allclose(back.object_poses, recording.object_poses, atol=1e-6)
    np.testing.assert_allclose(back.joint_poses, recording.joint_poses, atol=1e-6)
    np.testing.assert_array_equal(back.gaze.times_s, recording.gaze.times_s)
    np.testing.assert_allclose(back.gaze.far_points, recording.gaze.far_points, atol=1e-5)
    assert back.scene == recording.scene
    assert back.labels is not None and back.labels.labels == ("null", "reaching", "placing")
    assert back.source == "test" and back.metadata == {"actor": "tester"}
    assert back.start_time_unix == 1_700_000_000.0


def test_nan_survives_and_labels_can_be_replaced(tmp_path, recording):
    poses = recording.object_poses.copy()
    poses[10:20, 3] = np.nan
    rec = type(recording)(recording.scene, recording.times_s, poses, recording.joint_poses, labels=None)
    path = tmp_path / "s.h5"
    write_recording(path, rec)
    assert read_recording(path).labels is None
    vocab = LabelVocabulary(("idle", "approach", "lift"), "idle")
    write_labels(path, Segments.from_labels([0, 1, 2], ["approach", "lift"], vocab))
    back = read_recording(path)
    assert np.isnan(back.object_poses[10:20, 3]).all() and np.isfinite(back.object_poses[20:, 3]).all()
    assert back.labels.vocabulary == vocab and back.labels.labels == ("approach", "lift")


def test_never_overwrites_without_force(tmp_path, recording):
    path = tmp_path / "s.h5"
    path.write_bytes(b"precious")
    with pytest.raises(HaraInputError, match="s.h5: already exists; pass --force to overwrite it"):
        write_recording(path, recording)
    assert path.read_bytes() == b"precious"
    write_recording(path, recording, force=True)
    assert len(read_recording(path)) == len(recording)


def test_bad_files_get_one_clear_message(tmp_path, recording):
    with pytest.raises(HaraInputError, match="missing.h5: no such file"):
        read_recording(tmp_path / "missing.h5")
    text = tmp_path / "notes.h5"
    text.write_text("hello")
    with pytest.raises(HaraInputError, match="notes.h5: not an HDF5 file"):
        read_recording(text)
    good = tmp_path / "good.h5"
    write_recording(good, recording)
    data = good.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(HaraInputError, match="cut.h5: the HDF5 file is truncated"):
        read_recording(cut)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(HaraInputError, match="other.h5: an HDF5 file, but not a hara recording"):
        read_recording(other)
    future = tmp_path / "future.h5"
    write_recording(future, recording)
    with h5py.File(future, "r+") as f:
        f.attrs["format_version"] = 7
    with pytest.raises(HaraInputError, match="future.h5: recording format version 7 is not supported; this hara reads version 1"):
        read_recording(future)
    broken = tmp_path / "broken.h5"
    write_recording(broken, recording)
    with h5py.File(broken, "r+") as f:
        del f["gaze/times_s"]
    with pytest.raises(HaraInputError, match="broken.h5: not a complete hara recording; the dataset /gaze/times_s is missing"):
        read_recording(broken)


def test_streaming_writer_can_be_read_while_open(tmp_path):
    scene = default_scene()
    path = tmp_path / "live.h5"
    writer = RecordingWriter(path, scene, source="natnet", flush_interval_s=0.05)
    for k in range(5):
        writer.append_frames(np.arange(k * 12, (k + 1) * 12) / 120, np.zeros((12, 9, 7)), np.zeros((12, 13, 7)))
        writer.append_gaze(k * 0.1, [0, 0, 1.6], [1, 0, 1.6], 0.9)
    writer.flush()
    with h5py.File(path, "r", swmr=True) as f:
        assert f["mocap/times_s"].shape == (60,)
    writer.close(Segments.single(0.0, 0.5))
    back = read_recording(path)
    assert len(back) == 60 and len(back.gaze) == 5 and back.source == "natnet"


_WRITER_SCRIPT = """
import sys, time
import numpy as np
from hara.recording_file import RecordingWriter
from hara.scene import default_scene
writer = RecordingWriter(sys.argv[1], default_scene(), source="natnet", flush_interval_s=1.0)
frame = 0
while True:
    t = frame / 120
    poses = np.full((12, 9, 7), float(frame))
    poses[:, :, 0] = (frame + np.arange(12))[:, None]
    poses[:, :, 3:] = [0.0, 0.0, 0.0, 1.0]  # a zero quaternion would read as untracked
    writer.append_frames((frame + np.arange(12)) / 120, poses, np.zeros((12, 13, 7)))
    frame += 12
    print(frame, flush=True)
    time.sleep(0.1)
"""


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "crash.h5"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER_SCRIPT, str(path)], stdout=subprocess.PIPE, text=True
    )
    appended = 0
    deadline = time.monotonic() + 60
    assert proc.stdout is not None
    while appended < 12 * 30 and time.monotonic() < deadline:  # about 3 s of frames
        appended = int(proc.stdout.readline())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    back = read_recording(path)
    assert appended >= 360
    # Frames appended in the last second (120 of them, plus one batch of slack) may be lost.
    assert len(back) >= appended - 120 - 12
    np.testing.assert_allclose(back.times_s, np.arange(len(back)) / 120)
    np.testing.assert_allclose(back.object_poses[:, 0, 0], np.arange(len(back)))


_RELABEL_SCRIPT = """
import sys
import numpy as np
from hara.labels import LabelVocabulary, Segments
from hara.recording_file import write_labels
path, count = sys.argv[1], 0
while True:  # alternately 3 and 5 segments, each write reported once it is done
    k = 3 + 2 * (count % 2)
    write_labels(path, Segments(np.linspace(0.0, 0.5, k + 1), np.arange(k) % 3, LabelVocabulary()))
    count += 1
    print(count, flush=True)
"""


def test_write_labels_replaces_in_one_step_even_under_sigkill(tmp_path, recording):
    path = tmp_path / "labels.h5"
    write_recording(path, recording.with_labels(Segments.single(0.0, 0.5)))
    frames = read_recording(path).times_s
    rng = np.random.default_rng(7)
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-c", _RELABEL_SCRIPT, str(path)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        assert int(proc.stdout.readline()) >= 1  # running: now kill it somewhere inside a later write
        time.sleep(float(rng.uniform(0.0, 0.05)))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        back = read_recording(path)  # always readable, every stream intact, labels old or new
        np.testing.assert_array_equal(back.times_s, frames)
        assert back.labels is not None and len(back.labels) in (3, 5)
        np.testing.assert_allclose(back.labels.boundaries_s, np.linspace(0.0, 0.5, len(back.labels) + 1))
    write_labels(path, Segments.single(0.0, 0.5))  # and the copies the killed writers left are cleared away
    assert not list(tmp_path.glob(".labels.h5.labels-*.tmp"))


def test_write_labels_resizes_the_datasets_and_keeps_the_mode(tmp_path, recording):
    path = tmp_path / "s.h5"
    write_recording(path, recording)
    path.chmod(0o640)
    vocab = LabelVocabulary(("idle", "lift"), "idle")
    many = Segments(np.linspace(0.0, 0.5, 601), np.arange(600) % 2, vocab)
    for _ in range(3):
        write_labels(path, Segments.single(0.0, 0.5, vocab))
        write_labels(path, many)
    assert path.stat().st_mode & 0o777 == 0o640
    back = read_recording(path).labels
    assert back is not None and back.vocabulary == vocab and len(back) == 600
    assert not list(tmp_path.glob(".*.tmp"))
    with h5py.File(path, "r") as root:
        assert root["labels/label_ids"].maxshape == (None,)


def test_write_labels_refuses_what_is_not_a_recording(tmp_path):
    text = tmp_path / "notes.h5"
    text.write_text("hello")
    with pytest.raises(HaraInputError, match="notes.h5: not an HDF5 file"):
        write_labels(text, Segments.single(0.0, 1.0))
    with pytest.raises(HaraInputError, match="gone.h5: no such file"):
        write_labels(tmp_path / "gone.h5", Segments.single(0.0, 1.0))
    assert text.read_text() == "hello"


def test_read_recording_header_matches_the_whole_read(tmp_path: Path) -> None:
    from hara.recording_file import read_recording_header
    from hara.sim import simulate_session

    recording = simulate_session(seed=3, duration_s=20.0)
    path = tmp_path / "s.h5"
    write_recording(path, recording)
    header = read_recording_header(path)
    assert header.n_frames == len(recording)
    assert header.first_time_s == recording.times_s[0]
    assert header.last_time_s == recording.times_s[-1]
    assert header.labels is not None and recording.labels is not None
    np.testing.assert_array_equal(header.labels.boundaries_s, recording.labels.boundaries_s)
    assert header.scene.object_names == recording.scene.object_names


def test_read_recording_header_refuses_a_file_that_is_not_a_recording(tmp_path: Path) -> None:
    from hara.recording_file import read_recording_header

    path = tmp_path / "x.h5"
    path.write_bytes(b"not hdf5 at all")
    with pytest.raises(HaraInputError, match="not an HDF5 file"):
        read_recording_header(path)


def test_a_scene_without_joints_is_written_and_read_back(tmp_path: Path) -> None:
    import dataclasses

    from hara.scene import Skeleton
    from hara_testing import make_recording

    recording = make_recording(50)
    scene = dataclasses.replace(recording.scene, skeleton=Skeleton(joints=(), head=None, left_hand=None,
                                                                    right_hand=None))
    bare = dataclasses.replace(recording, scene=scene, joint_poses=np.zeros((50, 0, 7)))
    write_recording(tmp_path / "bare.h5", bare)
    back = read_recording(tmp_path / "bare.h5")
    assert back.joint_poses.shape == (50, 0, 7) and back.scene.skeleton.joints == ()
    np.testing.assert_array_equal(back.object_poses, bare.object_poses.astype(np.float32))
