"""Latency of one anticipation step per scorer, by stage, reference against compiled, on one core (issue 24).

    .venv/bin/python benchmarks/bench_anticipation.py [--data DIR] [--steps 200] [--repeats 3]
        [--scorers svm svm_proba hgb lstm lstm_structural] [--model NAME=FILE ...]

Data: the default simulated dataset of `hara demo` (20 minutes in 4 sessions, seed 1),
simulated into --data on first use. Every scorer is trained on the training part (or read
from --model files: a thesis-size SVM, its reduced form); the steps are the validation
samples at 1 Hz (the first --steps of them), each with the seed of its time, so every
scorer ranks the same trajectories. One BLAS/OpenMP thread.

Each scorer runs twice in one process: ``reference`` is the NumPy path (HARA_COMPILED=0, the
code before the compiled kernels), ``compiled`` the numba kernels (compiled before timing;
the first-call cost is printed). Prints, per scorer and path, the median over --repeats runs
of the p50/p95/p99 step latency and the median time of each stage (Anticipation.stages_s:
sampling, rollout, features, the scorer's call, the prior's features and call), and checks
that both paths rank the same labels.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

STAGES = ("sample", "rollout", "features", "score", "prior")


def load() -> float:
    return os.getloadavg()[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/hara-bench-anticipation"))
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scorers", nargs="*", default=["svm", "svm_proba", "hgb"],
                        help="Recognizers to train and score with (lstm and lstm_structural: --lstm-epochs each).")
    parser.add_argument("--model", action="append", default=[], metavar="NAME=FILE",
                        help="Also score with a saved model file (e.g. a thesis-size SVM and its reduced form).")
    parser.add_argument("--lstm-epochs", type=int, default=3, help="Epochs of lstm / lstm_structural scorers.")
    parser.add_argument("--no-prior", action="store_true", help="Leave out the hgb x direct hgb prior row.")
    args = parser.parse_args()

    from hara.anticipation import Anticipator, anticipate_step
    from hara.data.datasets import build_split
    from hara.evaluation.anticipation import anticipation_samples, direct_training_set, limited_threads
    from hara.evaluation.demo import DEFAULT_MINUTES, DEFAULT_SESSIONS
    from hara.models import create, load_model
    from hara.recording_file import read_recording
    from hara.sim import simulated_dataset

    folder = simulated_dataset(args.data / f"sim-{DEFAULT_MINUTES:g}min-{DEFAULT_SESSIONS}x-seed1",
                               minutes=DEFAULT_MINUTES, sessions=DEFAULT_SESSIONS, seed=1)
    split = build_split(folder, cache_dir=folder / ".hara-cache")
    samples = anticipation_samples(split.validation)
    steps = list(zip(samples.session_ids[: args.steps], samples.times_s[: args.steps], strict=True))
    recordings = {int(s): read_recording(split.validation.sessions[int(s)].path) for s in np.unique(samples.session_ids)}
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, one thread, "
          f"{len(steps)} steps, {args.repeats} repeats, load {load():.1f}")

    # The LSTMs are timed, not evaluated: a few epochs give a model of the same size and cost.
    lstm = {"max_epochs": args.lstm_epochs, "progress_bar": False, "threads": 1}
    fitted = {name: create(name, **(lstm if name.startswith("lstm") else {})).fit(split.train) for name in args.scorers}
    scorers: list[tuple[str, object, object]] = [(name, model, None) for name, model in fitted.items()]
    for entry in args.model:
        name, _, path = entry.partition("=")
        scorers.append((name, load_model(path), None))
    if not args.no_prior:
        future = direct_training_set(split.train, 1.0)
        prior = create("hgb").fit(future)
        frequencies = np.bincount(future.label_ids, minlength=len(future.vocabulary))
        hgb = fitted["hgb"] if "hgb" in fitted else create("hgb").fit(split.train)
        scorers.append(("hgb x direct hgb prior", hgb, (prior, frequencies)))

    print(f"{'scorer':26s} {'path':9s} {'p50_ms':>7s} {'p95_ms':>7s} {'p99_ms':>7s} {'trajs':>6s} "
          + " ".join(f"{s:>8s}" for s in STAGES) + f" {'first_s':>7s} {'load':>5s}")
    with limited_threads(1):
        for name, model, with_prior in scorers:
            prior, frequencies = with_prior if with_prior is not None else (None, None)
            anticipator = Anticipator(model, prior=prior, class_prior=frequencies)  # type: ignore[arg-type]
            ranked = {}
            for path in ("reference", "compiled"):
                os.environ["HARA_COMPILED"] = "0" if path == "reference" else "1"
                first = time.perf_counter()
                session, t = steps[0]
                anticipate_step(anticipator, recordings[int(session)], float(t), session=int(session))
                first_s = time.perf_counter() - first
                runs = []
                for _ in range(args.repeats):
                    total, stages, counts, labels = [], {k: [] for k in STAGES}, [], []
                    for session, t in steps:
                        start = time.perf_counter()
                        result = anticipate_step(anticipator, recordings[int(session)], float(t), session=int(session))
                        total.append(time.perf_counter() - start)
                        for key in STAGES:
                            stages[key].append(result.stages_s.get(key, 0.0))
                        counts.append(len(result.trajectories))
                        labels.append(result.labels)
                    ms = 1000 * np.array(total)
                    runs.append((np.percentile(ms, [50, 95, 99]), {k: 1000 * np.median(v) for k, v in stages.items()},
                                 np.mean(counts)))
                ranked[path] = labels
                p = np.median([r[0] for r in runs], axis=0)
                stage = {k: statistics.median(r[1][k] for r in runs) for k in STAGES}
                print(f"{name:26s} {path:9s} {p[0]:7.2f} {p[1]:7.2f} {p[2]:7.2f} {runs[0][2]:6.1f} "
                      + " ".join(f"{stage[k]:8.3f}" for k in STAGES) + f" {first_s:7.2f} {load():5.1f}", flush=True)
            same = sum(a == b for a, b in zip(ranked["reference"], ranked["compiled"], strict=True))
            print(f"{'':26s} same ranked labels on {same} of {len(steps)} steps")
    os.environ.pop("HARA_COMPILED", None)


if __name__ == "__main__":
    main()
