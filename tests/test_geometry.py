"""Tests for hara.geometry against slow, obviously correct references."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from hara import geometry as g

Arr = NDArray[np.float64]
SETTINGS = settings(max_examples=50, deadline=None)
TOL = 1e-9

# ---------------------------------------------------------------------------
# strategies and helpers
# ---------------------------------------------------------------------------


def _shoemake(u: Arr) -> Arr:
    """Uniform random unit quaternions (x, y, z, w) from u in [0, 1]^3."""
    u1, u2, u3 = u[..., 0], u[..., 1], u[..., 2]
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    return np.stack(
        [a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
         b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)],
        axis=-1,
    )


_SPECIAL_QUATS = [
    np.array(q, dtype=float)
    for q in (
        [0, 0, 0, 1], [0, 0, 0, -1], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
        [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], [0, np.sqrt(0.5), 0, np.sqrt(0.5)],
        [0.5, 0.5, 0.5, 0.5], [0.5, -0.5, 0.5, -0.5],
    )
]
unit = st.floats(0.0, 1.0)
quats = st.one_of(
    st.sampled_from(_SPECIAL_QUATS),
    st.tuples(unit, unit, unit).map(lambda u: _shoemake(np.array(u))),
)


def batch_quats(n: int) -> st.SearchStrategy[Arr]:
    return arrays(np.float64, (n, 3), elements=unit).map(_shoemake)


def vec3(lim: float) -> st.SearchStrategy[Arr]:
    return arrays(np.float64, (3,), elements=st.floats(-lim, lim))


sizes = arrays(np.float64, (3,), elements=st.floats(0.01, 2.0))
poses = st.tuples(vec3(2.0), quats).map(lambda pq: np.concatenate(pq))
scales = st.floats(0.1, 10.0)


def rot(q: Arr) -> Rotation:
    return Rotation.from_quat(q)


def assert_quat_close(a: Arr, b: Arr, atol: float = 1e-9) -> None:
    """Equal up to the sign ambiguity q ~ -q."""
    a, b = np.broadcast_arrays(a, b)
    err = np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    assert np.all(err < atol), err


def quat_angle(a: Arr, b: Arr) -> Arr:
    """Rotation angle of a^-1 b (slow reference via scipy)."""
    return np.asarray((rot(a).inv() * rot(b)).magnitude())


def brute_local(pose: Arr, p: Arr) -> Arr:
    return np.asarray(rot(pose[3:]).inv().apply(np.asarray(p) - pose[:3]))


def brute_point_box(p: Arr, pose: Arr, size: Arr) -> Arr:
    """Distance to an axis-aligned box in its own frame: |p - clamp(p)|."""
    local = brute_local(pose, p)
    h = size / 2
    return np.asarray(np.linalg.norm(local - np.clip(local, -h, h), axis=-1))


def rand_quats(rng: np.random.Generator, shape: tuple[int, ...]) -> Arr:
    return _shoemake(rng.random(shape + (3,)))


def rand_poses(rng: np.random.Generator, shape: tuple[int, ...]) -> Arr:
    return np.concatenate(
        [rng.uniform(-2, 2, shape + (3,)), rand_quats(rng, shape)], axis=-1
    )


# ---------------------------------------------------------------------------
# quaternions
# ---------------------------------------------------------------------------


@SETTINGS
@given(batch_quats(8), scales)
def test_matrices_from_quaternions(q: Arr, s: float) -> None:
    R = g.matrices_from_quaternions(s * q)
    assert R.shape == (8, 3, 3)
    np.testing.assert_allclose(R, rot(q).as_matrix(), atol=TOL)


@SETTINGS
@given(st.one_of(batch_quats(8), st.sampled_from([np.stack(_SPECIAL_QUATS)])))
def test_quaternions_from_matrices(q: Arr) -> None:
    R = rot(q).as_matrix()
    out = g.quaternions_from_matrices(R)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=TOL)
    assert np.all(out[..., 3] >= 0)
    assert_quat_close(out, q)
    np.testing.assert_allclose(g.matrices_from_quaternions(out), R, atol=TOL)
    ref = rot(q).as_quat(canonical=True)
    clear = np.abs(ref[..., 3]) > 1e-6  # sign is ambiguous only when w ~ 0
    np.testing.assert_allclose(out[clear], ref[clear], atol=TOL)


def test_quaternions_from_matrices_half_turns() -> None:
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1]], float)
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    R = Rotation.from_rotvec(np.pi * axes).as_matrix()
    out = g.quaternions_from_matrices(R)
    np.testing.assert_allclose(out[:, 3], 0.0, atol=TOL)
    assert_quat_close(out[:, :3], axes)
    np.testing.assert_allclose(g.matrices_from_quaternions(out), R, atol=TOL)


@SETTINGS
@given(quats, arrays(np.float64, (5, 3), elements=st.floats(-10, 10)), scales)
def test_rotate_vectors(q: Arr, v: Arr, s: float) -> None:
    out = g.rotate_vectors(s * q, v)
    np.testing.assert_allclose(out, v @ rot(q).as_matrix().T, atol=TOL)


@SETTINGS
@given(quats, quats, vec3(5.0), scales)
def test_compose_quaternions(qa: Arr, qb: Arr, v: Arr, s: float) -> None:
    out = g.compose_quaternions(s * qa, qb)
    np.testing.assert_allclose(np.linalg.norm(out), 1.0, atol=TOL)
    assert_quat_close(out, (rot(qa) * rot(qb)).as_quat())
    np.testing.assert_allclose(
        g.rotate_vectors(out, v), rot(qa).apply(rot(qb).apply(v)), atol=TOL
    )


@SETTINGS
@given(quats, vec3(5.0), scales)
def test_invert_quaternions(q: Arr, v: Arr, s: float) -> None:
    inv = g.invert_quaternions(s * q)
    assert_quat_close(inv, rot(q).inv().as_quat())
    assert_quat_close(g.compose_quaternions(q, inv), np.array([0, 0, 0, 1.0]))
    np.testing.assert_allclose(g.rotate_vectors(inv, g.rotate_vectors(q, v)), v,
                               atol=TOL)


# ---------------------------------------------------------------------------
# slerp
# ---------------------------------------------------------------------------


@SETTINGS
@given(quats, quats, arrays(np.float64, (6,), elements=unit))
def test_slerp_against_scipy(q0: Arr, q1: Arr, t: Arr) -> None:
    angle = quat_angle(q0, q1)
    assume(angle < np.pi - 1e-3)  # shortest path undefined at a half turn
    out = g.slerp_quaternions(q0, q1, t)
    assert out.shape == (6, 4)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=TOL)
    ref = Slerp([0.0, 1.0], Rotation.from_quat(np.stack([q0, q1])))(t).as_quat()
    assert_quat_close(out, ref, atol=1e-7)
    # Shortest path: negating an endpoint changes nothing.
    assert_quat_close(g.slerp_quaternions(q0, -q1, t), out)
    assert_quat_close(g.slerp_quaternions(-q0, q1, t), out)


@SETTINGS
@given(quats, quats)
def test_slerp_endpoints_and_midpoint(q0: Arr, q1: Arr) -> None:
    angle = quat_angle(q0, q1)
    assume(angle < np.pi - 1e-3)
    out = g.slerp_quaternions(q0, q1, np.array([0.0, 0.5, 1.0]))
    assert_quat_close(out[0], q0)
    assert_quat_close(out[2], q1)
    np.testing.assert_allclose(quat_angle(q0, out[1]), angle / 2, atol=1e-7)
    np.testing.assert_allclose(quat_angle(out[1], q1), angle / 2, atol=1e-7)


@SETTINGS
@given(quats, st.sampled_from([0.0, 1e-15, 1e-12, 1e-9, 1e-6]), vec3(1.0))
def test_slerp_nearly_identical(q0: Arr, eps: float, axis: Arr) -> None:
    q1 = q0 + eps * np.append(axis, 0.3)
    t = np.linspace(-0.5, 1.5, 9)
    out = g.slerp_quaternions(q0, q1, t)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=TOL)
    lerp = (1 - t)[:, None] * q0 + t[:, None] * q1
    assert_quat_close(out, lerp / np.linalg.norm(lerp, axis=-1, keepdims=True))


# ---------------------------------------------------------------------------
# poses and points
# ---------------------------------------------------------------------------


@SETTINGS
@given(poses, arrays(np.float64, (5, 3), elements=st.floats(-5, 5)))
def test_transform_points(pose: Arr, p: Arr) -> None:
    world = g.transform_points(pose, p)
    np.testing.assert_allclose(world, p @ rot(pose[3:]).as_matrix().T + pose[:3],
                               atol=TOL)
    back = g.inverse_transform_points(pose, world)
    np.testing.assert_allclose(back, p, atol=TOL)
    np.testing.assert_allclose(g.inverse_transform_points(pose, p),
                               brute_local(pose, p), atol=TOL)


@SETTINGS
@given(poses, sizes, arrays(np.float64, (5, 3), elements=st.floats(-5, 5)))
def test_points_in_plane_frames(pose: Arr, size: Arr, p: Arr) -> None:
    out = g.points_in_plane_frames(p, pose, size)
    ref = brute_local(pose, p) - np.array([0.0, 0.0, size[2] / 2])
    np.testing.assert_allclose(out, ref, atol=TOL)
    # The top-face centre is the origin of that frame.
    top = pose[:3] + rot(pose[3:]).apply([0.0, 0.0, size[2] / 2])
    np.testing.assert_allclose(g.points_in_plane_frames(top, pose, size), 0.0,
                               atol=TOL)


# ---------------------------------------------------------------------------
# boxes
# ---------------------------------------------------------------------------


@SETTINGS
@given(poses, sizes)
def test_box_corners(pose: Arr, size: Arr) -> None:
    out = g.box_corners(pose, size)
    assert out.shape == (8, 3)
    r = rot(pose[3:])
    for k, signs in enumerate(itertools.product((-1, 1), repeat=3)):
        ref = pose[:3] + r.apply(np.array(signs) * size / 2)
        np.testing.assert_allclose(out[k], ref, atol=TOL)


def _surface_samples(size: Arr, n: int) -> tuple[Arr, float]:
    """Dense grid on the 6 faces (local frame) and its covering radius."""
    h = size / 2
    pts = []
    bound = 0.0
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        ua, ub = np.meshgrid(np.linspace(-h[a], h[a], n), np.linspace(-h[b], h[b], n))
        bound = max(bound, 0.5 * np.hypot(size[a], size[b]) / (n - 1))
        for side in (-1, 1):
            face = np.zeros((n * n, 3))
            face[:, a], face[:, b], face[:, axis] = ua.ravel(), ub.ravel(), side * h[axis]
            pts.append(face)
    return np.concatenate(pts), bound


@SETTINGS
@given(poses, sizes, arrays(np.float64, (6, 3), elements=st.floats(-4, 4)))
def test_point_box_distances_sampled(pose: Arr, size: Arr, p: Arr) -> None:
    fast = g.point_box_distances(p, pose, size)
    local_samples, bound = _surface_samples(size, 61)
    samples = pose[:3] + rot(pose[3:]).apply(local_samples)
    brute = np.min(np.linalg.norm(p[:, None, :] - samples[None], axis=-1), axis=1)
    inside = np.all(np.abs(brute_local(pose, p)) <= size / 2, axis=-1)
    brute[inside] = 0.0
    assert np.all(fast <= brute + TOL)
    assert np.all(fast >= brute - bound - TOL)


@SETTINGS
@given(poses, sizes, arrays(np.float64, (6, 3), elements=st.floats(-1, 1)))
def test_point_box_distances_inside(pose: Arr, size: Arr, frac: Arr) -> None:
    p = pose[:3] + rot(pose[3:]).apply(frac * size / 2)
    np.testing.assert_allclose(g.point_box_distances(p, pose, size), 0.0, atol=TOL)


@SETTINGS
@given(poses, sizes, poses, sizes)
def test_corner_box_distances(pa: Arr, sa: Arr, pb: Arr, sb: Arr) -> None:
    fast = g.corner_box_distances(pa, sa, pb, sb)
    corners = [pa[:3] + rot(pa[3:]).apply(np.array(s) * sa / 2)
               for s in itertools.product((-1, 1), repeat=3)]
    ref = min(float(brute_point_box(c, pb, sb)) for c in corners)
    np.testing.assert_allclose(fast, ref, atol=TOL)


# ---------------------------------------------------------------------------
# rays
# ---------------------------------------------------------------------------


def _corner_projections(o: Arr, far: Arr, pose: Arr, size: Arr) -> Arr:
    corners = [pose[:3] + rot(pose[3:]).apply(np.array(s) * size / 2)
               for s in itertools.product((-1, 1), repeat=3)]
    d = (far - o) / np.linalg.norm(far - o)
    return np.array([(c - o) @ d for c in corners])


aimed = st.tuples(vec3(4.0), vec3(1.2))  # origin, target as a fraction of h


@SETTINGS
@given(poses, sizes, st.one_of(st.tuples(vec3(4.0), vec3(4.0)), aimed),
       st.booleans())
def test_ray_box_distances_sampled(pose: Arr, size: Arr, ray: tuple[Arr, Arr],
                                   target_is_fraction: bool) -> None:
    o, far = ray
    if target_is_fraction:  # aim at a point near or inside the box
        far = pose[:3] + rot(pose[3:]).apply(far * size / 2)
    assume(np.linalg.norm(far - o) > 1e-3)
    fast = float(g.ray_box_distances(o, far, pose, size))
    proj = _corner_projections(o, far, pose, size)
    if abs(proj.max()) > 1e-9:
        assert np.isnan(fast) == bool(np.all(proj < 0))
    if np.isnan(fast):
        return
    d = (far - o) / np.linalg.norm(far - o)
    t_max = np.linalg.norm(o - pose[:3]) + np.linalg.norm(size) / 2 + 0.5
    ts = np.linspace(0.0, t_max, 20001)
    sampled = brute_point_box(o + ts[:, None] * d, pose, size).min()
    step = ts[1] - ts[0]  # distance is 1-Lipschitz in t
    assert fast <= sampled + TOL
    assert fast >= sampled - step / 2 - TOL


@SETTINGS
@given(poses, sizes, vec3(1.0), arrays(np.float64, (3,), elements=st.floats(0.05, 3)),
       st.floats(0.5, 5.0), st.floats(0.1, 10.0))
def test_ray_box_distances_exact(pose: Arr, size: Arr, frac: Arr, off: Arr,
                                 back: float, far_len: float) -> None:
    h = size / 2

    def world(p: Any) -> Arr:
        return np.asarray(pose[:3] + rot(pose[3:]).apply(np.asarray(p, float)))

    def dist(o: Any, direction: Any) -> float:
        o, direction = np.asarray(o, float), np.asarray(direction, float)
        return float(g.ray_box_distances(world(o), world(o + far_len * direction),
                                         pose, size))

    # Through the box: from outside towards a point inside.
    o_loc = np.array([-h[0] - back, 0.3, -0.2])
    assert dist(o_loc, frac * h - o_loc) == pytest.approx(0.0, abs=TOL)
    # Origin inside.
    assert dist(frac * h, [0.3, -0.4, 0.5]) == pytest.approx(0.0, abs=TOL)
    # Passing the box along x at a known lateral offset in y, or in y and z.
    y, z = h[1] + off[1], h[2] + off[2]
    assert dist([-h[0] - back, y, 0.0], [1, 0, 0]) == pytest.approx(off[1], abs=TOL)
    assert dist([-h[0] - back, y, z], [1, 0, 0]) == pytest.approx(
        np.hypot(off[1], off[2]), abs=TOL)
    # Passing diagonally: the closest approach is to the edge (+hx, +hy, .).
    dd = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    edge = np.array([h[0], h[1], 0.0])
    o_diag = edge + np.array([off[0], off[0], 0.0]) - 3.0 * dd
    assert dist(o_diag, dd) == pytest.approx(np.sqrt(2) * off[0], abs=TOL)
    # Box behind the origin: NaN.
    assert np.isnan(dist([h[0] + back, 0.1, 0.0], [1, 0, 0]))
    slant = [1.0, 0.2 * back / (2 * h[1] + 1), -0.2 * back / (2 * h[2] + 1)]
    assert np.isnan(dist([h[0] + back, 0.1, 0.0], slant))
    # Beside the box, pointing sideways: not behind, closest at t = 0.
    assert dist([h[0] + back, 0.0, 0.0], [0, 1, 0]) == pytest.approx(back, abs=TOL)
    # Pointing away, but one face's corners are still ahead: closest at t = 0.
    o_away = np.array([h[0] + back, 0.0, 0.0])
    d_away = np.array([0.5 * h[1] / (2 * h[0] + back), 1.0, 0.0])
    assert dist(o_away, d_away) == pytest.approx(back, abs=TOL)


@SETTINGS
@given(poses, sizes, vec3(4.0), vec3(4.0))
def test_ray_plane_intersections(pose: Arr, size: Arr, o: Arr, far: Arr) -> None:
    r = rot(pose[3:]).as_matrix()
    ex, ey, ez = r[:, 0], r[:, 1], r[:, 2]
    d = far - o
    assume(np.linalg.norm(d) > 1e-3)
    assume(abs(d @ ez) / np.linalg.norm(d) > 1e-6)
    p0 = pose[:3] + ez * size[2] / 2
    t, a, b = np.linalg.solve(np.column_stack([d, -ex, -ey]), p0 - o)
    out = g.ray_plane_intersections(o, far, pose, size)
    assert out.shape == (2,)
    if t < -1e-9:
        assert np.all(np.isnan(out))
    elif t > 1e-9:
        np.testing.assert_allclose(out, [a, b], atol=1e-7)


@SETTINGS
@given(poses, sizes, vec3(3.0), st.floats(0.1, 5.0))
def test_ray_plane_parallel_is_nan(pose: Arr, size: Arr, o: Arr, s: float) -> None:
    ex = rot(pose[3:]).as_matrix()[:, 0]
    assert np.all(np.isnan(g.ray_plane_intersections(o, o + s * ex, pose, size)))
    assert np.all(np.isnan(g.ray_plane_intersections(o, o, pose, size)))


# ---------------------------------------------------------------------------
# normals and orientations
# ---------------------------------------------------------------------------


@SETTINGS
@given(batch_quats(8), scales)
def test_top_normals_and_tilt(q: Arr, s: float) -> None:
    n = g.top_normals(s * q)
    np.testing.assert_allclose(n, rot(q).apply([0.0, 0.0, 1.0]), atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=TOL)
    tilt = g.tilt_angles(s * q)
    np.testing.assert_allclose(tilt, np.arccos(np.clip(n[:, 2], -1, 1)), atol=1e-6)
    assert np.all((tilt >= 0) & (tilt <= np.pi))


def test_tilt_special_cases() -> None:
    q = Rotation.from_rotvec([[0, 0, 0], [np.pi, 0, 0], [0, np.pi / 2, 0],
                              [0, 0, 1.3], [1e-9, 0, 0]]).as_quat()
    np.testing.assert_allclose(g.tilt_angles(q), [0, np.pi, np.pi / 2, 0, 1e-9],
                               atol=1e-15, rtol=1e-7)


@SETTINGS
@given(batch_quats(8), batch_quats(8))
def test_angles_between_normals(qa: Arr, qb: Arr) -> None:
    out = g.angles_between_normals(qa, qb)
    na, nb = rot(qa).apply([0, 0, 1.0]), rot(qb).apply([0, 0, 1.0])
    ref = np.arccos(np.clip(np.sum(na * nb, axis=-1), -1, 1))
    np.testing.assert_allclose(out, ref, atol=1e-6)
    np.testing.assert_allclose(g.angles_between_normals(qb, qa), out, atol=TOL)
    np.testing.assert_allclose(g.angles_between_normals(qa, qa), 0.0, atol=1e-7)
    flipped = (rot(qa) * Rotation.from_rotvec([np.pi, 0, 0])).as_quat()
    np.testing.assert_allclose(g.angles_between_normals(qa, flipped), np.pi,
                               atol=1e-7)
    small = (rot(qa) * Rotation.from_rotvec([1e-8, 0, 0])).as_quat()
    np.testing.assert_allclose(g.angles_between_normals(qa, small), 1e-8, rtol=1e-4)


@SETTINGS
@given(quats, quats, vec3(3.0))
def test_relative_orientations(qp: Arr, qr: Arr, v: Arr) -> None:
    rel = g.relative_orientations(qp, qr)
    assert rel[3] >= 0
    np.testing.assert_allclose(np.linalg.norm(rel), 1.0, atol=TOL)
    assert_quat_close(rel, (rot(qr).inv() * rot(qp)).as_quat())
    assert_quat_close(g.compose_quaternions(qr, rel), qp)
    # A vector fixed to the primary, seen from the reference frame.
    np.testing.assert_allclose(g.rotate_vectors(rel, v),
                               rot(qr).inv().apply(rot(qp).apply(v)), atol=TOL)


# ---------------------------------------------------------------------------
# broadcasting and NaN propagation
# ---------------------------------------------------------------------------

T, N = 3, 4


def _inputs(rng: np.random.Generator) -> dict[str, Arr]:
    return {
        "q": rand_quats(rng, (T, N)), "q2": rand_quats(rng, (T, N)),
        "t": rng.random((T, N)),
        "pts": rng.uniform(-3, 3, (T, N, 3)), "pts2": rng.uniform(-3, 3, (T, N, 3)),
        "pose": rand_poses(rng, (T, N)), "pose2": rand_poses(rng, (T, N)),
        "size": rng.uniform(0.01, 2, (N, 3)), "size2": rng.uniform(0.01, 2, (N, 3)),
    }


# name -> (function, argument keys, trailing output shape)
CASES: dict[str, tuple[Callable[..., Arr], tuple[str, ...], tuple[int, ...]]] = {
    "matrices_from_quaternions": (g.matrices_from_quaternions, ("q",), (3, 3)),
    "rotate_vectors": (g.rotate_vectors, ("q", "pts"), (3,)),
    "compose_quaternions": (g.compose_quaternions, ("q", "q2"), (4,)),
    "invert_quaternions": (g.invert_quaternions, ("q",), (4,)),
    "slerp_quaternions": (g.slerp_quaternions, ("q", "q2", "t"), (4,)),
    "transform_points": (g.transform_points, ("pose", "pts"), (3,)),
    "inverse_transform_points": (g.inverse_transform_points, ("pose", "pts"), (3,)),
    "points_in_plane_frames": (g.points_in_plane_frames, ("pts", "pose", "size"),
                               (3,)),
    "box_corners": (g.box_corners, ("pose", "size"), (8, 3)),
    "point_box_distances": (g.point_box_distances, ("pts", "pose", "size"), ()),
    "corner_box_distances": (g.corner_box_distances,
                             ("pose", "size", "pose2", "size2"), ()),
    "ray_box_distances": (g.ray_box_distances, ("pts", "pts2", "pose", "size"), ()),
    "ray_plane_intersections": (g.ray_plane_intersections,
                                ("pts", "pts2", "pose", "size"), (2,)),
    "top_normals": (g.top_normals, ("q",), (3,)),
    "tilt_angles": (g.tilt_angles, ("q",), ()),
    "angles_between_normals": (g.angles_between_normals, ("q", "q2"), ()),
    "relative_orientations": (g.relative_orientations, ("q", "q2"), (4,)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_broadcasting_matches_elementwise(name: str) -> None:
    func, keys, tail = CASES[name]
    data = _inputs(np.random.default_rng(0))
    args = [data[k] for k in keys]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = func(*args)
    assert out.shape == (T, N) + tail
    assert out.dtype == np.float64
    for i in range(T):
        for j in range(N):
            elem = [data[k][j] if k.startswith("size") else data[k][i, j] for k in keys]
            np.testing.assert_allclose(out[i, j], func(*elem), atol=1e-12,
                                       equal_nan=True)


def test_broadcasting_single_box_many_points() -> None:
    rng = np.random.default_rng(1)
    pose, size = rand_poses(rng, ()), rng.uniform(0.1, 1, 3)
    pts = rng.uniform(-2, 2, (T, N, 3))
    assert g.point_box_distances(pts, pose, size).shape == (T, N)
    assert g.ray_box_distances(pts[0], pts[1:], pose, size).shape == (T - 1, N)
    assert g.slerp_quaternions([0, 0, 0, 1], pose[3:], np.linspace(0, 1, 5)).shape \
        == (5, 4)
    assert g.corner_box_distances(rand_poses(rng, (T, 1)), size,
                                  rand_poses(rng, (N,)), size).shape == (T, N)


@pytest.mark.parametrize("name", sorted(CASES))
def test_nan_propagation(name: str) -> None:
    """A NaN element (missing data) gives a NaN result for that element only.

    A fully NaN element must make the whole output element NaN; a single NaN
    component must not raise or warn, nor touch other elements.
    """
    func, keys, _ = CASES[name]
    data = _inputs(np.random.default_rng(2))
    ref = func(*[data[key] for key in keys]).reshape(T, N, -1)
    for k, comp in itertools.product(keys, (None, 0, -1)):
        args = [data[key].copy() for key in keys]
        bad = args[keys.index(k)]
        hit = np.zeros((T, N), bool)
        if k.startswith("size"):  # (N, 3): poisons column j = 1 for every i
            bad[1, slice(None) if comp is None else comp] = np.nan
            hit[:, 1] = True
        elif bad.ndim == 2:  # t, shape (T, N)
            bad[0, 1] = np.nan
            hit[0, 1] = True
        else:
            bad[0, 1, slice(None) if comp is None else comp] = np.nan
            hit[0, 1] = True
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            out = func(*args).reshape(T, N, -1)
        if comp is None and (name, k) == ("points_in_plane_frames", "size"):
            # Only the height above the face depends on the size.
            assert np.all(np.isnan(out[hit][:, 2]))
            assert np.all(np.isfinite(out[hit][:, :2]))
        elif comp is None:
            assert np.all(np.isnan(out[hit])), (k, out[hit])
        np.testing.assert_array_equal(out[~hit], ref[~hit])


def test_cross_equals_numpy_cross_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(50, 4, 3)), rng.normal(size=(4, 3))
    np.testing.assert_array_equal(g.cross(a, b), np.cross(a, b))
    np.testing.assert_array_equal(g.cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0])
