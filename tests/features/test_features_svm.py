"""The SVM vector against the per-frame reference, its schema, the live path and its errors."""

from __future__ import annotations

import numpy as np
import pytest
from features_random import Layout, layouts, random_recording, sample_times
from features_reference import svm_row
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from hara.data.inputs import SVM684, input_window
from hara.errors import HaraInputError
from hara.features import (
    FEATURE_VERSION,
    FeatureSchema,
    svm_features,
    svm_schema,
)
from hara.scene import PROPERTIES

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def assert_matches_reference(features, recording, *, gaze):
    for s, t in enumerate(features.times_s):
        expected, primaries, references = svm_row(recording, float(t), gaze=gaze)
        valid = np.isfinite(expected)
        assert_array_equal(features.valid[s], valid, err_msg=f"mask at t={t}")
        assert_allclose(features.values[s][valid], expected[valid], rtol=1e-9, atol=1e-9, err_msg=f"t={t}")
        assert np.all(features.values[s][~valid] == 0.0)
        assert features.primaries[s].tolist() == primaries
        assert features.references[s].tolist() == references


@SETTINGS
@given(layout=layouts(), gaze=st.booleans(), count=st.integers(1, 24), chunk=st.sampled_from([1, 5, 1000]))
def test_vector_matches_the_per_frame_reference(layout, gaze, count, chunk):
    recording = random_recording(layout)
    times = sample_times(np.random.default_rng(layout.seed), recording, count)
    features = svm_features(recording, times, gaze=gaze, chunk_samples=chunk)
    assert features.values.shape == (times.size, 684 if gaze else 432)
    assert features.schema == svm_schema(gaze=gaze)
    assert_matches_reference(features, recording, gaze=gaze)


@settings(max_examples=15, deadline=None)
@given(layout=layouts(max_frames=150))
def test_a_10_hz_grid_in_blocks_gives_what_one_block_gives(layout):
    # A grid makes most lag frames sample frames (the all-pairs path) and t - 250 ms not
    # (the chosen-pairs path); small blocks take one path for everything.
    recording = random_recording(layout)
    times = recording.times_s[0] + np.arange(0.0, recording.duration_s, 0.1)
    whole = svm_features(recording, times, chunk_samples=10_000)
    for chunk in (1, 7, 40):
        part = svm_features(recording, times, chunk_samples=chunk)
        assert_array_equal(part.valid, whole.valid)
        assert_allclose(part.values, whole.values, rtol=1e-12, atol=1e-12)
        assert_array_equal(part.references, whole.references)
    assert_matches_reference(whole, recording, gaze=True)


@settings(max_examples=20, deadline=None)
@given(layout=layouts())
def test_the_432_vector_is_the_684_vector_without_gaze_columns(layout):
    recording = random_recording(layout)
    times = sample_times(np.random.default_rng(layout.seed), recording, 5)
    with_gaze = svm_features(recording, times)
    without = svm_features(recording, times, gaze=False)
    columns = with_gaze.schema.indices(without.schema.columns)
    assert_array_equal(without.values, with_gaze.values[:, columns])
    assert_array_equal(without.valid, with_gaze.valid[:, columns])
    assert_array_equal(without.primaries, with_gaze.primaries[:, 3:])
    assert with_gaze.without_gaze().schema == without.schema


@settings(max_examples=15, deadline=None)
@given(layout=layouts(max_frames=150))
def test_live_window_gives_the_whole_recordings_row(layout):
    recording = random_recording(layout)
    newest = float(recording.times_s[-1])
    window = input_window(recording, newest, SVM684.reach_s)
    live = svm_features(window, [newest])
    whole = svm_features(recording, [newest])
    assert live.values.shape == (1, 684)
    assert_array_equal(live.valid, whole.valid)
    assert_allclose(live.values, whole.values, rtol=1e-12, atol=1e-12)
    assert_array_equal(live.primaries, whole.primaries)


def test_schema_lengths_and_names():
    full, no_gaze = svm_schema(), svm_schema(gaze=False)
    assert len(full) == 684 and len(no_gaze) == 432
    assert full.name == "svm684" and no_gaze.name == "svm432"
    assert full.version == FEATURE_VERSION
    assert len(set(full.columns)) == 684 and len(set(no_gaze.columns)) == 432
    for name in ("gaze1.props.movable", "gaze1.angle", "gaze1.angle.d250", "gaze1.rhand_dist.d500",
                 "rhand2.gaze_dist.d1000", "lhand3.ref2.dist.d500", "rhand3.ref3.angle.d1000"):
        assert name in full.columns
    assert not any(c.startswith("gaze") or "gaze_dist" in c for c in no_gaze.columns)
    assert set(no_gaze.columns) < set(full.columns)
    # One primary slot: properties, five features with changes, three references.
    slot = full.columns[:76]
    assert slot[:8] == tuple(f"gaze1.props.{p}" for p in PROPERTIES)
    assert slot[8:12] == ("gaze1.angle", "gaze1.angle.d250", "gaze1.angle.d500", "gaze1.angle.d1000")
    assert slot[12] == "gaze1.gaze_dist" and slot[24] == "gaze1.rhand_dist"
    assert slot[28:36] == tuple(f"gaze1.ref1.props.{p}" for p in PROPERTIES)
    assert slot[36:44] == ("gaze1.ref1.dist", "gaze1.ref1.dist.d250", "gaze1.ref1.dist.d500", "gaze1.ref1.dist.d1000",
                           "gaze1.ref1.angle", "gaze1.ref1.angle.d250", "gaze1.ref1.angle.d500",
                           "gaze1.ref1.angle.d1000")
    assert full.columns[76] == "gaze2.props.movable" and full.columns[3 * 76] == "lhand1.props.movable"
    assert no_gaze.columns[0] == "lhand1.props.movable" and no_gaze.columns[72] == "lhand2.props.movable"


def test_schema_round_trips_and_checks_a_model_schema():
    full = svm_schema()
    assert FeatureSchema.from_dict(full.to_dict()) == full
    full.require_same(FeatureSchema.from_dict(full.to_dict()))
    with pytest.raises(HaraInputError, match="column 0 is 'lhand1.props.movable' instead of 'gaze1.props.movable'"):
        full.require_same(svm_schema(gaze=False), source="model.json")
    with pytest.raises(HaraInputError, match="trained on features of version 'hara-features-0'"):
        FeatureSchema("svm684", full.columns, "hara-features-0").require_same(full)
    with pytest.raises(HaraInputError, match="has no column 'gaze1.speed'"):
        full.index("gaze1.speed")
    with pytest.raises(HaraInputError, match="needs 'name' and 'version'"):
        FeatureSchema.from_dict({"name": "svm684", "columns": [1, 2]})


def test_empty_slots_and_times_before_the_start_are_zero_and_invalid():
    layout = Layout(seed=3, objects=1, frames=40, rate_hz=30.0, missing_fraction=0.0, gaze="none",
                    skeleton="full", aimed_gaze=False, hands_inside=False)
    recording = random_recording(layout)
    features = svm_features(recording, [recording.times_s[0] - 1.0, recording.times_s[-1]])
    assert not features.valid[0].any() and not features.values[0].any()
    assert (features.primaries[0] == -1).all()
    row = features.valid[1].reshape(9, 76)
    assert not row[:3].any()  # no gaze: the gaze slots are empty
    assert row[3, :8].all() and not row[4].any() and not row[5].any()  # one object: lhand1 only
    assert not row[3, 28:].any()  # and it has no other object to refer to
    assert features.primaries[1].tolist() == [-1, -1, -1, 0, -1, -1, 0, -1, -1]


def test_bad_sample_times_and_empty_windows_are_refused(recording):
    with pytest.raises(HaraInputError, match="Sample times must be a 1-D array of finite seconds"):
        svm_features(recording, [[0.0, 1.0]])
    with pytest.raises(HaraInputError, match="Sample times must be a 1-D array of finite seconds"):
        svm_features(recording, [0.0, np.nan])
    assert svm_features(recording, []).values.shape == (0, 684)


def test_a_recording_without_frames_gives_missing_rows(recording):
    empty = recording.window(100.0, 101.0)
    features = svm_features(empty, [0.0, 1.0])
    assert features.values.shape == (2, 684) and not features.valid.any() and not features.values.any()
