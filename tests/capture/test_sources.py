"""Live sources: host times from device timestamps, and a scene from Motive's model definitions."""

from __future__ import annotations

import numpy as np
import pytest

from hara.capture.natnet.scene_frames import model_definitions_for
from hara.capture.sources import UNKNOWN_BODY_SIZE_M, ArrivalClock, scene_from_definitions
from hara.errors import HaraInputError
from hara.scene import default_scene


def test_frames_that_arrive_in_bursts_keep_the_device_spacing():
    device = np.arange(240) / 120.0
    rng = np.random.default_rng(0)
    delay = 0.002 + rng.exponential(0.001, device.size)
    delay[100:110] += np.linspace(0.08, 0.0, 10)  # held back, then handed on together
    arrival = 50.0 + device + delay
    clock = ArrivalClock(window_s=2.0)
    host = np.concatenate([clock.host_times(arrival[i:i + 7], device[i:i + 7]) for i in range(0, 240, 7)])
    steps = np.diff(host)
    assert steps.min() > 0.5 / 120 and steps.max() < 1.5 / 120  # no gap where the burst was
    assert np.all(host <= arrival + 1e-12)  # never later than the arrival
    assert np.abs(host - (50.0 + device)).max() < 0.01


def test_a_device_clock_that_jumps_back_starts_afresh():
    clock = ArrivalClock()
    first = clock.host_times(10.0 + np.arange(5) / 120, np.arange(5) / 120)
    again = clock.host_times(20.0 + np.arange(5) / 120, np.arange(5) / 120)  # Motive restarted: timestamps from 0
    assert first[0] == pytest.approx(10.0) and again[0] == pytest.approx(20.0)


def test_a_scene_made_from_model_definitions_has_every_body_and_the_skeleton():
    scene, notes = scene_from_definitions(model_definitions_for(default_scene()))
    assert scene.object_names == default_scene().object_names
    assert all(obj.size == (UNKNOWN_BODY_SIZE_M,) * 3 and not obj.properties for obj in scene.objects)
    assert scene.skeleton.joints == default_scene().skeleton.joints
    assert scene.skeleton.right_hand == "RHand" and "boxes without properties" in notes[0]
    from hara.capture.natnet import ModelDefinitions

    with pytest.raises(HaraInputError, match="hold no rigid body and no skeleton"):
        scene_from_definitions(ModelDefinitions(()))


class SlowArrivalClock:
    """The arrival clock a frame at a time: the reference the vectorized one must match."""

    def __init__(self, *, window_s: float = 2.0, jump_s: float = 0.5) -> None:
        self.window_s, self.jump_s = window_s, jump_s
        self.arrivals: list[float] = []
        self.delays: list[float] = []
        self.last_device_s = -np.inf

    def host_time(self, arrival: float, device: float) -> float:
        delay = arrival - device
        if device < self.last_device_s or (self.delays and abs(delay - min(self.delays)) > self.jump_s):
            self.arrivals, self.delays = [], []
        kept = [i for i, a in enumerate(self.arrivals) if a >= arrival - self.window_s]
        self.arrivals = [self.arrivals[i] for i in kept] + [arrival]
        self.delays = [self.delays[i] for i in kept] + [delay]
        self.last_device_s = device
        return device + min(self.delays)


@pytest.mark.parametrize("seed", range(6))
def test_the_arrival_clock_matches_the_frame_at_a_time_reference(seed):
    rng = np.random.default_rng(seed)
    count = 3000
    device = np.arange(count) / 120.0
    device[1700:] -= 9.0  # Motive restarted: its clock starts again lower
    delay = 0.001 + rng.exponential(0.002, count)
    delay[400:460] += np.linspace(0.3, 0.0, 60)  # a stall handed on at once
    delay[2500:] += 0.8  # the offset moves by more than jump_s: a jump forward
    arrival = np.maximum.accumulate(20.0 + np.arange(count) / 120.0 + delay)  # one host clock: never backwards
    device = arrival - delay if seed % 2 else device  # half the runs: the delays exactly as drawn
    window = 0.05 if seed == 5 else 2.0  # a window shorter than a poll's batch
    reference = SlowArrivalClock(window_s=window)
    expected = np.array([reference.host_time(a, d) for a, d in zip(arrival, device, strict=True)])
    clock = ArrivalClock(window_s=window)
    cuts = np.unique(np.concatenate([[0, count], rng.integers(0, count, 300)]))
    got = np.concatenate([clock.host_times(arrival[a:b], device[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


class FakePupilClient:
    """A Pupil client's surface that PupilGaze reads: queued datums and the host clock."""

    def __init__(self, datums: list) -> None:
        self.datums, self.now, self.alive = datums, 100.0, True
        self.received = self.below_confidence = self.bad_messages = self.dropped = self.reconnects = self.held = 0

    def clock(self) -> float:
        return self.now

    def poll(self) -> list:
        out, self.datums = self.datums, []
        return out


def test_pupil_gaze_drops_and_counts_datums_stamped_in_the_future():
    import dataclasses

    from hara.capture.pupil.protocol import BINOCULAR_TOPIC, GazeDatum
    from hara.capture.recorder import HeadsetTrack
    from hara.capture.sources import PupilGaze

    def datum(host_s: float) -> GazeDatum:
        return GazeDatum(BINOCULAR_TOPIC, host_s - 50.0, 0.9, (0.5, 0.5), (0.0, 0.0, 500.0),
                         ((30.0, 0.0, 0.0), (-30.0, 0.0, 0.0)), ((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)), (), host_s)

    scene = dataclasses.replace(default_scene(), headset_id=None)
    client = FakePupilClient([datum(99.7), datum(99.8), datum(105.0), datum(99.98)])
    gaze = PupilGaze(client, scene, wait_s=0.5, batch_s=0.1)  # type: ignore[arg-type]
    samples = gaze.poll(HeadsetTrack())
    np.testing.assert_allclose(samples.host_times_s, [99.7, 99.8, 99.98])  # ready: the oldest is 0.3 s old
    np.testing.assert_allclose(samples.device_times_s, [49.7, 49.8, 49.98])
    assert gaze.ahead == 1 and gaze.counters()["ahead"] == 1 and gaze.unplaced == 0
    client.datums = [datum(100.02)]
    assert len(gaze.poll(HeadsetTrack())) == 0  # younger than batch_s: it waits for more
    client.now = 100.2
    assert gaze.poll(HeadsetTrack()).host_times_s.tolist() == [100.02]
