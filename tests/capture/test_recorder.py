"""The recorder: one host clock, frames in order, a stalled stream flushed on the timer, SIGKILL loses <= 1 s."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hara.capture.recorder import GazeSamples, HeadsetTrack, MocapFrames, Recorder
from hara.recording import Recording
from hara.recording_file import RecordingWriter, read_recording
from hara_testing import make_recording

ROOT = Path(__file__).resolve().parents[2]


class ListMocap:
    """Hands out a recording's frames as if they arrived now, ``rate_hz`` a second, for ``for_s`` seconds."""

    def __init__(self, recording: Recording, *, clock, rate_hz: float = 120.0, for_s: float = 0.5) -> None:
        self.recording, self.clock, self.rate_hz, self.for_s = recording, clock, rate_hz, for_s
        self.start: float | None = None  # the first poll: the stream starts after the recorder
        self.sent = 0
        self.arrivals: list[float] = []

    @property
    def alive(self) -> bool:
        return self.start is None or self.clock() - self.start < self.for_s + 0.2

    def poll(self) -> MocapFrames:
        now = self.clock()
        if self.start is None:
            self.start = now
        due = min(int((min(now - self.start, self.for_s)) * self.rate_hz), len(self.recording))
        rows = np.arange(self.sent, due)
        self.sent = due
        times = self.start + rows / self.rate_hz
        self.arrivals += times.tolist()
        head = self.recording.scene.skeleton.index("Head")
        return MocapFrames(host_times_s=times, frame_numbers=rows + 1, device_times_s=rows / self.rate_hz,
                           object_poses=self.recording.object_poses[rows], joint_poses=self.recording.joint_poses[rows],
                           headset_poses=self.recording.joint_poses[rows, head])

    def counters(self) -> dict[str, int]:
        return {"received": self.sent, "dropped": 0}


class ListGaze:
    def __init__(self, times: np.ndarray) -> None:
        self.pending = times
        self.alive = True

    def poll(self, headset: HeadsetTrack) -> GazeSamples:
        ready = self.pending[self.pending <= headset.newest_s]
        self.pending = self.pending[self.pending > headset.newest_s]
        origins = headset.at(ready)[:, :3]
        return GazeSamples(ready, origins, origins + 1.0, np.ones(ready.size))

    def counters(self) -> dict[str, int]:
        return {"received": 0}


def test_a_stalled_stream_is_flushed_on_the_timer_and_frames_keep_one_clock(tmp_path):
    recording = make_recording(frames=120)
    writer = RecordingWriter(tmp_path / "live.h5", recording.scene, source="test", flush_interval_s=0.3)
    mocap = ListMocap(recording, clock=time.monotonic, for_s=0.4)
    recorder = Recorder(writer, mocap, clock=time.monotonic)
    stop = threading.Event()
    thread = threading.Thread(target=recorder.run, kwargs={"stop": stop})
    thread.start()
    try:
        time.sleep(1.2)  # the stream stalled 0.8 s ago; the writer was never closed
        seen = read_recording(tmp_path / "live.h5")
        assert len(seen) == mocap.sent == 48
        np.testing.assert_allclose(seen.times_s, np.asarray(mocap.arrivals) - recorder.start_s, atol=1e-9)
        np.testing.assert_array_equal(seen.object_poses, recording.object_poses[:48].astype(np.float32))
    finally:
        stop.set()
        thread.join(5)
    writer.close()
    status = recorder.update_status()
    assert status.frames == 48 and not status.mocap_alive and "MOCAP SILENT" in status.line()


def test_gaze_waits_for_the_headset_pose_and_goes_through_it(tmp_path):
    recording = make_recording(frames=240)
    clock_now = [100.0]
    writer = RecordingWriter(tmp_path / "g.h5", recording.scene, source="test")
    mocap = ListMocap(recording, clock=lambda: clock_now[0], for_s=1.0)
    gaze = ListGaze(np.array([100.05, 100.2, 100.9]))
    recorder = Recorder(writer, mocap, gaze, clock=lambda: clock_now[0])
    recorder.step()  # the stream starts at 100 s with the recording
    clock_now[0] = 100.25
    recorder.step()  # frames up to 100.25 s: the first two samples can be placed, the third waits
    assert recorder.status.gaze_samples == 2 and gaze.pending.tolist() == [100.9]
    clock_now[0] = 101.5
    recorder.step()
    writer.close()
    back = read_recording(tmp_path / "g.h5")
    np.testing.assert_allclose(back.gaze.times_s, [0.05, 0.2, 0.9], atol=1e-9)
    head = recording.scene.skeleton.index("Head")
    expected = np.interp(0.2, np.arange(240) / 120.0, recording.joint_poses[:, head, 0])
    assert back.gaze.origins[1, 0] == pytest.approx(expected, abs=1e-6)


def test_gaze_stamped_before_what_was_written_is_dropped_and_counted(tmp_path):
    recording = make_recording(frames=240)
    clock_now = [100.0]
    writer = RecordingWriter(tmp_path / "o.h5", recording.scene, source="test")
    mocap = ListMocap(recording, clock=lambda: clock_now[0], for_s=1.0)
    # The clock offset was measured again between the second and third sample, 2 ms earlier.
    gaze = ListGaze(np.array([99.9, 100.300, 100.305, 100.3035, 100.309, 100.314]))
    recorder = Recorder(writer, mocap, gaze, clock=lambda: clock_now[0])
    recorder.step()
    clock_now[0] = 100.5
    recorder.step()
    writer.close()
    back = read_recording(tmp_path / "o.h5")
    np.testing.assert_allclose(back.gaze.times_s, [0.300, 0.305, 0.309, 0.314], atol=1e-9)
    assert recorder.status.gaze_out_of_order == 1 and recorder.status.gaze_samples == 4  # 99.9: before the start


def test_headset_track_keeps_only_recent_poses():
    track = HeadsetTrack(keep_s=1.0, max_gap_s=0.05)
    times = np.arange(0.0, 3.0, 0.01)
    poses = np.zeros((times.size, 7))
    poses[:, 0], poses[:, 6] = times, 1.0
    track.add(times, poses)
    assert track.newest_s == pytest.approx(2.99)
    assert np.isnan(track.at(np.array([0.5]))).all()  # forgotten
    assert track.at(np.array([2.505]))[0, 0] == pytest.approx(2.505)


RECORDER_SCRIPT = """
import sys, time
sys.path.insert(0, {tests!r})
from hara.capture.recorder import Recorder
from hara.recording_file import RecordingWriter
from hara_testing import make_recording
from test_recorder import ListMocap

recording = make_recording(frames=2400)
writer = RecordingWriter({out!r}, recording.scene, source="test")
mocap = ListMocap(recording, clock=time.monotonic, for_s=60.0)
print("recording", flush=True)
Recorder(writer, mocap).run(duration_s=60.0)
"""


def test_sigkill_of_the_recorder_loses_at_most_a_second(tmp_path):
    out = tmp_path / "killed.h5"
    script = textwrap.dedent(RECORDER_SCRIPT.format(tests=str(ROOT / "tests" / "capture"), out=str(out)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")])}
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, env=env)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == b"recording"
        started = time.monotonic()
        time.sleep(2.5)
        os.kill(child.pid, signal.SIGKILL)
        ran = time.monotonic() - started
    finally:
        child.wait(10)
    back = read_recording(out)  # the file stays readable
    assert len(back) >= (ran - 1.0 - 0.3) * 120  # at most the last second lost (and the start-up slack)
    assert np.all(np.diff(back.times_s) > 0)
