"""`hara label`: the labeling tool (PySide6 and pyqtgraph), or its window drawn to a PNG."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app
from hara.errors import HaraInputError
from hara.labeltool import JOURNAL_POLICIES, SCENE_VIEWS


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise HaraInputError(f"--size must be WIDTHxHEIGHT in pixels, like 1600x1000. Got {text!r} instead.") from None
    if not (320 <= width <= 8000 and 240 <= height <= 8000):
        raise HaraInputError(f"--size must be between 320x240 and 8000x8000 pixels. Got {text!r} instead.")
    return width, height


@app.command("label")
@click.argument("session", type=click.Path(path_type=Path))
@click.option("--model", "model_file", type=click.Path(path_type=Path), default=None,
              help="Pre-label with this model's smoothed segmentation (a .hara-model file) and show its scores.")
@click.option("--predictions", "predictions_file", type=click.Path(path_type=Path), default=None,
              help="Pre-label with the recognition of this predictions file (hara predict) of SESSION.")
@click.option("--screenshot", type=click.Path(path_type=Path), default=None,
              help="Draw the window to this PNG file and exit (works without a display).")
@click.option("--time", "time_s", type=float, default=None,
              help="Open at this time, seconds from the session start (the screenshot's moment).")
@click.option("--view", type=click.Choice(SCENE_VIEWS), default="auto", show_default=True,
              help="The scene view: 3D (OpenGL), 2D top and side views, or 3D where OpenGL works.")
@click.option("--journal", "journal_policy", type=click.Choice(JOURNAL_POLICIES), default="ask", show_default=True,
              help="Unsaved labels found beside a session (a crash, a close without saving): ask, restore, discard.")
@click.option("--size", "size", default="1600x1000", show_default=True, help="Screenshot size WIDTHxHEIGHT, pixels.")
def label(session: Path, model_file: Path | None, predictions_file: Path | None, screenshot: Path | None,
          time_s: float | None, view: str, journal_policy: str, size: str) -> None:
    """Label SESSION (a session file, or a folder of them: PageUp/PageDown move between them).

    Split, merge and relabel segments by keyboard while the scene plays (? shows the keys);
    every edit is autosaved beside the session within about a second (SESSION.labels-journal.json)
    and Ctrl+S stores the labels in the session file. With --model or --predictions a session
    without labels starts from the model's segmentation and L walks its low-confidence
    segments; a session with labels keeps them, shows the model's beneath, and P takes those.
    """
    from hara.labeltool.session import session_paths

    if model_file is not None and predictions_file is not None:
        raise HaraInputError("Give --model or --predictions, not both.")
    paths = session_paths(session)
    if predictions_file is not None and session.is_dir():
        raise HaraInputError(f"{session}: --predictions is for one session file, not a folder (use --model).")
    if screenshot is not None:
        if screenshot.suffix.lower() != ".png":
            raise HaraInputError(f"{screenshot}: the screenshot must be a .png file.")
        if not screenshot.parent.is_dir():
            raise HaraInputError(f"{screenshot}: the folder {screenshot.parent} does not exist.")
    pixels = _size(size)
    prelabeler = None
    if model_file is not None:
        from hara.labeltool.prelabel import prelabel_with_model
        from hara.models import load_model

        model = load_model(model_file)
        prelabeler = lambda recording: prelabel_with_model(model, recording)  # noqa: E731
    elif predictions_file is not None:
        from hara.labeltool.prelabel import prelabels_from_predictions
        from hara.predictions import read_predictions

        predictions = read_predictions(predictions_file)
        prelabeler = lambda recording: prelabels_from_predictions(  # noqa: E731
            predictions, recording, source=str(predictions_file))
    from hara.labeltool.app import run_label_tool

    click.echo(run_label_tool(paths, prelabeler=prelabeler, journal_policy=journal_policy, view=view,
                              start_s=time_s, screenshot=screenshot, size=pixels))
