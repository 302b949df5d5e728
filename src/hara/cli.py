"""The `hara` command: a thin shell over the library's functions.

Exit status: 0 on success, 1 on an unexpected error, 2 on bad input (a usage error, or a
file or value hara cannot use). Bad input prints one line that names the file and the problem;
``--debug`` (anywhere on the command line) shows the traceback as well.
"""

from __future__ import annotations

import json
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

import click

from hara import __version__
from hara.errors import HaraInputError

EXIT_BAD_INPUT = 2


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="hara")
@click.option("--debug", is_flag=True, help="Show tracebacks of errors (may stand anywhere on the line).")
def app(debug: bool) -> None:
    """hara: human activity recognition and anticipation from motion capture and eye gaze.

    Start with `hara simulate` to make labeled sessions, then `hara info SESSION`.
    """


def _write_json(path: str | None, payload: object) -> None:
    text = json.dumps(payload, indent=2, sort_keys=False)
    if path in (None, "-"):
        click.echo(text)
    else:
        Path(str(path)).write_text(text + "\n", encoding="utf-8")


# --------------------------------------------------------------------------------------
# info


@app.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per file instead of tables.")
def info(files: tuple[Path, ...], as_json: bool) -> None:
    """Summarize recording FILES: duration, frame rate, tracking and label statistics.

    The label table has the shape of thesis Table 3.2 (share of segments, share of time and
    mean duration per label). With --json, a single file prints one object with the keys
    duration_s, frames, frame_rate_hz, objects, gaze_valid_fraction and labels.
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
        _write_json(None, reports[0] if len(reports) == 1 else reports)


# --------------------------------------------------------------------------------------
# labels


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


# --------------------------------------------------------------------------------------
# scene


@app.group()
def scene() -> None:
    """Check scene files and print the default (thesis) scene."""


@scene.command("check")
@click.argument("scene_file", type=click.Path(path_type=Path))
def scene_check(scene_file: Path) -> None:
    """Validate SCENE_FILE and list its objects."""
    from hara.scene import load_scene

    loaded = load_scene(scene_file)
    click.echo(f"{scene_file}: scene {loaded.name!r} with {len(loaded.objects)} objects")
    for obj in loaded.objects:
        size = " x ".join(f"{100 * s:g}" for s in obj.size)
        click.echo(f"  {obj.body_id:>4}  {obj.name:<14} {obj.shape:<8} {size:<18} cm  {', '.join(obj.properties)}")


@scene.command("default")
def scene_default() -> None:
    """Print the thesis scene as YAML (a starting point for your own scene file)."""
    from hara.scene import default_scene

    click.echo(default_scene().to_yaml(), nl=False)


# --------------------------------------------------------------------------------------
# entry point


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        app.main(args=args, prog_name="hara", standalone_mode=False)
    except HaraInputError as exc:
        if debug:
            traceback.print_exc()
        click.echo(f"hara: error: {exc}", err=True)
        return EXIT_BAD_INPUT
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("hara: aborted", err=True)
        return 130
    except KeyboardInterrupt:
        click.echo("hara: interrupted", err=True)
        return 130
    return 0
