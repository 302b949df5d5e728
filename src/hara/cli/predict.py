"""`hara predict`: predictions files for any session, labeled or not."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app
from hara.cli.common import progress_bar
from hara.errors import HaraInputError


@app.command()
@click.option("--model", "model_paths", required=True, multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="A model file (hara train); repeat for several, each writes its own predictions.")
@click.argument("sessions", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the predictions files (created when missing).")
@click.option("--rate", "rate_hz", type=click.FloatRange(min=0.01, max=1000.0), default=10.0, show_default=True,
              help="Recognitions per second of session time.")
@click.option("--smooth", type=click.Choice(["online", "viterbi", "none"]), default="online", show_default=True,
              help="Smooth the labels with the model's HMM: causally, as live (online), over the whole "
                   "session (viterbi), or not.")
@click.option("--anticipate", is_flag=True, help="Also anticipate the activity --horizon ahead, every --every s.")
@click.option("--horizon", "horizon_s", type=click.FloatRange(min=0.05, max=10.0), default=1.0, show_default=True)
@click.option("--every", "every_s", type=click.FloatRange(min=0.05), default=1.0, show_default=True,
              help="Seconds between anticipations.")
@click.option("--sampler-map", "sampler_map_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A YAML file mapping the model's labels to the thesis's samplers (samplers: {approach: "
                   "reaching, ...}); without it the thesis's label names are used.")
@click.option("--force", is_flag=True, help="Overwrite predictions files that exist.")
def predict(model_paths: tuple[Path, ...], sessions: tuple[Path, ...], out_dir: Path, rate_hz: float, smooth: str,
            anticipate: bool, horizon_s: float, every_s: float, sampler_map_path: Path | None, force: bool) -> None:
    """Write what MODEL predicts for each SESSION (with or without labels) to OUT/<session>.predictions.h5.

    `hara view SESSION --predictions FILE` and `hara snapshot --predictions FILE` show them;
    the file names its session, and is refused with another.
    """
    from hara.anticipation import Anticipator
    from hara.anticipation.labels import SamplerMap
    from hara.models import load_model
    from hara.predictions import write_predictions
    from hara.recognition import predict_recording
    from hara.recording_file import read_recording

    models = [load_model(path) for path in model_paths]
    names = [m.name for m in models]
    if len(set(names)) < len(names):
        raise HaraInputError(f"Two of the models are {sorted(n for n in names if names.count(n) > 1)[0]!r}: "
                             "their predictions files would have one name.")
    targets = {(session, model.name): out_dir / (f"{session.stem}.predictions.h5" if len(models) == 1
                                                 else f"{session.stem}.{model.name}.predictions.h5")
               for session in sessions for model in models}
    if sampler_map_path is not None and not anticipate:
        raise HaraInputError("--sampler-map is for anticipation; add --anticipate.")
    sampler_map = SamplerMap.read(sampler_map_path) if sampler_map_path is not None else None
    anticipators = {model.name: Anticipator(model, horizon_s=horizon_s, sampler_map=sampler_map)
                    for model in models} if anticipate else {}
    for ahead in anticipators.values():
        note = ahead.label_samplers.never_anticipated(ahead.model.name)
        if note is not None:
            click.echo(note, err=True)
    existing = [path for path in targets.values() if path.exists()]
    if existing and not force:
        raise HaraInputError(f"{existing[0]}: already exists; pass --force to overwrite it.")
    out_dir.mkdir(parents=True, exist_ok=True)
    for session in sessions:
        recording = read_recording(session)
        for model in models:
            anticipator = anticipators.get(model.name)
            try:
                with progress_bar(f"{session.name}: {model.name}", "sample") as progress:
                    predictions = predict_recording(model, recording, rate_hz=rate_hz, smooth=smooth,
                                                    anticipator=anticipator, every_s=every_s, progress=progress,
                                                    session=str(session))
            except HaraInputError as exc:
                raise HaraInputError(f"{session} with {model.name!r}: {exc}") from exc
            path = targets[(session, model.name)]
            write_predictions(path, predictions, force=force)
            rec = predictions.recognition
            assert rec is not None
            counts = {predictions.vocabulary.names[i]: int((rec.label_ids == i).sum()) for i in set(rec.label_ids)}
            top = ", ".join(f"{name} {100 * count / len(rec):.0f} %" for name, count in
                            sorted(counts.items(), key=lambda kv: -kv[1])[:3])
            click.echo(f"wrote {path}: {len(rec)} recognitions at {rate_hz:g} Hz ({smooth} smoothing; {top})"
                       + (f", {len(predictions.anticipation)} anticipations" if predictions.anticipation else ""))
