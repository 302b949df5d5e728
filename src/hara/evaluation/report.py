"""Figures and the written report: confusion matrices, timelines, grid heat-map, learning curve, tables.

Every figure uses the vocabulary's label colours (:meth:`hara.labels.LabelVocabulary.color`)
and is written as PNG with matplotlib's non-interactive backend.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from hara.data.checks import split_line
from hara.data.datasets import Dataset
from hara.data.metrics import row_normalized
from hara.evaluation.evaluate import Evaluation
from hara.evaluation.metrics import OVERLAPS
from hara.labels import LabelVocabulary

if TYPE_CHECKING:
    from hara.evaluation.gridsearch import GridResult
    from hara.evaluation.learning import LearningCurve


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_confusion(confusion: npt.ArrayLike, vocabulary: LabelVocabulary, path: str | Path, *, title: str) -> None:
    """A row-normalized confusion matrix (thesis Figure 6.3) as PNG: rows true, columns predicted."""
    plt = _pyplot()
    fractions = row_normalized(confusion)
    names = vocabulary.names
    size = 1.0 + 0.62 * len(names)
    fig, ax = plt.subplots(figsize=(size + 1.2, size))
    image = ax.imshow(fractions, vmin=0.0, vmax=1.0, cmap="Blues")
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(names)), names)
    for row in range(len(names)):
        for column in range(len(names)):
            value = fractions[row, column]
            if value >= 0.005:
                ax.text(column, row, f"{value:.2f}", ha="center", va="center", fontsize=8,
                        color="white" if value > 0.6 else "black")
    ax.set_xlabel("predicted label")
    ax.set_ylabel("true label")
    ax.set_title(title)
    fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_timeline(
    validation: Dataset,
    rows: Mapping[str, npt.ArrayLike],
    path: str | Path,
    *,
    title: str,
    max_sessions: int = 6,
) -> None:
    """Label strips over time per session: one row per entry of ``rows`` (e.g. true, predicted, smoothed)."""
    plt = _pyplot()
    from matplotlib.patches import Patch

    vocabulary = validation.vocabulary
    colors = vocabulary.colors
    runs = validation.runs()[:max_sessions]
    fig, axes = plt.subplots(len(runs), 1, figsize=(12, 1.2 + (0.42 * len(rows) + 0.45) * len(runs)), squeeze=False)
    for ax, run in zip(axes[:, 0], runs, strict=True):
        times = validation.times_s[run]
        step = float(np.median(np.diff(times))) if times.size > 1 else 0.1
        edges = np.concatenate([times, [times[-1] + step]])
        strip = np.stack([np.asarray(ids)[run] for ids in rows.values()])
        ax.pcolormesh(edges, np.arange(len(rows) + 1), strip, cmap=_label_cmap(colors), vmin=-0.5,
                      vmax=len(vocabulary) - 0.5, shading="flat")
        ax.set_yticks(np.arange(len(rows)) + 0.5, list(rows))
        ax.invert_yaxis()
        session = validation.sessions[int(validation.session_ids[run[0]])].name
        ax.set_title(f"{session}, {times[0]:.0f}-{edges[-1]:.0f} s", fontsize=9, loc="left")
    axes[-1, 0].set_xlabel("time in session (s)")
    handles = [Patch(color=vocabulary.color(i), label=name) for i, name in enumerate(vocabulary.names)]
    fig.suptitle(title, fontsize=10)
    height = fig.get_figheight()
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.35 / height, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _label_cmap(colors: npt.ArrayLike) -> Any:
    from matplotlib.colors import ListedColormap

    return ListedColormap(np.asarray(colors))


def plot_grid(result: GridResult, path: str | Path) -> None:
    """The grid search table as a heat-map (thesis Figure 6.1): mean macro F1 per C and gamma."""
    plt = _pyplot()
    scores = result.mean_f1
    fig, ax = plt.subplots(figsize=(1.2 + 0.8 * len(result.gammas), 1.0 + 0.6 * len(result.Cs)))
    image = ax.imshow(scores, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(result.gammas)), [_power(g) for g in result.gammas])
    ax.set_yticks(range(len(result.Cs)), [_power(c) for c in result.Cs])
    best = np.unravel_index(int(np.nanargmax(scores)), scores.shape)
    for i in range(scores.shape[0]):
        for j in range(scores.shape[1]):
            weight = "bold" if (i, j) == best else "normal"
            ax.text(j, i, f"{scores[i, j]:.3f}", ha="center", va="center", fontsize=8, weight=weight,
                    color="black" if scores[i, j] > np.nanmean(scores) else "white")
    ax.set_xlabel("gamma")
    ax.set_ylabel("C")
    ax.set_title(f"{result.model}: macro F1, {result.folds}-fold cross-validation")
    fig.colorbar(image, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _power(value: float) -> str:
    exponent = np.log2(value)
    return f"2^{int(round(exponent))}" if abs(exponent - round(exponent)) < 1e-9 else f"{value:g}"


def plot_learning_curve(curve: LearningCurve, path: str | Path) -> None:
    """Macro F1 against training subset size, mean and standard deviation over repeats (thesis Figure 6.2)."""
    plt = _pyplot()
    sizes = np.array(curve.sizes)
    mean, std = np.array(curve.mean_f1), np.array(curve.std_f1)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.fill_between(sizes, mean - std, mean + std, alpha=0.25, label="± 1 standard deviation")
    ax.plot(sizes, mean, marker="o", label="mean over subsets")
    ax.set_xlabel("training samples")
    ax.set_ylabel("validation macro F1")
    ax.set_title(f"{curve.model}: learning curve")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------
# Tables


def results_table(evaluations: Sequence[Evaluation], *, smoothed: bool = False) -> str:
    """Thesis Table 6.1 as Markdown: macro F1 and per-class F1 per model."""
    if not evaluations:
        return ""
    names = evaluations[0].vocabulary.names
    lines = ["| model | macro F1 | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for result in evaluations:
        metrics = result.smoothed_frame if smoothed and result.smoothed_frame is not None else result.frame
        cells = " | ".join(f"{v:.2f}" if here else "—" for v, here in zip(metrics.f1, metrics.present, strict=True))
        lines.append(f"| {result.model} | {metrics.macro_f1:.3f} | {cells} |")
    return "\n".join(lines)


def segment_table(evaluations: Sequence[Evaluation]) -> str:
    """Frame and segment metrics, without and with smoothing, as Markdown."""
    head = ["macro F1", "edit"] + [f"F1@{round(k * 100)}" for k in OVERLAPS]
    lines = ["| model | smoothing | " + " | ".join(head) + " | segments (pred / true) |",
             "|---|---|" + "---|" * (len(head) + 1)]
    for result in evaluations:
        rows = [("none", result.frame, result.segments)]
        if result.smoothed_frame is not None and result.smoothed_segments is not None:
            rows.append(("HMM", result.smoothed_frame, result.smoothed_segments))
        for label, frame, segments in rows:
            values = [frame.macro_f1, segments.edit] + [segments.f1_at[k] for k in OVERLAPS]
            cells = " | ".join(f"{v:.3f}" for v in values)
            lines.append(f"| {result.model} | {label} | {cells} | "
                         f"{segments.predicted_segments} / {segments.true_segments} |")
    return "\n".join(lines)


def timing_table(evaluations: Sequence[Evaluation]) -> str:
    lines = ["| model | training samples | validation samples | fit (s) | predict (s) |", "|---|---|---|---|---|"]
    for result in evaluations:
        fit = "—" if result.fit_s is None else f"{result.fit_s:.1f}"
        lines.append(f"| {result.model} | {result.n_train} | {result.n_val} | {fit} | {result.predict_s:.2f} |")
    return "\n".join(lines)


def data_section(how: Mapping[str, Any], inputs: Sequence[Mapping[str, Any]] = ()) -> str:
    """The report's paragraph on the data: the split line, the trimming, the inputs present, the warnings.

    ``how`` is a split's ``how`` as :func:`hara.data.checks.describe_split` fills it; each of
    ``inputs`` is what :func:`hara.cli.common.check_inputs` returns (kind, valid fraction, gaze).
    """
    lines = [f"Data: {split_line(how)}."]
    for entry in inputs:
        gaze = "with gaze" if entry.get("gaze") else "no gaze"
        lines.append(f"Inputs ({entry.get('role', 'training')}): {entry.get('kind')}, "
                     f"{float(entry.get('valid_fraction', 0.0)):.0%} of the values present, {gaze}.")
    warnings = [*how.get("warnings", ()), *(w for entry in inputs for w in entry.get("warnings", ()))]
    lines += [f"Warning: {warning}" for warning in warnings]
    return "\n\n".join(lines)


def report_header(title: str, preamble: str = "") -> list[str]:
    """The first sections of a Markdown report: its title and, when given, a preamble."""
    return [f"# {title}", preamble] if preamble else [f"# {title}"]


def write_markdown(path: Path, sections: Sequence[str]) -> Path:
    """The non-empty sections, a blank line apart, as a UTF-8 Markdown file."""
    path.write_text("\n\n".join(section for section in sections if section) + "\n", encoding="utf-8")
    return path


def write_evaluation_report(
    out_dir: str | Path,
    evaluations: Sequence[Evaluation],
    validation: Dataset,
    *,
    title: str = "hara recognition report",
    preamble: str = "",
    extra_sections: Sequence[tuple[str, str]] = (),
) -> list[Path]:
    """Write ``report.md`` with the tables and per model a confusion PNG and a timeline PNG.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    sections = report_header(title, preamble)
    sections += ["## Frame-wise F1 (thesis Table 6.1)", results_table(evaluations)]
    if any(r.smoothed_frame is not None for r in evaluations):
        sections += ["### With HMM smoothing", results_table(evaluations, smoothed=True)]
    sections += ["## Segment metrics", "Edit score and F1@{10,25,50} over non-background segments, per "
                 "validation stretch; fractions, not percent.", segment_table(evaluations)]
    sections += ["## Times", timing_table(evaluations)]
    figures = []
    for result in evaluations:
        confusion_png = out / f"confusion_{result.model}.png"
        plot_confusion(result.frame.confusion, result.vocabulary, confusion_png,
                       title=f"{result.model}: macro F1 {result.frame.macro_f1:.3f}")
        rows: dict[str, npt.ArrayLike] = {"true": result.true_ids, "predicted": result.predicted_ids}
        if result.smoothed_ids is not None:
            rows["smoothed"] = result.smoothed_ids
        timeline_png = out / f"timeline_{result.model}.png"
        plot_timeline(validation, rows, timeline_png, title=f"{result.model}: true and predicted labels")
        written += [confusion_png, timeline_png]
        figures.append(f"### {result.model}\n\n![confusion]({confusion_png.name})\n\n![timeline]({timeline_png.name})")
    for heading, body in extra_sections:
        sections += [f"## {heading}", body]
    sections += ["## Figures", *figures]
    written.append(write_markdown(out / "report.md", sections))
    return written
