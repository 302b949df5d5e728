"""Speed of the simulated lab: minutes of labeled sessions per second of one core.

Run with ``.venv/bin/python benchmarks/bench_simulate.py``; ``--check`` also prints the label
statistics against thesis Table 3.2 and the gaze lead for ``simulate(minutes=30, sessions=3,
seed=1)``. The target is 100 times real time or faster (125 minutes in 75 s or less).
"""

from __future__ import annotations

import os

# One core: keep BLAS and friends from starting threads (set before NumPy is imported).
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hara.sim import simulate, simulate_session_with_truth  # noqa: E402
from hara.sim.checks import gaze_leads_s, label_statistics, statistics_table  # noqa: E402


def time_simulation(minutes: float, sessions: int, seed: int) -> float:
    """Seconds to simulate ``minutes`` in ``sessions`` (every session fully generated)."""
    start = time.perf_counter()
    frames = 0
    for recording in simulate(minutes=minutes, sessions=sessions, seed=seed):
        frames += len(recording)
    elapsed = time.perf_counter() - start
    assert frames > 0
    return elapsed


def check(minutes: float = 30.0, sessions: int = 3, seed: int = 1) -> None:
    """Print the Done-when statistics of issue 3."""
    recordings, leads = [], []
    for index in range(sessions):
        recording, truth = simulate_session_with_truth(
            duration_s=minutes * 60.0 / sessions, seed=seed, session_index=index
        )
        recordings.append(recording)
        leads.append(gaze_leads_s(recording, truth.events))
    print(f"simulate(minutes={minutes:g}, sessions={sessions}, seed={seed}) vs thesis Table 3.2")
    print(statistics_table(label_statistics(r.labels for r in recordings if r.labels is not None)))
    all_leads = np.concatenate(leads)
    print(
        f"gaze within 10 cm of the object -> grasp: median {np.median(all_leads):.3f} s "
        f"over {all_leads.size} reaches (target 0.3-1.2 s)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=125.0)
    parser.add_argument("--sessions", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--check", action="store_true", help="also print label statistics and the gaze lead")
    args = parser.parse_args()

    runs = [time_simulation(args.minutes, args.sessions, seed) for seed in range(args.repeats)]
    seconds = statistics.median(runs)
    factor = args.minutes * 60.0 / seconds
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs (1 used)"
    print(f"{'minutes':>8} {'sessions':>8} {'seconds':>8} {'x real time':>12}  machine")
    print(f"{args.minutes:8.1f} {args.sessions:8d} {seconds:8.2f} {factor:12.1f}  {machine}")
    print(f"runs: {', '.join(f'{r:.2f} s' for r in runs)} (median of {args.repeats}); target >= 100x real time")
    if args.check:
        print()
        check()


if __name__ == "__main__":
    main()
