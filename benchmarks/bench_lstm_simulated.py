"""The LSTM recognizers on the default simulated dataset, over several seeds (issue 7).

For every seed the lab is simulated (``hara.sim.simulate(minutes, sessions, seed)``; by
default the dataset of ``hara demo``: its minutes and sessions per seed, seeds 1..5), the
sessions are written as session files and split by the thesis's protocol
(:func:`hara.data.datasets.build_split`: trimmed, 10 Hz, first 80 % of each session
trains, the last 20 % validates); each model is trained on the training part with that seed
and scored on the validation part. Prints per model the macro F1 and accuracy as mean and
standard deviation over the seeds, next to the SVM on the same data when it is available,
and the SVM's lead over each model paired by dataset. With ``--data-seed N`` every seed trains
on the data of seed N (``--data-seed 1``: the demo's dataset), so the spread is that of
training alone. For an ensemble (``members`` > 1) the first member is scored alone too
("one member": the same network as ``members=1`` would train).

Run with::

    .venv/bin/python benchmarks/bench_lstm_simulated.py --out /tmp/bench_lstm [--seeds 1 2 3 4 5]
        [--models lstm lstm_improved lstm_structural lstm_structural_improved svm] [--jobs 1]
        [--threads 1] [--data-seed 1] [--set members=3 --tag _x3]

On a shared 2-core machine use ``--threads 1``: two torch threads on two busy cores wait
for each other at every parallel region and an epoch can take ten times as long.

Results go to ``OUT/<model>-<seed>.json`` (with the model file and the learning curves as PNG
beside them), the
sessions to ``DATA/seed<seed>/``, so an interrupted run resumes and ``--summarize`` prints the
table of what exists. Macro F1 is that of :func:`hara.evaluation.evaluate.evaluate` (as in
``hara demo``'s results.json).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from hara.evaluation.demo import DEFAULT_MINUTES, DEFAULT_SESSIONS

DEFAULT_MODELS = ("lstm", "lstm_improved", "lstm_structural", "lstm_structural_improved", "svm")
#: The seeds of ``hara demo --seeds 5``; the minutes and sessions per seed are the demo's too.
DEFAULT_SEEDS = (1, 2, 3, 4, 5)


def prepare(data: Path, seed: int, minutes: float, sessions: int) -> Path:
    """Simulate and write the sessions of one seed and fill their feature cache (once)."""
    from hara.data.datasets import build_split
    from hara.sim import simulated_dataset

    folder = simulated_dataset(data / f"seed{seed}", minutes=minutes, sessions=sessions, seed=seed)
    build_split(folder, cache_dir=folder / "cache")
    return folder


def run_job(out: str, data: str, seed: int, model_name: str, device: str, threads: int,
            max_epochs: int | None, overrides: dict[str, Any], tag: str, data_seed: int | None) -> dict[str, Any]:
    """Train one model with one seed on one seed's data (``data_seed``, default the same
    seed) and score it on the validation part; an ensemble's members are scored alone too."""
    from hara.data.datasets import build_split
    from hara.evaluation.evaluate import evaluate
    from hara.models import create, load_model
    from hara.models.lstm import EnsembleNetwork

    result_path = Path(out) / f"{model_name}{tag}-{seed}.json"
    if result_path.exists():
        return json.loads(result_path.read_text())
    data_seed = seed if data_seed is None else data_seed
    folder = Path(data) / f"seed{data_seed}"
    split = build_split(folder, cache_dir=folder / "cache")
    params: dict[str, Any] = {}
    if model_name.startswith("lstm"):
        params = {"seed": seed, "device": device, "threads": threads, "progress_bar": False,
                  "curves": str(result_path.with_suffix(".png"))}
        if max_epochs:
            params["max_epochs"] = max_epochs
        if overrides:
            from hara.models.torch_training import lstm_config

            base = lstm_config("improved" if model_name.endswith("improved") else "thesis")
            params["config"] = {**base.to_dict(), **overrides, "name": f"{base.name}{tag}"}
    # A trained LSTM is kept, so that scoring it again never means training it again
    # (reloaded, its fit time is that of the training loop alone).
    model_path = result_path.with_suffix(".hara-model")
    if model_name.startswith("lstm") and model_path.exists():
        model = load_model(model_path)
        fit_s = float(model.training_["fit_s"])
    else:
        model = create(model_name, **params)
        started = time.perf_counter()
        model.fit(split.train, validation=split.validation)
        fit_s = time.perf_counter() - started
        if model_name.startswith("lstm"):
            model.save(model_path)
    metrics = evaluate(model, split.validation, fit_s=fit_s).to_dict()
    member_f1 = []
    if isinstance(getattr(model, "network_", None), EnsembleNetwork):
        ensemble = model.network_
        try:
            for member in ensemble.members:
                model.network_ = member
                member_f1.append(evaluate(model, split.validation).frame.macro_f1)
        finally:
            model.network_ = ensemble
    result = {
        "model": model_name + tag, "seed": seed, "data_seed": data_seed, "config_overrides": overrides,
        "member_macro_f1": member_f1,
        **{key: metrics[key] for key in ("macro_f1", "accuracy", "per_class_f1", "n_train", "n_val", "fit_s",
                                         "predict_s")},
        "epochs": getattr(model, "training_", {}).get("epochs"),
        "best_epoch": getattr(model, "training_", {}).get("best_epoch"),
        "device": getattr(model, "training_", {}).get("device", "cpu"),
        "machine": platform.node(),
    }
    result_path.parent.mkdir(parents=True, exist_ok=True)
    result_path.write_text(json.dumps(result, indent=1))
    return result


def summarize(out: Path, models: list[str]) -> str:
    rows = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    # Mean ± sample standard deviation (n - 1) over the seeds; hara demo's results.json
    # gives the population one (n), which is smaller by sqrt((n - 1) / n).
    svm = {r.get("data_seed", r["seed"]): r["macro_f1"] for r in rows if r["model"] == "svm"}
    lines = [f"{'model':26s} {'seeds':>5s} {'macro F1':>15s} {'accuracy':>15s} {'epochs':>7s} {'fit_s':>7s} "
             f"{'svm - model':>15s} {'one member':>15s}"]
    for name in models:
        mine = [r for r in rows if r["model"] == name]
        if not mine:
            lines.append(f"{name:26s} {0:5d}   (no results)")
            continue
        f1 = [r["macro_f1"] for r in mine]
        accuracy = [r["accuracy"] for r in mine]
        std = statistics.stdev if len(mine) > 1 else (lambda values: 0.0)
        epochs = [r["epochs"] for r in mine if r.get("epochs")]
        lines.append(f"{name:26s} {len(mine):5d} {statistics.mean(f1):7.3f} ± {std(f1):5.3f} "
                     f"{statistics.mean(accuracy):7.3f} ± {std(accuracy):5.3f} "
                     f"{statistics.mean(epochs) if epochs else 0:7.1f} "
                     f"{statistics.mean(r['fit_s'] for r in mine):7.0f}" + _extras(mine, svm, std))
    return "\n".join(lines)


def _extras(mine: list[dict[str, Any]], svm: dict[int, float], std: Any) -> str:
    """The SVM's lead on the same data (paired by data seed) and the first members alone."""
    gaps = [svm[r.get("data_seed", r["seed"])] - r["macro_f1"] for r in mine if r.get("data_seed", r["seed"]) in svm]
    text = f" {statistics.mean(gaps):7.3f} ± {std(gaps):5.3f}" if len(gaps) == len(mine) else f" {'':15s}"
    single = [r["member_macro_f1"][0] for r in mine if r.get("member_macro_f1")]
    if len(single) == len(mine):
        text += f" {statistics.mean(single):7.3f} ± {std(single):5.3f}"
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the results")
    parser.add_argument("--data", type=Path, default=None, help="folder for the sessions [default: OUT/data]")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    parser.add_argument("--data-seed", type=int, default=None,
                        help="train every seed on this one seed's data (1: the demo's dataset) "
                             "[default: each seed on its own data]")
    parser.add_argument("--models", nargs="+", default=list(DEFAULT_MODELS))
    parser.add_argument("--minutes", type=float, default=DEFAULT_MINUTES)
    parser.add_argument("--sessions", type=int, default=DEFAULT_SESSIONS)
    parser.add_argument("--jobs", type=int, default=1, help="jobs in parallel (processes)")
    parser.add_argument("--threads", type=int, default=2, help="CPU threads per LSTM job")
    parser.add_argument("--device", default="", help="'' picks a GPU when there is one")
    parser.add_argument("--max-epochs", type=int, default=None)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=JSON",
                        help="override LSTM configuration fields (e.g. shift_m=0 dropout=0.1)")
    parser.add_argument("--tag", default="", help="suffix of the result names (for --set experiments)")
    parser.add_argument("--summarize", action="store_true", help="only print the table of existing results")
    args = parser.parse_args()
    out: Path = args.out
    data: Path = args.data or out / "data"
    if not args.summarize:
        out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            data_seeds = args.seeds if args.data_seed is None else [args.data_seed]
            for future in as_completed([pool.submit(prepare, data, s, args.minutes, args.sessions)
                                        for s in data_seeds]):
                future.result()
            print(f"data ready in {time.perf_counter() - started:.0f} s", flush=True)
            # The slowest jobs first, so the pool drains evenly.
            order = sorted(((s, m) for s in args.seeds for m in args.models),
                           key=lambda job: (not job[1].startswith("lstm_structural"), job[0]))
            overrides = {key: json.loads(value) for key, value in (item.split("=", 1) for item in args.set)}
            futures = {pool.submit(run_job, str(out), str(data), s, m, args.device, args.threads,
                                   args.max_epochs, overrides, args.tag, args.data_seed): (s, m) for s, m in order}
            for future in as_completed(futures):
                seed, name = futures[future]
                try:
                    result = future.result()
                    print(f"{name} seed {seed}: macro F1 {result['macro_f1']:.3f}, {result['fit_s']:.0f} s, "
                          f"{result.get('epochs')} epochs on {result['device']}", flush=True)
                except Exception as exc:  # report and go on: one failed job must not lose the others
                    print(f"{name} seed {seed}: FAILED {type(exc).__name__}: {exc}", flush=True)
    data_note = "each on its own data" if args.data_seed is None else f"all on the data of seed {args.data_seed}"
    print(f"# {args.minutes:g} simulated minutes in {args.sessions} sessions per seed, seeds {args.seeds} "
          f"({data_note}); "
          f"machine {platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs)")
    print(summarize(out, [m + args.tag for m in args.models]))


if __name__ == "__main__":
    main()
