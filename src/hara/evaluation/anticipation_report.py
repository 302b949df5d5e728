"""Anticipation experiments end to end: the rows of thesis Table 6.2 and beyond, and their report.

:func:`run_anticipation` evaluates, on one split, every given recognizer as the scorer of the
thesis's sampled trajectories, then (optionally) the first recognizer with the data-driven
sampler, and a direct anticipation model trained on the training part; all rows see the
same validation samples and, where sampled, the same trajectories.
:func:`write_anticipation_report` writes ``anticipation.md`` with the table, a confusion
matrix of the top-1 per row (thesis Figure 6.6) and a picture of one anticipation step.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hara.anticipation.anticipator import DEFAULT_HORIZON_S, DEFAULT_TOP_K, Anticipator, thesis_sampler
from hara.anticipation.labels import FallbackSampler, SamplerMap
from hara.anticipation.rollout import future_times
from hara.data.datasets import DatasetSplit
from hara.evaluation.anticipation import (
    ANTICIPATION_RATE_HZ,
    AnticipationEvaluation,
    anticipation_samples,
    anticipation_table,
    direct_training_set,
    evaluate_direct,
    evaluate_persistence,
    evaluate_sampled,
)
from hara.models.base import Recognizer, create
from hara.predictions import AnticipationSeries, Predictions

#: ``progress(message, done, total)``: the row being computed and the steps done in it.
RowProgress = Callable[[str, int, int], None]
#: The direct model trained when none is named.
DEFAULT_DIRECT_MODEL = "hgb"


def run_anticipation(
    scorers: Sequence[Recognizer],
    split: DatasetSplit,
    *,
    horizon_s: float = DEFAULT_HORIZON_S,
    top_k: int = DEFAULT_TOP_K,
    rate_hz: float = ANTICIPATION_RATE_HZ,
    data_driven: bool = True,
    direct_model: str | None = DEFAULT_DIRECT_MODEL,
    progress: RowProgress | None = None,
    sampler_map: SamplerMap | None = None,
    say: Callable[[str], None] | None = None,
) -> list[AnticipationEvaluation]:
    """Every row of the anticipation table on ``split`` (see the module docstring).

    Parameters
    ----------
    scorers : sequence of Recognizer
        Fitted recognizers with per-class scores, one row each with the thesis's samplers.
    split : DatasetSplit
        The training part feeds the data-driven sampler and the direct model; the
        validation part is evaluated.
    horizon_s, top_k, rate_hz : float, int, float
    data_driven : bool
        Add the row of the first scorer with the data-driven sampler.
    direct_model : str or None
        The recognizer (registry name) trained as the direct model; None adds no such row.
        When it gives probabilities, every scorer that does as well gets a further row
        with the direct model as the prior of its trajectories (see :class:`Anticipator`).
    progress : callable, optional
    sampler_map : SamplerMap, optional
        The scorers' labels mapped onto the thesis's samplers (default: by name). Labels that
        no sampler stands for get the training data's motion (:class:`FallbackSampler`), and
        ``say`` is told so in one line.
    say : callable, optional
        Gets the one-line notes.
    """
    from hara.anticipation.datadriven import MotionLibrary

    samples = anticipation_samples(split.validation, horizon_s=horizon_s, rate_hz=rate_hz)
    rows: list[AnticipationEvaluation] = []

    def bar(name: str) -> Callable[[int, int], None] | None:
        if progress is None:
            return None
        return lambda done, total: progress(name, done, total)

    libraries: dict[float, MotionLibrary] = {}

    def library() -> MotionLibrary:  # built once, for the first row that needs it
        if horizon_s not in libraries:
            libraries[horizon_s] = MotionLibrary.from_dataset(split.train, future_times(horizon_s), horizon_s)
        return libraries[horizon_s]

    # The baselines that anticipate nothing: the label now carried forward (the true one, and
    # the first scorer's recognition: what a robot without anticipation has).
    rows.append(evaluate_persistence(split.validation, horizon_s=horizon_s, top_k=top_k, samples=samples))
    if scorers:
        rows.append(evaluate_persistence(split.validation, horizon_s=horizon_s, top_k=top_k, samples=samples,
                                         recognizer=scorers[0]))
    for model in scorers:
        anticipator = Anticipator(model, horizon_s=horizon_s, top_k=top_k, sampler_map=sampler_map)
        if anticipator.uncovered:
            uncovered = anticipator.uncovered
            sampler = FallbackSampler(thesis_sampler(), library(), uncovered)
            anticipator = Anticipator(model, horizon_s=horizon_s, top_k=top_k, sampler=sampler,
                                      sampler_map=sampler_map)
            if say is not None:
                say(f"note: no sampler makes futures of {', '.join(uncovered)}; {model.name!r} scores the "
                    "training data's motion for them (data-driven fallback). Map them onto samplers with "
                    "--sampler-map (docs/own-data.md).")
        rows.append(evaluate_sampled(anticipator, split.validation, samples=samples, progress=bar(model.name)))
    if data_driven and scorers:
        model = scorers[0]
        name = f"{model.name} + data-driven sampler"
        if progress is not None:
            progress(f"{name}: motion library", 0, len(samples))
        anticipator = Anticipator(model, horizon_s=horizon_s, top_k=top_k, sampler=library(),
                                  sampler_map=sampler_map)
        rows.append(evaluate_sampled(anticipator, split.validation, samples=samples, name=name, progress=bar(name)))
    if direct_model is not None:
        name = f"direct {direct_model}"
        if progress is not None:
            progress(f"{name}: training", 0, len(samples))
        start = time.perf_counter()
        future = direct_training_set(split.train, horizon_s)
        direct = create(direct_model).fit(future)
        rows.append(evaluate_direct(direct, split.validation, horizon_s=horizon_s, top_k=top_k, samples=samples,
                                    name=name, fit_s=time.perf_counter() - start))
        if direct.score_kind == "probability":
            frequencies = np.bincount(future.label_ids, minlength=len(future.vocabulary))
            for model in (m for m in scorers if m.score_kind == "probability"):
                weighed = f"{model.name} x {name} prior"
                anticipator = Anticipator(model, horizon_s=horizon_s, top_k=top_k, prior=direct,
                                          class_prior=frequencies, sampler_map=sampler_map)
                rows.append(evaluate_sampled(anticipator, split.validation, samples=samples, name=weighed,
                                             progress=bar(weighed)))
    if say is not None:
        for line in silent_failures(rows):
            say(line)
    return rows


def silent_failures(rows: Sequence[AnticipationEvaluation]) -> list[str]:
    """A note for each row that ranks no step right (top-k) where another row does: garbage, not a result."""
    right = [row for row in rows if row.top_k_accuracy() > 0]
    if not right:
        return []
    best = max(right, key=lambda row: row.top_k_accuracy())
    return [f"note: {row.name!r} ranks the true label among its {row.ranked_ids.shape[1]} best at none of the "
            f"{row.true_ids.size} steps, where {best.name!r} does at {100 * best.top_k_accuracy():.0f} %: its "
            "parts do not fit together (check the labels each part was trained on)"
            for row in rows if row.top_k_accuracy() == 0 and row.true_ids.size]


def results_json(rows: Sequence[AnticipationEvaluation]) -> dict[str, Any]:
    """``{row name: fields}`` as in `hara anticipate --json` and `hara demo`'s ``anticipation``."""
    return {row.name: row.to_dict() for row in rows}


def anticipation_predictions(row: AnticipationEvaluation, split: DatasetSplit, session: int) -> Predictions:
    """One session's anticipated top-k trajectories of a sampled row, as a predictions file holds them."""
    keep = np.flatnonzero(row.samples.session_ids == session)
    recording_scene = split.validation.recording(session).scene
    anticipation = AnticipationSeries(
        times_s=row.samples.times_s[keep],
        step_times_s=row.step_times_s,
        label_ids=row.ranked_ids[keep],
        scores=row.ranked_scores[keep],
        object_index=row.ranked_objects[keep],
        joint_index=row.ranked_joints[keep],
        trajectories=row.ranked_poses[keep],
    )
    return Predictions(vocabulary=row.vocabulary, model=row.name, anticipation=anticipation,
                       object_names=recording_scene.object_names, joint_names=recording_scene.skeleton.joints,
                       score_kind="decision", session=split.validation.sessions[session].name)


def _example_step(row: AnticipationEvaluation) -> int | None:
    """A step worth a picture: top-1 right, a non-background label, and an object moving."""
    background = row.vocabulary.background_id
    good = (row.ranked_ids[:, 0] == row.true_ids) & (row.true_ids != background) & (row.ranked_objects[:, 0] >= 0)
    for preferred in ("pouring", "drinking", "placing", "scrubbing"):
        if preferred in row.vocabulary.names:
            match = np.flatnonzero(good & (row.true_ids == row.vocabulary.id(preferred)))
            if match.size:
                return int(match[match.size // 2])
    found = np.flatnonzero(good)
    return int(found[0]) if found.size else None


def write_anticipation_report(out_dir: str | Path, rows: Sequence[AnticipationEvaluation], split: DatasetSplit, *,
                              title: str = "hara anticipation report", preamble: str = "") -> list[Path]:
    """Write ``anticipation.md``, a confusion PNG per row and an example step's snapshot.

    Returns
    -------
    list of Path
        The files written.
    """
    from hara.evaluation.report import plot_confusion, report_header, write_markdown
    from hara.viz.snapshot import save_snapshot

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if not rows:
        return written
    horizon = rows[0].horizon_s
    sections = [*report_header(title, preamble),
                f"## Anticipation {horizon:g} s ahead (thesis Table 6.2)",
                f"{len(rows[0].true_ids)} validation samples at 1 Hz. Top-3 accuracy: the true label {horizon:g} s "
                "later is among the three best labels; top-1 macro F1 and per-class F1 of the best label; latency "
                "of one step (sampling, rollout, features, scoring) on one core, milliseconds.",
                anticipation_table(rows),
                "Top-3 accuracy counted over the three best trajectories (labels may repeat; the thesis's count): "
                + ", ".join(f"{r.name} {r.top_k_accuracy(trajectories=True):.3f}" for r in rows
                            if r.method == "sampled") + "."]
    figures = []
    for row in rows:
        slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", row.name.replace(" + ", "_")).strip("_")  # a plain file name
        png = out / f"anticipation_confusion_{slug}.png"
        plot_confusion(row.top1.confusion, row.vocabulary, png,
                       title=f"{row.name}: top-1 macro F1 {row.top1.macro_f1:.3f}")
        written.append(png)
        figures.append(f"![{row.name}]({png.name})")
    sampled = [r for r in rows if r.method == "sampled"]
    if sampled:
        best = max(sampled, key=lambda r: r.top1.macro_f1)
        step = _example_step(best)
        if step is not None:
            session = int(best.samples.session_ids[step])
            time_s = float(best.samples.times_s[step])
            recording = split.validation.recording(session)
            png = out / "anticipation_example.png"
            later = best.vocabulary.names[int(best.true_ids[step])]
            save_snapshot(png, recording, time_s, force=True, predictions=anticipation_predictions(best, split, session),
                          window_s=4.0, title=f"{best.name}: {split.validation.sessions[session].name}, "
                                              f"{later} {best.horizon_s:g} s later")
            written.append(png)
            figures.insert(0, f"One step of {best.name} at {time_s:.0f} s: the three best trajectories in their "
                              f"labels' colours.\n\n![example]({png.name})")
    sections += ["## Figures", *figures]
    written.append(write_markdown(out / "anticipation.md", sections))
    return written
