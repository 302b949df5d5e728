"""The simulated gaze: it leads the hand, rests on task-relevant places, and is noisy."""

import dataclasses

import numpy as np
import pytest

from hara.geometry import ray_box_distances
from hara.sim import GazeModel, Scenario, simulate_session_with_truth
from hara.sim.checks import gaze_leads_s


@pytest.fixture(scope="module")
def session():
    return simulate_session_with_truth(duration_s=480.0, seed=8)


def test_the_gaze_reaches_an_object_before_the_hand_grasps_it(session) -> None:
    recording, truth = session
    leads = gaze_leads_s(recording, truth.events)
    assert leads.size > 40
    assert 0.3 <= np.median(leads) <= 1.2
    assert np.mean(leads > 0.2) > 0.9


def test_without_lead_the_gaze_arrives_with_the_hand() -> None:
    scenario = dataclasses.replace(Scenario(), gaze=dataclasses.replace(GazeModel(), lead_s=(0.0, 0.0)))
    recording, truth = simulate_session_with_truth(duration_s=240.0, seed=8, scenario=scenario)
    leads = gaze_leads_s(recording, truth.events)
    assert leads.size > 20
    assert np.median(leads) < 0.15


def test_the_gaze_rests_on_the_container_while_pouring(session) -> None:
    recording, truth = session
    scene, gaze, labels = recording.scene, recording.gaze, truth.labels
    containers = [scene.index("bowl"), scene.index("openable_base")]
    valid = gaze.valid(0.5)
    shares = []
    for start, end, name in zip(labels.starts_s, labels.ends_s, labels.labels, strict=True):
        if name != "pouring":
            continue
        # The second half: the cup is over the container and tilted.
        inside = valid & (gaze.times_s > start + 0.5 * (end - start)) & (gaze.times_s < end)
        frames = np.rint(gaze.times_s[inside] * 120).astype(int)
        near = np.zeros(inside.sum(), dtype=bool)
        for container in containers:
            distance = ray_box_distances(
                gaze.origins[inside],
                gaze.far_points[inside],
                truth.object_poses[frames, container],
                scene.sizes[container],
            )
            near |= np.nan_to_num(distance, nan=np.inf) < 0.1
        shares.append(near.mean())
    assert shares and np.median(shares) > 0.8


def test_gaze_noise_matches_the_scenario(session) -> None:
    recording, _ = session
    clean = dataclasses.replace(Scenario(), gaze=dataclasses.replace(GazeModel(), noise_deg=0.0, blinks_per_min=0.0))
    clean_recording, _ = simulate_session_with_truth(duration_s=480.0, seed=8, scenario=clean)
    noisy, exact = recording.gaze, clean_recording.gaze
    np.testing.assert_array_equal(noisy.times_s, exact.times_s)  # same clock, only the noise differs
    valid = noisy.confidence > 0
    a = noisy.far_points[valid] - noisy.origins[valid]
    b = exact.far_points[valid] - exact.origins[valid]
    cosine = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    error_deg = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    rms = np.sqrt(np.mean(error_deg**2))
    assert 1.0 <= rms <= 2.0


def test_blinks_give_invalid_samples_at_the_configured_rate(session) -> None:
    recording, _ = session
    invalid = recording.gaze.confidence == 0
    onsets = np.count_nonzero(np.diff(invalid.astype(int)) == 1)
    minutes = 480.0 / 60
    assert 10.0 <= onsets / minutes <= 20.0  # 15 per minute configured
    assert 0.02 < invalid.mean() < 0.07  # 15/min x 0.15 s = 3.75 % of the time


def test_saccades_are_fast_and_fixations_still() -> None:
    scenario = Scenario().without_noise()
    recording, truth = simulate_session_with_truth(duration_s=120.0, seed=3, scenario=scenario)
    gaze = recording.gaze
    direction = gaze.far_points - gaze.origins
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    step = np.degrees(np.arccos(np.clip(np.sum(direction[1:] * direction[:-1], axis=1), -1.0, 1.0)))
    speed = step / np.diff(gaze.times_s)
    assert np.percentile(speed, 99.5) > 200.0  # saccades: hundreds of degrees per second
    assert np.median(speed) < 20.0  # mostly fixating
