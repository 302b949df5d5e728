"""Random streams drawn piece by piece, and exact statistics of sequences too long to hold.

Each stage of the simulator draws from its own generator in a fixed order over the whole
session: all the position noise of every frame, then all the rotation noise, and so on. To
make a session in chunks and still draw exactly the same numbers, every run of draws gets a
generator of its own, :func:`forked` where that run starts in the stage's stream; the stream
reaches the next run's start by :func:`skip`, which draws the numbers in blocks and drops
them, so memory does not grow with the session. Drawing ``n`` values in pieces gives the
same values as drawing them at once (NumPy fills arrays one value after the other).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Draws ``n`` values from a generator.
Draw = Callable[[np.random.Generator, int], object]

#: Values drawn per block while skipping.
SKIP_BLOCK = 1 << 20


def normals(rng: np.random.Generator, count: int) -> FloatArray:
    """``count`` standard normal values."""
    return rng.standard_normal(count)


def uniforms(rng: np.random.Generator, count: int) -> FloatArray:
    """``count`` values uniform on [0, 1)."""
    return rng.random(count)


def forked(rng: np.random.Generator) -> np.random.Generator:
    """A generator in the state of ``rng`` that draws on its own from now on."""
    return copy.deepcopy(rng)


def skip(rng: np.random.Generator, draw: Draw, count: int) -> None:
    """Advance ``rng`` past ``count`` draws of ``draw``, as if they had been drawn at once."""
    done = 0
    while done < count:
        block = min(SKIP_BLOCK, count - done)
        draw(rng, block)
        done += block


def accumulated(values: FloatArray, carry: float | None) -> FloatArray:
    """``np.cumsum(values)`` of a piece of a sequence, continued from the previous piece.

    Parameters
    ----------
    values : ndarray, shape (n,)
    carry : float or None
        The last running sum of the previous piece; None for the first piece.

    Returns
    -------
    ndarray, shape (n,)
        The same numbers as the matching part of ``np.cumsum`` over the whole sequence,
        whose sums run strictly left to right.
    """
    if carry is None:
        return np.cumsum(values)
    return np.cumsum(np.concatenate([[carry], values]))[1:]


def differences(pieces: Iterable[FloatArray]) -> Iterator[FloatArray]:
    """``np.diff`` of a sequence given in pieces, piece by piece."""
    last: float | None = None
    for piece in pieces:
        if piece.size == 0:
            continue
        yield np.diff(piece) if last is None else np.diff(np.concatenate([[last], piece]))
        last = float(piece[-1])


def exact_median(pieces: Callable[[], Iterable[FloatArray]], *, bins: int = 4096) -> float:
    """``np.median`` of a long sequence of finite values, exactly, holding one piece at a time.

    Parameters
    ----------
    pieces : callable
        Returns an iterable over the sequence's pieces (1-D arrays), the same each call; it is
        called three times: for the count and range, for a histogram, and for the values in
        the one or two bins that hold the middle ranks.
    bins : int
        Histogram bins.

    Returns
    -------
    float
        The middle value, or the mean of the two middle values, as ``np.median`` computes it;
        NaN for an empty sequence.
    """
    count, low, high = 0, np.inf, -np.inf
    for piece in pieces():
        if piece.size:
            count += piece.size
            low, high = min(low, float(piece.min())), max(high, float(piece.max()))
    if count == 0:
        return float("nan")
    ranks = [(count - 1) // 2, count // 2]
    edges = np.linspace(low, high, bins + 1)[1:-1]
    histogram = np.zeros(bins, dtype=np.int64)
    for piece in pieces():
        histogram += np.bincount(np.searchsorted(edges, piece, side="right"), minlength=bins)
    before = np.concatenate([[0], np.cumsum(histogram)])
    wanted = sorted({int(np.searchsorted(before, rank, side="right")) - 1 for rank in ranks})
    found: dict[int, list[tuple[FloatArray, NDArray[np.int64]]]] = {b: [] for b in wanted}
    for piece in pieces():
        where = np.searchsorted(edges, piece, side="right")
        for b in wanted:
            values, counts = np.unique(piece[where == b], return_counts=True)
            found[b].append((values, counts))
    middle = []
    for rank in ranks:
        b = int(np.searchsorted(before, rank, side="right")) - 1
        values = np.concatenate([v for v, _ in found[b]])
        counts = np.concatenate([c for _, c in found[b]])
        distinct, inverse = np.unique(values, return_inverse=True)
        totals = np.bincount(inverse, weights=counts, minlength=distinct.size)
        position = int(np.searchsorted(np.cumsum(totals), rank - before[b], side="right"))
        middle.append(distinct[position])
    if count % 2:
        return float(middle[0])
    return float(np.mean(np.array(middle)))
