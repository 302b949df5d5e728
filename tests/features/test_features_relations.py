"""The vectors for any scene: every relation of the scene (``relations``) and the plain baseline (``positions``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hara import geometry
from hara.data.inputs import POSITIONS, RELATIONS, input_window
from hara.errors import HaraInputError
from hara.features.frames import frame_indices_at
from hara.features.relations import RELATION_LAGS_S, hand_joints, relation_features, relation_schema
from hara.models import create, load_model
from hara.recording_file import read_recording


@pytest.fixture(scope="module")
def session(sim_dir):
    return read_recording(sim_dir / "session_000.h5")


def test_the_columns_name_every_hand_object_and_object_pair_and_their_changes(session):
    scene = session.scene
    hands, objects = len(hand_joints(scene)), len(scene.objects)
    base = 3 * (hands + objects) + objects + hands * objects + objects * (objects - 1) // 2
    schema = relation_schema(scene)
    assert len(schema) == base * (1 + len(RELATION_LAGS_S))
    skeleton = scene.skeleton
    assert hand_joints(scene) == (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand),
                                  skeleton.index(skeleton.head))
    first, second = scene.object_names[:2]
    for name in (f"{skeleton.right_hand}.x", f"{first}.tilt", f"{skeleton.left_hand}~{first}.dist",
                 f"{first}~{second}.dist", f"{first}~{second}.dist/d0.25", f"{first}.z/d1"):
        assert name in schema.columns
    assert len(relation_schema(scene, "positions")) == 3 * (hands + objects) * 2


def test_the_values_are_the_poses_distances_and_their_changes_per_second(session):
    scene, skeleton = session.scene, session.scene.skeleton
    times = np.array([0.0, 3.0, 7.55, 12.0])
    features = relation_features(session, times)
    columns = features.schema.columns
    hand = skeleton.index(skeleton.right_hand)
    cup = 0
    name = scene.object_names[cup]
    for row, t in enumerate(times):
        now, before = frame_indices_at(session.times_s, [t, t - 0.5])
        joint_now = session.joint_poses[now, hand]
        assert features.values[row, columns.index(f"{skeleton.right_hand}.y")] == pytest.approx(joint_now[1])
        distance = float(geometry.point_box_distances(joint_now[:3], session.object_poses[now, cup], scene.sizes[cup]))
        assert features.values[row, columns.index(f"{skeleton.right_hand}~{name}.dist")] == pytest.approx(distance)
        change = columns.index(f"{name}.z/d0.5")
        if before < 0:  # the first sample has no past: its changes are missing
            assert not features.valid[row, change] and features.values[row, change] == 0.0
        else:
            expected = (session.object_poses[now, cup, 2] - session.object_poses[before, cup, 2]) / 0.5
            assert features.values[row, change] == pytest.approx(expected)
    assert features.valid[1:].mean() > 0.9


def test_a_live_window_gives_the_rows_of_the_whole_recording(session):
    for kind in (RELATIONS, POSITIONS):
        times = [4.0, 9.3]
        whole = kind.compute(session, times)
        for row, t in enumerate(times):
            window = kind.compute(input_window(session, t, kind.reach_s), [t])
            np.testing.assert_array_equal(window.values[0], whole.values[row])
            np.testing.assert_array_equal(window.valid[0], whole.valid[row])


def test_relation_models_train_save_load_and_refuse_another_scene(sim_split, session, tmp_path):
    for name in ("hgb_relations", "baseline"):
        model = create(name, max_iter=4, max_leaf_nodes=6).fit(sim_split.train)
        path = tmp_path / f"{name}.hara-model"
        model.save(path)
        loaded = load_model(path)
        np.testing.assert_allclose(loaded.scores(sim_split.validation), model.scores(sim_split.validation))
        fewer = dataclasses.replace(session.scene, objects=session.scene.objects[:-1])
        other = dataclasses.replace(session, scene=fewer, object_poses=session.object_poses[:, :-1])
        with pytest.raises(HaraInputError, match=f"The model '{name}'"):
            loaded.scores(loaded.input_kind.compute(other, [5.0]))
