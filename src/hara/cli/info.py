"""`hara info`: summarize recordings."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app, write_json


@app.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per file instead of tables.")
def info(files: tuple[Path, ...], as_json: bool) -> None:
    """Summarize recording FILES: duration, frame rate, tracking and label statistics.

    The label table has the shape of thesis Table 3.2 (share of segments, share of time and
    mean duration per label). The tracking table gives per body the raw tracked share and
    the plausible one, which leaves out jumps faster than 10 m/s, frozen poses (3 or more
    identical frames) and id swaps, and counts them. With --json, a single file prints one
    object with the keys duration_s, frames, frame_rate_hz, gaps, objects and joints (each
    body: tracked_fraction, tracked_plausible_fraction, quality), gaze_valid_fraction and labels.
    """
    from hara.info import format_info, recording_info
    from hara.recording_file import read_recording

    reports = []
    for path in files:
        summary = recording_info(read_recording(path))
        if as_json:
            reports.append(summary.to_json())
        else:
            click.echo(format_info(summary, title=str(path)))
    if as_json:
        write_json(None, reports[0] if len(reports) == 1 else reports)
