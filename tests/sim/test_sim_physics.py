"""Physical plausibility of the simulated motion (on noise-free ground truth)."""

import numpy as np
import pytest
from scipy.signal import find_peaks

from hara.geometry import angles_between_normals, box_corners, inverse_transform_points, tilt_angles, transform_points
from hara.sim import Scenario, simulate_session_with_truth

RATE = 120.0


@pytest.fixture(scope="module")
def session():
    recording, truth = simulate_session_with_truth(duration_s=400.0, seed=4, scenario=Scenario().without_noise())
    return recording, truth


def held_frames(truth, count: int, objects: int) -> np.ndarray:
    held = np.zeros((count, objects), dtype=bool)
    since: dict[int, int] = {}
    for event in truth.events:
        frame = int(round(event.time_s * RATE))
        if event.kind == "grasp":
            since.setdefault(event.object_index, frame)
        elif event.object_index in since:
            held[since.pop(event.object_index) : frame + 1, event.object_index] = True
    for index, frame in since.items():
        held[frame:, index] = True
    return held


def test_objects_that_are_not_held_rest_on_a_plane_and_stay_put(session) -> None:
    recording, truth = session
    scene, poses = recording.scene, truth.object_poses
    held = held_frames(truth, len(recording), len(scene.objects))
    planes = [i for i, o in enumerate(scene.objects) if o.has("plane")]
    checked = 0
    for index, obj in enumerate(scene.objects):
        if not obj.has("movable"):
            continue
        free = np.nonzero(~held[:, index])[0]
        lowest = box_corners(poses[free, index], scene.sizes[index])[..., 2].min(axis=-1)
        gap = np.full(free.size, np.inf)
        for plane in planes:
            if plane == index:
                continue
            local = inverse_transform_points(poses[free, plane], poses[free, index, :3])
            above = (np.abs(local[:, 0]) <= scene.sizes[plane][0] / 2) & (
                np.abs(local[:, 1]) <= scene.sizes[plane][1] / 2
            )
            top = poses[free, plane, 2] + scene.sizes[plane][2] / 2
            gap = np.minimum(gap, np.where(above, np.abs(lowest - top), np.inf))
        assert gap.max() <= 0.01, obj.name
        consecutive = np.diff(free) == 1
        steps = np.linalg.norm(np.diff(poses[free, index, :3], axis=0), axis=1)[consecutive]
        assert steps.max() < 1e-9, obj.name
        checked += 1
    assert checked == 6
    # Held objects do move: the script really carries things around.
    assert held.any(axis=0).sum() >= 4


def test_hands_do_not_sink_into_the_tables(session) -> None:
    recording, truth = session
    scene = recording.scene
    joints = scene.skeleton.joints
    for hand in ("LHand", "RHand"):
        position = truth.joint_poses[:, joints.index(hand), :3]
        for table in (scene.index("table"), scene.index("bigtable")):
            local = inverse_transform_points(truth.object_poses[:, table], position)
            size = scene.sizes[table]
            over = (np.abs(local[:, 0]) <= size[0] / 2) & (np.abs(local[:, 1]) <= size[1] / 2)
            depth = size[2] / 2 - local[over, 2]
            assert depth.size == 0 or depth.max() <= 0.01


def test_arms_keep_their_length(session) -> None:
    recording, truth = session
    joints = recording.scene.skeleton.joints
    for side in "LR":
        shoulder, elbow, hand = (
            truth.joint_poses[:, joints.index(side + name), :3] for name in ("UArm", "FArm", "Hand")
        )
        upper = np.linalg.norm(elbow - shoulder, axis=1)
        lower = np.linalg.norm(hand - elbow, axis=1)
        assert np.ptp(upper) < 1e-9
        assert np.percentile(lower, 99.9) - np.median(lower) < 0.02  # the hand stays within reach


def test_each_reach_has_one_speed_peak(session) -> None:
    recording, truth = session
    joints = recording.scene.skeleton.joints
    peaks = []
    for event in truth.events:
        if event.kind != "grasp" or event.activity != "reaching":
            continue
        segment = int(truth.labels.segment_at(event.time_s - 1e-3))
        assert truth.labels.labels[segment] == "reaching"
        first = int(np.ceil(truth.labels.boundaries_s[segment] * RATE))
        last = int(np.floor(event.time_s * RATE)) + 1
        for side in event.hands:
            hand = truth.joint_poses[first:last, joints.index(side + "Hand"), :3]
            speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) * RATE
            if speed.sum() / RATE < 0.02:
                continue  # the hand was already there (it has just put the object down)
            found, _ = find_peaks(speed, prominence=0.05 * speed.max())
            peaks.append(found.size)
    assert len(peaks) > 30
    assert set(peaks) == {1}


def test_pouring_drinking_and_the_lid_turn_by_the_right_angles(session) -> None:
    recording, truth = session
    scene, labels = recording.scene, truth.labels
    frame_labels = labels.label_ids_at(recording.times_s)
    vocabulary = labels.vocabulary
    cup_tilt = np.degrees(tilt_angles(truth.object_poses[:, scene.index("cup"), 3:]))
    for label, low, high in (("pouring", 130, 160), ("drinking", 75, 110)):
        for start, end, name in zip(labels.starts_s, labels.ends_s, labels.labels, strict=True):
            if name == label:
                peak = cup_tilt[int(start * RATE) : int(end * RATE)].max()
                assert low <= peak <= high, (label, start, peak)
    assert cup_tilt[frame_labels == vocabulary.id("null")].max() < 1.0
    lid, base = scene.index("openable_lid"), scene.index("openable_base")
    lid_angle = np.degrees(angles_between_normals(truth.object_poses[:, lid, 3:], truth.object_poses[:, base, 3:]))
    assert set(np.unique(np.round(lid_angle[frame_labels == vocabulary.id("null")]))) <= set(range(0, 1)) | set(
        range(100, 121)
    )
    assert "opening" in labels.labels and "closing" in labels.labels


def test_a_closed_lid_sits_on_its_base(session) -> None:
    recording, truth = session
    scene = recording.scene
    lid, base = scene.index("openable_lid"), scene.index("openable_base")
    angle = angles_between_normals(truth.object_poses[:, lid, 3:], truth.object_poses[:, base, 3:])
    closed = angle < 1e-6
    assert closed.any()
    lid_in_base = inverse_transform_points(truth.object_poses[closed, base], truth.object_poses[closed, lid, :3])
    expected = scene.sizes[base][2] / 2 + scene.sizes[lid][2] / 2
    np.testing.assert_allclose(lid_in_base, np.tile([0.0, 0.0, expected], (closed.sum(), 1)), atol=1e-6)


def test_the_scrubber_tip_stays_on_the_scrubbed_surface(session) -> None:
    recording, truth = session
    scene, labels = recording.scene, truth.labels
    scrubber = scene.index("scrubber")
    size = scene.sizes[scrubber]
    ends = np.stack([transform_points(truth.object_poses[:, scrubber], [0.0, 0.0, s * size[2] / 2]) for s in (1, -1)])
    table_top = 0.75
    scrubbing = [
        (s, e) for s, e, n in zip(labels.starts_s, labels.ends_s, labels.labels, strict=True) if n == "scrubbing"
    ]
    assert scrubbing
    for start, end in scrubbing:
        middle = slice(int((start + 0.5 * (end - start)) * RATE), int((start + 0.6 * (end - start)) * RATE))
        lowest_end = ends[:, middle, 2].min(axis=0)
        # Either on a table top (radius above it) or inside the cup or bowl, below the rim.
        assert np.all(lowest_end < table_top + 0.12), (start, lowest_end.max())
