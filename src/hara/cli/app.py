"""The `hara` click group that every command module adds its commands to."""

from __future__ import annotations

import json
from pathlib import Path

import click

from hara import __version__
from hara.atomic_files import write_text_atomically
from hara.errors import HaraInputError


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="hara")
@click.option("--debug", is_flag=True, help="Show tracebacks of errors (may stand anywhere on the line).")
def app(debug: bool) -> None:
    """hara: human activity recognition and anticipation from motion capture and eye gaze.

    Start with `hara simulate` to make labeled sessions, then `hara info SESSION`.
    """


def check_output_file(path: str | Path | None, *, force: bool, option: str = "--json") -> None:
    """Refuse an output file that exists (without ``force``), is a folder, or lies in no folder.

    Called before a command's work, so that a long run never ends in a refusal.

    Raises
    ------
    HaraInputError
    """
    if path is None or str(path) == "-":
        return
    target = Path(str(path))
    if target.is_dir():
        raise HaraInputError(f"{target}: is a folder; {option} needs a file name.")
    if target.exists() and not force:
        raise HaraInputError(f"{target}: already exists; pass --force to overwrite it.")
    if not target.parent.is_dir():
        raise HaraInputError(f"{target}: the folder {target.parent} does not exist.")


def check_report_folder(folder: Path | None, main_file: str, *, force: bool, option: str = "--report") -> None:
    """Refuse a report folder that is a file, lies in no folder, or holds ``main_file`` already (without ``force``).

    Raises
    ------
    HaraInputError
    """
    if folder is None:
        return
    if folder.exists() and not folder.is_dir():
        raise HaraInputError(f"{folder}: is a file; {option} needs a folder.")
    if (folder / main_file).exists() and not force:
        raise HaraInputError(f"{folder}: already holds {main_file}; pass --force to overwrite the report.")
    if not folder.exists() and not folder.parent.is_dir():
        raise HaraInputError(f"{folder}: the folder {folder.parent} does not exist.")


def write_json(path: str | Path | None, payload: object, *, force: bool = False) -> None:
    """Print ``payload`` as JSON, or write it to ``path`` atomically (a temporary file, then a rename).

    Raises
    ------
    HaraInputError
        As :func:`check_output_file`.
    """
    text = json.dumps(payload, indent=2, sort_keys=False)
    if path is None or str(path) == "-":  # click gives Path("-") for --json -
        click.echo(text)
        return
    check_output_file(path, force=force)
    write_text_atomically(Path(str(path)), text + "\n")
