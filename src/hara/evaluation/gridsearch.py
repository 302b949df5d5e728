"""Grid search of the SVM's C and gamma (thesis 6.2, Figure 6.1), fast and exhaustive.

The thesis's grid is C = 2^-1..2^4 and gamma = 2^-13..2^-6 (48 pairs), each scored by the
macro F1 of a 2-fold cross-validation on the training samples (scikit-learn's
``StratifiedKFold``, unshuffled, as ``GridSearchCV(cv=2)``). Two methods give the same
table:

``precomputed`` (default)
    Per fold the squared distances between all training samples, and from the held-out
    samples to them, are computed once with BLAS; the RBF kernel matrix ``exp(-gamma D)``
    of the smallest gamma follows, and each larger gamma's is a power of the previous one
    (its square, for the thesis's factor of 2). libsvm trains on it
    (``SVC(kernel="precomputed")``) for every C, so no kernel value is computed twice and
    libsvm's solver only looks values up. The fits of one gamma run in parallel threads
    (libsvm releases the GIL) sharing the one matrix. Memory: about 12 bytes x (training
    fold size)^2, 11 GB for the thesis's 30,000 samples per fold.
``rbf``
    Plain ``SVC(kernel="rbf")`` fits, one per (C, gamma, fold), in parallel processes: the
    exhaustive reference, to check ``precomputed`` against where it is affordable.

Given a Dask scheduler address, the fits run on that cluster through joblib's Dask backend
(one task per fold and gamma for ``precomputed``, per fit for ``rbf``); without one they
run locally.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.data.datasets import Dataset
from hara.data.metrics import frame_metrics
from hara.errors import HaraInputError
from hara.features.svm import SvmFeatures
from hara.models.base import ProgressCallback, model_class
from hara.models.kernels import ovo_pair_weights, ovr_shape, squared_distances

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

THESIS_C_EXPONENTS: tuple[int, ...] = tuple(range(-1, 5))
THESIS_GAMMA_EXPONENTS: tuple[int, ...] = tuple(range(-13, -5))
METHODS: tuple[str, ...] = ("precomputed", "rbf")
#: How long to try reaching a Dask scheduler, seconds.
DASK_CONNECT_TIMEOUT_S = 10.0
#: Held-out samples scored together (bounds the kernel block).
_BLOCK = 2048


@dataclass(frozen=True)
class GridResult:
    """Cross-validated macro F1 over a grid of C and gamma.

    Attributes
    ----------
    model : str
        ``svm`` or ``svm_nogaze`` (which features).
    Cs, gammas : tuple of float
    folds : int
    fold_f1 : ndarray, shape (len(Cs), len(gammas), folds)
    method : str
    elapsed_s : float
        Wall time of the whole search.
    samples : int
        Samples searched over (all folds together).
    backend : str
        ``local`` or the Dask scheduler address.
    """

    model: str
    Cs: tuple[float, ...]
    gammas: tuple[float, ...]
    folds: int
    fold_f1: FloatArray
    method: str
    elapsed_s: float
    samples: int
    backend: str = "local"
    fit_seconds: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def mean_f1(self) -> FloatArray:
        """Mean over folds, shape (len(Cs), len(gammas))."""
        return self.fold_f1.mean(axis=2)

    @property
    def std_f1(self) -> FloatArray:
        return self.fold_f1.std(axis=2)

    @property
    def best(self) -> tuple[float, float]:
        """(C, gamma) with the highest mean F1 (the first such in C, then gamma order)."""
        i, j = np.unravel_index(int(np.argmax(self.mean_f1)), self.mean_f1.shape)
        return self.Cs[i], self.gammas[j]

    @property
    def best_f1(self) -> float:
        return float(self.mean_f1.max())

    def to_dict(self) -> dict[str, Any]:
        best_c, best_gamma = self.best
        return {
            "model": self.model,
            "method": self.method,
            "backend": self.backend,
            "folds": self.folds,
            "samples": self.samples,
            "C": list(self.Cs),
            "gamma": list(self.gammas),
            "mean_f1": self.mean_f1.tolist(),
            "std_f1": self.std_f1.tolist(),
            "best": {"C": best_c, "gamma": best_gamma, "macro_f1": self.best_f1},
            "elapsed_s": self.elapsed_s,
            "fit_s_total": float(self.fit_seconds.sum()) if self.fit_seconds.size else None,
        }

    def table(self) -> str:
        """Markdown: rows C, columns gamma, mean macro F1 (the best in bold)."""
        best = np.unravel_index(int(np.argmax(self.mean_f1)), self.mean_f1.shape)
        head = "| C \\ gamma | " + " | ".join(f"2^{np.log2(g):.0f}" for g in self.gammas) + " |"
        lines = [head, "|---|" + "---|" * len(self.gammas)]
        for i, c in enumerate(self.Cs):
            cells = [f"**{v:.3f}**" if (i, j) == best else f"{v:.3f}" for j, v in enumerate(self.mean_f1[i])]
            lines.append(f"| 2^{np.log2(c):.0f} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def powers_of_two(exponents: Sequence[int]) -> tuple[float, ...]:
    return tuple(float(2.0**e) for e in exponents)


def _macro_f1(true: IntArray, scores: FloatArray, classes: IntArray, labels: int) -> float:
    predicted = classes[np.argmax(scores, axis=1)]
    return frame_metrics(true, predicted, labels).macro_f1


def rbf_from_distances(distances: NDArray[np.float32], gamma: float, *, n_jobs: int = 1) -> FloatArray:
    """``exp(-gamma D)`` as float64 (what libsvm reads), computed in row blocks by ``n_jobs`` threads."""
    from joblib import Parallel, delayed

    kernel = np.empty(distances.shape, dtype=np.float64)
    bounds = np.linspace(0, distances.shape[0], max(1, n_jobs) * 4 + 1).astype(int)

    def block(start: int, stop: int) -> None:
        np.multiply(distances[start:stop], -gamma, out=kernel[start:stop], dtype=np.float64)
        np.exp(kernel[start:stop], out=kernel[start:stop])

    Parallel(n_jobs=n_jobs, backend="threading")(
        delayed(block)(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    return kernel


def _fit_precomputed(kernel: FloatArray, y: IntArray, C: float, *, class_weight: str | None, tol: float,
                     cache_size_mb: float) -> tuple[IntArray, FloatArray, FloatArray, IntArray, IntArray, float]:
    from sklearn.svm import SVC

    start = time.perf_counter()
    svc = SVC(kernel="precomputed", C=C, class_weight=class_weight, tol=tol, cache_size=cache_size_mb).fit(kernel, y)
    return (svc.support_.astype(np.int64), np.asarray(svc._dual_coef_), np.asarray(svc._intercept_),
            np.asarray(svc._n_support, dtype=np.int64), svc.classes_.astype(np.int64), time.perf_counter() - start)


def _held_out_f1(distances_ba: NDArray[np.float32], y_b: IntArray, gamma: float, fitted: tuple[Any, ...],
                 labels: int) -> float:
    support, dual, intercept, n_support, classes, _ = fitted
    weights, first, second = ovo_pair_weights(dual, n_support)
    weights32 = weights.astype(np.float32)
    decisions = np.empty((distances_ba.shape[0], weights.shape[1]))
    for start in range(0, distances_ba.shape[0], _BLOCK):
        block = distances_ba[start:start + _BLOCK][:, support]
        block *= -gamma
        np.exp(block, out=block)
        decisions[start:start + _BLOCK] = block @ weights32
    decisions += intercept
    return _macro_f1(y_b, ovr_shape(decisions, first, second, classes.size), classes, labels)


def raise_kernel(kernel: FloatArray, ratio: float, *, n_jobs: int = 1) -> None:
    """``kernel ** ratio`` in place: the RBF kernel of ``ratio`` times the gamma (squaring for ratio 2)."""
    from joblib import Parallel, delayed

    bounds = np.linspace(0, kernel.shape[0], max(1, n_jobs) * 4 + 1).astype(int)

    def block(start: int, stop: int) -> None:
        part = kernel[start:stop]
        if ratio == 2.0:
            np.square(part, out=part)
        else:
            np.power(part, ratio, out=part)

    Parallel(n_jobs=n_jobs, backend="threading")(
        delayed(block)(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True))


def _precomputed_gamma(kernel: FloatArray, y_a: IntArray, distances_ba: NDArray[np.float32],
                       y_b: IntArray, gamma: float, Cs: Sequence[float], *, labels: int, n_jobs: int,
                       svc_params: dict[str, Any]) -> tuple[list[float], list[float]]:
    """F1 and fit seconds of every C for one fold and the kernel matrix of one gamma, fits in ``n_jobs`` threads."""
    from joblib import Parallel, delayed

    def one(C: float) -> tuple[float, float]:
        fitted = _fit_precomputed(kernel, y_a, C, **svc_params)
        return _held_out_f1(distances_ba, y_b, gamma, fitted, labels), fitted[-1]

    results = Parallel(n_jobs=n_jobs, backend="threading")(delayed(one)(C) for C in Cs)
    return [r[0] for r in results], [r[1] for r in results]


def _precomputed_task(x_a: NDArray[np.float32], y_a: IntArray, x_b: NDArray[np.float32], y_b: IntArray,
                      gamma: float, Cs: Sequence[float], labels: int,
                      svc_params: dict[str, Any]) -> tuple[list[float], list[float]]:
    """One (fold, gamma) task of a cluster run: distances, kernel and all Cs on one worker."""
    kernel = rbf_from_distances(squared_distances(x_a, x_a), gamma)
    distances_ba = squared_distances(x_b, x_a)
    return _precomputed_gamma(kernel, y_a, distances_ba, y_b, gamma, Cs, labels=labels, n_jobs=1,
                              svc_params=svc_params)


def _rbf_task(x_a: NDArray[np.float32], y_a: IntArray, x_b: NDArray[np.float32], y_b: IntArray, C: float,
              gamma: float, labels: int, svc_params: dict[str, Any]) -> tuple[float, float]:
    """One plain RBF SVC fit, scored on the held-out fold with scikit-learn's own decision function."""
    from sklearn.svm import SVC

    start = time.perf_counter()
    svc = SVC(kernel="rbf", C=C, gamma=gamma, class_weight=svc_params["class_weight"], tol=svc_params["tol"],
              cache_size=svc_params["cache_size_mb"]).fit(x_a, y_a)
    seconds = time.perf_counter() - start
    return _macro_f1(y_b, svc.decision_function(x_b), svc.classes_.astype(np.int64), labels), seconds


def _connect(scheduler: str) -> Any:
    try:
        from distributed import Client
    except ImportError:
        raise HaraInputError("Running the grid search on a Dask cluster needs dask and distributed: "
                             "pip install 'dask[distributed]'.") from None
    try:
        return Client(scheduler, timeout=f"{DASK_CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError) as exc:
        raise HaraInputError(f"Cannot reach the Dask scheduler at {scheduler} ({exc}).") from exc


def grid_search(
    dataset: Dataset,
    *,
    model: str = "svm",
    Cs: Sequence[float] = powers_of_two(THESIS_C_EXPONENTS),
    gammas: Sequence[float] = powers_of_two(THESIS_GAMMA_EXPONENTS),
    folds: int = 2,
    method: str = "precomputed",
    n_jobs: int = 2,
    scheduler: str | None = None,
    class_weight: str | None = "balanced",
    tol: float = 1e-3,
    cache_size_mb: float = 500.0,
    progress: ProgressCallback | None = None,
) -> GridResult:
    """Cross-validated macro F1 of the SVM for every (C, gamma).

    Parameters
    ----------
    dataset : Dataset
        The training samples (the search never sees the validation split).
    model : {"svm", "svm_nogaze"}
        Which feature vector (684 or 432).
    Cs, gammas : sequence of float
        Default: the thesis's grid.
    folds : int
        Cross-validation folds (default 2, the thesis's).
    method : {"precomputed", "rbf"}
        See the module docstring; both give the same table up to solver tolerance.
    n_jobs : int
        Parallel fits on this machine.
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``): run the fits on that cluster.
    progress : callable, optional
        ``progress(done, total)`` after each unit of work.

    Raises
    ------
    HaraInputError
        For an unknown model or method, an empty grid, too few folds or samples, a value
        that is not positive, or an unreachable scheduler.
    """
    from sklearn.model_selection import StratifiedKFold

    from hara.models.svm import SvmRecognizer

    cls = model_class(model)
    if not issubclass(cls, SvmRecognizer) or cls.input_kind.name not in ("svm684", "svm432"):
        raise HaraInputError(f"The grid search tunes C and gamma of the one-vs-one SVM (svm, or svm_nogaze on the "
                             f"432 vector); {model!r} is not one.")
    if method not in METHODS:
        raise HaraInputError(f"Unknown grid search method {method!r}; the methods are {', '.join(METHODS)}.")
    grid_c, grid_gamma = tuple(float(c) for c in Cs), tuple(float(g) for g in gammas)
    if not grid_c or not grid_gamma or min(grid_c + grid_gamma) <= 0:
        raise HaraInputError("The grid needs at least one C and one gamma, all positive.")
    if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
        raise HaraInputError(f"The grid search needs a whole number of folds >= 2. Got {folds!r} instead.")
    inputs = dataset.inputs(cls.input_kind)
    assert isinstance(inputs, SvmFeatures)
    x, y = inputs.as_float32().values, dataset.label_ids
    counts = np.bincount(y)
    if counts[counts > 0].min() < folds or np.count_nonzero(counts) < 2:
        raise HaraInputError(f"{folds}-fold cross-validation needs at least {folds} samples of each of at least "
                             "2 labels.")
    labels = len(dataset.vocabulary)
    splits = list(StratifiedKFold(n_splits=folds).split(x, y))
    svc_params = {"class_weight": class_weight, "tol": float(tol), "cache_size_mb": float(cache_size_mb)}
    f1 = np.zeros((len(grid_c), len(grid_gamma), folds))
    seconds = np.zeros_like(f1)
    start = time.perf_counter()
    client = _connect(scheduler) if scheduler else None
    try:
        if method == "precomputed" and client is None:
            total, done = folds * len(grid_gamma), 0
            # Ascending gammas: the next kernel is a power of the last (the square for the thesis's
            # factor 2), so the training distances are needed only once and then freed.
            order = np.argsort(grid_gamma)
            for fold, (train, test) in enumerate(splits):
                kernel = rbf_from_distances(squared_distances(x[train], x[train]), grid_gamma[order[0]],
                                            n_jobs=n_jobs)
                distances_ba = squared_distances(x[test], x[train])
                for rank, j in enumerate(order):
                    if rank:
                        raise_kernel(kernel, grid_gamma[j] / grid_gamma[order[rank - 1]], n_jobs=n_jobs)
                    scores, fit_s = _precomputed_gamma(kernel, y[train], distances_ba, y[test], grid_gamma[j],
                                                       grid_c, labels=labels, n_jobs=n_jobs, svc_params=svc_params)
                    f1[:, j, fold], seconds[:, j, fold] = scores, fit_s
                    done += 1
                    if progress is not None:
                        progress(done, total)
                del kernel, distances_ba
        else:
            _run_tasks(x, y, splits, grid_c, grid_gamma, method, labels, svc_params, f1, seconds,
                       n_jobs=n_jobs, dask=client is not None, progress=progress)
    finally:
        if client is not None:
            client.close()
    return GridResult(model=model, Cs=grid_c, gammas=grid_gamma, folds=folds, fold_f1=f1, method=method,
                      elapsed_s=time.perf_counter() - start, samples=int(y.size),
                      backend=scheduler or "local", fit_seconds=seconds)


def _run_tasks(x: NDArray[np.float32], y: IntArray, splits: list[tuple[IntArray, IntArray]], grid_c: tuple[float, ...],
               grid_gamma: tuple[float, ...], method: str, labels: int, svc_params: dict[str, Any], f1: FloatArray,
               seconds: FloatArray, *, n_jobs: int, dask: bool, progress: ProgressCallback | None) -> None:
    """Independent tasks through joblib: local processes, or a Dask cluster."""
    from joblib import Parallel, delayed, parallel_config

    keys: list[tuple[int, ...]]
    if method == "precomputed":
        keys = [(fold, j) for fold in range(len(splits)) for j in range(len(grid_gamma))]
        calls = [delayed(_precomputed_task)(x[splits[k[0]][0]], y[splits[k[0]][0]], x[splits[k[0]][1]],
                                            y[splits[k[0]][1]], grid_gamma[k[1]], grid_c, labels, svc_params)
                 for k in keys]
    else:
        keys = [(fold, i, j) for fold in range(len(splits)) for i in range(len(grid_c)) for j in range(len(grid_gamma))]
        calls = [delayed(_rbf_task)(x[splits[k[0]][0]], y[splits[k[0]][0]], x[splits[k[0]][1]], y[splits[k[0]][1]],
                                    grid_c[k[1]], grid_gamma[k[2]], labels, svc_params) for k in keys]
    backend = {"backend": "dask"} if dask else {"backend": "loky", "n_jobs": n_jobs}
    with parallel_config(**backend):
        results = Parallel(return_as="generator")(calls)
        for done, (key, result) in enumerate(zip(keys, results, strict=True), start=1):
            if method == "precomputed":
                f1[:, key[1], key[0]], seconds[:, key[1], key[0]] = result
            else:
                f1[key[1], key[2], key[0]], seconds[key[1], key[2], key[0]] = result
            if progress is not None:
                progress(done, len(keys))
