"""The simulated eye tracker: a gaze ray from between the eyes at about 200 Hz.

The script plans fixations (see :class:`hara.sim.tracks.Fixations`); this module turns
them into the tracker's stream, vectorized over samples: irregular timestamps on the
tracker's own clock, saccades between fixations with durations from the main sequence
(about 2.2 ms per degree plus 21 ms, so they are fast), angular noise (a slowly wandering
part and a white part), and blinks, during which samples are invalid (confidence 0).
"""

from __future__ import annotations

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from hara.recording import GazeStream
from hara.sim.motion import minimum_jerk
from hara.sim.scenario import GazeModel
from hara.sim.tracks import Fixations

FloatArray = NDArray[np.float64]

#: Distance of the far point along the gaze ray, metres.
FAR_POINT_M = 10.0


def gaze_sample_times(duration_s: float, model: GazeModel, rng: np.random.Generator) -> FloatArray:
    """Irregular sample times on ``[0, duration_s)``, about ``model.rate_hz`` per second.

    Intervals vary by ``model.timestamp_jitter`` (relative), and about 1 % of the samples
    are missing, as with the Pupil tracker.
    """
    period = 1.0 / model.rate_hz
    count = int(duration_s * model.rate_hz * 1.1) + 16
    intervals = period * np.clip(1.0 + model.timestamp_jitter * rng.standard_normal(count), 0.3, 3.0)
    if model.timestamp_jitter > 0:
        intervals += period * (rng.random(count) < 0.01)
    times = rng.uniform(0.0, period) + np.concatenate([[0.0], np.cumsum(intervals[:-1])])
    return times[times < duration_s]


def _perpendicular_basis(directions: FloatArray) -> tuple[FloatArray, FloatArray]:
    helper = np.where(np.abs(directions[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    first = np.cross(directions, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    return first, np.cross(directions, first)


def _unit(vectors: FloatArray) -> FloatArray:
    out: FloatArray = vectors / np.maximum(np.linalg.norm(vectors, axis=1, keepdims=True), 1e-12)
    return out


def blink_mask(times_s: FloatArray, model: GazeModel, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Samples that fall inside a blink (Poisson onsets, gamma durations), shape (G,)."""
    mask = np.zeros(times_s.size, dtype=bool)
    if model.blinks_per_min <= 0 or times_s.size == 0:
        return mask
    duration = float(times_s[-1])
    count = rng.poisson(model.blinks_per_min * duration / 60.0)
    onsets = np.sort(rng.uniform(0.0, duration, count))
    lengths = rng.gamma(4.0, model.blink_mean_s / 4.0, count)
    first = np.searchsorted(times_s, onsets)
    last = np.searchsorted(times_s, onsets + lengths)
    marks = np.zeros(times_s.size + 1, dtype=np.int64)
    np.add.at(marks, first, 1)
    np.add.at(marks, last, -1)
    return np.cumsum(marks[:-1]) > 0


def render_gaze(
    fixations: Fixations,
    *,
    times_s: FloatArray,
    frame_times_s: FloatArray,
    eyes: FloatArray,
    object_poses: FloatArray,
    base_poses: FloatArray,
    model: GazeModel,
    rng: np.random.Generator,
) -> GazeStream:
    """The gaze stream for planned fixations.

    Parameters
    ----------
    fixations : Fixations
    times_s : ndarray, shape (G,)
        Sample times (see :func:`gaze_sample_times`).
    frame_times_s : ndarray, shape (T,)
        Motion-capture frame times.
    eyes : ndarray, shape (T, 3)
        Midpoint between the eyes at each frame (noise-free).
    object_poses : ndarray, shape (T, N, 7)
        Noise-free object poses, for targets on objects.
    base_poses : ndarray, shape (T, 7)
        The actor's base, for targets in the body frame.
    model : GazeModel
    rng : numpy.random.Generator

    Returns
    -------
    GazeStream
        Origins between the eyes, far points 10 m along the ray, confidence 0 in blinks and
        0.8-1.0 otherwise.
    """
    frame_rate = 1.0 / np.median(np.diff(frame_times_s)) if frame_times_s.size > 1 else 120.0
    frame = np.clip(np.rint(times_s * frame_rate).astype(np.int64), 0, frame_times_s.size - 1)
    origins = np.stack([np.interp(times_s, frame_times_s, eyes[:, k]) for k in range(3)], axis=-1)
    target, fixation = fixations.targets(times_s, frame, object_poses, base_poses)
    before, _ = fixations.targets(times_s, frame, object_poses, base_poses, previous=True)
    direction = _unit(target - origins)
    previous = _unit(before - origins)

    # Saccade from the previous target to the current one, with main-sequence duration.
    starts = np.asarray(fixations.start_s)[fixation]
    amplitude_deg = np.degrees(np.arccos(np.clip(np.sum(direction * previous, axis=1), -1.0, 1.0)))
    saccade_s = 0.021 + 0.0022 * amplitude_deg
    elapsed = times_s - starts
    blend = np.where(fixation > 0, minimum_jerk(elapsed / saccade_s), 1.0)[:, None]
    direction = _unit((1.0 - blend) * previous + blend * direction)

    # Angular noise: half of the variance wanders slowly (fixation scatter, drift), half is white.
    sigma = np.radians(model.noise_deg) / np.sqrt(2.0)
    if sigma > 0:
        period = float(np.median(np.diff(times_s))) if times_s.size > 1 else 1.0 / model.rate_hz
        alpha = np.exp(-period / 0.3)
        drive = rng.standard_normal((times_s.size, 2)) * np.sqrt(1.0 - alpha**2)
        slow, _ = scipy.signal.lfilter([1.0], [1.0, -alpha], drive, axis=0, zi=rng.standard_normal((1, 2)) * alpha)
        noise = sigma * np.sqrt(0.5) * (slow + rng.standard_normal((times_s.size, 2)))
        first, second = _perpendicular_basis(direction)
        direction = _unit(direction + noise[:, :1] * first + noise[:, 1:] * second)

    blinking = blink_mask(times_s, model, rng)
    confidence = np.clip(0.8 + 0.2 * rng.beta(5.0, 1.5, times_s.size), 0.0, 1.0)
    if blinking.any():
        # The eyelid covers the pupil: the tracker reports a garbage ray with no confidence.
        first, second = _perpendicular_basis(direction[blinking])
        garbage = np.radians(15.0) * rng.standard_normal((int(blinking.sum()), 2))
        direction[blinking] = _unit(direction[blinking] + garbage[:, :1] * first + garbage[:, 1:] * second)
        confidence[blinking] = 0.0
    return GazeStream(
        times_s=times_s,
        origins=origins,
        far_points=origins + FAR_POINT_M * direction,
        confidence=confidence,
    )


def look_targets_at_frames(
    fixations: Fixations, frame_times_s: FloatArray, object_poses: FloatArray, base_poses: FloatArray
) -> FloatArray:
    """The fixated point at every frame (no saccade, no noise), shape (T, 3): what the head follows."""
    frame = np.arange(frame_times_s.size, dtype=np.int64)
    points, _ = fixations.targets(frame_times_s, frame, object_poses, base_poses)
    return points
