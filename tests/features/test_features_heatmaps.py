"""Heatmaps: the cells tile the faces, values follow the distances, occluders zero their cells."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from hara import geometry
from hara.errors import HaraInputError
from hara.features import FACES, object_heatmap, plane_coordinates, plane_heatmap

UPRIGHT = [0.0, 0.0, 0.0, 1.0]
FACE_NORMALS = {"top": [0, 0, 1], "bottom": [0, 0, -1], "+x": [1, 0, 0], "-x": [-1, 0, 0],
                "+y": [0, 1, 0], "-y": [0, -1, 0]}


@settings(max_examples=60, deadline=None)
@given(
    centre=hnp.arrays(np.float64, 3, elements=st.floats(-2, 2)),
    q=hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1),
    size=hnp.arrays(np.float64, 3, elements=st.floats(0.01, 1.7)),
    point=hnp.arrays(np.float64, 3, elements=st.floats(-3, 3)),
    faces=st.lists(st.sampled_from(FACES), min_size=1, max_size=6, unique=True),
)
def test_object_heatmap_cells_and_values(centre, q, size, point, faces):
    pose = np.concatenate([centre, q])
    heatmap = object_heatmap(pose, size, point, faces=tuple(faces))
    rotation = Rotation.from_quat(q)
    for number, face in enumerate(faces):
        on_face = heatmap.face_index == number
        normal = rotation.apply(FACE_NORMALS[face])
        assert_allclose(heatmap.normals[on_face], np.broadcast_to(normal, (on_face.sum(), 3)), atol=1e-12)
        local = rotation.inv().apply(heatmap.centres[on_face] - centre)
        axis = int(np.flatnonzero(FACE_NORMALS[face])[0])
        assert_allclose(local[:, axis], np.sign(FACE_NORMALS[face][axis]) * size[axis] / 2, atol=1e-12)
        assert np.all(np.abs(local) <= size / 2 + 1e-12)  # on the face, inside its edges
        others = [a for a in range(3) if a != axis]
        assert heatmap.cell_area_m2[on_face].sum() == pytest.approx(size[others[0]] * size[others[1]])
        for a in others:  # about 5 cm per cell along each side, or one cell for a narrow face
            count = np.unique(np.round(local[:, a], 9)).size
            assert count == max(1, round(size[a] / 0.05))
    for c in range(heatmap.values.size):  # one cell at a time
        assert heatmap.values[c] == pytest.approx(1.0 - min(float(np.linalg.norm(heatmap.centres[c] - point)), 1.0))


def test_plane_heatmap_uses_the_objects_plane_coordinates():
    table = np.array([0.5, -0.2, 0.75, *Rotation.from_euler("z", 30, degrees=True).as_quat()])
    size = np.array([1.6, 0.8, 0.02])
    cup = np.array([0.7, -0.1, 0.81])
    xy = plane_coordinates(table, size, cup)
    heatmap = plane_heatmap(table, size, xy)
    assert heatmap.faces == ("top",) and heatmap.values.size == 32 * 16
    assert_allclose(heatmap.face_uv, geometry.points_in_plane_frames(heatmap.centres, table, size)[:, :2], atol=1e-12)
    for c in range(heatmap.values.size):
        distance = float(np.hypot(*(heatmap.face_uv[c] - xy)))
        assert heatmap.values[c] == pytest.approx(1.0 - min(distance, 1.0))
    assert heatmap.values.max() > 0.97  # a cell lies within 3 cm of the cup


def test_occlusion_zeroes_cells_under_resting_objects_only():
    table, size = np.array([0.0, 0.0, 0.7, *UPRIGHT]), np.array([0.8, 0.8, 0.02])
    top = 0.71
    resting = [0.1, 0.1, top + 0.05, *UPRIGHT]  # a 20 x 20 x 10 cm box on the table
    floating = [-0.2, -0.2, top + 0.3, *UPRIGHT]  # held 25 cm above it
    occluders = np.array([resting, floating])
    sizes = np.array([[0.2, 0.2, 0.1], [0.2, 0.2, 0.1]])
    plain = plane_heatmap(table, size, [0.0, 0.0])
    checked = plane_heatmap(table, size, [0.0, 0.0], occluder_poses=occluders, occluder_sizes=sizes)
    x, y = plain.face_uv[:, 0], plain.face_uv[:, 1]
    under = (np.abs(x - 0.1) <= 0.1) & (np.abs(y - 0.1) <= 0.1)
    assert under.sum() == 16
    assert np.all(checked.values[under] == 0.0)
    assert_allclose(checked.values[~under], plain.values[~under])
    # Untracked occluders are ignored; the object heatmap checks the same way.
    nan_occluder = np.full((1, 7), np.nan)
    again = object_heatmap(table, size, [0.0, 0.0, 1.0], faces=("top",), occluder_poses=nan_occluder,
                           occluder_sizes=[[0.1, 0.1, 0.1]])
    assert np.all(again.values > 0)
    blocked = object_heatmap(table, size, [0.0, 0.0, 1.0], faces=("top",), occluder_poses=occluders,
                             occluder_sizes=sizes)
    assert np.all(blocked.values[under] == 0.0) and np.all(blocked.values[~under] > 0)


def test_missing_points_give_zero_maps():
    heatmap = object_heatmap([0, 0, 0, *UPRIGHT], [0.1, 0.1, 0.1], [np.nan] * 3)
    assert heatmap.values.size == 6 * 4 and not heatmap.values.any()


def test_bad_heatmap_arguments_are_refused():
    pose, size = [0, 0, 0, *UPRIGHT], [0.1, 0.1, 0.1]
    with pytest.raises(HaraInputError, match="Heatmap faces must be some of top, bottom"):
        object_heatmap(pose, size, [0, 0, 0], faces=("front",))
    with pytest.raises(HaraInputError, match="needs a pose of 7 numbers and a size of 3 positive numbers"):
        object_heatmap(pose[:3], size, [0, 0, 0])
    with pytest.raises(HaraInputError, match="needs a pose of 7 numbers and a size of 3 positive numbers"):
        plane_heatmap(pose, [0.1, 0.0, 0.1], [0, 0])
    with pytest.raises(HaraInputError, match="cell size must be a positive number of metres. Got -0.05"):
        plane_heatmap(pose, size, [0, 0], cell_size_m=-0.05)
    with pytest.raises(HaraInputError, match="needs occluder_poses"):
        plane_heatmap(pose, size, [0, 0], occluder_poses=np.zeros((2, 7)), occluder_sizes=np.ones((1, 3)))
    with pytest.raises(HaraInputError, match=r"Got shapes \(2, 6\) and \(2, 3\)"):
        plane_heatmap(pose, size, [0, 0], occluder_poses=np.zeros((2, 6)), occluder_sizes=np.ones((2, 3)))
    with pytest.raises(HaraInputError, match="needs occluder_poses"):
        plane_heatmap(pose, size, [0, 0], occluder_poses=np.zeros((2, 7)))
    with pytest.raises(HaraInputError, match=r"The heatmap's point must be 3 numbers in metres. Got shape \(2,\)"):
        object_heatmap(pose, size, [0, 0])
    with pytest.raises(HaraInputError, match="The heatmap's plane_xy must be 2 numbers"):
        plane_heatmap(pose, size, [0, 0, 0])


def test_box_cells_give_the_single_box_heatmaps_of_many_boxes_at_once() -> None:
    from hara.features.heatmaps import box_cells

    rng = np.random.default_rng(3)
    quaternions = rng.normal(size=(3, 4))
    poses = np.concatenate([rng.normal(size=(3, 3)), quaternions / np.linalg.norm(quaternions, axis=1)[:, None]], 1)
    sizes = np.array([[0.3, 0.2, 0.1], [0.08, 0.08, 0.12], [1.2, 0.6, 0.04]])
    hands = rng.normal(size=(2, 3))
    cells = box_cells(poses, sizes, faces=("+x", "-x", "+y", "-y"))
    values = cells.values(hands)
    for b in range(3):
        block = slice(cells.starts[b], cells.starts[b + 1])
        assert np.all(cells.owner[block] == b)
        for h in range(2):
            one = object_heatmap(poses[b], sizes[b], hands[h], faces=("+x", "-x", "+y", "-y"))
            np.testing.assert_array_equal(cells.centres[block], one.centres)
            np.testing.assert_array_equal(cells.normals[block], one.normals)
            np.testing.assert_array_equal(values[h, block], one.values)
    tops = box_cells(poses, sizes, faces=("top",))
    point = np.array([0.1, -0.2, 0.5])
    xy = plane_coordinates(poses, sizes, point)
    flat = tops.plane_values(xy)
    for b in range(3):
        one = plane_heatmap(poses[b], sizes[b], plane_coordinates(poses[b], sizes[b], point))
        np.testing.assert_array_equal(flat[tops.starts[b]:tops.starts[b + 1]], one.values)
    assert box_cells(np.zeros((0, 7)), np.zeros((0, 3))).centres.shape == (0, 3)
