"""Motion-capture realism (thesis A.1): marker jitter, rigid-body dropouts, head glitches.

All functions return new arrays and draw from the generator they are given, vectorized
over frames.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hara.geometry import axis_angle_quaternions, compose_quaternions
from hara.sim.actor import head_glitch_rotation
from hara.sim.scenario import TrackingNoise

FloatArray = NDArray[np.float64]

#: Typical spread of a rigid body's markers; sets the orientation noise that matches the jitter.
MARKER_SPREAD_M = 0.05


def jittered(poses: FloatArray, jitter_m: float, rng: np.random.Generator) -> FloatArray:
    """Poses (T, K, 7) with Gaussian position noise and the matching orientation noise."""
    if jitter_m <= 0:
        return poses.copy()
    out = poses.copy()
    out[..., :3] += jitter_m * rng.standard_normal(poses.shape[:-1] + (3,))
    rotation_vector = (jitter_m / MARKER_SPREAD_M) * rng.standard_normal(poses.shape[:-1] + (3,))
    angle = np.linalg.norm(rotation_vector, axis=-1)
    axis = rotation_vector / np.maximum(angle, 1e-12)[..., None]
    out[..., 3:] = compose_quaternions(axis_angle_quaternions(axis, angle), poses[..., 3:])
    return out


def random_runs(
    count_frames: int, *, rate_per_min: float, mean_s: float, frame_rate_hz: float, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """Frames inside runs with Poisson onsets and gamma lengths, shape (count_frames,)."""
    mask = np.zeros(count_frames, dtype=bool)
    minutes = count_frames / frame_rate_hz / 60.0
    count = rng.poisson(rate_per_min * minutes) if rate_per_min > 0 else 0
    if count == 0:
        return mask
    starts = rng.integers(0, count_frames, count)
    lengths = np.maximum(1, np.rint(rng.gamma(2.0, mean_s / 2.0, count) * frame_rate_hz).astype(np.int64))
    marks = np.zeros(count_frames + 1, dtype=np.int64)
    np.add.at(marks, starts, 1)
    np.add.at(marks, np.minimum(starts + lengths, count_frames), -1)
    return np.cumsum(marks[:-1]) > 0


def with_dropouts(
    poses: FloatArray, noise: TrackingNoise, frame_rate_hz: float, rng: np.random.Generator
) -> FloatArray:
    """Object poses (T, N, 7) with NaN runs where a rigid body was not tracked."""
    out = poses.copy()
    for body in range(poses.shape[1]):
        lost = random_runs(
            poses.shape[0],
            rate_per_min=noise.dropouts_per_min,
            mean_s=noise.dropout_mean_s,
            frame_rate_hz=frame_rate_hz,
            rng=rng,
        )
        out[lost, body] = np.nan
    return out


def with_head_glitches(
    head_poses: FloatArray, noise: TrackingNoise, frame_rate_hz: float, rng: np.random.Generator
) -> FloatArray:
    """Head poses (T, 7) where Motive mistook headset markers for head markers.

    During a glitch the orientation is off by a large rotation (30-180 degrees) that stays
    fixed relative to the head; the position stays right.
    """
    glitched = random_runs(
        head_poses.shape[0],
        rate_per_min=noise.head_glitches_per_min,
        mean_s=noise.head_glitch_mean_s,
        frame_rate_hz=frame_rate_hz,
        rng=rng,
    )
    out = head_poses.copy()
    if not glitched.any():
        return out
    # One rotation per glitch run.
    run_id = np.cumsum(np.diff(np.concatenate([[0], glitched.astype(np.int64)])) == 1)[glitched]
    rotations = head_glitch_rotation(rng, int(run_id.max()))[run_id - 1]
    out[glitched, 3:] = compose_quaternions(head_poses[glitched, 3:], rotations)
    return out
