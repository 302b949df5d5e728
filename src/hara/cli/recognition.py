"""`hara train`, `evaluate`, `gridsearch`, `learning-curve` and `demo`: activity recognition end to end."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from hara.cli.app import app, check_output_file, check_report_folder, write_json
from hara.cli.common import check_inputs, data_options, json_option, load_split, progress_bar
from hara.errors import HaraInputError


def _parse_params(pairs: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs; values are read as JSON when they parse (numbers, true, null), else as text."""
    params: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise HaraInputError(f"--param takes KEY=VALUE (e.g. C=8). Got {pair!r} instead.")
        try:
            value: Any = json.loads(text)
        except ValueError:
            value = text
        params[key.strip()] = value
    return params


def _echo_table(evaluations: Sequence[Any]) -> None:
    from hara.evaluation.report import results_table, segment_table

    click.echo(results_table(evaluations))
    click.echo("")
    click.echo(segment_table(evaluations))


# --------------------------------------------------------------------------------------
# train


@app.command()
@click.option("--model", "model_name", required=True, help="The recognizer: svm, svm_ovr, svm_proba, svm_nogaze, hgb, ...")
@data_options
@click.option("--out", "out", required=True, type=click.Path(path_type=Path), help="The model file to write.")
@click.option("--param", "params", multiple=True, help="A model parameter, KEY=VALUE (e.g. C=8 gamma=0.0039); repeatable.")
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
@json_option
def train(model_name: str, data: tuple[Path, ...], train: tuple[str, ...], test: tuple[str, ...], split: str | None,
          train_fraction: float | None, validation: tuple[str, ...], rate_hz: float, cache_dir: Path | None,
          no_cache: bool, trim_background: bool | None, out: Path, params: tuple[str, ...], force: bool,
          json_out: Path | None) -> None:
    """Train a recognizer on the training split of labeled sessions and save it to OUT.

    The file holds arrays and JSON only (no pickle), with the labels, the feature schema and
    the hara version, so `hara evaluate` can refuse data it does not fit.
    """
    from hara.models import create

    check_output_file(out, force=force, option="--out")
    check_output_file(json_out, force=force)
    model = create(model_name, **_parse_params(params))
    result = load_split(data, split=split, train_fraction=train_fraction, validation=validation, rate_hz=rate_hz,
                        cache_dir=cache_dir, no_cache=no_cache, train=train, test=test,
                        trim_background=trim_background)
    inputs = check_inputs(result.train, kind=model.input_kind.name, model=model_name)
    start = time.perf_counter()
    with progress_bar(f"training {model_name}", "fit") as progress:
        model.fit(result.train, validation=result.validation, progress=progress)
    fit_s = time.perf_counter() - start
    model.training_ = {"data": [str(d) for d in data], "split": result.how, "fit_s": fit_s,
                       "label_counts": result.train.describe()["label_counts"], "inputs": inputs}
    model.save(out, force=force)
    click.echo(f"trained {model_name} on {len(result.train)} samples of {len(result.train.sessions)} sessions "
               f"in {fit_s:.1f} s; wrote {out}")
    if json_out is not None:
        write_json(json_out, force=force, payload={"model": model_name, "file": str(out), "params": model.get_params(),
                              "n_train": len(result.train), "fit_s": fit_s, "split": result.how, "inputs": inputs})


# --------------------------------------------------------------------------------------
# evaluate


@app.command()
@click.option("--model", "model_file", required=True, type=click.Path(path_type=Path), help="A model file (hara train).")
@data_options
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write report.md with confusion matrix and timeline PNGs to this folder.")
@click.option("--predictions", "predictions_out", type=click.Path(path_type=Path), default=None,
              help="Write the per-sample scores for `hara view --predictions`: a file (.h5) when one session is "
                   "evaluated, else a folder with one file per session.")
@click.option("--smoothing/--no-smoothing", default=True, show_default=True,
              help="Also report the labels after HMM smoothing of the scores.")
@click.option("--force", is_flag=True, help="Overwrite the prediction, report and --json files that exist.")
@json_option
def evaluate(model_file: Path, data: tuple[Path, ...], train: tuple[str, ...], test: tuple[str, ...],
             split: str | None, train_fraction: float | None, validation: tuple[str, ...], rate_hz: float,
             cache_dir: Path | None, no_cache: bool, trim_background: bool | None, report_dir: Path | None, predictions_out: Path | None, smoothing: bool, force: bool,
             json_out: Path | None) -> None:
    """Evaluate a model file on the validation split: per-class precision, recall, F1, macro F1,
    segment metrics (edit, F1@10/25/50), without and with temporal smoothing.

    The split defaults to the one the model was trained with.
    """
    from hara.evaluation.evaluate import evaluate as run_evaluation
    from hara.evaluation.report import data_section, write_evaluation_report
    from hara.models import load_model
    from hara.recognition import smoother_for

    check_output_file(json_out, force=force)
    check_report_folder(report_dir, "report.md", force=force)
    model = load_model(model_file)
    result = load_split(data, split=split, train_fraction=train_fraction, validation=validation, rate_hz=rate_hz,
                        cache_dir=cache_dir, no_cache=no_cache, train=train, test=test,
                        trim_background=trim_background, default=model.training_.get("split"))
    model.check_inputs(result.validation)
    inputs = check_inputs(result.validation, kind=model.input_kind.name, model=model.name, role="test",
                          elsewhere=result.train)
    smoother = smoother_for(result.train) if smoothing else None
    evaluation = run_evaluation(model, result.validation, smoother=smoother, fit_s=model.training_.get("fit_s"))
    _echo_table([evaluation])
    if report_dir is not None:
        written = write_evaluation_report(report_dir, [evaluation], result.validation,
                                          title=f"hara evaluate: {model_file.name}",
                                          preamble=data_section(result.how, [inputs]))
        click.echo(f"wrote {len(written)} report files to {report_dir}")
    if predictions_out is not None:
        _write_predictions(predictions_out, evaluation, result.validation, force=force)
    if json_out is not None:
        write_json(json_out, force=force, payload={"model_file": str(model_file), "split": result.how,
                                                   "inputs": inputs, "recognition": {model.name: evaluation.to_dict()}})


def _write_predictions(path: Path, evaluation: Any, validation: Any, *, force: bool) -> None:
    import numpy as np

    from hara.evaluation.evaluate import recognition_predictions
    from hara.predictions import write_predictions

    sessions = [int(i) for i in np.unique(validation.session_ids)]
    if len(sessions) == 1 and path.suffix:
        write_predictions(path, recognition_predictions(evaluation, validation, sessions[0]), force=force)
        click.echo(f"wrote predictions for {validation.sessions[sessions[0]].name} to {path}")
        return
    if path.exists() and not path.is_dir():
        raise HaraInputError(f"{path}: the evaluation covers {len(sessions)} sessions; --predictions needs a folder "
                             "for them (or choose one session with --split session --validation NAME).")
    path.mkdir(parents=True, exist_ok=True)
    for index in sessions:
        name = validation.sessions[index].name
        write_predictions(path / f"{name}.predictions.h5", recognition_predictions(evaluation, validation, index),
                          force=force)
    click.echo(f"wrote predictions for {len(sessions)} sessions to {path}")


# --------------------------------------------------------------------------------------
# gridsearch


@app.command()
@data_options
@click.option("--model", "model_name", type=click.Choice(["svm", "svm_nogaze"]), default="svm", show_default=True,
              help="Which feature vector to tune the RBF SVM on (684 or 432).")
@click.option("--c-exp", "c_exp", nargs=2, type=int, default=(-1, 4), show_default=True,
              help="C = 2^FIRST .. 2^LAST (the thesis's range).")
@click.option("--gamma-exp", "gamma_exp", nargs=2, type=int, default=(-13, -6), show_default=True,
              help="gamma = 2^FIRST .. 2^LAST (the thesis's range).")
@click.option("--folds", type=click.IntRange(min=2), default=2, show_default=True, help="Cross-validation folds.")
@click.option("--method", type=click.Choice(["precomputed", "rbf"]), default="precomputed", show_default=True,
              help="precomputed: one kernel matrix per gamma shared by all C (fast); rbf: plain fits (reference).")
@click.option("--jobs", "n_jobs", type=click.IntRange(min=1), default=2, show_default=True, help="Parallel fits here.")
@click.option("--scheduler", default=None, help="A Dask scheduler address (tcp://host:8786): run the fits there.")
@click.option("--max-samples", type=click.IntRange(min=10), default=None,
              help="Search on a random subset of this many training samples (quicker).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds --max-samples.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write gridsearch.md and the heat map gridsearch.png to this folder.")
@click.option("--force", is_flag=True, help="Overwrite --json's file and the grid's files in --out if they exist.")
@json_option
def gridsearch(data: tuple[Path, ...], train: tuple[str, ...], test: tuple[str, ...], split: str | None,
               train_fraction: float | None, validation: tuple[str, ...], rate_hz: float, cache_dir: Path | None,
               no_cache: bool, trim_background: bool | None, model_name: str, c_exp: tuple[int, int],
               gamma_exp: tuple[int, int], folds: int, method: str, n_jobs: int, scheduler: str | None,
               max_samples: int | None, seed: int, out_dir: Path | None, force: bool, json_out: Path | None) -> None:
    """Grid-search C and gamma of the SVM on the training split (thesis Figure 6.1): macro F1 of a
    FOLDS-fold cross-validation per pair, as a table and a heat map."""
    import numpy as np

    from hara.evaluation.gridsearch import grid_search, powers_of_two
    from hara.evaluation.report import data_section, plot_grid

    for name, (first, last) in (("--c-exp", c_exp), ("--gamma-exp", gamma_exp)):
        if last < first:
            raise HaraInputError(f"{name} takes FIRST LAST with FIRST <= LAST. Got {first} {last} instead.")
    check_output_file(json_out, force=force)
    check_report_folder(out_dir, "gridsearch.md", force=force, option="--out")
    result = load_split(data, split=split, train_fraction=train_fraction, validation=validation, rate_hz=rate_hz,
                        cache_dir=cache_dir, no_cache=no_cache, train=train, test=test,
                        trim_background=trim_background)
    inputs = check_inputs(result.train, kind="svm684" if model_name == "svm" else "svm432", model=model_name)
    training = result.train
    if max_samples is not None and max_samples < len(training):
        rows = np.sort(np.random.default_rng(seed).choice(len(training), size=max_samples, replace=False))
        training = training.subset(rows)
    with progress_bar(f"grid search ({method})", "task") as progress:
        grid = grid_search(training, model=model_name, Cs=powers_of_two(range(c_exp[0], c_exp[1] + 1)),
                           gammas=powers_of_two(range(gamma_exp[0], gamma_exp[1] + 1)), folds=folds, method=method,
                           n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    click.echo(grid.table())
    best_c, best_gamma = grid.best
    click.echo(f"best: C = 2^{np.log2(best_c):.0f}, gamma = 2^{np.log2(best_gamma):.0f}, macro F1 {grid.best_f1:.3f} "
               f"({len(grid.Cs) * len(grid.gammas)} pairs x {folds} folds on {grid.samples} samples in "
               f"{grid.elapsed_s:.0f} s)")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        plot_grid(grid, out_dir / "gridsearch.png")
        (out_dir / "gridsearch.md").write_text(f"# Grid search ({model_name})\n\n{data_section(result.how, [inputs])}"
                                               f"\n\n{grid.table()}\n\n![grid](gridsearch.png)\n", encoding="utf-8")
        click.echo(f"wrote {out_dir / 'gridsearch.png'} and {out_dir / 'gridsearch.md'}")
    if json_out is not None:
        write_json(json_out, force=force, payload={"gridsearch": grid.to_dict(), "split": result.how,
                                                   "inputs": inputs})


# --------------------------------------------------------------------------------------
# learning-curve


@app.command("learning-curve")
@data_options
@click.option("--model", "model_name", default="svm", show_default=True, help="The recognizer to train.")
@click.option("--param", "params", multiple=True, help="A model parameter, KEY=VALUE; repeatable.")
@click.option("--fractions", default="0.025,0.05,0.1,0.125,0.25,0.5,0.75,1", show_default=True,
              help="Training subset sizes as fractions of the training samples, comma-separated.")
@click.option("--repeats", default=None,
              help="Subsets per size, comma-separated [default: 15 up to 12.5 %, 5 to 25 %, 3 to 50 %, then 1].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds the subset draws.")
@click.option("--jobs", "n_jobs", type=click.IntRange(min=1), default=2, show_default=True, help="Parallel fits.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write learning_curve.md and learning_curve.png to this folder.")
@click.option("--force", is_flag=True, help="Overwrite --json's file and the curve's files in --out if they exist.")
@json_option
def learning_curve_command(data: tuple[Path, ...], train: tuple[str, ...], test: tuple[str, ...],
                           split: str | None, train_fraction: float | None, validation: tuple[str, ...],
                           rate_hz: float, cache_dir: Path | None, no_cache: bool, trim_background: bool | None,
                           model_name: str, params: tuple[str, ...], fractions: str, repeats: str | None, seed: int,
                           n_jobs: int, out_dir: Path | None, force: bool, json_out: Path | None) -> None:
    """Learning curve (thesis Figure 6.2): validation macro F1 of models trained on random subsets
    of the training split, mean and standard deviation per subset size."""
    from hara.evaluation.learning import learning_curve
    from hara.evaluation.report import data_section, plot_learning_curve
    from hara.models import create

    def numbers(text: str, kind: type) -> list[Any]:
        try:
            return [kind(part) for part in text.split(",") if part.strip()]
        except ValueError:
            raise HaraInputError(f"Expected comma-separated numbers. Got {text!r} instead.") from None

    check_output_file(json_out, force=force)
    check_report_folder(out_dir, "learning_curve.md", force=force, option="--out")
    result = load_split(data, split=split, train_fraction=train_fraction, validation=validation, rate_hz=rate_hz,
                        cache_dir=cache_dir, no_cache=no_cache, train=train, test=test,
                        trim_background=trim_background)
    inputs = check_inputs(result.train, kind=create(model_name).input_kind.name, model=model_name)
    with progress_bar(f"learning curve ({model_name})", "fit") as progress:
        curve = learning_curve(result.train, result.validation, model=model_name, params=_parse_params(params),
                               fractions=numbers(fractions, float),
                               repeats=None if repeats is None else numbers(repeats, int), seed=seed, n_jobs=n_jobs,
                               progress=progress)
    click.echo(curve.table())
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        plot_learning_curve(curve, out_dir / "learning_curve.png")
        (out_dir / "learning_curve.md").write_text(
            f"# Learning curve ({model_name})\n\n{data_section(result.how, [inputs])}\n\n{curve.table()}\n\n"
            "![curve](learning_curve.png)\n", encoding="utf-8")
        click.echo(f"wrote {out_dir / 'learning_curve.png'}")
    if json_out is not None:
        write_json(json_out, force=force, payload={"learning_curve": curve.to_dict(), "split": result.how,
                                                   "inputs": inputs})


# --------------------------------------------------------------------------------------
# demo


@app.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("demo_out"),
              show_default=True, help="Folder for the sessions, results.json and the report.")
@click.option("--seeds", type=click.IntRange(min=1), default=1, show_default=True,
              help="Simulate and evaluate this many datasets (seeds 1..N) and report mean and standard deviation.")
@click.option("--minutes", type=click.FloatRange(min=2.0), default=None,
              help="Minutes of simulated activity per seed [default: 20].")
@click.option("--sessions", type=click.IntRange(min=1), default=None, help="Sessions per seed [default: 4].")
@click.option("--models", default=None, help="Comma-separated models [default: svm,svm_nogaze,hgb].")
@click.option("--anticipation/--no-anticipation", default=True, show_default=True,
              help="Also anticipate 1 s ahead with the trained models (hara anticipate's rows).")
@click.option("--force", is_flag=True, help="Overwrite --json's file; write into an --out folder that is not an earlier demo's.")
@json_option
def demo(out_dir: Path, seeds: int, minutes: float | None, sessions: int | None, models: str | None,
         anticipation: bool, force: bool, json_out: Path | None) -> None:
    """Simulate labeled sessions, train and evaluate svm, svm_nogaze and hgb (gradient-boosted trees),
    anticipate 1 s ahead with them, print the results tables and write OUT/results.json, OUT/report.md
    and OUT/anticipation.md with figures."""
    from hara.evaluation.demo import DEFAULT_MODELS, run_demo

    check_output_file(json_out, force=force)
    if out_dir.is_dir() and any(out_dir.iterdir()) and not force and not (
            (out_dir / "results.json").exists() or (out_dir / "seed_1" / ".hara-simulated").exists()):
        raise HaraInputError(f"{out_dir}: holds files of its own, and the demo would simulate into it; choose "
                             "another --out or pass --force.")
    chosen = tuple(m.strip() for m in models.split(",") if m.strip()) if models else DEFAULT_MODELS
    kwargs: dict[str, Any] = {"anticipation": anticipation}
    if minutes is not None:
        kwargs["minutes"] = minutes
    if sessions is not None:
        kwargs["sessions"] = sessions
    from tqdm import tqdm

    bar = tqdm(desc="demo", unit="step", disable=None, leave=False)

    def step(message: str, done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.set_postfix_str(message)
        bar.refresh()

    try:
        outcome = run_demo(out_dir, seeds=seeds, models=chosen, progress=step, **kwargs)
    finally:
        bar.close()
    click.echo(outcome.summary_table())
    click.echo("")
    from hara.evaluation.report import segment_table

    if len(outcome.results["seeds"]) > 1:
        click.echo("Segment metrics of seed 1 (results.json holds the means over the seeds):")
    click.echo(segment_table(outcome.first_seed))
    if outcome.results.get("anticipation"):
        click.echo("\nAnticipation 1 s ahead (thesis Table 6.2; per-class F1 in anticipation.md):")
        click.echo(outcome.anticipation_table())
    click.echo(f"\nwrote {out_dir / 'results.json'} and {out_dir / 'report.md'} ({outcome.elapsed_s:.0f} s)")
    _demo_live_replay(outcome, out_dir / "seed_1")
    if json_out is not None:
        write_json(json_out, force=force, payload=outcome.results)


def _demo_live_replay(outcome: Any, sessions: Path) -> None:
    """The demo's last step: a few seconds of a demo session replayed live (hgb where trained) and its latency line."""
    from hara.live.trial import live_trial
    from hara.recording_file import read_recording

    files = sorted(sessions.glob("*.h5"))
    if not files or not outcome.first_models:
        return
    models = outcome.first_models
    model = models.get("hgb") or next(iter(models.values()))
    trial = live_trial(model, read_recording(files[-1]), speed=5.0, duration_s=3.0, session=files[-1].name)
    click.echo(trial.line())
