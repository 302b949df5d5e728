"""Rollout, batch scoring and the anticipator on small simulated sessions."""

from __future__ import annotations

import numpy as np
import pytest

from hara import geometry
from hara.anticipation import Anticipator, input_offsets, rollout_recording, scene_state, seed_for_time
from hara.anticipation.rollout import BLOCK_S, future_times
from hara.anticipation.samplers import sample_trajectories
from hara.anticipation.trajectories import MOVES
from hara.data.inputs import SEQUENCE, SVM684
from hara.errors import HaraInputError
from hara.features.frames import frame_indices_at
from hara.models import create
from hara.recording import align_gaze
from hara.recording_file import read_recording


@pytest.fixture(scope="module")
def svm(sim_split):
    return create("svm").fit(sim_split.train)


@pytest.fixture(scope="module")
def session(sim_split):
    info = sim_split.validation.sessions[int(sim_split.validation.session_ids[0])]
    return read_recording(info.path)


def _busy_time(recording, label):
    """A time inside a segment of ``label`` (so that a candidate object is in hand)."""
    segments = recording.labels
    for start, end, name in zip(segments.starts_s, segments.ends_s, segments.labels, strict=True):
        if name == label and end - start > 1.0 and start > 2.0:
            return float(start + 0.5 * (end - start))
    raise AssertionError(f"no {label} segment")


def test_input_offsets_cover_the_svm_lags_and_the_sequence_steps():
    np.testing.assert_allclose(input_offsets(1.0), np.round(np.arange(0, 11) / 10, 9).tolist()[:8] + [0.75, 0.8, 0.9,
                                                                                                     1.0])
    half = input_offsets(0.5)
    assert half[0] == pytest.approx(-0.5) and half[-1] == pytest.approx(0.5) and 0.0 in half


def test_the_rolled_out_recording_moves_the_object_and_hand_and_holds_everything_else(session):
    t = _busy_time(session, "pouring")
    state = scene_state(session, t)
    times = future_times(1.0)
    trajectories = sample_trajectories(state, np.random.default_rng(0), times, 1.0)
    assert "pouring" in trajectories.activities
    rolled, sample_times = rollout_recording(session, state, trajectories, 1.0)
    np.testing.assert_allclose(sample_times, (np.arange(len(trajectories)) + 1) * BLOCK_S + 1.0)
    frames = frame_indices_at(rolled.times_s, sample_times)
    now = frame_indices_at(rolled.times_s, sample_times - 1.0)
    for k in range(len(trajectories)):
        end_objects, end_joints = rolled.object_poses[frames[k]], rolled.joint_poses[frames[k]]
        moved_object = int(trajectories.object_index[k]) if trajectories.moves[k] == MOVES.index("object") else -1
        if moved_object >= 0:
            np.testing.assert_allclose(end_objects[moved_object], trajectories.poses[k, -1])
            hand = int(trajectories.hand[k])
            grip_now = geometry.compose_poses(geometry.invert_poses(state.objects[moved_object]), state.joints[hand])
            grip_end = geometry.compose_poses(geometry.invert_poses(end_objects[moved_object]), end_joints[hand])
            np.testing.assert_allclose(grip_end[:3], grip_now[:3], atol=1e-9)
        others = [i for i in range(len(state.objects)) if i != moved_object]
        np.testing.assert_array_equal(end_objects[others], state.objects[others])
        # The block starts with the real current frame.
        np.testing.assert_array_equal(rolled.object_poses[now[k]], state.objects)
    # Gaze is the current gaze on every rolled-out frame.
    current = align_gaze(session.gaze, [t])
    aligned = rolled.aligned_gaze
    assert aligned.valid.all() == bool(current.valid[0])
    if current.valid[0]:
        np.testing.assert_allclose(aligned.origins, np.broadcast_to(current.origins[0], aligned.origins.shape))


def test_a_short_horizon_reads_the_recorded_past(session):
    t = _busy_time(session, "placing")
    state = scene_state(session, t)
    trajectories = sample_trajectories(state, np.random.default_rng(1), future_times(0.5), 0.5)
    rolled, sample_times = rollout_recording(session, state, trajectories, 0.5)
    past = frame_indices_at(rolled.times_s, sample_times[0] - 1.0)  # 0.5 s before now
    real = frame_indices_at(session.times_s, [t - 0.5])[0]
    np.testing.assert_array_equal(rolled.object_poses[past], session.object_poses[real])
    np.testing.assert_array_equal(rolled.joint_poses[past], session.joint_poses[real])


@pytest.mark.parametrize("label", ["pouring", "placing", "reaching"])
def test_batch_scoring_agrees_with_one_trajectory_at_a_time(svm, session, label):
    anticipator = Anticipator(svm)
    t = _busy_time(session, label)
    state, trajectories = anticipator.sample(session, t, np.random.default_rng(2))
    assert len(trajectories) > 1
    np.testing.assert_allclose(anticipator.score(session, state, trajectories),
                               anticipator.score_one_by_one(session, state, trajectories), rtol=1e-6, atol=1e-9)
    # The LSTMs' raw sequences, too.
    rolled, times = rollout_recording(session, state, trajectories, 1.0)
    batch = SEQUENCE.compute(rolled, times)
    single = SEQUENCE.concat([SEQUENCE.compute(*rollout_recording(session, state,
                                                                                 trajectories.take([k]), 1.0))
                            for k in range(len(trajectories))])
    for field in ("objects", "objects_valid", "joints", "joints_valid", "gaze", "gaze_valid"):
        np.testing.assert_array_equal(getattr(batch, field), getattr(single, field))


def test_anticipation_is_deterministic_given_the_seed_and_ranks_distinct_labels(svm, session):
    anticipator = Anticipator(svm)
    t = _busy_time(session, "pouring")
    a = anticipator.anticipate(session, t, seed=seed_for_time(t))
    b = anticipator.anticipate(session, t, seed=seed_for_time(t))
    assert a.labels == b.labels and [x.score for x in a.ranked] == [x.score for x in b.ranked]
    np.testing.assert_array_equal(np.nan_to_num(a.trajectories.poses), np.nan_to_num(b.trajectories.poses))
    assert 1 <= len(a.ranked) <= 3 and len(set(a.labels)) == len(a.labels)
    scores = [x.score for x in a.ranked]
    assert scores == sorted(scores, reverse=True)
    assert max(a.scores) == pytest.approx(scores[0])
    best = a.ranked[0]
    assert best.times_s.size == future_times(1.0).size
    if best.object is not None:
        assert best.object_poses.shape == (best.times_s.size, 7) and best.hand_poses.shape == best.object_poses.shape
    keep_all = Anticipator(svm, distinct=False, top_k=5).anticipate(session, t, seed=seed_for_time(t))
    assert [x.score for x in keep_all.ranked] == sorted(a.scores.tolist(), reverse=True)[:5]


def test_the_anticipator_refuses_bad_settings(svm, session):
    with pytest.raises(HaraInputError, match="horizon must be a positive"):
        Anticipator(svm, horizon_s=0.0)
    with pytest.raises(HaraInputError, match="top_k must be at least 1"):
        Anticipator(svm, top_k=0)
    with pytest.raises(HaraInputError, match="not fitted"):
        Anticipator(create("svm"))
    with pytest.raises(HaraInputError, match="no frame at or before"):
        Anticipator(svm).anticipate(session, -5.0)


def test_a_direct_prior_weighs_each_trajectory_by_its_label_s_belief(svm, sim_split, session):
    from hara.evaluation.anticipation import direct_training_set

    small = {"max_iter": 10, "max_leaf_nodes": 8}
    scorer = create("hgb", **small).fit(sim_split.train)
    future = direct_training_set(sim_split.train, 1.0)
    prior = create("hgb", **small).fit(future)
    frequencies = np.bincount(future.label_ids, minlength=len(future.vocabulary))
    weighed = Anticipator(scorer, prior=prior, class_prior=frequencies)
    plain = Anticipator(scorer)
    t = _busy_time(session, "placing")
    state, trajectories = plain.sample(session, t, np.random.default_rng(3))
    own = plain.score(session, state, trajectories)
    belief = prior.scores(prior.input_kind.compute(session, [t]))[0]
    ids = plain.label_ids(trajectories)
    expected = np.log(own) + np.log(belief[ids]) - np.log(frequencies[ids] / frequencies.sum())
    np.testing.assert_allclose(weighed.score(session, state, trajectories), expected, rtol=1e-9)
    np.testing.assert_allclose(weighed.score_one_by_one(session, state, trajectories), expected, rtol=1e-6)
    with pytest.raises(HaraInputError, match="needs probabilities from both models"):
        Anticipator(svm, prior=prior)


def test_current_inputs_equal_those_of_the_whole_recording(svm, sim_split, session):
    from hara.anticipation.anticipator import current_inputs

    times = sim_split.validation.times_s[sim_split.validation.session_ids == sim_split.validation.session_ids[0]]
    for t in times[::37]:
        np.testing.assert_array_equal(current_inputs(svm, session, float(t)).values,
                                      SVM684.compute(session, [float(t)]).values)


def test_a_prior_of_other_labels_or_malformed_frequencies_is_refused(sim_split):
    import dataclasses

    from hara.labels import LabelVocabulary

    small = {"max_iter": 5, "max_leaf_nodes": 4}
    scorer = create("hgb", **small).fit(sim_split.train)
    names = sim_split.train.vocabulary.names
    other = dataclasses.replace(sim_split.train, vocabulary=LabelVocabulary(tuple(f"x{n}" for n in names), "xnull"))
    prior = create("hgb", **small).fit(other)
    with pytest.raises(HaraInputError, match="The prior 'hgb' knows the labels"):
        Anticipator(scorer, prior=prior)
    with pytest.raises(HaraInputError, match="class_prior needs 8 non-negative frequencies"):
        Anticipator(scorer, prior=scorer, class_prior=[1.0, 2.0])


def test_the_step_seed_is_one_non_negative_int64_for_any_finite_time_and_session():
    from hara.anticipation.anticipator import SEED_MODULUS

    assert seed_for_time(12.3456) == 12_346 and seed_for_time(2.0, 3) == 2_000 + 3 * 1_000_003
    assert seed_for_time(-0.25) == SEED_MODULUS - 250  # a stream's first frames may precede its start
    assert seed_for_time(1e300, 7) == (int(round(1e300 * 1000.0)) + 7 * 1_000_003) % SEED_MODULUS
    for t, session in ((-1e12, -5), (0.0, 0), (3.5, 2**70)):
        seed = seed_for_time(t, session)
        assert 0 <= seed < SEED_MODULUS
        np.random.default_rng(seed)  # a valid seed
    with pytest.raises(HaraInputError, match="needs a finite time; got nan"):
        seed_for_time(float("nan"))
    with pytest.raises(HaraInputError, match="needs a finite time; got inf"):
        seed_for_time(float("inf"))


def test_the_one_loop_gives_each_step_what_the_step_gives(session, svm):
    from hara.anticipation import anticipate_step, anticipate_times

    anticipator = Anticipator(svm)
    times = np.array([3.0, 4.5, 6.0])
    steps = anticipate_times(anticipator, lambda _: session, [0, 2, 2], times)
    for row, (t, number) in enumerate(zip(times, (0, 2, 2), strict=True)):
        one = anticipate_step(anticipator, session, float(t), session=number)
        alone = anticipator.anticipate(session, float(t), seed=seed_for_time(t, number))
        assert one.labels == alone.labels
        np.testing.assert_array_equal(one.scores, alone.scores)
        np.testing.assert_array_equal(steps.ids[row, :len(one.ranked)], [a.label_id for a in one.ranked])
        np.testing.assert_array_equal(steps.scores[row, :len(one.ranked)], [a.score for a in one.ranked])
        assert steps.trajectory_counts[row] == len(one.trajectories) and steps.latency_s[row] > 0
    with pytest.raises(HaraInputError, match="2 session numbers for 3 anticipation times"):
        anticipate_times(anticipator, lambda _: session, [0, 0], times)


@pytest.mark.parametrize("horizon_s", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("gaze", [True, False])
def test_the_compiled_rollout_reads_what_the_rolled_out_recording_gives(session, horizon_s, gaze):
    from hara.anticipation.rollout import rollout_svm_inputs
    from hara.anticipation.samplers import SamplerConfig
    from hara.features.compiled import svm_features_of
    from hara.features.svm import svm_features

    for t in np.arange(5.0, float(session.times_s[-1]) - 3.0, 7.3):
        state = scene_state(session, float(t))
        trajectories = sample_trajectories(state, np.random.default_rng(seed_for_time(t)), future_times(horizon_s),
                                           horizon_s, SamplerConfig())
        rolled, sample_times = rollout_recording(session, state, trajectories, horizon_s)
        reference = svm_features(rolled, sample_times, gaze=gaze)
        compiled = svm_features_of(rollout_svm_inputs(session, state, trajectories, horizon_s, gaze=gaze),
                                   block_s=BLOCK_S, horizon_s=horizon_s)
        compiled = compiled if gaze else compiled.without_gaze()
        np.testing.assert_array_equal(compiled.times_s, sample_times)
        np.testing.assert_array_equal(compiled.valid, reference.valid)
        np.testing.assert_array_equal(compiled.primaries, reference.primaries)
        np.testing.assert_array_equal(compiled.references, reference.references)
        np.testing.assert_allclose(compiled.values, reference.values, rtol=1e-12, atol=1e-14)


@pytest.fixture(scope="module")
def hgb(sim_split):
    return create("hgb", max_iter=20).fit(sim_split.train)


# The SVM's compiled kernel sums its float32 products in another order than BLAS: scores agree to float32 rounding.
@pytest.mark.parametrize(("scorer", "rtol"), [("hgb", 1e-9), ("svm", 2e-5)])
def test_the_compiled_step_ranks_and_scores_as_the_reference(request, session, scorer, rtol, monkeypatch):
    anticipator = Anticipator(request.getfixturevalue(scorer))
    times = np.arange(4.0, float(session.times_s[-1]) - 2.0, 3.1)
    compiled = [anticipator.anticipate(session, float(t), seed=seed_for_time(t)) for t in times]
    monkeypatch.setenv("HARA_COMPILED", "0")
    reference = [anticipator.anticipate(session, float(t), seed=seed_for_time(t)) for t in times]
    for a, b in zip(compiled, reference, strict=True):
        assert a.labels == b.labels
        np.testing.assert_allclose(a.scores, b.scores, rtol=rtol)
        for x, y in zip(a.ranked, b.ranked, strict=True):
            for poses in ("object_poses", "hand_poses"):
                if getattr(y, poses) is not None:
                    np.testing.assert_array_equal(getattr(x, poses), getattr(y, poses))


def test_the_rollout_kernel_moves_objects_and_hands_as_the_reference_bit_for_bit(session):
    from hara.anticipation.rollout import hand_poses, rollout_svm_inputs
    from hara.anticipation.samplers import SamplerConfig

    skeleton = session.scene.skeleton
    feature_joints = [skeleton.index(name) for name in (skeleton.head, skeleton.left_hand, skeleton.right_hand)]
    checked = 0
    for t in np.arange(3.0, float(session.times_s[-1]) - 2.0, 2.3):
        state = scene_state(session, float(t))
        trajectories = sample_trajectories(state, np.random.default_rng(seed_for_time(t)), future_times(1.0), 1.0,
                                           SamplerConfig())
        inputs = rollout_svm_inputs(session, state, trajectories, 1.0)
        hands = hand_poses(state, trajectories)
        columns = np.searchsorted(trajectories.times_s, [0.5, 0.75, 1.0])
        future = inputs.joint_positions[1:].reshape(len(trajectories), 3, 3, 3)  # (K, the 3 future times, joint, xyz)
        moved_objects = inputs.object_poses[1:].reshape((len(trajectories), 3) + state.objects.shape)
        for k in range(len(trajectories)):
            for slot, joint in enumerate(feature_joints):
                moving = trajectories.moves[k] != MOVES.index("nothing") and joint == trajectories.hand[k]
                expected = hands[k, columns, :3] if moving else np.broadcast_to(state.joints[joint, :3], (3, 3))
                np.testing.assert_array_equal(future[k, :, slot], expected)
                checked += moving
            if trajectories.moves[k] == MOVES.index("object"):
                np.testing.assert_array_equal(moved_objects[k, :, trajectories.object_index[k]],
                                              trajectories.poses[k, columns])
    assert checked > 10


@pytest.mark.parametrize("present", [(0, 1, 2, 3, 4), (1,)])  # (1,): a prior that saw one label only
def test_labels_the_prior_or_the_scorer_never_saw_rank_below_those_they_saw(session, hgb, present):
    import copy

    from hara.anticipation.trajectories import Trajectories

    names = hgb.vocabulary_.names
    labels = len(names)
    counts = np.zeros(labels)
    counts[list(present)] = 100.0
    belief = np.zeros(labels)  # a prior trained without the other labels gives them 0
    belief[list(present)] = 1.0 / len(present)
    prior = copy.copy(hgb)
    prior.scores = lambda inputs: belief[None, :]  # type: ignore[method-assign]
    anticipator = Anticipator(hgb, prior=prior, class_prior=counts)
    times = future_times(1.0)
    trajectories = Trajectories.concat([Trajectories.of(name, "nothing", -1, -1, times,
                                                        np.full((1, times.size, 7), np.nan)) for name in names], times)
    state = scene_state(session, 10.0)
    own = np.full(labels, 0.5)
    never_scored = labels - 1  # a label the scorer never saw either: its own score is 0
    own[never_scored] = 0.0
    weighed = anticipator._weighed(session, state, own, trajectories)
    absent = [i for i in range(labels) if i not in present]
    # Each label the prior saw: log 0.5 + log(1 / n) - log(1 / n); one it never saw keeps the floor, undivided.
    np.testing.assert_allclose(weighed[list(present)], np.log(0.5))
    np.testing.assert_allclose(weighed[[i for i in absent if i != never_scored]], np.log(0.5) + np.log(1e-6))
    assert weighed[never_scored] == pytest.approx(2 * np.log(1e-6))
    assert weighed[absent].max() < weighed[list(present)].min()
    assert np.argsort(-weighed, kind="stable")[0] == present[0]
