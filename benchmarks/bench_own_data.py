"""hara's models against the plain baseline on lab-like data (issue 18, item 9).

    .venv/bin/python benchmarks/bench_own_data.py [--data DIR] [--models baseline hgb_relations hgb svm]

Data: the default simulated dataset of `hara demo` (20 minutes in 4 sessions, seed 1, made
into --data on first use), turned into a small lab's takes by :func:`hara.sim.lab_like.lab_like`:
table, cup, bowl and box only, the hands as two rigid bodies standing in for the hand joints,
no skeleton otherwise, no gaze, the lab's labels (approach, put, pour, drink; the rest idle),
60-second takes. The first three sessions' takes train, the last session's takes test (as
"subject 0 trains, subject 1 tests"), with `--train` / `--test` files and the background kept
(`--no-trim-background`: short takes start and end in it). Prints per model the number of
input columns, macro F1 on the test takes, and the training time.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/hara-bench-anticipation"))
    parser.add_argument("--models", nargs="+", default=["baseline", "hgb_relations", "hgb", "svm"])
    args = parser.parse_args()

    from hara.data.datasets import build_split
    from hara.data.metrics import frame_metrics
    from hara.evaluation.demo import DEFAULT_MINUTES, DEFAULT_SESSIONS
    from hara.models import create
    from hara.recording_file import read_recording, write_recording
    from hara.sim import simulated_dataset
    from hara.sim.lab_like import lab_like

    folder = simulated_dataset(args.data / f"sim-{DEFAULT_MINUTES:g}min-{DEFAULT_SESSIONS}x-seed1",
                               minutes=DEFAULT_MINUTES, sessions=DEFAULT_SESSIONS, seed=1)
    takes = args.data / "lab-like-takes"
    sessions = sorted(folder.glob("session_*.h5"))
    train, test = [], []
    for number, path in enumerate(sessions):
        for index, take in enumerate(lab_like(read_recording(path))):
            target = takes / f"{path.stem}_take{index}.h5"
            if not target.exists():
                takes.mkdir(parents=True, exist_ok=True)
                write_recording(target, take)
            (test if number == len(sessions) - 1 else train).append(target)
    split = build_split(train=train, test=test, cache_dir=takes / ".hara-cache", trim=False)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; "
          f"{len(train)} training takes ({len(split.train)} samples), {len(test)} test takes "
          f"({len(split.validation)} samples), labels {', '.join(split.train.vocabulary.names)}")
    print(f"{'model':16s} {'columns':>8s} {'macro_F1':>9s} {'fit_s':>7s}")
    for name in args.models:
        start = time.perf_counter()
        model = create(name).fit(split.train)
        fit_s = time.perf_counter() - start
        predicted = model.predict(split.validation)
        metrics = frame_metrics(split.validation.label_ids, predicted, len(split.validation.vocabulary))
        inputs = split.train.inputs(model.input_kind)
        columns = inputs.values.shape[1] if hasattr(inputs, "values") else 0
        print(f"{name:16s} {columns:8d} {metrics.macro_f1:9.3f} {fit_s:7.0f}", flush=True)


if __name__ == "__main__":
    main()
