"""The `hara` click group that every command module adds its commands to."""

from __future__ import annotations

import json
from pathlib import Path

import click

from hara import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="hara")
@click.option("--debug", is_flag=True, help="Show tracebacks of errors (may stand anywhere on the line).")
def app(debug: bool) -> None:
    """hara: human activity recognition and anticipation from motion capture and eye gaze.

    Start with `hara simulate` to make labeled sessions, then `hara info SESSION`.
    """


def write_json(path: str | Path | None, payload: object) -> None:
    """Print ``payload`` as JSON, or write it to ``path``."""
    text = json.dumps(payload, indent=2, sort_keys=False)
    if path is None or str(path) == "-":  # click gives Path("-") for --json -
        click.echo(text)
    else:
        Path(str(path)).write_text(text + "\n", encoding="utf-8")
