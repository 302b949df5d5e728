"""`hara anticipate`: the activity a second ahead, evaluated as thesis 6.4 does."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from hara.cli.app import app, check_output_file, check_report_folder, write_json
from hara.cli.common import check_inputs, data_options, json_option, load_split, progress_bar
from hara.errors import HaraInputError

if TYPE_CHECKING:
    from hara.data.datasets import DatasetSplit
    from hara.evaluation.anticipation import AnticipationEvaluation


@app.command()
@click.option("--model", "model_files", required=True, multiple=True, type=click.Path(path_type=Path),
              help="A model file (hara train) to score the sampled trajectories with; may be repeated, one "
                   "row each.")
@data_options
@click.option("--horizon", "horizon_s", type=click.FloatRange(min=0.1, max=5.0), default=1.0, show_default=True,
              help="How far ahead to anticipate, seconds (0.5, 1 and 2 are the usual ones).")
@click.option("--top-k", type=click.IntRange(min=1), default=3, show_default=True,
              help="How many futures count as anticipated (top-k accuracy).")
@click.option("--every", "every_s", type=click.FloatRange(min=0.1), default=1.0, show_default=True,
              help="Seconds between evaluated validation samples (the thesis: 1).")
@click.option("--data-driven/--no-data-driven", default=True, show_default=True,
              help="Add a row for the first model with the data-driven sampler (training motion replayed).")
@click.option("--direct", "direct_model", default="hgb", show_default=True,
              help="Add a row for a direct model of this kind (trained on the training part to predict the label "
                   "HORIZON ahead); 'none' for no such row.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write anticipation.md with confusion matrices and an example step to this folder.")
@click.option("--predictions", "predictions_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write the first model's anticipated top-k trajectories per validation session to this folder "
                   "(SESSION.anticipation.h5, for `hara view --predictions` and `hara snapshot --predictions`).")
@click.option("--sampler-map", "sampler_map_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A YAML file mapping the models' labels to the thesis's samplers (samplers: {approach: "
                   "reaching, ...}); labels without a sampler get the training data's motion.")
@click.option("--force", is_flag=True, help="Overwrite the prediction, report and --json files that exist.")
@json_option
def anticipate(model_files: tuple[Path, ...], data: tuple[Path, ...], train: tuple[str, ...], test: tuple[str, ...],
               split: str | None, train_fraction: float | None, validation: tuple[str, ...], rate_hz: float,
               cache_dir: Path | None, no_cache: bool, trim_background: bool | None, horizon_s: float, top_k: int, every_s: float, data_driven: bool, direct_model: str,
               report_dir: Path | None, predictions_dir: Path | None, sampler_map_path: Path | None, force: bool,
               json_out: Path | None) -> None:
    """Anticipate the activity HORIZON seconds ahead on the validation split and score it (thesis Table 6.2).

    Per validation sample (one a second), trajectories are sampled for every activity the
    current state allows, rolled out, and scored by each model; the three best labels are
    compared with the true label HORIZON later. Every model sees the same trajectories.
    Prints top-3 accuracy, top-1 macro and per-class F1, and the latency of one step.
    """
    from hara.anticipation.labels import LabelSamplers, SamplerMap
    from hara.evaluation.anticipation import anticipation_table
    from hara.evaluation.anticipation_report import results_json, run_anticipation, write_anticipation_report
    from hara.evaluation.report import data_section
    from hara.models import create, load_model

    check_output_file(json_out, force=force)
    check_report_folder(report_dir, "anticipation.md", force=force)
    models = [load_model(path) for path in model_files]
    sampler_map = SamplerMap.read(sampler_map_path) if sampler_map_path is not None else None
    for model in models:  # a map naming labels a model lacks fails before the work
        LabelSamplers.of(model.vocabulary_, sampler_map)
    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise HaraInputError(f"Two model files hold the same model ({', '.join(names)}); give each kind once.")
    direct = None if direct_model.lower() == "none" else direct_model
    if direct is not None:
        create(direct)  # an unknown name fails before the work
    result = load_split(data, split=split, train_fraction=train_fraction, validation=validation, rate_hz=rate_hz,
                        cache_dir=cache_dir, no_cache=no_cache, train=train, test=test,
                        trim_background=trim_background, default=models[0].training_.get("split"))
    inputs = []
    for path, model in zip(model_files, models, strict=True):
        try:
            model.check_inputs(result.validation)
            # every tenth sample: no sequence inputs at 10 Hz for an evaluation that steps at 1 Hz
            inputs.append(check_inputs(result.validation, kind=model.input_kind.name, model=model.name, role="test",
                                       elsewhere=result.train, every=10))
        except HaraInputError as exc:
            raise HaraInputError(f"{path}: {exc}") from None
    with progress_bar("anticipating", "step") as bar:
        rows = run_anticipation(models, result, horizon_s=horizon_s, top_k=top_k, rate_hz=1.0 / every_s,
                                data_driven=data_driven, direct_model=direct,
                                progress=lambda message, done, total: bar(done, total),
                                sampler_map=sampler_map, say=lambda line: click.echo(line, err=True))
    click.echo(f"{len(rows[0].true_ids)} validation samples, one every {every_s:g} s; the label {horizon_s:g} s later "
               f"against the {top_k} best labels (top-{top_k} accuracy) and the best one (F1); latency of one step "
               "on one core:")
    click.echo(anticipation_table(rows))
    if report_dir is not None:
        written = write_anticipation_report(report_dir, rows, result, title="hara anticipate",
                                            preamble=data_section(result.how, inputs))
        click.echo(f"wrote {len(written)} report files to {report_dir}")
    if predictions_dir is not None:
        _write_predictions(predictions_dir, next(r for r in rows if r.method == "sampled"), result, force=force)
    if json_out is not None:
        write_json(json_out, force=force, payload={"models": [str(p) for p in model_files], "split": result.how,
                                                   "inputs": inputs, "anticipation": results_json(rows)})


def _write_predictions(folder: Path, row: AnticipationEvaluation, split: DatasetSplit, *, force: bool) -> None:
    import numpy as np

    from hara.evaluation.anticipation_report import anticipation_predictions
    from hara.predictions import write_predictions

    if folder.exists() and not folder.is_dir():
        raise HaraInputError(f"{folder}: is a file; --predictions needs a folder.")
    folder.mkdir(parents=True, exist_ok=True)
    sessions = [int(i) for i in np.unique(row.samples.session_ids)]
    for index in sessions:
        name = split.validation.sessions[index].name
        write_predictions(folder / f"{name}.anticipation.h5", anticipation_predictions(row, split, index), force=force)
    click.echo(f"wrote the anticipations of {row.name} for {len(sessions)} sessions to {folder}")
