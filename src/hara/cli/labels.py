"""`hara labels`: label segments as CSV."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app
from hara.errors import HaraInputError


@app.group()
def labels() -> None:
    """Export and import a session's labels as CSV segments (start_s,end_s,label)."""


@labels.command("export")
@click.argument("session", type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path), help="The CSV file to write.")
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
def labels_export(session: Path, out: Path, force: bool) -> None:
    """Write SESSION's label segments to a CSV file."""
    from hara.labels import write_labels_csv
    from hara.recording_file import read_recording

    recording = read_recording(session)
    if recording.labels is None:
        raise HaraInputError(f"{session}: the recording has no labels.")
    write_labels_csv(out, recording.labels, force=force)
    click.echo(f"wrote {len(recording.labels)} segments to {out}")


@labels.command("import")
@click.argument("session", type=click.Path(path_type=Path))
@click.argument("csv_file", type=click.Path(path_type=Path))
@click.option("--labels", "label_names", default=None,
              help="Comma-separated label vocabulary in id order (default: the thesis's eight labels).")
@click.option("--background", default=None, help="The background label (default: the first label).")
@click.option("--force", is_flag=True, help="Replace labels the session already has.")
def labels_import(
    session: Path, csv_file: Path, label_names: str | None, background: str | None, force: bool
) -> None:
    """Store the segments of CSV_FILE as SESSION's labels; gaps become the background label."""
    from hara.labels import LabelVocabulary, read_labels_csv
    from hara.recording_file import read_recording, write_labels

    vocabulary = LabelVocabulary()
    if label_names:
        names = tuple(n.strip() for n in label_names.split(",") if n.strip())
        vocabulary = LabelVocabulary(names, background or names[0])
    recording = read_recording(session)
    if recording.labels is not None and not force:
        raise HaraInputError(f"{session}: already has labels; pass --force to replace them.")
    segments = read_labels_csv(csv_file, vocabulary=vocabulary, duration_s=recording.duration_s)
    write_labels(session, segments)
    click.echo(f"stored {len(segments)} segments in {session}")
