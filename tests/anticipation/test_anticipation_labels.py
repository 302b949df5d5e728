"""A lab's own labels on the thesis's samplers: the sampler map, relabeled futures, the fallback."""

from __future__ import annotations

import numpy as np
import pytest

from hara.anticipation import Anticipator
from hara.anticipation.labels import FallbackSampler, LabelSamplers, SamplerMap
from hara.anticipation.samplers import null_trajectory
from hara.anticipation.trajectories import MOVES, Trajectories
from hara.data.datasets import Dataset, SessionInfo
from hara.errors import HaraInputError
from hara.features import SvmFeatures
from hara.labels import LabelVocabulary
from hara.models import create
from hara.recording_file import read_recording

LAB = LabelVocabulary(("idle", "approach", "grasp", "put_down", "wipe"), "idle")


@pytest.fixture(scope="module")
def lab_model():
    """hgb on random vectors with a lab's labels: its scores are arbitrary, its vocabulary is the point."""
    rng = np.random.default_rng(0)
    values = rng.normal(size=(200, 684)).astype(np.float32)
    labels = rng.integers(0, len(LAB), size=200)
    data = Dataset(vocabulary=LAB, sessions=(SessionInfo("s"),), session_ids=np.zeros(200, dtype=np.int64),
                   times_s=np.arange(200) / 10, label_ids=labels, computed={"svm684": SvmFeatures.from_values(values)})
    return create("hgb", max_iter=3, max_leaf_nodes=4).fit(data)


@pytest.fixture(scope="module")
def session(sim_split):
    return read_recording(sim_split.validation.sessions[int(sim_split.validation.session_ids[0])].path)


def test_the_thesis_labels_map_by_name_and_the_background_is_null():
    vocabulary = LabelVocabulary(("null", "reaching", "placing", "wiping"), "null")
    samplers = LabelSamplers.of(vocabulary)
    assert samplers.labels_of == {"reaching": (1,), "placing": (2,), "null": (0,)}
    assert samplers.uncovered == ("wiping",)


def test_a_sampler_map_is_read_from_yaml_with_null_as_the_null_sampler(tmp_path):
    path = tmp_path / "samplers.yaml"
    path.write_text("samplers:\n  approach: reaching\n  grasp: reaching\n  put_down: placing\n  idle: null\n")
    mapping = SamplerMap.read(path)
    assert dict(mapping.activity_of) == {"approach": "reaching", "grasp": "reaching", "put_down": "placing",
                                         "idle": "null"}
    samplers = LabelSamplers.of(LAB, mapping)
    assert samplers.labels_of == {"reaching": (1, 2), "placing": (3,), "null": (0,)}
    assert samplers.uncovered == ("wipe",)


@pytest.mark.parametrize(("text", "message"), [
    ("samplers:\n  approach: flying\n", "mapped to 'flying', which is no sampler"),
    ("approach: reaching\n", "needs a 'samplers:' mapping"),
    ("samplers: []\n", "needs a 'samplers:' mapping"),
    ("samplers:\n  approach: [reaching]\n", "line 2: labels and samplers must be names"),
])
def test_a_bad_sampler_map_is_refused_in_one_line(tmp_path, text, message):
    path = tmp_path / "samplers.yaml"
    path.write_text(text)
    with pytest.raises(HaraInputError, match=message):
        SamplerMap.read(path)


def test_a_map_naming_a_label_the_model_lacks_is_refused():
    with pytest.raises(HaraInputError, match="the model has no label 'reach'; its labels are idle, approach"):
        LabelSamplers.of(LAB, SamplerMap({"reach": "reaching"}, source="samplers.yaml"))


def test_futures_are_named_and_scored_by_the_lab_labels_they_stand_for(lab_model, session):
    mapping = SamplerMap({"approach": "reaching", "grasp": "reaching", "put_down": "placing", "idle": "null"})
    anticipator = Anticipator(lab_model, sampler_map=mapping)
    assert anticipator.uncovered == ("wipe",)
    found: set[str] = set()
    for t in np.arange(5.0, session.duration_s - 2.0, 2.0):
        result = anticipator.anticipate(session, float(t), seed=int(t))
        names = result.trajectories.activities
        assert set(names) <= {"approach", "grasp", "put_down", "idle"}
        # Reaching futures stand for two labels: each appears as often as the other, with the same poses.
        approach = [i for i, a in enumerate(names) if a == "approach"]
        grasp = [i for i, a in enumerate(names) if a == "grasp"]
        assert len(approach) == len(grasp)
        for a, g in zip(approach, grasp, strict=True):
            np.testing.assert_array_equal(result.trajectories.poses[a], result.trajectories.poses[g])
        assert np.all(result.label_ids >= 0) and np.all(np.isfinite(result.scores))
        assert [r.label for r in result.ranked] == [LAB.names[i] for i in result.ranked_label_ids()[:3]]
        found |= set(names)
    assert {"approach", "grasp", "idle"} <= found


def test_without_a_map_a_lab_model_has_only_the_null_future_and_says_which_labels_it_lacks(lab_model, session):
    anticipator = Anticipator(lab_model)
    assert anticipator.uncovered == ("approach", "grasp", "put_down", "wipe")
    result = anticipator.anticipate(session, 10.0, seed=1)
    assert result.trajectories.activities == ("idle",)


def test_the_fallback_takes_only_the_uncovered_labels_from_the_library(session):
    from hara.anticipation import scene_state
    from hara.anticipation.rollout import future_times

    times = future_times(1.0)
    state = scene_state(session, 10.0)

    def library(state, rng, times_s, horizon_s, activities):
        hand = state.hands[0]
        poses = np.broadcast_to(state.joints[hand], (2, times_s.size, 7)).copy()
        replayed = Trajectories(("wipe", "approach"), np.full(2, MOVES.index("hand")), np.full(2, -1),
                                np.full(2, hand), times_s, poses)
        return Trajectories.concat([replayed, null_trajectory(times_s)], times_s)

    def primary(state, rng, times_s, horizon_s, activities):
        return null_trajectory(times_s)

    sampler = FallbackSampler(primary, library, ("wipe",))
    out = sampler(state, np.random.default_rng(0), times, 1.0, ("null",))
    assert out.activities == ("null", "wipe")


def test_the_evaluation_falls_back_to_training_motion_for_unmapped_labels_and_says_so(sim_dir, tmp_path):
    from hara.data.datasets import build_split
    from hara.evaluation.anticipation_report import run_anticipation
    from hara.recording_file import write_recording
    from hara.sim.lab_like import lab_like

    paths = []
    for name in ("session_000.h5", "session_001.h5"):
        for k, take in enumerate(lab_like(read_recording(sim_dir / name), take_s=20.0)):
            paths.append(tmp_path / f"{name[:-3]}_{k}.h5")
            write_recording(paths[-1], take)
    split = build_split(train=paths[:-2], test=paths[-2:], trim=False)
    model = create("hgb", max_iter=4, max_leaf_nodes=6).fit(split.train)
    notes: list[str] = []
    mapping = SamplerMap({"approach": "reaching", "put": "placing"})
    rows = run_anticipation([model], split, data_driven=False, direct_model=None, sampler_map=mapping,
                            say=notes.append)
    assert len(notes) == 1 and "no sampler makes futures of pour, drink" in notes[0]
    row = rows[0]
    assert 0.0 <= row.top_k_accuracy() <= 1.0
    named = {split.train.vocabulary.names[i] for i in row.ranked_ids[row.ranked_ids >= 0]}
    assert "idle" in named and named <= set(split.train.vocabulary.names)
