"""`hara meta`: show or set a session's free metadata (actor, take, ...), which `--split actor` reads."""

from __future__ import annotations

import re
from pathlib import Path

import click

from hara.cli.app import app, check_output_file, write_json
from hara.cli.common import json_option
from hara.errors import HaraInputError

_ASSIGNMENT = re.compile(r"^([A-Za-z_][\w.-]*)=(.*)$", re.S)


def parse_assignments(pairs: list[str]) -> dict[str, str]:
    """``KEY=VALUE`` pairs as a mapping; a key starts with a letter or ``_``, then letters, digits, ``_.-``.

    Raises
    ------
    HaraInputError
        For a pair without ``=`` or with a bad key.
    """
    values: dict[str, str] = {}
    for pair in pairs:
        match = _ASSIGNMENT.match(pair)
        if match is None:
            raise HaraInputError(f"--set takes KEY=VALUE (e.g. actor=S1 take=3). Got {pair!r} instead.")
        values[match.group(1)] = match.group(2)
    return values


@app.command()
@click.argument("items", nargs=-1, required=True, metavar="SESSION... [KEY=VALUE...]")
@click.option("--set", "assignments", multiple=True, metavar="KEY=VALUE",
              help="Set a metadata entry (e.g. --set actor=S1 take=3: the pairs after --set count too).")
@click.option("--unset", "removals", multiple=True, metavar="KEY", help="Remove a metadata entry; repeatable.")
@click.option("--force", is_flag=True, help="Overwrite --json's file if it exists.")
@json_option
def meta(items: tuple[str, ...], assignments: tuple[str, ...], removals: tuple[str, ...], force: bool,
         json_out: Path | None) -> None:
    """Show the free metadata of SESSION files, or set and remove entries (--set, --unset).

    The metadata is text: `actor` is what `--split actor` holds out, `take` and any other key
    are free. Each file is rewritten atomically (a copy renamed over it).
    """
    from hara.recording_file import read_recording_metadata, write_metadata

    check_output_file(json_out, force=force)
    sessions = [Path(item) for item in items if Path(item).exists() or not _ASSIGNMENT.match(item)]
    extra = [item for item in items if not Path(item).exists() and _ASSIGNMENT.match(item)]
    if extra and not assignments:
        raise HaraInputError(f"{extra[0]}: no such session file; to set metadata write --set {extra[0]}.")
    values = parse_assignments([*assignments, *extra])
    clash = sorted(set(values) & set(removals))
    if clash:
        raise HaraInputError(f"--set and --unset both name {clash[0]!r}; choose one.")
    if not sessions:
        raise HaraInputError("Name the session files whose metadata to show or change.")
    for path in sessions:
        if not path.is_file():
            raise HaraInputError(f"{path}: no such session file.")
    result: dict[str, dict[str, str]] = {}
    for path in sessions:
        metadata = read_recording_metadata(path)
        if values or removals:
            metadata = {key: value for key, value in {**metadata, **values}.items() if key not in removals}
            write_metadata(path, metadata)
        result[str(path)] = metadata
        shown = ", ".join(f"{key}={value}" for key, value in sorted(metadata.items())) or "(no metadata)"
        click.echo(f"{path}: {shown}")
    if json_out is not None:
        write_json(json_out, force=force, payload={"metadata": result})
