"""`hara reduce`: a faster SVM with fewer kernel centres, and what it costs in macro F1."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app, check_output_file, write_json
from hara.cli.common import data_options, json_option, load_split


@app.command()
@click.argument("model_file", type=click.Path(path_type=Path))
@click.option("--vectors", "vectors", type=int, required=True,
              help="Kernel centres of the reduced model (fewer than the model's support vectors).")
@data_options
@click.option("--out", "out", required=True, type=click.Path(path_type=Path), help="The reduced model file to write.")
@click.option("--fit-samples", type=click.IntRange(min=1), default=30_000, show_default=True,
              help="Fit the reduced model to the decision values of at most this many training samples (a random "
                   "subset of more).")
@click.option("--ridge", type=float, default=1e-6, show_default=True,
              help="Ridge penalty of the weights, relative to the mean diagonal of the centres' Gram matrix.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds the choice of fitting samples and centres.")
@click.option("--force", is_flag=True, help="Overwrite OUT (and --json's file) if they exist.")
@json_option
def reduce(model_file: Path, vectors: int, data: tuple[Path, ...], train: tuple[str, ...], test: tuple[str, ...],
           split: str | None, train_fraction: float | None, validation: tuple[str, ...], rate_hz: float,
           cache_dir: Path | None, no_cache: bool, trim_background: bool | None, out: Path, fit_samples: int,
           ridge: float, seed: int, force: bool, json_out: Path | None) -> None:
    """Reduce the SVM in MODEL_FILE (svm, svm_nogaze, svm_ovr, svm_proba) to VECTORS kernel centres.

    The centres are a random subset of each class's support vectors; their weights are fitted
    by ridge least squares to the exact model's decision values on the training split. Prints the
    support vectors (exact -> reduced), the macro F1 of both models on the validation split and
    the loss, how often their labels agree, and the time of an 8-sample batch of each on one
    thread. OUT is a model of the same type: use it wherever the exact model goes. The split
    defaults to the one the model was trained with.
    """
    from hara.models import load_model
    from hara.models.reduced_svm import check_reducible, reduce_svm

    check_output_file(out, force=force, option="--out")
    check_output_file(json_out, force=force)
    model = load_model(model_file)
    check_reducible(model, vectors, ridge=ridge)
    result = load_split(data, split=split, train_fraction=train_fraction, validation=validation, rate_hz=rate_hz,
                        cache_dir=cache_dir, no_cache=no_cache, train=train, test=test,
                        trim_background=trim_background, default=model.training_.get("split"))
    model.check_inputs(result.validation)
    reduction = reduce_svm(model, result.train, result.validation, vectors=vectors, ridge=ridge,
                           max_fit_samples=fit_samples, seed=seed)
    for line in reduction.lines():
        click.echo(line)
    reduction.model.save(out, force=force)
    click.echo(f"wrote {out}")
    if json_out is not None:
        write_json(json_out, force=force, payload={"model_file": str(model_file), "file": str(out),
                                                   "model": model.name, "split": result.how,
                                                   "reduction": reduction.to_dict()})
