"""What the views draw: bones, gaze rays, box faces, cylinders, heatmap grids and values."""

from __future__ import annotations

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.geometry import box_corners
from hara.scene import Skeleton, default_scene
from hara.viz.colors import heat_colors, packed_rgba, rgba_u8
from hara.viz.heatmaps import (
    HeatmapSeries,
    hand_heatmap_grids,
    hand_heatmaps,
    point_heatmap_values,
    sample_frame_indices,
    surface_grid,
)
from hara.viz.shapes import bone_pairs, bone_segments, box_face_polygons, cylinder_polygons, gaze_segments
from hara_testing import make_recording

IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def test_bones_are_motives_upper_body_and_skip_untracked_joints():
    pairs = bone_pairs(Skeleton())
    assert pairs.shape == (12, 2)
    assert Skeleton().joints[pairs[3, 0]] == "Neck" and Skeleton().joints[pairs[3, 1]] == "Head"
    partial = Skeleton(joints=("Head", "Neck", "LHand"), head="Head", left_hand="LHand", right_hand=None)
    assert bone_pairs(partial).tolist() == [[1, 0]]  # Neck -> Head only
    poses = np.zeros((2, 3, 7))
    poses[:, :, :3] = [[0, 0, 1.5], [0, 0, 1.4], [0.3, 0.2, 1.0]]
    segments = bone_segments(poses, bone_pairs(partial))
    assert segments.shape == (2, 1, 2, 3)
    np.testing.assert_allclose(segments[0, 0], [[0, 0, 1.4], [0, 0, 1.5]])


def test_gaze_rays_are_clipped_to_two_metres():
    origins = np.zeros((3, 3))
    far = np.array([[10.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])
    rays = gaze_segments(origins, far)
    np.testing.assert_allclose(rays[0, 1], [2.0, 0.0, 0.0])
    np.testing.assert_allclose(rays[1, 1], [0.0, 0.5, 0.0])  # short rays keep their length
    assert np.isnan(rays[2]).any()  # a far point on the origin has no direction
    np.testing.assert_allclose(gaze_segments(origins, far, max_length_m=1.0)[0, 1], [1.0, 0.0, 0.0])


def test_box_faces_are_the_six_outward_faces_of_the_rotated_box():
    angle = 0.7
    pose = np.array([1.0, 2.0, 0.5, 0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])
    size = np.array([0.2, 0.4, 0.1])
    faces = box_face_polygons(pose, size)
    assert faces.shape == (6, 4, 3)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    for index, (axis, sign) in enumerate([(0, -1), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)]):
        offset = faces[index].mean(axis=0) - pose[:3]
        np.testing.assert_allclose(offset, rotation[:, axis] * sign * size[axis] / 2, atol=1e-12)
        edges = np.diff(faces[index], axis=0, append=faces[index][:1])
        assert np.all(np.linalg.norm(edges, axis=1) > 0.05)  # corners go around the face
    corners = box_corners(pose, size)
    assert {tuple(c) for c in faces.reshape(-1, 3).round(9)} == {tuple(c) for c in corners.round(9)}


def test_cylinders_are_prisms_of_their_radius_and_height():
    polygons = cylinder_polygons(IDENTITY, [0.08, 0.08, 0.10], sides=12)
    assert len(polygons) == 14
    sides = np.concatenate(polygons[:12])
    np.testing.assert_allclose(np.linalg.norm(sides[:, :2], axis=1), 0.04)
    assert sides[:, 2].min() == pytest.approx(-0.05) and sides[:, 2].max() == pytest.approx(0.05)
    assert polygons[-1].shape == (12, 3) and np.allclose(polygons[-1][:, 2], 0.05)


def test_colours_convert_to_the_bytes_rerun_stores():
    assert rgba_u8((1.0, 0.5, 0.0)).tolist() == [255, 128, 0, 255]
    assert rgba_u8((1.0, 0.5, 0.0, 1.0), alpha=0.0).tolist() == [255, 128, 0, 0]
    assert int(packed_rgba((1.0, 0.0, 0.0))) == 0xFF0000FF
    colors = heat_colors([0.0, 1.0, np.nan])
    assert colors[2, 3] == 0 and colors[1, 3] > colors[0, 3] > 0


def test_table_top_grid_has_5_cm_cells_just_above_the_face():
    table = default_scene().object("table")
    grid = surface_grid(table, 0, ["top"])
    assert len(grid) == 256
    np.testing.assert_allclose(grid.half_sizes_local[:, :2], 0.025)
    np.testing.assert_allclose(grid.centers_local[:, 2], 0.01 + 0.002)
    assert grid.centers_local[:, 0].min() == pytest.approx(-0.375) and grid.centers_local[:, 0].max() == pytest.approx(0.375)
    sides = surface_grid(default_scene().object("cup"), 2, ["-x", "+x", "-y", "+y"])
    assert len(sides) == 4 * 2 * 2  # 8 x 10 cm faces: 2 x 2 cells each
    with pytest.raises(HaraInputError, match="Unknown face 'front'"):
        surface_grid(table, 0, ["front"])
    with pytest.raises(HaraInputError, match="cell size must be positive"):
        surface_grid(table, 0, ["top"], cell_size_m=0.0)


def test_hand_grids_cover_plane_tops_and_movable_sides():
    scene = default_scene()
    grids = {scene.objects[g.object_index].name: g for g in hand_heatmap_grids(scene.objects)}
    assert "openable_lid" not in grids
    assert set(grids) == {"table", "bigtable", "cup", "bowl", "scrubber", "box", "bigbox", "openable_base"}
    assert np.all(grids["bigtable"].centers_local[:, 2] > 0)  # top only
    assert np.any(grids["box"].centers_local[:, 2] > 0.06) and np.any(np.abs(grids["box"].centers_local[:, 0]) > 0.1)


def test_heatmap_values_match_a_slow_reference():
    rng = np.random.default_rng(3)
    grid = surface_grid(default_scene().object("box"), 5, ["top", "-x"])
    q = rng.normal(size=(7, 4))
    poses = np.concatenate([rng.uniform(-0.5, 0.5, (7, 3)), q / np.linalg.norm(q, axis=1, keepdims=True)], axis=1)
    hands = rng.uniform(-1, 1, (7, 2, 3))
    hands[2, 0] = np.nan  # one hand lost: the other one counts
    hands[3] = np.nan  # both lost: no value
    values = point_heatmap_values(grid, poses, hands, max_distance_m=1.0)
    from scipy.spatial.transform import Rotation

    for t in range(7):
        for c in range(len(grid)):
            centre = poses[t, :3] + Rotation.from_quat(poses[t, 3:]).apply(grid.centers_local[c])
            distances = [np.linalg.norm(centre - h) for h in hands[t] if np.all(np.isfinite(h))]
            expected = 1 - min(min(distances), 1.0) if distances else np.nan
            np.testing.assert_allclose(values[t, c], expected, atol=1e-12)


def test_hand_heatmaps_sample_the_session_clock_and_chunks_agree():
    recording = make_recording(240)
    series = hand_heatmaps(recording, rate_hz=10.0)
    assert series.times_s.size == 20 and all(v.shape[0] == 20 for v in series.values)
    assert all(np.nanmin(v) >= 0 and np.nanmax(v) <= 1 for v in series.values)
    whole = recording.times_s[sample_frame_indices(recording.times_s, 10.0, frame_period_s=1 / 120)]
    parts = [recording.window(a, b).times_s for a, b in [(0.0, 0.73), (0.73, 2.0)]]
    chunked = np.concatenate([p[sample_frame_indices(p, 10.0, frame_period_s=1 / 120)] for p in parts])
    np.testing.assert_array_equal(whole, chunked)
    with pytest.raises(HaraInputError, match="rate must be positive"):
        hand_heatmaps(recording, rate_hz=0.0)
    with pytest.raises(HaraInputError, match=r"must have shape \(20, 256\)"):
        HeatmapSeries(series.times_s, series.grids[:1], (np.zeros((20, 3)),))
