"""Frame lookup, temporal changes and sample times."""

from __future__ import annotations

import numpy as np
import pytest
from features_random import layouts, random_recording
from features_reference import LAGS, Frame, frame_at
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from hara.errors import HaraInputError
from hara.features import (
    feature_changes,
    frame_indices_at,
    lagged_frame_indices,
    object_features,
    temporal_changes,
    uniform_sample_times,
)


@settings(max_examples=50, deadline=None)
@given(layout=layouts(), queries=st.lists(st.floats(-1.0, 4.0), min_size=1, max_size=10))
def test_frame_lookup_matches_a_linear_scan(layout, queries):
    recording = random_recording(layout)
    queries = queries + [float(t) for t in recording.times_s[:3]]
    got = frame_indices_at(recording.times_s, queries)
    assert got.tolist() == [frame_at(recording, t) for t in queries]
    lagged = lagged_frame_indices(recording.times_s, queries)
    assert lagged.tolist() == [[frame_at(recording, t - lag) for lag in (0.0, *LAGS)] for t in queries]


def test_sample_times_on_a_10_hz_grid_find_the_frame_stamped_there():
    times = np.arange(1200) / 120.0
    samples = np.arange(100) * 0.1  # 0.30000000000000004 and friends
    assert_array_equal(frame_indices_at(times, samples), np.arange(100) * 12)
    assert_array_equal(frame_indices_at(times, [np.nan, -0.5]), [-1, -1])


@settings(max_examples=30, deadline=None)
@given(layout=layouts(max_frames=150))
def test_feature_changes_match_the_reference(layout):
    recording = random_recording(layout)
    rng = np.random.default_rng(layout.seed)
    samples = rng.uniform(recording.times_s[0] - 0.2, recording.times_s[-1], 5)
    features = object_features(recording)
    angle_changes = feature_changes(recording.times_s, features.angle, samples, is_angle=True)
    head_changes = feature_changes(recording.times_s, features.head_distance, samples)
    assert angle_changes.shape == (5, 3, layout.objects)
    for s, t in enumerate(samples):
        now = Frame(recording, frame_at(recording, t))
        for lag_number, lag in enumerate(LAGS):
            past = Frame(recording, frame_at(recording, t - lag))
            for i in range(layout.objects):
                expected_angle = (now.object_values(i)[0] - past.object_values(i)[0]) * 2.5 / lag * 0.5
                expected_head = (now.object_values(i)[2] - past.object_values(i)[2]) * 2.5 / lag
                assert_allclose(angle_changes[s, lag_number, i], expected_angle, atol=1e-9, equal_nan=True)
                assert_allclose(head_changes[s, lag_number, i], expected_head, atol=1e-9, equal_nan=True)


def test_temporal_changes_scale_to_2_5_s_and_angles_by_half():
    now = np.array([1.0])
    past = np.array([[0.5, 0.0, -1.0]])
    assert_allclose(temporal_changes(now, past), [[0.5 * 10, 1.0 * 5, 2.0 * 2.5]])
    assert_allclose(temporal_changes(now, past, is_angle=True), [[2.5, 2.5, 2.5]])


def test_uniform_sample_times(recording):
    times = uniform_sample_times(recording, 10.0)
    assert times[0] == recording.times_s[0] and times[-1] <= recording.times_s[-1]
    assert_allclose(np.diff(times), 0.1)
    assert times.size == int(np.floor((recording.times_s[-1] - recording.times_s[0]) * 10 + 1e-6)) + 1
    with pytest.raises(HaraInputError, match="The sample rate must be a positive number of Hz. Got 0.0"):
        uniform_sample_times(recording, 0.0)
