"""Datasets from session files: trimming, the thesis's time split, session and actor splits, inputs."""

from __future__ import annotations

import numpy as np
import pytest

from hara.data.datasets import (
    Dataset,
    SessionInfo,
    build_split,
    find_sessions,
    load_sessions,
    split_by_actor,
    split_by_session,
    split_by_time,
    split_dataset,
    trimmed_range,
)
from hara.errors import HaraInputError
from hara.features import sequence_inputs, svm_features
from hara.features.store import session_features
from hara.labels import LabelVocabulary
from hara.recording_file import read_recording


def test_trimmed_range_drops_leading_and_trailing_background():
    assert trimmed_range([0, 0, 3, 0, 2, 0, 0], 0) == slice(2, 5)
    assert trimmed_range([1, 0, 1], 0) == slice(0, 3)
    assert trimmed_range([0, 0], 0) == slice(0, 0)


@pytest.fixture(scope="module")
def full(sim_dir):
    return load_sessions(find_sessions(sim_dir), cache_dir=sim_dir / ".hara-cache")


def test_load_sessions_trims_each_session(full, sim_dir):
    assert [s.name for s in full.sessions] == ["session_000", "session_001"]
    assert [s.actor for s in full.sessions] == ["actor1", "actor2"]
    for index, session in enumerate(full.sessions):
        raw, _ = session_features(session.path, cache_dir=sim_dir / ".hara-cache")
        rows = full.session_ids == index
        active = np.flatnonzero(raw.label_ids != raw.vocabulary.background_id)
        np.testing.assert_array_equal(full.times_s[rows], raw.times_s[active[0]:active[-1] + 1])
        np.testing.assert_array_equal(full.label_ids[rows], raw.label_ids[active[0]:active[-1] + 1])
        assert full.label_ids[rows][0] != 0 and full.label_ids[rows][-1] != 0
        np.testing.assert_allclose(np.diff(full.times_s[rows]), 0.1, atol=1e-9)  # 10 Hz


def test_time_split_is_first_80_percent_of_each_session(full):
    split = split_by_time(full)
    assert split.how == {"split": "time", "train_fraction": 0.8}
    assert len(split.train) + len(split.validation) == len(full)
    for index in range(len(full.sessions)):
        train_times = split.train.times_s[split.train.session_ids == index]
        val_times = split.validation.times_s[split.validation.session_ids == index]
        assert train_times.max() < val_times.min()
        assert train_times.size / (train_times.size + val_times.size) == pytest.approx(0.8, abs=1e-3)
    np.testing.assert_array_equal(split.train.inputs("svm684").values,
                                  full.inputs("svm684").values[np.isin(np.arange(len(full)), _rows_of(full, split.train))])


def _rows_of(full, part):
    keys = {(s, round(t, 6)) for s, t in zip(full.session_ids, full.times_s, strict=True)}
    assert len(keys) == len(full)
    wanted = {(s, round(t, 6)) for s, t in zip(part.session_ids, part.times_s, strict=True)}
    return [i for i, key in enumerate(zip(full.session_ids, np.round(full.times_s, 6), strict=True)) if key in wanted]


def test_session_and_actor_splits(full):
    by_session = split_by_session(full, validation_sessions=["session_000"])
    assert set(by_session.validation.session_names) == {"session_000"}
    assert set(by_session.train.session_names) == {"session_001"}
    assert split_by_session(full).how["validation_sessions"] == ["session_001"]
    by_actor = split_by_actor(full)
    assert by_actor.how == {"split": "actor", "validation_actors": ["actor2"]}
    assert set(by_actor.validation.session_names) == {"session_001"}
    with pytest.raises(HaraInputError, match="Unknown session 'session_9'; the sessions are session_000, session_001"):
        split_by_session(full, validation_sessions=["session_9"])
    with pytest.raises(HaraInputError, match="Unknown actor 'bob'; the actors are actor1, actor2"):
        split_by_actor(full, validation_actors=["bob"])
    with pytest.raises(HaraInputError, match="must leave at least one session for training"):
        split_by_session(full, validation_sessions=["session_000", "session_001"])
    with pytest.raises(HaraInputError, match="Unknown split 'random'"):
        split_dataset(full, split="random")
    with pytest.raises(HaraInputError, match="takes no validation names"):
        split_dataset(full, split="time", validation=["session_000"])
    with pytest.raises(HaraInputError, match="training fraction must lie between 0 and 1"):
        split_by_time(full, train_fraction=1.5)


def test_inputs_of_every_kind_follow_the_samples(full):
    part = full.subset(np.array([5, 3, len(full) - 1]))  # out of order, two sessions
    recordings = [read_recording(s.path) for s in full.sessions]
    sequences = part.inputs("sequence")
    assert sequences.objects.shape[:2] == (3, 11)
    for row in range(3):
        recording = recordings[int(part.session_ids[row])]
        direct = sequence_inputs(recording, part.times_s[row:row + 1])
        np.testing.assert_array_equal(sequences.objects[row], direct.objects[0])
        np.testing.assert_array_equal(sequences.gaze[row], direct.gaze[0])
        features = svm_features(recording, part.times_s[row:row + 1])
        np.testing.assert_allclose(part.inputs("svm684").values[row], features.values[0], rtol=1e-6, atol=1e-6)
    no_gaze = part.inputs("svm432")
    assert no_gaze.values.shape == (3, 432)
    # A subset of a subset keeps the sequences it already computed.
    again = part.subset([2])
    assert "sequence" in again.computed
    np.testing.assert_array_equal(again.inputs("sequence").objects[0], sequences.objects[2])
    with pytest.raises(HaraInputError, match="Unknown input kind 'pixels'"):
        part.inputs("pixels")


def test_runs_split_at_sessions_and_gaps(full):
    split = split_by_time(full)
    runs = split.validation.runs()
    assert len(runs) == 2
    assert sum(r.size for r in runs) == len(split.validation)
    gappy = full.subset(np.r_[0:50, 80:120])
    assert [r.size for r in gappy.runs()] == [50, 40]


def test_dataset_validates_its_arrays():
    vocabulary = LabelVocabulary()
    with pytest.raises(HaraInputError, match="one shape"):
        Dataset(vocabulary, (SessionInfo("a"),), np.zeros(2, dtype=int), np.zeros(3), np.zeros(2, dtype=int))
    with pytest.raises(HaraInputError, match=r"label ids must lie in 0\.\.7"):
        Dataset(vocabulary, (SessionInfo("a"),), np.zeros(1, dtype=int), np.zeros(1), np.array([8]))
    with pytest.raises(HaraInputError, match="has no file to compute 'sequence' inputs from"):
        Dataset(vocabulary, (SessionInfo("a"),), np.zeros(1, dtype=int), np.zeros(1), np.array([1])).inputs("sequence")


def test_find_sessions_and_build_split_errors(tmp_path, sim_dir):
    with pytest.raises(HaraInputError, match="no such file or folder"):
        find_sessions(tmp_path / "missing")
    with pytest.raises(HaraInputError, match="no session files"):
        find_sessions(tmp_path)
    (tmp_path / "notes.h5").write_bytes(b"not hdf5")
    with pytest.raises(HaraInputError, match="no session files"):
        find_sessions(tmp_path)
    split = build_split(sim_dir, cache_dir=sim_dir / ".hara-cache", split="session")
    assert split.how["rate_hz"] == 10.0


def test_unlabeled_and_mismatched_sessions_are_refused(tmp_path, recording):
    import dataclasses

    from hara.labels import Segments
    from hara.recording_file import write_recording

    write_recording(tmp_path / "plain.h5", dataclasses.replace(recording, labels=None))
    with pytest.raises(HaraInputError, match="plain.h5: the session has no labels"):
        load_sessions([tmp_path / "plain.h5"])
    write_recording(tmp_path / "a.h5", recording)
    other = LabelVocabulary(("idle", "reaching", "placing"), "idle")
    duration = float(recording.times_s[-1])
    relabeled = Segments.from_labels([0.0, duration / 2, duration], ["idle", "placing"], other)
    write_recording(tmp_path / "b.h5", dataclasses.replace(recording, labels=relabeled))
    with pytest.raises(HaraInputError, match=r"b.h5: the session's labels \['idle', 'reaching', 'placing'\]"):
        load_sessions([tmp_path / "a.h5", tmp_path / "b.h5"])
    idle = Segments.from_labels([0.0, duration], ["null"])
    write_recording(tmp_path / "c.h5", dataclasses.replace(recording, labels=idle))
    with pytest.raises(HaraInputError, match="c.h5: the session holds only the background label 'null'"):
        load_sessions([tmp_path / "c.h5"])
