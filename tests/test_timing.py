"""hara.timing: clock offsets from round trips and a sync description, and pose resampling (against a slow reference)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from hara.errors import HaraInputError
from hara.timing import ClockSync, offset_from_round_trips, poses_at_times


def random_quaternions(rng, shape):
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _slow_poses_at(times, poses, query, max_gap):
    out = np.full((query.size, poses.shape[1], 7), np.nan)
    for b in range(poses.shape[1]):
        ok = np.isfinite(poses[:, b]).all(axis=1)
        t, p = times[ok], poses[ok, b]
        for i, q in enumerate(query):
            same = np.flatnonzero(np.abs(t - q) <= 1e-6)
            if same.size:
                out[i, b] = p[same[0]]
                continue
            later = np.flatnonzero(t > q)
            if not later.size or later[0] == 0 or t[later[0]] - t[later[0] - 1] > max_gap:
                continue
            k = later[0]
            w = (q - t[k - 1]) / (t[k] - t[k - 1])
            out[i, b, :3] = (1 - w) * p[k - 1, :3] + w * p[k, :3]
            out[i, b, 3:] = Slerp([0, 1], Rotation.from_quat(p[[k - 1, k], 3:]))(w).as_quat()
    return out


def test_poses_at_times_matches_a_slow_reference():
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.005, 0.02, 80))
    poses = np.concatenate([rng.uniform(-1, 1, (80, 3, 3)), random_quaternions(rng, (80, 3))], axis=2)
    poses[10:14, 0] = np.nan
    poses[:, 2] = np.nan
    query = np.concatenate([rng.uniform(times[0] - 0.1, times[-1] + 0.1, 300), times[[0, 5, 79]]])
    fast = poses_at_times(times, poses, query, max_gap_s=0.03)
    slow = _slow_poses_at(times, poses, query, 0.03)
    assert (np.isnan(fast) == np.isnan(slow)).all()
    finite = np.isfinite(slow).all(axis=2)
    np.testing.assert_allclose(fast[finite][:, :3], slow[finite][:, :3], atol=1e-12)
    dots = np.abs(np.sum(fast[finite][:, 3:] * slow[finite][:, 3:], axis=1))  # q and -q are one rotation
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    np.testing.assert_array_equal(fast[-1, 0], poses[79, 0])  # a sample on the query is taken as it is


@settings(max_examples=50, deadline=None)
@given(offset=st.floats(-1e6, 1e6), seed=st.integers(0, 1000), trips=st.integers(1, 20))
def test_the_quickest_round_trip_gives_the_offset_within_half_its_length(offset, seed, trips):
    rng = np.random.default_rng(seed)
    sent = np.sort(rng.uniform(0, 100, trips))
    there, back = rng.exponential(0.002, trips), rng.exponential(0.002, trips)
    device = sent + there - offset  # the device's clock reads session time minus the offset
    received = sent + there + back
    estimate = offset_from_round_trips(sent, device, received)
    quickest = int(np.argmin(there + back))
    assert estimate.round_trip_s == pytest.approx(there[quickest] + back[quickest])
    assert abs(estimate.offset_s - offset) <= estimate.uncertainty_s + 1e-6 * max(1.0, abs(offset))


def test_round_trips_that_cannot_be_are_refused():
    with pytest.raises(HaraInputError, match="needs round trips of three equal lengths; got 0, 0 and 0"):
        offset_from_round_trips([], [], [])
    with pytest.raises(HaraInputError, match="got 2, 1 and 2"):
        offset_from_round_trips([0, 1], [5], [0.1, 1.1])
    with pytest.raises(HaraInputError, match="must be finite numbers"):
        offset_from_round_trips([0], [np.nan], [0.1])
    with pytest.raises(HaraInputError, match="cannot arrive before its request"):
        offset_from_round_trips([1.0], [5.0], [0.5])


def test_a_sync_event_is_parsed_from_the_command_line_form():
    assert ClockSync.parse("100.5=2.0") == ClockSync(pupil_time_s=100.5, session_time_s=2.0)
    assert ClockSync.parse("annotation:start=0.25") == ClockSync(annotation="start", session_time_s=0.25)
    with pytest.raises(HaraInputError, match="A sync event is PUPIL_TIME=SESSION_TIME"):
        ClockSync.parse("100")
