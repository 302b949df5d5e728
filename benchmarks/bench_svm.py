"""Speed of the SVM on thesis-size data: solvers, prediction paths and the thesis's grid search.

    .venv/bin/python benchmarks/bench_svm.py [--work DIR] [--solvers libsvm,sklearnex] [--skip-grid]

Data: 125 simulated minutes in 10 sessions (seed 7), the thesis's protocol (leading and
trailing null dropped, first 80 % of each session trains, samples at 10 Hz): about 60,000
training and 15,000 validation samples of the 684 vector, as in thesis chapter 6. The
sessions and their feature cache are kept in --work, so a second run starts at once.

Prints, with the machine's load average beside each row (other work on the machine slows
everything down):

1. per solver (scikit-learn's libsvm; scikit-learn-intelex's oneDAL when importable): the
   fit on all training samples, the solver's own prediction of the validation samples, and
   hara's BLAS prediction from the fitted arrays (what ``svm`` uses), with macro F1;
2. the thesis's grid (C = 2^-1..2^4, gamma = 2^-13..2^-6, 2-fold cross-validation, 48 pairs,
   96 fits on 30,000 samples each) with the precomputed-kernel method on --jobs threads;
3. the check that it finds the exhaustive search's optimum: both methods on a random
   subset of --check-samples training samples (plain RBF fits, the exhaustive reference).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from hara.data.datasets import build_split
from hara.data.metrics import frame_metrics
from hara.evaluation.gridsearch import THESIS_C_EXPONENTS, THESIS_GAMMA_EXPONENTS, grid_search, powers_of_two
from hara.models.kernels import KernelExpansion, ovo_pair_weights, ovr_shape
from hara.models.svm import DEFAULT_C, DEFAULT_GAMMA, make_svc, svc_class


def load() -> float:
    return float(open("/proc/loadavg").read().split()[0]) if Path("/proc/loadavg").exists() else float("nan")


def thesis_data(work: Path, *, minutes: float, sessions: int, seed: int):  # noqa: ANN201
    from hara.sim import simulated_dataset

    folder = simulated_dataset(work / f"sim-{minutes:g}min-{sessions}x-seed{seed}", minutes=minutes,
                               sessions=sessions, seed=seed)
    return build_split(folder, cache_dir=folder / ".hara-cache")


def macro_f1(true: np.ndarray, predicted: np.ndarray) -> float:
    return frame_metrics(true, predicted, int(max(true.max(), predicted.max())) + 1).macro_f1


def solver_rows(solver: str, x: np.ndarray, y: np.ndarray, x_val: np.ndarray, y_val: np.ndarray,
                own_predict_samples: int) -> None:
    try:
        svc_class(solver)
    except Exception as exc:  # noqa: BLE001  (report why the solver is missing and go on)
        print(f"{solver:<10} not available: {exc}")
        return
    estimator = make_svc(C=DEFAULT_C, gamma=DEFAULT_GAMMA, class_weight="balanced", tol=1e-3, cache_size_mb=2000.0,
                         max_iter=-1, solver=solver)
    start = time.perf_counter()
    estimator.fit(x, y)
    fit_s = time.perf_counter() - start
    print(f"{solver:<10} fit          {x.shape[0]:>6} x {x.shape[1]}  {fit_s:8.1f} s   "
          f"{estimator.support_vectors_.shape[0]} support vectors   load {load():.1f}", flush=True)
    part = x_val[:own_predict_samples]
    start = time.perf_counter()
    own = estimator.predict(part)
    own_s = time.perf_counter() - start
    print(f"{solver:<10} own predict  {part.shape[0]:>6} samples   {own_s:8.1f} s   "
          f"({own_s / part.shape[0] * 1e3:.2f} ms/sample; x{x_val.shape[0] / part.shape[0]:.1f} for all "
          f"{x_val.shape[0]}: {own_s * x_val.shape[0] / part.shape[0]:.0f} s)   load {load():.1f}", flush=True)
    weights, first, second = ovo_pair_weights(estimator._dual_coef_, estimator._n_support)
    expansion = KernelExpansion(estimator.support_vectors_, weights, estimator._intercept_, DEFAULT_GAMMA)
    start = time.perf_counter()
    scores = ovr_shape(expansion(x_val), first, second, estimator.classes_.size)
    blas_s = time.perf_counter() - start
    predicted = estimator.classes_[np.argmax(scores, axis=1)]
    agree = float(np.mean(predicted[: part.shape[0]] == own))
    print(f"{solver:<10} hara predict {x_val.shape[0]:>6} samples   {blas_s:8.1f} s   macro F1 "
          f"{macro_f1(y_val, predicted):.3f}, agrees with own predict on {agree:.1%}   load {load():.1f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("bench_out/svm"), help="sessions and feature cache")
    parser.add_argument("--minutes", type=float, default=125.0)
    parser.add_argument("--sessions", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--solvers", default="libsvm,sklearnex", help="comma-separated: libsvm, sklearnex")
    parser.add_argument("--fit-samples", type=int, default=None, help="train on this many samples (default all)")
    parser.add_argument("--own-predict-samples", type=int, default=3000,
                        help="validation samples for the solvers' own (slow) predict; the rest is extrapolated")
    parser.add_argument("--jobs", type=int, default=2, help="threads of the grid search")
    parser.add_argument("--skip-solvers", action="store_true")
    parser.add_argument("--skip-grid", action="store_true")
    parser.add_argument("--check-samples", type=int, default=6000, help="samples of the exhaustive-search check")
    args = parser.parse_args()

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, python "
          f"{platform.python_version()}, numpy {np.__version__}; load average {load():.1f}")
    start = time.perf_counter()
    split = thesis_data(args.work, minutes=args.minutes, sessions=args.sessions, seed=args.seed)
    x, y = split.train.inputs("svm684").values, split.train.label_ids
    x_val, y_val = split.validation.inputs("svm684").values, split.validation.label_ids
    print(f"data: {args.minutes:g} simulated min in {args.sessions} sessions: {x.shape[0]} training and "
          f"{x_val.shape[0]} validation samples of {x.shape[1]} features ({time.perf_counter() - start:.0f} s)\n",
          flush=True)

    if not args.skip_solvers:
        print("1. solvers: RBF SVC, C = 2^3, gamma = 2^-8, balanced class weights")
        fit_rows = slice(None) if args.fit_samples is None else slice(0, args.fit_samples)
        for solver in args.solvers.split(","):
            solver_rows(solver.strip(), x[fit_rows], y[fit_rows], x_val, y_val, args.own_predict_samples)
        print()

    if not args.skip_grid:
        print(f"2. the thesis grid: 6 C x 8 gamma, 2-fold, on {x.shape[0]} samples, precomputed kernels, "
              f"{args.jobs} threads", flush=True)
        grid = grid_search(split.train, Cs=powers_of_two(THESIS_C_EXPONENTS),
                           gammas=powers_of_two(THESIS_GAMMA_EXPONENTS), n_jobs=args.jobs)
        best_c, best_gamma = grid.best
        print(grid.table())
        print(f"full grid: {grid.elapsed_s:.0f} s ({grid.elapsed_s / 60:.1f} min; goal 30 min); best C = "
              f"2^{np.log2(best_c):.0f}, gamma = 2^{np.log2(best_gamma):.0f}, macro F1 {grid.best_f1:.3f}; "
              f"sum of fit times {grid.fit_seconds.sum():.0f} s   load {load():.1f}\n", flush=True)

    rng = np.random.default_rng(0)
    rows = np.sort(rng.choice(len(split.train), size=min(args.check_samples, len(split.train)), replace=False))
    subset = split.train.subset(rows)
    print(f"3. fast against exhaustive search, full thesis grid, on {len(subset)} training samples", flush=True)
    results = {}
    for method in ("precomputed", "rbf"):
        results[method] = grid_search(subset, method=method, n_jobs=args.jobs)
        best_c, best_gamma = results[method].best
        print(f"{method:<12} {results[method].elapsed_s:7.1f} s   best C = 2^{np.log2(best_c):.0f}, gamma = "
              f"2^{np.log2(best_gamma):.0f}, macro F1 {results[method].best_f1:.4f}   load {load():.1f}", flush=True)
    difference = np.abs(results["precomputed"].mean_f1 - results["rbf"].mean_f1)
    same = results["precomputed"].best == results["rbf"].best
    print(f"same optimum: {'yes' if same else 'NO'}; largest difference in the table {difference.max():.4f} "
          f"(mean {difference.mean():.4f}); speed-up x{results['rbf'].elapsed_s / results['precomputed'].elapsed_s:.1f}")


if __name__ == "__main__":
    main()
