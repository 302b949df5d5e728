"""Sampled futures as arrays: which item moves, how, and under which label; cubic Bezier curves."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: What a trajectory moves.
MOVES: tuple[str, ...] = ("nothing", "hand", "object")


@dataclass(frozen=True)
class Trajectories:
    """K sampled futures over the same times after now.

    Attributes
    ----------
    activities : tuple of str
        The activity each trajectory stands for (``"reaching"``, ..., ``"null"``), shape (K,).
    moves : ndarray of int64, shape (K,)
        Index into :data:`MOVES`: nothing (null), the hand (reaching) or an object with the
        nearest hand following it (every other activity).
    object_index : ndarray of int64, shape (K,)
        The object the activity is about (reached for, moved, opened); -1 for null.
    hand : ndarray of int64, shape (K,)
        The moving hand on the joint axis; -1 for null.
    times_s : ndarray, shape (F,)
        Seconds after now, increasing, all > 0.
    poses : ndarray, shape (K, F, 7)
        Poses of the moving item (the hand for reaching, the object otherwise); NaN for null.
    """

    activities: tuple[str, ...]
    moves: IntArray
    object_index: IntArray
    hand: IntArray
    times_s: FloatArray
    poses: FloatArray

    def __len__(self) -> int:
        return len(self.activities)

    @classmethod
    def empty(cls, times_s: npt.ArrayLike) -> Trajectories:
        times = np.asarray(times_s, dtype=np.float64)
        none = np.zeros(0, dtype=np.int64)
        return cls((), none, none.copy(), none.copy(), times, np.zeros((0, times.size, 7)))

    @classmethod
    def of(cls, activity: str, moves: str, object_index: int, hand: int, times_s: npt.ArrayLike,
           poses: npt.ArrayLike) -> Trajectories:
        """Trajectories of one activity and moved item; ``poses`` (K, F, 7)."""
        block = np.asarray(poses, dtype=np.float64)
        count = block.shape[0]
        return cls((activity,) * count, np.full(count, MOVES.index(moves), dtype=np.int64),
                   np.full(count, object_index, dtype=np.int64), np.full(count, hand, dtype=np.int64),
                   np.asarray(times_s, dtype=np.float64), block)

    @classmethod
    def concat(cls, parts: Sequence[Trajectories], times_s: npt.ArrayLike) -> Trajectories:
        """All trajectories of ``parts`` (which share ``times_s``) in order."""
        if not parts:
            return cls.empty(times_s)
        return cls(
            tuple(a for p in parts for a in p.activities),
            np.concatenate([p.moves for p in parts]),
            np.concatenate([p.object_index for p in parts]),
            np.concatenate([p.hand for p in parts]),
            np.asarray(times_s, dtype=np.float64),
            np.concatenate([p.poses for p in parts]),
        )

    def take(self, index: npt.ArrayLike) -> Trajectories:
        rows = np.asarray(index, dtype=np.int64).reshape(-1)
        return Trajectories(tuple(self.activities[i] for i in rows), self.moves[rows], self.object_index[rows],
                            self.hand[rows], self.times_s, self.poses[rows])


def bernstein_basis(s: npt.ArrayLike) -> FloatArray:
    """The cubic Bernstein polynomials ``(1-s)**3, 3 (1-s)**2 s, 3 (1-s) s**2, s**3`` at ``s`` (F,), shape (4, F).

    :func:`cubic_bezier` weighs its control points by them; the compiled samplers take them as
    an argument (NumPy's ``**`` is a SIMD ``pow`` that a kernel would not match bit for bit).
    """
    t = np.asarray(s, dtype=np.float64)[None, :, None]
    u = 1.0 - t
    out: FloatArray = np.concatenate([u**3, 3.0 * u**2 * t, 3.0 * u * t**2, t**3])[..., 0]
    return out


def cubic_bezier(p0: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike, p3: npt.ArrayLike,
                 s: npt.ArrayLike) -> FloatArray:
    """Points of cubic Bezier curves.

    Parameters
    ----------
    p0, p1, p2, p3 : array_like, shape (K, 3)
        Control points (start, two in between, end).
    s : array_like, shape (F,)
        Curve parameters in [0, 1].

    Returns
    -------
    ndarray, shape (K, F, 3)
    """
    basis = bernstein_basis(s)[:, None, :, None]
    a, b, c, d = (np.asarray(p, dtype=np.float64)[:, None, :] for p in (p0, p1, p2, p3))
    out: FloatArray = basis[0] * a + basis[1] * b + basis[2] * c + basis[3] * d
    return out
