"""`hara demo`: simulate a dataset, train and evaluate recognizers, write results.json and a report.

Per seed: :func:`hara.sim.simulate` writes the sessions, the thesis's protocol splits them
(:func:`hara.data.datasets.build_split`), each model is trained on the training part
and evaluated on the validation part, raw and with HMM smoothing; then the trained models
score the thesis's sampled futures one second ahead (:mod:`hara.evaluation.anticipation_report`:
each model with the hand-made samplers, the first with the data-driven sampler, a direct
``hgb`` model, and the probability models weighed by it). With several seeds the results hold
the mean and standard deviation over seeds.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hara import __version__
from hara.data.datasets import build_split
from hara.errors import HaraInputError
from hara.evaluation.anticipation import AnticipationEvaluation
from hara.evaluation.anticipation_report import results_json, run_anticipation, write_anticipation_report
from hara.evaluation.evaluate import Evaluation, evaluate
from hara.evaluation.report import write_evaluation_report
from hara.models.base import Recognizer, create
from hara.recognition import smoother_for
from hara.sim import simulated_dataset

DEFAULT_MODELS: tuple[str, ...] = ("svm", "svm_nogaze", "hgb")
DEFAULT_MINUTES = 20.0
DEFAULT_SESSIONS = 4

#: ``progress(message, done, total)``.
DemoProgress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class DemoOutcome:
    """What the demo measured.

    Attributes
    ----------
    results : dict
        The content of ``results.json``.
    first_seed : list of Evaluation
        The evaluations of the first seed (those in the report's figures).
    elapsed_s : float
    first_anticipation : list of AnticipationEvaluation
        The anticipation rows of the first seed (empty when anticipation was skipped).
    first_models : dict of str to Recognizer
        The models trained on the first seed, by name (what the live replay at the end runs).
    """

    results: dict[str, Any]
    first_seed: list[Evaluation]
    elapsed_s: float
    first_anticipation: list[AnticipationEvaluation] = field(default_factory=list)
    first_models: dict[str, Recognizer] = field(default_factory=dict)

    def anticipation_table(self) -> str:
        """Top-3 accuracy and top-1 macro F1 (mean ± std over seeds when several), latency, Markdown."""
        rows = self.results.get("anticipation", {})
        if not rows:
            return ""
        several = len(self.results["seeds"]) > 1
        lines = ["| scorer | top-3 accuracy | labels possible | top-1 macro F1 | changes: top-3 | "
                 "changes: top-1 macro F1 | lead s (share) | p50 ms | p95 ms | p99 ms |",
                 "|---|---|---|---|---|---|---|---|---|---|"]
        for name, entry in rows.items():
            top3, top1, change3, change1 = (
                f"{entry[key]:.3f}" + (f" ± {entry[key + '_std']:.3f}" if several else "")
                for key in ("top3_accuracy", "top1_macro_f1", "change_top3_accuracy", "change_top1_macro_f1"))
            latency = entry["latency_ms"]
            possible = entry.get("labels_possible")
            lead, share = entry.get("median_lead_s"), entry.get("anticipated_starts")
            lead_cell = "—" if share is None else (f"{lead:.1f} ({100 * share:.0f} %)" if lead is not None
                                                   else "0 (0 %)")
            lines.append(f"| {name} | {top3} | {'—' if possible is None else f'{possible:.1f}'} | {top1} | "
                         f"{change3} | {change1} | {lead_cell} | {latency['p50']:.1f} | {latency['p95']:.1f} | "
                         f"{latency['p99']:.1f} |")
        return "\n".join(lines)

    def summary_table(self) -> str:
        """Macro F1 (mean ± std over seeds when there are several) and per-class F1 per model, Markdown."""
        recognition = self.results["recognition"]
        names = list(next(iter(recognition.values()))["per_class_f1"])
        seeds = self.results["seeds"]
        lines = ["| model | macro F1 | smoothed | " + " | ".join(names) + " | fit (s) |",
                 "|---|---|---|" + "---|" * (len(names) + 1)]
        for model, entry in recognition.items():
            spread = f" ± {entry['macro_f1_std']:.3f}" if len(seeds) > 1 else ""
            smoothed = entry.get("smoothed", {}).get("macro_f1")
            cells = " | ".join("—" if entry["per_class_f1"][n] is None else f"{entry['per_class_f1'][n]:.2f}"
                               for n in names)
            lines.append(f"| {model} | {entry['macro_f1']:.3f}{spread} | "
                         f"{'—' if smoothed is None else f'{smoothed:.3f}'} | {cells} | {entry['fit_s']:.1f} |")
        return "\n".join(lines)


def _mean_of(values: Sequence[float | None], reduce: Callable[[Any], Any]) -> float | None:
    """``reduce`` over the seeds where the label had a score; None where it had none."""
    known = [v for v in values if v is not None]
    return float(reduce(known)) if known else None


def _mean_entry(entries: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean over seeds of one model's results, with the standard deviation of the macro F1."""
    first = entries[0]
    macro = np.array([e["macro_f1"] for e in entries])
    out: dict[str, Any] = {
        "macro_f1": float(macro.mean()),
        "macro_f1_std": float(macro.std()),
        "per_class_f1": {k: _mean_of([e["per_class_f1"][k] for e in entries], np.mean) for k in first["per_class_f1"]},
        "per_class_f1_std": {k: _mean_of([e["per_class_f1"][k] for e in entries], np.std)
                             for k in first["per_class_f1"]},
        "accuracy": float(np.mean([e["accuracy"] for e in entries])),
        "n_train": int(round(np.mean([e["n_train"] for e in entries]))),
        "n_val": int(round(np.mean([e["n_val"] for e in entries]))),
        "fit_s": float(np.mean([e["fit_s"] for e in entries])),
        "predict_s": float(np.mean([e["predict_s"] for e in entries])),
        "segments": {k: float(np.mean([e["segments"][k] for e in entries])) for k in first["segments"]},
    }
    if "smoothed" in first:
        smooth = np.array([e["smoothed"]["macro_f1"] for e in entries])
        out["smoothed"] = {
            "macro_f1": float(smooth.mean()),
            "macro_f1_std": float(smooth.std()),
            "segments": {k: float(np.mean([e["smoothed"]["segments"][k] for e in entries]))
                         for k in first["smoothed"]["segments"]},
        }
    return out


def _mean_anticipation(entries: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean over seeds of one anticipation row, with standard deviations of the two headline numbers."""
    first = entries[0]
    out: dict[str, Any] = {"method": first["method"], "horizon_s": first["horizon_s"], "top_k": first["top_k"]}
    for key in ("top3_accuracy", "top3_accuracy_trajectories", "top1_accuracy", "top1_macro_f1",
                "mean_trajectories", "change_top3_accuracy", "change_top1_accuracy", "change_top1_macro_f1"):
        values = np.array([e[key] for e in entries])
        out[key] = float(values.mean())
        out[f"{key}_std"] = float(values.std())
    for key in ("labels_possible", "median_lead_s", "anticipated_starts", "change_samples"):
        out[key] = _mean_of([e[key] for e in entries], np.mean)
    out["per_class_f1"] = {k: _mean_of([e["per_class_f1"][k] for e in entries], np.mean)
                           for k in first["per_class_f1"]}
    out["latency_ms"] = {k: float(np.mean([e["latency_ms"][k] for e in entries])) for k in first["latency_ms"]}
    out["n_samples"] = int(round(np.mean([e["n_samples"] for e in entries])))
    if "fit_s" in first:
        out["fit_s"] = float(np.mean([e["fit_s"] for e in entries]))
    return out


def run_demo(
    out_dir: str | Path,
    *,
    seeds: int = 1,
    models: Sequence[str] = DEFAULT_MODELS,
    minutes: float = DEFAULT_MINUTES,
    sessions: int = DEFAULT_SESSIONS,
    anticipation: bool = True,
    progress: DemoProgress | None = None,
) -> DemoOutcome:
    """Simulate, train, evaluate and report (see the module docstring).

    Writes ``out_dir/seed_<s>/session_*.h5``, ``out_dir/results.json`` and
    ``out_dir/report.md`` with its PNGs.

    Raises
    ------
    HaraInputError
        For an unknown model, fewer than one seed, or an output path that is a file.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise HaraInputError(f"{out}: is a file, not a folder.")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise HaraInputError(f"--seeds must be a whole number >= 1. Got {seeds!r} instead.")
    if not models:
        raise HaraInputError("The demo needs at least one model.")
    for name in models:
        create(name)  # an unknown model fails before the work
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    steps_per_seed = 2 + len(models) + int(anticipation)
    total = seeds * steps_per_seed
    per_seed: list[dict[str, Any]] = []
    first_seed: list[Evaluation] = []
    first_anticipation: list[AnticipationEvaluation] = []
    first_validation = first_split = None
    first_models: dict[str, Recognizer] = {}

    def report(message: str, done: int) -> None:
        if progress is not None:
            progress(message, done, total)

    for k, seed in enumerate(range(1, seeds + 1)):
        base = k * steps_per_seed
        folder = out / f"seed_{seed}"
        report(f"seed {seed}: simulating {minutes:g} min", base)
        simulated_dataset(folder, minutes=minutes, sessions=sessions, seed=seed)
        report(f"seed {seed}: features", base + 1)
        split = build_split(folder, cache_dir=folder / ".hara-cache")
        smoother = smoother_for(split.train)
        evaluations, fitted = [], []
        for m, name in enumerate(models):
            report(f"seed {seed}: training {name}", base + 2 + m)
            fit_start = time.perf_counter()
            model = create(name).fit(split.train, validation=split.validation)
            fit_s = time.perf_counter() - fit_start
            evaluations.append(evaluate(model, split.validation, smoother=smoother, fit_s=fit_s))
            fitted.append(model)
        entry: dict[str, Any] = {"seed": seed, "sessions": str(folder), "split": split.how,
                                 "recognition": {e.model: e.to_dict() for e in evaluations}}
        rows: list[AnticipationEvaluation] = []
        if anticipation:
            report(f"seed {seed}: anticipating", base + 2 + len(models))
            rows = run_anticipation(fitted, split)
            entry["anticipation"] = results_json(rows)
        per_seed.append(entry)
        if k == 0:
            first_seed, first_validation, first_anticipation, first_split = (
                evaluations, split.validation, rows, split)
            first_models = {model.name: model for model in fitted}
    report("writing the report", total)
    recognition = {name: (per_seed[0]["recognition"][name] if seeds == 1
                          else _mean_entry([s["recognition"][name] for s in per_seed])) for name in models}
    anticipated = {name: (per_seed[0]["anticipation"][name] if seeds == 1
                          else _mean_anticipation([s["anticipation"][name] for s in per_seed]))
                   for name in per_seed[0].get("anticipation", {})}
    elapsed = time.perf_counter() - start
    results: dict[str, Any] = {
        "recognition": recognition,
        "anticipation": anticipated,
        "seeds": [s["seed"] for s in per_seed],
        "per_seed": per_seed if seeds > 1 else [],
        "data": {"minutes": minutes, "sessions": sessions, "rate_hz": 10.0, "split": per_seed[0]["split"]},
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": _cpu_count()},
        "hara_version": __version__,
        "elapsed_s": elapsed,
    }
    outcome = DemoOutcome(results=results, first_seed=first_seed, elapsed_s=elapsed,
                          first_anticipation=first_anticipation, first_models=first_models)
    assert first_validation is not None
    preamble = (f"Simulated {minutes:g} minutes in {sessions} sessions per seed (seeds {results['seeds']}); "
                "the first 80 % of each session (leading and trailing null dropped) trains, the last 20 % "
                "validates; samples at 10 Hz. Figures are for seed 1.")
    extra = [("Summary over seeds", outcome.summary_table())] if seeds > 1 else []
    if first_anticipation:
        assert first_split is not None
        write_anticipation_report(out, first_anticipation, first_split, title="hara demo: anticipation 1 s ahead",
                                  preamble=preamble)
        extra.append(("Anticipation 1 s ahead (thesis Table 6.2)",
                      outcome.anticipation_table() + "\n\nPer-class F1, confusion matrices and an example step: "
                      "[anticipation.md](anticipation.md)."))
    write_evaluation_report(out, first_seed, first_validation, title="hara demo: activity recognition",
                            preamble=preamble, extra_sections=extra)
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return outcome


def _cpu_count() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1
