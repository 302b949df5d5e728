"""`hara view` (the session in Rerun) and `hara snapshot` (one picture, matplotlib)."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app


@app.command()
@click.argument("session", type=click.Path(path_type=Path))
@click.option("--predictions", "predictions_file", type=click.Path(path_type=Path), default=None,
              help="A predictions file (HDF5) whose labels, scores and trajectories to show.")
@click.option("--save", "save", type=click.Path(path_type=Path), default=None,
              help="Write a Rerun recording (.rrd) here instead of opening the viewer.")
@click.option("--heatmaps", is_flag=True, help="Show hand-proximity heatmaps on object surfaces (10 Hz).")
@click.option("--rate", "max_rate_hz", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Show at most this many frames per second (smaller files; default: every frame).")
@click.option("--force", is_flag=True, help="Overwrite the .rrd file if it exists.")
def view(
    session: Path,
    predictions_file: Path | None,
    save: Path | None,
    heatmaps: bool,
    max_rate_hz: float | None,
    force: bool,
) -> None:
    """Show SESSION in the Rerun viewer: objects, skeleton, gaze, labels, predictions.

    Opens the viewer where a display exists ($DISPLAY or $WAYLAND_DISPLAY) and --save is not
    given. Otherwise it writes SESSION with the suffix .rrd (or the --save file), which
    `rerun FILE.rrd` opens later on any machine. An existing file is kept unless --force.
    """
    from hara.predictions import read_predictions
    from hara.recording_file import read_recording
    from hara.viz.rerun_session import choose_view_target, save_session_rrd, spawn_session_viewer

    target = choose_view_target(session, save, force=force)
    recording = read_recording(session)
    predictions = read_predictions(predictions_file) if predictions_file is not None else None
    if predictions is not None:
        predictions.check_session(recording, source=str(predictions_file))
    if target.save_path is None:
        spawn_session_viewer(recording, predictions=predictions, heatmaps=heatmaps, max_rate_hz=max_rate_hz,
                             recording_name=session.name)
        click.echo(f"opened the Rerun viewer on {session}")
        return
    save_session_rrd(target.save_path, recording, predictions=predictions, heatmaps=heatmaps,
                     max_rate_hz=max_rate_hz, force=force, recording_name=session.name)
    click.echo(f"saved {target.save_path} ({target.reason}); open it with: rerun {target.save_path}")


@app.command()
@click.argument("session", type=click.Path(path_type=Path))
@click.option("--time", "time_s", type=float, required=True, help="The moment to draw, seconds from the start.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="The PNG file to write.")
@click.option("--predictions", "predictions_file", type=click.Path(path_type=Path), default=None,
              help="A predictions file: adds the predicted label and the anticipated trajectories.")
@click.option("--window", "window_s", type=float, default=None,
              help="Add a strip of true against predicted labels over TIME +/- this many seconds.")
@click.option("--size", "size", default="1200x900", show_default=True, help="Image size WIDTHxHEIGHT, pixels.")
@click.option("--trail", "trail_s", type=float, default=1.0, show_default=True,
              help="Draw the paths of the hands and moving objects over this many past seconds (0: none).")
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
def snapshot(
    session: Path,
    time_s: float,
    out: Path,
    predictions_file: Path | None,
    window_s: float | None,
    size: str,
    trail_s: float,
    force: bool,
) -> None:
    """Draw SESSION at --time as a PNG: the 3D scene, the current label and the gaze ray.

    Works without a display. With --predictions it adds the anticipated trajectories in
    their label colours; with --window a strip of true against predicted labels.
    """
    from hara.predictions import read_predictions
    from hara.recording_file import read_recording
    from hara.viz.snapshot import check_snapshot_path, parse_size_px, save_snapshot

    size_px = parse_size_px(size)
    check_snapshot_path(out, force=force)
    recording = read_recording(session)
    predictions = read_predictions(predictions_file) if predictions_file is not None else None
    if predictions is not None:
        predictions.check_session(recording, source=str(predictions_file))
    save_snapshot(out, recording, time_s, force=force, predictions=predictions, window_s=window_s,
                  size_px=size_px, trail_s=trail_s, title=session.name, source=str(session))
    click.echo(f"wrote {out}")
