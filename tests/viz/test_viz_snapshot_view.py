"""Where a snapshot looks: clipping to the view, the view box and the camera."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from hara.labels import Segments
from hara.recording import GazeStream, Recording
from hara.scene import default_scene
from hara.viz.shapes import clip_polygon_to_box, clip_segment_to_box
from hara.viz.snapshot import render_snapshot
from hara.viz.snapshot_scene import camera_azimuth_deg, draw_objects, ghost_frames, view_box

STANDING = {  # a person at the origin facing +x, metres
    "Hip": (0, 0, 1.0), "Ab": (0, 0, 1.1), "Chest": (0, 0, 1.3), "Neck": (0, 0, 1.45), "Head": (0, 0, 1.6),
    "LShoulder": (0, 0.18, 1.42), "LUArm": (0, 0.2, 1.3), "LFArm": (0, 0.2, 1.1), "LHand": (0.05, 0.2, 0.95),
    "RShoulder": (0, -0.18, 1.42), "RUArm": (0, -0.2, 1.3), "RFArm": (0, -0.2, 1.1), "RHand": (0.05, -0.2, 0.95),
}


def reaching_recording(direction=(1.0, 0.0)) -> Recording:
    """2 s: the right hand sweeps 60 cm along ``direction`` in the second second; a long table ahead."""
    scene = default_scene()
    frames = 240
    times = np.arange(frames) / 120.0
    joints = np.zeros((frames, len(scene.skeleton.joints), 7))
    joints[..., 6] = 1.0
    for j, name in enumerate(scene.skeleton.joints):
        joints[:, j, :3] = STANDING[name]
    sweep = np.clip(times - 1.0, 0.0, 1.0)[:, None] * 0.6 * np.array([*direction, 0.0])
    joints[:, scene.skeleton.index("RHand"), :3] += sweep
    objects = np.full((frames, len(scene.objects), 7), np.nan)
    objects[:, scene.index("bigtable")] = [0.7, 0.0, 0.74, 0, 0, 0, 1]  # 1.6 m long across the actor's front
    objects[:, scene.index("cup")] = [0.5, -0.2, 0.8, 0, 0, 0, 1]
    objects[:, scene.index("bowl")] = [4.0, 4.0, 0.8, 0, 0, 0, 1]  # far away: not framed
    gaze_times = np.arange(0, 2, 1 / 200)
    gaze = GazeStream(gaze_times, np.tile([0.05, 0, 1.6], (gaze_times.size, 1)),
                      np.tile([10.0, 0, 0.0], (gaze_times.size, 1)), np.ones(gaze_times.size))
    return Recording(scene, times, objects, joints, gaze=gaze,
                     labels=Segments.from_labels([0.0, 1.0, 2.0], ["null", "reaching"]))


def test_polygons_are_cut_at_the_box():
    square = np.array([[-1.0, -1.0, 0.5], [1.0, -1.0, 0.5], [1.0, 1.0, 0.5], [-1.0, 1.0, 0.5]])
    clipped = clip_polygon_to_box(square, [0.0, -0.5, 0.0], [2.0, 0.5, 1.0])
    assert clipped.min(axis=0).tolist() == [0.0, -0.5, 0.5] and clipped.max(axis=0).tolist() == [1.0, 0.5, 0.5]
    assert clipped.shape[0] == 4
    np.testing.assert_array_equal(clip_polygon_to_box(square, [-2, -2, 0], [2, 2, 1]), square)
    assert clip_polygon_to_box(square, [3, 3, 0], [4, 4, 1]).shape == (0, 3)
    assert clip_polygon_to_box(square, [-2, -2, 0.6], [2, 2, 1]).shape == (0, 3)  # the plane lies below


def test_segments_are_cut_at_the_box():
    np.testing.assert_allclose(clip_segment_to_box([-1, 0, 0], [3, 0, 0], [0, -1, -1], [2, 1, 1]),
                               [[0, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(clip_segment_to_box([0.5, 0.5, 0.5], [0.6, 0.5, 0.5], [0, 0, 0], [1, 1, 1]),
                               [[0.5, 0.5, 0.5], [0.6, 0.5, 0.5]])
    assert clip_segment_to_box([-1, 5, 0], [3, 5, 0], [0, -1, -1], [2, 1, 1]) is None
    assert clip_segment_to_box([5, 0, 0], [6, 0, 0], [0, -1, -1], [2, 1, 1]) is None


def test_random_segments_match_a_sampled_reference():
    rng = np.random.default_rng(0)
    low, high = np.zeros(3), np.ones(3)
    for _ in range(200):
        a, b = rng.uniform(-1, 2, 3), rng.uniform(-1, 2, 3)
        samples = a + np.linspace(0, 1, 4001)[:, None] * (b - a)
        inside = samples[np.all((samples >= low) & (samples <= high), axis=1)]
        clipped = clip_segment_to_box(a, b, low, high)
        if inside.shape[0] < 2:
            continue
        assert clipped is not None
        np.testing.assert_allclose(clipped, inside[[0, -1]], atol=2e-3)


def test_view_frames_the_actor_and_the_table_around_them_not_far_objects():
    recording = reaching_recording()
    low, high = view_box(recording, 200, [])
    assert np.all(low <= [0, -0.2, 0.95]) and np.all(high >= [0.05, 0.2, 1.6])  # the actor
    assert high[0] >= 0.54 and low[2] <= 0.75  # the cup and the table top
    assert high[0] < 2.0 and high[1] < 1.5  # not the bowl at (4, 4); the 1.6 m table is cut
    figure = Figure()
    ax = figure.add_subplot(projection="3d")
    draw_objects(ax, recording, 200, low, high)
    (collection,) = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    # matplotlib 3.11 keeps the polygons padded to one length, the padding marked invalid
    faces, invalid = collection._faces, np.broadcast_to(collection._invalid_vertices, collection._faces.shape[:2])
    vertices = faces[~invalid]
    assert np.all(vertices >= low - 1e-9) and np.all(vertices <= high + 1e-9)


@pytest.mark.parametrize(("direction", "expected"), [((1.0, 0.0), (0.0, -1.0)), ((0.0, -1.0), (1.0, 0.0))])
def test_camera_looks_across_the_stroke_from_the_front(direction, expected):
    recording = reaching_recording(direction)
    azimuth = np.deg2rad(camera_azimuth_deg(recording, 239, 1.0))
    camera = np.array([np.cos(azimuth), np.sin(azimuth)])
    stroke = np.asarray(direction)
    assert abs(camera @ stroke) < 0.4  # nearly at right angles to the motion
    assert camera @ np.asarray(expected) > 0.8


def test_ghosts_are_spread_over_the_trail():
    recording = reaching_recording()
    ghosts = ghost_frames(recording, 239, 1.0)
    assert len(ghosts) == 3 and ghosts[0] == 119 and abs(ghosts[1] - 159) <= 1 and ghosts[2] == 199
    assert ghost_frames(recording, 0, 1.0) == []
    assert ghost_frames(recording, 239, 0.0) == []


def test_a_reaching_snapshot_shows_the_label_colour(tmp_path):
    recording = reaching_recording()
    figure = render_snapshot(recording, 1.9, size_px=(600, 450))
    figure.canvas.draw()
    image = np.asarray(figure.canvas.buffer_rgba())[..., :3] / 255.0
    blue = np.asarray(recording.labels.vocabulary.color("reaching"))
    assert np.sum(np.all(np.abs(image - blue) < 0.02, axis=-1)) > 200
