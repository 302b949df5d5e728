"""Per-frame object and pair features against the per-frame, per-object reference."""

from __future__ import annotations

import numpy as np
import pytest
from features_random import layouts, random_recording
from features_reference import (
    Frame,
    corner_distance,
    gaze_in_plane,
    normal_angle,
    position_in_plane,
    relative_orientation,
)
from hypothesis import given, settings
from numpy.testing import assert_allclose

from hara.features import object_features, pair_features


def frames_to_check(recording, rng):
    return np.concatenate([[-1], rng.integers(0, len(recording), 4)])


@settings(max_examples=30, deadline=None)
@given(layout=layouts())
def test_object_features_match_the_reference(layout):
    recording = random_recording(layout)
    frames = frames_to_check(recording, np.random.default_rng(layout.seed))
    features = object_features(recording, frames)
    assert features.angle.shape == (frames.size, layout.objects)
    planes = [obj.has("plane") for obj in recording.scene.objects]
    for row, index in enumerate(frames):
        frame = Frame(recording, int(index))
        for i in range(layout.objects):
            expected = frame.object_values(i)
            got = [features.angle[row, i], features.gaze_distance[row, i], features.head_distance[row, i],
                   features.left_hand_distance[row, i], features.right_hand_distance[row, i]]
            assert_allclose(got, expected, atol=1e-9, equal_nan=True)
            plane_xy = gaze_in_plane(frame.boxes[i], frame.origin, frame.far) if planes[i] else [np.nan] * 2
            assert_allclose(features.gaze_in_plane[row, i], plane_xy, atol=1e-9, equal_nan=True)


@settings(max_examples=30, deadline=None)
@given(layout=layouts())
def test_pair_features_match_the_reference(layout):
    recording = random_recording(layout)
    frames = frames_to_check(recording, np.random.default_rng(layout.seed))
    features = pair_features(recording, frames)
    count = layout.objects
    assert features.distance.shape == (frames.size, count, count)
    planes = [obj.has("plane") for obj in recording.scene.objects]
    for row, index in enumerate(frames):
        boxes = Frame(recording, int(index)).boxes
        for i in range(count):
            for j in range(count):
                if i == j:
                    assert np.isnan(features.distance[row, i, j]) and np.isnan(features.normal_angle[row, i, j])
                    continue
                a, b = boxes[i], boxes[j]
                assert_allclose(features.distance[row, i, j], corner_distance(a, b), atol=1e-9, equal_nan=True)
                assert_allclose(features.normal_angle[row, i, j], normal_angle(a, b), atol=1e-9, equal_nan=True)
                position = position_in_plane(a, b) if planes[j] else [np.nan] * 3
                assert_allclose(features.position_in_reference[row, i, j], position, atol=1e-9, equal_nan=True)
                got, expected = features.relative_orientation[row, i, j], np.array(relative_orientation(a, b))
                if np.isnan(expected).any():
                    assert np.isnan(got).all()
                else:  # q and -q are one rotation; both have w >= 0 only up to w == 0
                    assert abs(float(np.dot(got, expected))) == pytest.approx(1.0, abs=1e-9)
                    assert got[3] >= 0


def test_defaults_cover_every_frame(recording):
    features = object_features(recording)
    assert features.angle.shape == (len(recording), len(recording.scene.objects))
    assert np.array_equal(features.frame_indices, np.arange(len(recording)))
    pairs = pair_features(recording, [0, len(recording) - 1])
    assert pairs.relative_orientation.shape == (2, 9, 9, 4)


def test_bad_frame_indices_are_refused(recording):
    from hara.errors import HaraInputError

    with pytest.raises(HaraInputError, match=r"Frame indices must be a 1-D array of integers from -1 to 239"):
        object_features(recording, [240])
    with pytest.raises(HaraInputError, match="type float64"):
        pair_features(recording, [0.5])
