"""Snapshots write the objects' names and draw stand-in joints as such (issue 18, item 11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hara.recording import Recording
from hara.scene import Scene, SceneObject, Skeleton, default_scene
from hara.viz.shapes import bone_pairs
from hara.viz.snapshot import render_snapshot
from hara_testing import make_recording

REAL_CSV = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real"
            / "optitrack_motive_csv_pool_experiment" / "optitrack_2019-12-02_original_motive_format.csv")


def texts(figure) -> list[str]:  # noqa: ANN001  (a matplotlib Figure)
    return [t.get_text() for ax in figure.axes for t in ax.texts]


def hand_scene() -> Scene:
    objects = (
        SceneObject(1, "cup", "cup", "cylinder", (0.08, 0.08, 0.1), (0.9, 0.9, 0.95, 1.0), ("movable",)),
        SceneObject(2, "bowl", "bowl", "cube", (0.2, 0.2, 0.065), (0.9, 0.6, 0.2, 1.0), ("movable",)),
        SceneObject(3, "far away", "box", "cube", (0.1, 0.1, 0.1), (0.5, 0.5, 0.5, 1.0), ("movable",)),
    )
    skeleton = Skeleton(joints=("RFArm", "RHand"), head=None, left_hand=None, right_hand="RHand",
                        rigid_bodies={"RFArm": 8, "RHand": 7})
    return Scene(objects, skeleton)


def hand_recording(frames: int = 120) -> Recording:
    times = np.arange(frames) / 120.0
    objects = np.zeros((frames, 3, 7))
    objects[..., 6] = 1.0
    objects[:, :, :3] = [[0.0, 0.0, 1.0], [0.3, 0.0, 1.0], [5.0, 5.0, 1.0]]
    joints = np.zeros((frames, 2, 7))
    joints[..., 6] = 1.0
    joints[:, :, :3] = [[-0.5, 0.6, 1.3], [0.1, 0.1, 1.2]]  # pivots 0.9 m apart: no limb
    return Recording(hand_scene(), times, objects, joints, source="import")


def test_objects_in_view_are_named_and_those_outside_are_not():
    figure = render_snapshot(hand_recording(), 0.5)
    written = texts(figure)
    assert "cup" in written and "bowl" in written
    assert "far away" not in written


def test_stand_in_joints_are_named_and_get_no_bone():
    recording = hand_recording()
    assert bone_pairs(recording.scene.skeleton).shape == (0, 2)
    figure = render_snapshot(recording, 0.5)
    assert {"RHand (stand-in)", "RFArm (stand-in)"} <= set(texts(figure))
    ax = figure.axes[0]
    _, legend = ax.get_legend_handles_labels()
    assert "joint stand-ins (rigid bodies)" in legend


def test_a_stand_in_next_to_real_joints_keeps_only_the_real_bones():
    skeleton = Skeleton(rigid_bodies={"RHand": 7})
    names = [(skeleton.joints[a], skeleton.joints[b]) for a, b in bone_pairs(skeleton)]
    assert ("RFArm", "RHand") not in names and ("LFArm", "LHand") in names
    assert len(names) == 11


def test_simulated_scenes_are_named():
    recording = make_recording(240)
    figure = render_snapshot(recording, 1.0)
    written = set(texts(figure))
    assert written & set(default_scene().object_names)
    assert not any(text.endswith("(stand-in)") for text in written)


def test_names_do_not_cover_each_other():
    recording = hand_recording()
    objects = recording.object_poses.copy()
    objects[:, 1, :3] = [0.02, 0.0, 1.0]  # the bowl right next to the cup
    recording = Recording(recording.scene, recording.times_s, objects, recording.joint_poses)
    figure = render_snapshot(recording, 0.5)
    renderer = figure.canvas.get_renderer()
    boxes = {t.get_text(): t.get_window_extent(renderer) for t in figure.axes[0].texts}
    assert not boxes["cup"].overlaps(boxes["bowl"])


def test_an_imported_motive_take_is_drawn_with_its_body_names():
    if not REAL_CSV.is_file():
        pytest.skip(f"{REAL_CSV} is not there (../shared/data/real is absent or incomplete)")
    from hara.importers import import_motive_csv

    recording = import_motive_csv(REAL_CSV).recording
    figure = render_snapshot(recording, 10.0)
    assert {"Right Hand", "Right Forearm", "Right Upper Arm", "Cue Stick", "Cue Ball 1"} <= set(texts(figure))
