"""The component-first kernels against hara.geometry (itself checked by brute force)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.testing import assert_allclose, assert_array_equal

from hara import geometry
from hara.features import _kernels

coordinates = st.floats(-2.0, 2.0, allow_nan=False).map(lambda v: round(v, 2))  # zeros and repeats happen
sizes = st.floats(0.01, 1.0)


def quaternions(count):
    return hnp.arrays(np.float64, (count, 4), elements=st.floats(-1, 1)).filter(
        lambda q: np.all(np.linalg.norm(q, axis=-1) > 0.1)
    )


@settings(max_examples=200, deadline=None)
@given(
    origins=hnp.arrays(np.float64, (8, 3), elements=coordinates),
    directions=hnp.arrays(np.float64, (8, 3), elements=st.sampled_from([0.0, 1.0, -1.0, 0.5, -0.25]) | coordinates),
    centres=hnp.arrays(np.float64, (8, 3), elements=coordinates),
    q=quaternions(8) | st.just(np.tile([0.0, 0.0, 0.0, 1.0], (8, 1))),
    size=hnp.arrays(np.float64, (8, 3), elements=sizes),
)
def test_ray_box_distances_match_geometry(origins, directions, centres, q, size):
    # Axis-aligned, zero and degenerate directions included (the sampled components).
    poses = np.concatenate([centres, q], axis=1)
    expected = geometry.ray_box_distances(origins, origins + directions, poses, size)
    rotations = _kernels.rotation_components(q)
    positions = _kernels.component_first(centres)
    length = np.linalg.norm(directions, axis=1, keepdims=True)
    unit = np.where(length > 0, directions / np.where(length > 0, length, 1.0), 0.0)
    local_o = _kernels.to_local(_kernels.component_first(origins), positions, rotations)
    local_d = _kernels.to_local(_kernels.component_first(unit), 0.0, rotations)
    distance, entry = _kernels.ray_box_distances(local_o, local_d, _kernels.component_first(size / 2))
    assert_array_equal(np.isnan(distance), np.isnan(expected))
    assert_allclose(distance, expected, atol=1e-9, equal_nan=True)
    hits = distance == 0.0
    assert np.all(np.isfinite(entry[hits])) and np.all(entry[hits] >= 0) and np.all(np.isinf(entry[~hits]))
    # The ray point at the entry lies on the box (within rounding).
    at_entry = geometry.point_box_distances(origins + np.where(hits, entry, 0.0)[:, None] * unit, poses, size)
    assert_allclose(at_entry[hits], 0.0, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(
    centres=hnp.arrays(np.float64, (5, 3), elements=coordinates),
    q=quaternions(5),
    size=hnp.arrays(np.float64, (5, 3), elements=sizes),
)
def test_all_pair_corner_distances_and_normal_angles_match_geometry(centres, q, size):
    poses = np.concatenate([centres, q], axis=1)
    expected = geometry.corner_box_distances(poses[:, None], size[:, None], poses[None], size[None])
    angles = geometry.angles_between_normals(q[:, None], q[None])
    p = _kernels.component_first(centres)[:, None]  # one frame
    r = _kernels.rotation_components(q)[:, :, None]
    h = _kernels.component_first(size / 2)
    distance, angle, centre = _kernels.box_pair_measures(p[:, :, :, None], r[:, :, :, :, None], h[:, :, None],
                                                         p[:, :, None, :], r[:, :, :, None, :], h[:, None, :])
    assert_allclose(distance[0], expected, atol=1e-12)
    assert_allclose(angle[0], angles, atol=1e-9)
    assert_allclose(centre[0], np.linalg.norm(centres[:, None] - centres[None], axis=-1), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(q=quaternions(6), points=hnp.arrays(np.float64, (6, 3), elements=coordinates),
       centres=hnp.arrays(np.float64, (6, 3), elements=coordinates),
       size=hnp.arrays(np.float64, (6, 3), elements=sizes))
def test_rotations_points_and_tilts_match_geometry(q, points, centres, size):
    r = _kernels.rotation_components(q)
    assert_allclose(np.moveaxis(r, (0, 1), (-2, -1)), geometry.matrices_from_quaternions(q), atol=1e-15)
    assert_allclose(_kernels.tilt_angles(r), geometry.tilt_angles(q), atol=1e-12)
    poses = np.concatenate([centres, q], axis=1)
    local = _kernels.to_local(_kernels.component_first(points), _kernels.component_first(centres), r)
    assert_allclose(local.T, geometry.inverse_transform_points(poses, points), atol=1e-12)
    assert_allclose(_kernels.point_box_distances(local, _kernels.component_first(size / 2)),
                    geometry.point_box_distances(points, poses, size), atol=1e-12)


def test_missing_poses_give_nan_without_warnings():
    nan = np.full((3, 2), np.nan)
    r = _kernels.rotation_components(np.full((2, 4), np.nan))
    h = np.full((3, 2), 0.1)
    with np.errstate(all="raise"):
        distance, entry = _kernels.ray_box_distances(nan, nan, h)
        corner, angle, centre = _kernels.box_pair_measures(nan, r, h, nan, r, h)
        rotation = _kernels.rotation_components(np.zeros((2, 4)))
    assert np.isnan(distance).all() and np.isinf(entry).all() and np.isnan(corner).all()
    assert np.isnan(angle).all() and np.isnan(centre).all() and np.isnan(rotation).all()
