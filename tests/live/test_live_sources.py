"""Feeding the live loop from the recorder's kind of sources, and replays paced against the clock."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from live_testing import live_session, quick_model

from hara.capture.natnet.client import ReceivedFrame
from hara.capture.recorder import GazeSamples, HeadsetTrack, MocapFrames
from hara.live import LiveLoop, replay, run_sources
from hara.live.messages import RecognitionMessage, StatusMessage
from hara.live.sources import StampedClient, Tap
from hara.recording import Recording


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_sources")


@pytest.fixture(scope="module")
def session(folder: Path) -> Recording:
    return live_session(folder, duration_s=12.0, seed=2)[0]


@pytest.fixture(scope="module")
def model(folder: Path):  # noqa: ANN201
    return quick_model(folder)[0]


class PlayedMocap:
    """A motion-capture source that hands out a session's frames as they fall due on the clock, then stops."""

    def __init__(self, session: Recording, start_s: float, *, stop_after_s: float) -> None:
        self.session, self.start_s, self.stop_after_s = session, start_s, stop_after_s
        self.frame = 0

    @property
    def alive(self) -> bool:
        return time.monotonic() - self.start_s < self.stop_after_s

    def poll(self) -> MocapFrames:
        now = min(time.monotonic() - self.start_s, self.stop_after_s)
        due = int(np.searchsorted(self.session.times_s, now, side="right"))
        rows = slice(self.frame, due)
        self.frame = max(self.frame, due)
        times = self.session.times_s[rows]
        return MocapFrames(times + self.start_s, np.arange(rows.start, rows.start + times.size), times,
                           self.session.object_poses[rows], self.session.joint_poses[rows])

    def counters(self) -> dict[str, int]:
        return {"received": self.frame, "dropped": 0}


class PlayedGaze:
    """A gaze source (already in the world frame) playing a session's samples, never ahead of the headset track."""

    def __init__(self, session: Recording, start_s: float) -> None:
        self.session, self.start_s, self.sample = session, start_s, 0
        self.polls = 0

    @property
    def alive(self) -> bool:
        return True

    def poll(self, headset: HeadsetTrack) -> GazeSamples:
        self.polls += 1
        g = self.session.gaze
        due = int(np.searchsorted(g.times_s, time.monotonic() - self.start_s, side="right"))
        rows = slice(self.sample, due)
        self.sample = max(self.sample, due)
        return GazeSamples(g.times_s[rows] + self.start_s, g.origins[rows], g.far_points[rows], g.confidence[rows])

    def counters(self) -> dict[str, int]:
        return {"received": self.sample}


def test_live_sources_are_polled_into_the_loop_and_a_stop_is_reported(session, model):
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, publish=messages.append, silence_s=0.5)
    start = time.monotonic()
    mocap, gaze = PlayedMocap(session, start, stop_after_s=2.5), PlayedGaze(session, start)
    final = run_sources(loop, mocap, gaze, start_s=start, duration_s=4.0, status_every_s=0.5)
    recognized = [m for m in messages if isinstance(m, RecognitionMessage)]
    statuses = [m for m in messages if isinstance(m, StatusMessage)]
    assert 15 <= len(recognized) + loop.recognition.skipped <= 26  # 2.5 s of frames at 10 Hz
    assert recognized[-1].session_time_s <= 2.5 + 1e-9
    assert np.all(np.diff([m.step for m in recognized]) >= 1)
    assert statuses[0].mocap.alive and statuses[0].mocap.counters["dropped"] == 0
    assert final is statuses[-1] and not final.mocap.alive and final.gaze is not None
    assert any("mocap silent" in e for s in statuses for e in s.events)
    assert gaze.polls < 4.0 / 0.002  # polled when frames came, and now and then: not at every turn


def test_a_paced_replay_keeps_to_the_clock(session, model):
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, publish=messages.append)
    started = time.monotonic()
    final = replay(loop, session, speed=4.0, duration_s=1.5)
    elapsed = time.monotonic() - started
    assert elapsed == pytest.approx(1.5, abs=0.5)
    recognized = [m for m in messages if isinstance(m, RecognitionMessage)]
    assert recognized[-1].session_time_s == pytest.approx(6.0, abs=0.5)  # 1.5 s at 4 x real time
    assert len(recognized) + final.recognition.skipped == recognized[-1].step + 1


def test_a_replay_stops_when_asked(session, model):
    loop = LiveLoop(model, session.scene)
    stop = threading.Event()
    stop.set()
    final = replay(loop, session, speed=1.0, stop=stop)
    assert final.recognition.published == 0 and loop.buffer.frames_received == 0


class FakeClient:
    """What a NatNet client's poll hands out, and an attribute the source reads."""

    frames_received = 3

    def poll(self) -> list[ReceivedFrame]:
        return [ReceivedFrame(10.0 + i, None) for i in range(3)]  # type: ignore[arg-type]


def test_a_stamped_client_keeps_the_arrival_times_of_its_last_poll():
    stamped = StampedClient(FakeClient())  # type: ignore[arg-type]
    assert len(stamped.poll()) == 3
    np.testing.assert_array_equal(stamped.arrivals, [10.0, 11.0, 12.0])
    assert stamped.frames_received == 3 and stamped.as_client() is stamped


def test_recording_while_predicting_writes_the_frames_and_gaze_the_loop_took(session, model, folder):
    from hara.recording_file import RecordingWriter, read_recording

    loop = LiveLoop(model, session.scene)
    start = time.monotonic()
    mocap, gaze = PlayedMocap(session, start, stop_after_s=1.5), PlayedGaze(session, start)
    with RecordingWriter(folder / "taken.h5", session.scene, source="natnet", device_clocks=True) as writer:
        run_sources(loop, mocap, gaze, start_s=start, duration_s=2.0, record=writer)
    recorded = read_recording(folder / "taken.h5")
    frames, samples = loop.buffer.frames_received, loop.buffer.gaze_received
    assert 150 <= frames == len(recorded) == mocap.frame and samples == len(recorded.gaze) > 100
    np.testing.assert_allclose(recorded.times_s, session.times_s[:frames], atol=1e-9)
    np.testing.assert_array_equal(recorded.object_poses, session.object_poses[:frames].astype(np.float32))
    np.testing.assert_allclose(recorded.gaze.times_s, session.gaze.times_s[:samples], atol=1e-9)
    np.testing.assert_allclose(recorded.gaze.origins, session.gaze.origins[:samples], atol=1e-6)
    window = loop.buffer.window(1.0, 0.5)  # what the loop holds is what the file holds
    rows = np.searchsorted(recorded.times_s, window.times_s[[0, -1]])
    np.testing.assert_array_equal(recorded.object_poses[rows[0]:rows[1] + 1],
                                  window.object_poses.astype(np.float32))


def test_a_tap_hands_out_what_was_polled_once_and_in_order(session):
    start = time.monotonic() - 1.0
    tap = Tap(PlayedMocap(session, start, stop_after_s=10.0))
    first, second = tap.poll(), tap.poll()
    taken = tap.take()
    assert taken is not None and tap.take() is None
    np.testing.assert_array_equal(taken.frame_numbers, np.concatenate([first.frame_numbers, second.frame_numbers]))
    assert taken.headset_poses is None and len(tap.recorded.poll()) == 0
    assert tap.alive and tap.counters()["received"] == len(taken)
