"""Thesis 6.4's evaluation: samples at 1 Hz, future labels, top-k counting, direct models, the motion library."""

from __future__ import annotations

import numpy as np
import pytest

from hara.anticipation import Anticipator
from hara.anticipation.datadriven import MotionLibrary
from hara.anticipation.state import scene_state
from hara.anticipation.trajectories import MOVES
from hara.data.datasets import Dataset, SessionInfo
from hara.errors import HaraInputError
from hara.evaluation.anticipation import (
    AnticipationEvaluation,
    AnticipationSamples,
    anticipation_samples,
    anticipation_table,
    direct_training_set,
    evaluate_direct,
    evaluate_sampled,
    future_label_rows,
)
from hara.features.frames import frame_indices_at
from hara.labels import LabelVocabulary
from hara.models import create
from hara.recording_file import read_recording

VOCABULARY = LabelVocabulary(("null", "reaching", "placing"), "null")


def _dataset(times_by_session, labels_by_session):
    ids = np.concatenate([np.full(len(t), i) for i, t in enumerate(times_by_session)])
    return Dataset(vocabulary=VOCABULARY, sessions=tuple(SessionInfo(f"s{i}") for i in range(len(times_by_session))),
                   session_ids=ids, times_s=np.concatenate(times_by_session),
                   label_ids=np.concatenate(labels_by_session))


def test_future_rows_stay_in_their_session_and_samples_lie_on_the_1_hz_grid():
    times = [np.round(np.arange(20, 45) / 10, 6), np.round(np.arange(0, 12) / 10, 6)]
    labels = [np.arange(25) % 3, np.arange(12) % 3]
    data = _dataset(times, labels)
    future = future_label_rows(data, 1.0)
    assert future[0] == 10 and data.times_s[future[0]] == pytest.approx(3.0)
    assert (future[:25] < 25).all() and future[15] == -1 and future[14] == 24
    assert future[25] == 35 and future[26] == 36 and future[27] == -1
    samples = anticipation_samples(data)
    np.testing.assert_allclose(samples.times_s, [2.0, 3.0, 0.0])
    np.testing.assert_array_equal(samples.session_ids, [0, 0, 1])
    np.testing.assert_array_equal(samples.future_label_ids, data.label_ids[future[samples.rows]])
    with pytest.raises(HaraInputError, match="too short"):
        anticipation_samples(data, horizon_s=5.0)


def test_the_direct_training_set_carries_the_label_a_horizon_later():
    data = _dataset([np.round(np.arange(0, 30) / 10, 6)], [np.repeat([0, 1, 2], 10)])
    direct = direct_training_set(data, 1.0)
    assert len(direct) == 20
    np.testing.assert_array_equal(direct.label_ids, np.repeat([1, 2], 10))
    np.testing.assert_allclose(direct.times_s, data.times_s[:20])


def test_top_k_counting_and_json_fields():
    truth = np.array([0, 1, 2, 1])
    ranked = np.array([[0, 1, -1], [2, 0, 1], [1, 0, -1], [0, 2, -1]])
    by_trajectory = np.array([[0, 0, 1], [2, 2, 2], [1, 1, 0], [0, 2, 2]])
    samples = AnticipationSamples(np.zeros(4, dtype=np.int64), np.arange(4.0), truth, np.arange(4),
                                  current_label_ids=np.array([0, 0, 1, 1]))
    row = AnticipationEvaluation(
        name="x", method="sampled", vocabulary=VOCABULARY, horizon_s=1.0, true_ids=truth, ranked_ids=ranked,
        trajectory_ranked_ids=by_trajectory, latency_s=np.array([0.010, 0.020, 0.030, 0.040]),
        trajectories_per_step=np.array([6, 6, 7, 7]), samples=samples, ranked_scores=np.zeros((4, 3)),
        ranked_objects=np.full((4, 3), -1), ranked_joints=np.full((4, 3), -1),
        ranked_poses=np.full((4, 3, 2, 7), np.nan), step_times_s=np.array([0.5, 1.0]),
        labels_possible=np.array([2, 3, 2, 2]))
    assert row.top_k_accuracy() == pytest.approx(0.5)
    assert row.top_k_accuracy(trajectories=True) == pytest.approx(0.25)
    data = row.to_dict()
    assert data["top3_accuracy"] == pytest.approx(0.5) and data["top3_accuracy_trajectories"] == pytest.approx(0.25)
    # top-1: [0, 2, 1, 0] against [0, 1, 2, 1]: only null right.
    assert data["per_class_f1"] == {"null": pytest.approx(2 / 3), "reaching": 0.0, "placing": 0.0}
    assert data["top1_macro_f1"] == pytest.approx(2 / 9)
    assert data["latency_ms"]["p50"] == pytest.approx(25.0) and data["latency_ms"]["p99"] == pytest.approx(39.7)
    assert data["mean_trajectories"] == pytest.approx(6.5) and data["n_samples"] == 4
    # The change samples (the label 1 s later differs from now's): 1 (0 -> 1) and 2 (1 -> 2).
    np.testing.assert_array_equal(samples.changes, [False, True, True, False])
    assert data["change_samples"] == 2 and data["change_top3_accuracy"] == pytest.approx(0.5)
    assert data["change_top1_accuracy"] == 0.0 and data["change_top1_macro_f1"] == 0.0
    assert data["labels_possible"] == pytest.approx(2.25)
    # One segment start (step 2, label 1), not ranked first by the step before it.
    np.testing.assert_array_equal(row.lead_times_s(), [0.0])
    assert data["median_lead_s"] is None and data["anticipated_starts"] == 0.0
    table = anticipation_table([row])
    assert "| x | 0.500 | 2.2 | 0.222 | 0.500 | 0.000 | 0 (0 %) | 0.67 | 0.00 | 0.00 | 25.0 |" in table
    assert "changes (2): top-3" in table


def test_the_lead_time_runs_from_the_earliest_step_that_already_ranked_the_next_label_first():
    current = np.array([0, 0, 0, 1, 1, 1, 2, 0, 0, 1])
    top1 = np.array([0, 1, 1, 1, 2, 2, 2, 0, 1, 1])
    sessions = np.array([0, 0, 0, 0, 0, 0, 0, 0, 1, 1])  # the last two: another session
    times = np.array([0.0, 1, 2, 3, 4, 5, 6, 7, 0, 1])
    samples = AnticipationSamples(sessions, times, current, np.arange(10), current_label_ids=current)
    ranked = np.stack([top1, np.full(10, -1), np.full(10, -1)], axis=1)
    row = AnticipationEvaluation(
        name="y", method="direct", vocabulary=VOCABULARY, horizon_s=1.0, true_ids=current, ranked_ids=ranked,
        trajectory_ranked_ids=ranked, latency_s=np.zeros(10), trajectories_per_step=np.zeros(10, dtype=np.int64),
        samples=samples, ranked_scores=np.zeros((10, 3)), ranked_objects=np.full((10, 3), -1),
        ranked_joints=np.full((10, 3), -1), ranked_poses=np.full((10, 3, 2, 7), np.nan),
        step_times_s=np.array([0.5, 1.0]))
    # Starts: step 3 (label 1, first by steps 1-2: 2 s ahead), step 6 (label 2, by steps 4-5: 2 s),
    # step 7 (label 0: step 6 ranked 2, 0 s), step 9 (label 1, by step 8 of the same session: 1 s).
    np.testing.assert_array_equal(row.lead_times_s(), [2.0, 2.0, 0.0, 1.0])
    assert row.median_lead_s() == (2.0, 0.75)


@pytest.fixture(scope="module")
def svm(sim_split):
    return create("svm").fit(sim_split.train)


def test_sampled_and_direct_rows_on_simulated_sessions(svm, sim_split):
    samples = anticipation_samples(sim_split.validation)
    assert len(samples) >= 20
    row = evaluate_sampled(Anticipator(svm), sim_split.validation, samples=samples)
    data = row.to_dict()
    assert 0.0 <= data["top1_macro_f1"] <= 1.0 and 0.0 <= data["top3_accuracy"] <= 1.0
    assert data["top3_accuracy"] >= data["top3_accuracy_trajectories"] - 1e-12
    assert (row.trajectories_per_step >= 2).all()  # at least one activity and null, always
    filled = row.ranked_ids >= 0
    assert filled[:, 0].all() and np.all(np.isfinite(row.ranked_scores[filled]))
    moved = (row.ranked_objects >= 0) | (row.ranked_joints >= 0)
    assert np.isfinite(row.ranked_poses[moved]).all()
    again = evaluate_sampled(Anticipator(svm), sim_split.validation, samples=samples)
    np.testing.assert_array_equal(again.ranked_ids, row.ranked_ids)  # seeds come from the sample times
    direct = create("hgb", max_iter=10, max_leaf_nodes=8).fit(direct_training_set(sim_split.train, 1.0))
    direct_row = evaluate_direct(direct, sim_split.validation, samples=samples)
    assert direct_row.method == "direct" and (direct_row.ranked_ids >= 0).all()
    assert len(set(map(tuple, np.sort(direct_row.ranked_ids, axis=1)))) >= 1
    assert np.all(np.diff(direct_row.ranked_scores, axis=1) <= 0)
    with pytest.raises(HaraInputError, match="trained with the labels"):
        other = Dataset(vocabulary=VOCABULARY, sessions=sim_split.validation.sessions,
                        session_ids=sim_split.validation.session_ids[:3], times_s=sim_split.validation.times_s[:3],
                        label_ids=np.zeros(3, dtype=np.int64))
        evaluate_sampled(Anticipator(svm), other)


def test_the_motion_library_replays_a_training_state_s_own_future(svm, sim_split):
    anticipator = Anticipator(svm)
    library = MotionLibrary.from_dataset(sim_split.train, anticipator.times_s, 1.0, neighbours=5)
    assert len(library) > 100 and library.descriptors.shape[0] == len(library)
    train = sim_split.train
    # A training moment where an object is carried: its own stored future comes back first.
    carried = np.flatnonzero(library.moves == MOVES.index("object"))
    assert carried.size
    row = int(carried[carried.size // 2])
    session, t = int(library.source_sessions[row]), float(library.source_times_s[row])
    recording = read_recording(train.sessions[session].path)
    state = scene_state(recording, t)
    trajectories = library(state, np.random.default_rng(0), anticipator.times_s, 1.0, anticipator.activities)
    assert trajectories.activities[-1] == "null" and len(trajectories) == 6
    assert library.nearest(library.descriptors[row], 1)[0] == row
    assert trajectories.activities[0] == library.activities[row]
    obj = int(library.object_index[row])
    assert trajectories.moves[0] == MOVES.index("object") and trajectories.object_index[0] == obj
    later = recording.object_poses[frame_indices_at(recording.times_s, [t + 1.0])[0]]
    np.testing.assert_allclose(trajectories.poses[0, -1, :3], later[obj, :3], atol=1e-4)
    with pytest.raises(HaraInputError, match="holds 1 s of motion"):
        library(state, np.random.default_rng(0), anticipator.times_s[:3], 0.3, anticipator.activities)


def test_a_row_that_ranks_nothing_right_where_others_do_is_said():
    from hara.evaluation.anticipation_report import silent_failures

    truth = np.array([0, 1, 2, 1])
    samples = AnticipationSamples(np.zeros(4, dtype=np.int64), np.arange(4.0), truth, np.arange(4))

    def row(name: str, ranked: np.ndarray) -> AnticipationEvaluation:
        return AnticipationEvaluation(
            name=name, method="sampled", vocabulary=VOCABULARY, horizon_s=1.0, true_ids=truth, ranked_ids=ranked,
            trajectory_ranked_ids=ranked, latency_s=np.zeros(4), trajectories_per_step=np.ones(4, dtype=np.int64),
            samples=samples, ranked_scores=np.zeros(ranked.shape), ranked_objects=np.full(ranked.shape, -1),
            ranked_joints=np.full(ranked.shape, -1), ranked_poses=np.full(ranked.shape + (2, 7), np.nan),
            step_times_s=np.array([0.5, 1.0]))

    good = row("a", np.array([[0, -1], [1, -1], [0, -1], [1, -1]]))  # 3 of 4
    garbage = row("a x b prior", np.array([[1, 2], [0, 2], [1, 0], [0, 2]]))  # none
    (line,) = silent_failures([good, garbage])
    assert line == ("note: 'a x b prior' ranks the true label among its 2 best at none of the 4 steps, where 'a' "
                    "does at 75 %: its parts do not fit together (check the labels each part was trained on)")
    assert silent_failures([good]) == [] and silent_failures([garbage]) == []


def test_persistence_needs_the_label_now():
    from hara.evaluation.anticipation import evaluate_persistence

    samples = AnticipationSamples(np.zeros(2, dtype=np.int64), np.arange(2.0), np.array([0, 1]), np.arange(2))
    data = _dataset([np.round(np.arange(0, 30) / 10, 6)], [np.repeat([0, 1, 2], 10)])
    with pytest.raises(HaraInputError, match="Persistence needs each sample's label now"):
        evaluate_persistence(data, samples=samples)
