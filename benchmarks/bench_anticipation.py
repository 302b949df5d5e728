"""Latency of one anticipation step per scorer, by stage, on one core (issue 8).

    .venv/bin/python benchmarks/bench_anticipation.py [--data DIR] [--steps 200] [--repeats 3]

Data: the default simulated dataset of `hara demo` (20 minutes in 4 sessions, seed 1),
simulated into --data on first use. Every scorer is trained on the training part; the
steps are the validation samples at 1 Hz (the first --steps of them), each with the seed
of its time, so every scorer ranks the same trajectories. One BLAS/OpenMP thread.

Prints, per scorer, the median over --repeats runs of the p50/p95/p99 step latency and the
median time of each stage (sampling, rollout, features, model call, the prior's call),
then the SVM scoring cost as the number of support vectors grows: scikit-learn's
``SVC.decision_function`` (libsvm, no BLAS) against hara's kernel expansion (one matrix
product) for a batch of 40 samples, on the fitted model and on random support vectors of
the thesis-size model's count.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np


def load() -> float:
    return os.getloadavg()[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/hara-bench-anticipation"))
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scorers", nargs="+", default=["svm", "svm_ovr", "svm_proba", "hgb"],
                        help="Recognizers to score with (lstm and lstm_structural train for minutes).")
    args = parser.parse_args()

    from hara.anticipation import Anticipator, seed_for_time
    from hara.anticipation.anticipator import current_inputs
    from hara.anticipation.rollout import rollout_recording
    from hara.data.datasets import build_split
    from hara.evaluation.anticipation import anticipation_samples, direct_training_set, limited_threads
    from hara.evaluation.demo import DEFAULT_MINUTES, DEFAULT_SESSIONS
    from hara.models import create
    from hara.recording_file import read_recording
    from hara.sim import simulated_dataset

    folder = simulated_dataset(args.data / f"sim-{DEFAULT_MINUTES:g}min-{DEFAULT_SESSIONS}x-seed1",
                               minutes=DEFAULT_MINUTES, sessions=DEFAULT_SESSIONS, seed=1)
    split = build_split(folder, cache_dir=folder / ".hara-cache")
    samples = anticipation_samples(split.validation)
    steps = list(zip(samples.session_ids[: args.steps], samples.times_s[: args.steps], strict=True))
    recordings = {int(s): read_recording(split.validation.sessions[int(s)].path) for s in np.unique(samples.session_ids)}
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, one thread, "
          f"{len(steps)} steps, load {load():.1f}")

    future = direct_training_set(split.train, 1.0)
    prior = create("hgb").fit(future)
    frequencies = np.bincount(future.label_ids, minlength=len(future.vocabulary))
    fitted = {name: create(name).fit(split.train) for name in args.scorers}
    hgb = fitted["hgb"] if "hgb" in fitted else create("hgb").fit(split.train)
    scorers = [(name, model, None) for name, model in fitted.items()] + [("hgb x direct hgb prior", hgb, prior)]
    print(f"{'scorer':26s} {'p50_ms':>7s} {'p95_ms':>7s} {'p99_ms':>7s} {'trajs':>6s} {'sample':>7s} "
          f"{'rollout':>7s} {'features':>8s} {'model':>7s} {'prior':>7s} {'load':>5s}")
    with limited_threads(1):
        for name, model, with_prior in scorers:
            anticipator = Anticipator(model, prior=with_prior, class_prior=frequencies if with_prior else None)
            runs = []
            for _ in range(args.repeats):
                total, stages, counts = [], {k: [] for k in ("sample", "rollout", "features", "model", "prior")}, []
                for session, t in steps:
                    recording = recordings[int(session)]
                    a = time.perf_counter()
                    state, trajectories = anticipator.sample(recording, float(t),
                                                             np.random.default_rng(seed_for_time(t, int(session))))
                    b = time.perf_counter()
                    rolled, times = rollout_recording(recording, state, trajectories, 1.0)
                    c = time.perf_counter()
                    inputs = model.input_kind.compute(rolled, times)
                    d = time.perf_counter()
                    model.scores(inputs)
                    e = time.perf_counter()
                    if with_prior is not None:
                        with_prior.scores(current_inputs(with_prior, recording, float(t)))
                    f = time.perf_counter()
                    for key, value in zip(stages, (b - a, c - b, d - c, e - d, f - e), strict=True):
                        stages[key].append(value)
                    counts.append(len(trajectories))
                    # The whole step as the API runs it (what the evaluation times).
                    start = time.perf_counter()
                    anticipator.anticipate(recording, float(t), seed=seed_for_time(t, int(session)))
                    total.append(time.perf_counter() - start)
                ms = 1000 * np.array(total)
                runs.append((np.percentile(ms, [50, 95, 99]), {k: 1000 * np.median(v) for k, v in stages.items()},
                             np.mean(counts)))
            p = np.median([r[0] for r in runs], axis=0)
            stage = {k: statistics.median(r[1][k] for r in runs) for k in runs[0][1]}
            print(f"{name:26s} {p[0]:7.1f} {p[1]:7.1f} {p[2]:7.1f} {runs[0][2]:6.1f} {stage['sample']:7.2f} "
                  f"{stage['rollout']:7.2f} {stage['features']:8.2f} {stage['model']:7.2f} {stage['prior']:7.2f} "
                  f"{load():5.1f}")
        support_vector_scaling(split, args.repeats)


def support_vector_scaling(split, repeats: int) -> None:  # noqa: ANN001
    """libsvm's decision_function against the kernel expansion for a batch of 40 samples."""
    from sklearn.svm import SVC

    from hara.models.kernels import KernelExpansion
    from hara.models.svm import DEFAULT_C, DEFAULT_GAMMA

    x = split.train.inputs("svm684").values
    y = split.train.label_ids
    batch = split.validation.inputs("svm684").values[:40]
    svc = SVC(C=DEFAULT_C, gamma=DEFAULT_GAMMA, class_weight="balanced").fit(x, y)
    expansion = KernelExpansion(svc.support_vectors_, np.zeros((svc.support_vectors_.shape[0], 28)),
                                np.zeros(28), DEFAULT_GAMMA)
    rng = np.random.default_rng(0)
    print(f"\n{'support vectors':>16s} {'libsvm_ms':>10s} {'expansion_ms':>13s}   (batch of 40, 684 features)")

    def timed(call) -> float:  # noqa: ANN001
        times = []
        for _ in range(max(repeats, 5)):
            start = time.perf_counter()
            call()
            times.append(time.perf_counter() - start)
        return 1000 * statistics.median(times)

    print(f"{svc.support_vectors_.shape[0]:16d} {timed(lambda: svc.decision_function(batch)):10.1f} "
          f"{timed(lambda: expansion(batch)):13.1f}")
    for count in (6_700, 22_000):
        vectors = rng.normal(size=(count, x.shape[1])).astype(np.float32)
        synthetic = KernelExpansion(vectors, np.zeros((count, 28)), np.zeros(28), DEFAULT_GAMMA)
        print(f"{count:16d} {'—':>10s} {timed(lambda s=synthetic: s(batch)):13.1f}")


if __name__ == "__main__":
    main()
