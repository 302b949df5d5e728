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
