"""Learning curves (thesis 6.3.1, Figure 6.2): validation macro F1 against training subset size.

For each subset size, several random subsets of the training samples (more for small
sizes, where subsets differ most: the thesis used 15 up to 12.5 % of the data and a single
one above 50 %) train a fresh model each; the mean and standard deviation of their macro F1
on the validation samples form the curve.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.data.datasets import Dataset
from hara.data.metrics import frame_metrics
from hara.errors import HaraInputError
from hara.models.base import ProgressCallback, create

#: Default subset sizes as fractions of the training samples.
DEFAULT_FRACTIONS: tuple[float, ...] = (0.025, 0.05, 0.1, 0.125, 0.25, 0.5, 0.75, 1.0)


def default_repeats(fraction: float) -> int:
    """Subsets per size, as the thesis: 15 up to 12.5 %, 5 up to 25 %, 3 up to 50 %, then 1."""
    if fraction <= 0.125 + 1e-9:
        return 15
    if fraction <= 0.25 + 1e-9:
        return 5
    if fraction <= 0.5 + 1e-9:
        return 3
    return 1


@dataclass(frozen=True)
class LearningCurve:
    """Validation macro F1 per training subset size.

    Attributes
    ----------
    model : str
    sizes : tuple of int
        Training samples per subset.
    f1 : tuple of tuple of float
        Per size, the macro F1 of each subset.
    elapsed_s : float
    """

    model: str
    sizes: tuple[int, ...]
    f1: tuple[tuple[float, ...], ...]
    elapsed_s: float

    @property
    def mean_f1(self) -> tuple[float, ...]:
        return tuple(float(np.mean(v)) for v in self.f1)

    @property
    def std_f1(self) -> tuple[float, ...]:
        return tuple(float(np.std(v)) for v in self.f1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "sizes": list(self.sizes),
            "repeats": [len(v) for v in self.f1],
            "mean_f1": list(self.mean_f1),
            "std_f1": list(self.std_f1),
            "f1": [list(v) for v in self.f1],
            "elapsed_s": self.elapsed_s,
        }

    def table(self) -> str:
        lines = ["| training samples | subsets | mean macro F1 | std |", "|---|---|---|---|"]
        for size, values, mean, std in zip(self.sizes, self.f1, self.mean_f1, self.std_f1, strict=True):
            lines.append(f"| {size} | {len(values)} | {mean:.3f} | {std:.3f} |")
        return "\n".join(lines)


def _subset(train: Dataset, size: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """A random subset of ``size`` samples that holds at least two labels (sorted indices)."""
    for _ in range(100):
        rows = np.sort(rng.choice(len(train), size=size, replace=False))
        if np.unique(train.label_ids[rows]).size >= 2:
            return rows
    raise HaraInputError(f"Random subsets of {size} training samples keep holding a single label; use larger sizes.")


def learning_curve(
    train: Dataset,
    validation: Dataset,
    *,
    model: str = "svm",
    params: dict[str, Any] | None = None,
    fractions: Sequence[float] = DEFAULT_FRACTIONS,
    repeats: Sequence[int] | None = None,
    seed: int = 0,
    n_jobs: int = 1,
    progress: ProgressCallback | None = None,
) -> LearningCurve:
    """Train ``model`` on random subsets of ``train`` and score each on ``validation``.

    Parameters
    ----------
    fractions : sequence of float
        Subset sizes as fractions of the training samples, in (0, 1].
    repeats : sequence of int, optional
        Subsets per size; default :func:`default_repeats`.
    seed : int
        Seeds the subset draws.
    n_jobs : int
        Fits in parallel (threads; the SVM's libsvm releases the GIL).

    Raises
    ------
    HaraInputError
        For fractions outside (0, 1], repeats that do not match them, or as the model's fit.
    """
    from joblib import Parallel, delayed

    fractions = tuple(float(f) for f in fractions)
    if not fractions or any(not 0 < f <= 1 for f in fractions):
        raise HaraInputError(f"Learning curve fractions must lie in (0, 1]. Got {list(fractions)} instead.")
    counts = tuple(default_repeats(f) for f in fractions) if repeats is None else tuple(int(r) for r in repeats)
    if len(counts) != len(fractions) or min(counts) < 1:
        raise HaraInputError(f"Give one repeat count >= 1 per fraction ({len(fractions)}). Got {list(counts)} instead.")
    rng = np.random.default_rng(seed)
    sizes = tuple(max(2, int(round(f * len(train)))) for f in fractions)
    jobs = [(k, _subset(train, size, rng) if size < len(train) else np.arange(len(train)))
            for k, (size, count) in enumerate(zip(sizes, counts, strict=True)) for _ in range(count)]
    create(model, **(params or {}))  # unknown model or parameter: fail before the work
    labels = len(train.vocabulary)
    start = time.perf_counter()

    def one(rows: NDArray[np.int64]) -> float:
        fitted = create(model, **(params or {})).fit(train.subset(rows))
        return frame_metrics(validation.label_ids, fitted.predict(validation), labels).macro_f1

    scores: list[list[float]] = [[] for _ in sizes]
    results = Parallel(n_jobs=n_jobs, backend="threading", return_as="generator")(delayed(one)(rows) for _, rows in jobs)
    for done, ((k, _), score) in enumerate(zip(jobs, results, strict=True), start=1):
        scores[k].append(score)
        if progress is not None:
            progress(done, len(jobs))
    return LearningCurve(model=model, sizes=sizes, f1=tuple(tuple(s) for s in scores),
                         elapsed_s=time.perf_counter() - start)
