"""Motion primitives of the simulated lab: minimum-jerk profiles, Fitts durations, poses.

Everything here is a pure function vectorized over time. Human point-to-point movements
follow the minimum-jerk profile of Flash and Hogan (1985), whose speed is bell-shaped with
one peak; their duration grows with the logarithm of distance over target width (Fitts's
law) and varies from one movement to the next.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.geometry import (
    axis_angle_quaternions,
    compose_quaternions,
    rotate_vectors,
    slerp_quaternions,
)

FloatArray = NDArray[np.float64]

UP = np.array([0.0, 0.0, 1.0])
IDENTITY_QUATERNION = np.array([0.0, 0.0, 0.0, 1.0])


def minimum_jerk(s: npt.ArrayLike) -> FloatArray:
    """The minimum-jerk position profile ``10 s^3 - 15 s^4 + 6 s^5``.

    Parameters
    ----------
    s : array_like, shape (...)
        Normalized time; clipped to [0, 1].

    Returns
    -------
    ndarray, shape (...)
        Progress from 0 to 1 with zero velocity and acceleration at both ends.
    """
    u = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    out: FloatArray = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
    return out


def progress(times_s: npt.ArrayLike, start_s: float, end_s: float) -> FloatArray:
    """Minimum-jerk progress of a movement from ``start_s`` to ``end_s`` at ``times_s``."""
    span = max(end_s - start_s, 1e-9)
    return minimum_jerk((np.asarray(times_s, dtype=np.float64) - start_s) / span)


def keyframe_profile(times_s: npt.ArrayLike, key_times_s: npt.ArrayLike, key_values: npt.ArrayLike) -> FloatArray:
    """Values that move between keyframes with minimum-jerk profiles.

    Between two consecutive keyframes the value goes from one to the next with zero speed
    at both, so equal neighbouring values mean a hold. Before the first keyframe the value
    is the first one, after the last the last one.

    Parameters
    ----------
    times_s : array_like, shape (T,)
    key_times_s : array_like, shape (K,)
        Non-decreasing keyframe times, seconds.
    key_values : array_like, shape (K, ...)

    Returns
    -------
    ndarray, shape (T, ...)
    """
    times = np.asarray(times_s, dtype=np.float64)
    keys = np.asarray(key_times_s, dtype=np.float64)
    values = np.asarray(key_values, dtype=np.float64)
    if keys.size == 1:
        return np.broadcast_to(values[0], times.shape + values.shape[1:]).copy()
    index = np.clip(np.searchsorted(keys, times, side="right") - 1, 0, keys.size - 2)
    t0, t1 = keys[index], keys[index + 1]
    s = minimum_jerk((times - t0) / np.maximum(t1 - t0, 1e-9))
    s = s.reshape(s.shape + (1,) * (values.ndim - 1))
    out: FloatArray = values[index] + (values[index + 1] - values[index]) * s
    return out


def fitts_duration_s(
    distance_m: float,
    width_m: float,
    *,
    intercept_s: float,
    slope_s: float,
    speed: float,
    variability: float,
    rng: np.random.Generator,
    minimum_s: float = 0.25,
) -> float:
    """Movement time after Fitts's law (Shannon form) with lognormal variability.

    ``MT = (a + b log2(1 + D / W)) / speed``, times a lognormal factor with log-sd
    ``variability``.

    Parameters
    ----------
    distance_m, width_m : float
        Distance to the target and the target's width, metres.
    intercept_s, slope_s : float
        Fitts's a and b, seconds.
    speed : float
        The actor's speed factor (1 = average, larger is faster).
    variability : float
        Log standard deviation of the movement-to-movement variation.
    rng : numpy.random.Generator
    minimum_s : float
        Shortest movement, seconds.
    """
    index = np.log2(1.0 + max(distance_m, 0.0) / max(width_m, 1e-3))
    duration = (intercept_s + slope_s * index) / speed
    return float(max(minimum_s, duration * np.exp(variability * rng.standard_normal())))






def frames_from_axes(x_axis: npt.ArrayLike, up_hint: npt.ArrayLike) -> FloatArray:
    """Quaternions of frames whose local x is ``x_axis`` and local z is closest to ``up_hint``.

    Parameters
    ----------
    x_axis, up_hint : array_like, shape (..., 3)
        Need not be unit length; ``up_hint`` must not be parallel to ``x_axis``.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    from hara.geometry import quaternions_from_matrices

    x = np.asarray(x_axis, dtype=np.float64)
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    hint = np.broadcast_to(np.asarray(up_hint, dtype=np.float64), x.shape)
    z = hint - np.sum(hint * x, axis=-1, keepdims=True) * x
    z = z / np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-12)
    y = np.cross(z, x)
    return quaternions_from_matrices(np.stack([x, y, z], axis=-1))






def arc_poses(s: npt.ArrayLike, start: FloatArray, end: FloatArray, lift_m: float) -> FloatArray:
    """Poses along a lifted straight path: position ``start + (end - start) s + 4 lift s (1 - s) up``.

    Parameters
    ----------
    s : array_like, shape (T,)
        Progress 0..1 (a minimum-jerk profile makes the speed bell-shaped).
    start, end : ndarray, shape (7,)
    lift_m : float
        Height of the arc above the straight line at mid-way, metres.

    Returns
    -------
    ndarray, shape (T, 7)
        Orientation slerped with the same progress.
    """
    u = np.asarray(s, dtype=np.float64)[:, None]
    position = start[:3] + (end[:3] - start[:3]) * u + (4.0 * lift_m) * u * (1.0 - u) * UP
    orientation = slerp_quaternions(start[3:], end[3:], u[:, 0])
    return np.concatenate([position, orientation], axis=-1)


def lift_for(start: FloatArray, end: FloatArray) -> float:
    """Arc height that clears the surfaces at both ends of a transport, metres."""
    horizontal = float(np.hypot(*(end[:2] - start[:2])))
    return 0.03 + 0.12 * min(horizontal, 1.0) + 0.4 * abs(float(end[2] - start[2]))


def tilt_about_pivot(
    upright: FloatArray, pivot_world: FloatArray, axis_world: FloatArray, angle_rad: npt.ArrayLike
) -> FloatArray:
    """Poses of a body rotated by ``angle_rad`` about a world axis through a fixed point.

    Parameters
    ----------
    upright : ndarray, shape (7,)
        The pose at angle 0.
    pivot_world : ndarray, shape (3,)
    axis_world : ndarray, shape (3,)
        Unit axis.
    angle_rad : array_like, shape (T,)

    Returns
    -------
    ndarray, shape (T, 7)
    """
    angles = np.asarray(angle_rad, dtype=np.float64)
    rotation = axis_angle_quaternions(np.broadcast_to(axis_world, angles.shape + (3,)), angles)
    position = pivot_world + rotate_vectors(rotation, upright[:3] - pivot_world)
    return np.concatenate([position, compose_quaternions(rotation, upright[3:])], axis=-1)


def wrap_angle(angle_rad: npt.ArrayLike) -> FloatArray:
    """Angles wrapped to (-pi, pi]."""
    out: FloatArray = np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=np.float64), 2.0 * np.pi)
    return out


def rest_height_offset(orientation: FloatArray, size: npt.ArrayLike) -> float:
    """Half the vertical extent of a box with this orientation: its centre height above its support."""
    from hara.geometry import rest_height

    return float(rest_height(orientation, size))
