"""The thesis's synthetic sanity dataset for the simple LSTM (thesis 6.3.2).

2D trajectories start from one point and move forward in y; each ends at a random x, and
the class is that target x in one of 8 equal bins. Only the first half of each trajectory
is given to the model, so it must extrapolate where the motion is heading. The thesis used
75,000 trajectories split as the activity data (80 % training) and reached macro F1 0.96.

The exact trajectory shape is not in the thesis; here the lateral motion is a smoothstep
(minimum-jerk-like) ``x(s) = x_end (3 s^2 - 2 s^3)`` along ``y(s) = s``, ``s`` in [0, 1],
with Gaussian noise on every point.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError

#: Trajectories and split of the thesis.
SANITY_TRAJECTORIES = 75_000
SANITY_TRAIN_FRACTION = 0.8


def sanity_trajectories(
    count: int = SANITY_TRAJECTORIES,
    *,
    seed: int,
    steps: int = 22,
    classes: int = 8,
    noise_m: float = 0.01,
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """The first halves of ``count`` random trajectories and their classes.

    Parameters
    ----------
    count : int
        Number of trajectories (default 75,000).
    seed : int
    steps : int
        Points per whole trajectory; the model sees the first ``steps // 2``.
    classes : int
        Bins of the target x over [-1, 1).
    noise_m : float
        Standard deviation of the noise on every coordinate (units of the trajectory length).

    Returns
    -------
    sequences : ndarray of float32, shape (count, steps // 2, 2)
        ``x, y`` per point, oldest first.
    labels : ndarray of int64, shape (count,)
        The bin of each trajectory's target x, 0 .. classes - 1.

    Raises
    ------
    HaraInputError
        When a count is not a positive whole number or the noise is negative.
    """
    for name, value, low in (("count", count, 1), ("steps", steps, 2), ("classes", classes, 2)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise HaraInputError(f"The sanity dataset's {name} must be a whole number >= {low}. Got {value!r} instead.")
    if not noise_m >= 0:
        raise HaraInputError(f"The sanity dataset's noise must be >= 0. Got {noise_m!r} instead.")
    rng = np.random.default_rng(seed)
    targets = rng.uniform(-1.0, 1.0, size=count)
    progress = np.linspace(0.0, 1.0, steps)[: steps // 2]
    lateral = targets[:, None] * (3 * progress**2 - 2 * progress**3)[None, :]
    forward = np.broadcast_to(progress, lateral.shape)
    points = np.stack([lateral, forward], axis=-1) + rng.normal(0.0, noise_m, size=lateral.shape + (2,))
    return points.astype(np.float32), target_classes(targets, classes)


def target_classes(targets: NDArray[np.float64], classes: int = 8) -> NDArray[np.int64]:
    """The bin of each target x over [-1, 1) (values outside go to the end bins)."""
    bins = np.floor((np.asarray(targets) + 1.0) / 2.0 * classes).astype(np.int64)
    return np.clip(bins, 0, classes - 1)


def least_squares_classes(sequences: NDArray[np.floating], *, steps: int = 22, classes: int = 8) -> NDArray[np.int64]:
    """The classes that the known trajectory shape gives: the target x fitted by least squares
    to the observed lateral positions (the maximum-likelihood fit under the Gaussian noise),
    then binned. What a model can reach on this data is about what this reaches.

    Parameters
    ----------
    sequences : array, shape (count, steps // 2, 2)
        As returned by :func:`sanity_trajectories` with the same ``steps``.
    """
    progress = np.linspace(0.0, 1.0, steps)[: steps // 2]
    shape = 3 * progress**2 - 2 * progress**3
    lateral = np.asarray(sequences, dtype=np.float64)[..., 0]
    if lateral.shape[1:] != shape.shape:
        raise HaraInputError(f"Sanity sequences of {steps} steps have {shape.size} points each; "
                             f"got {lateral.shape[1:] or 'no'} instead.")
    return target_classes(lateral @ shape / (shape @ shape), classes)
