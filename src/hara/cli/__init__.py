"""The `hara` command: a thin shell over the library's functions.

Exit status: 0 on success, 1 on an unexpected error, 2 on bad input (a usage error, or a
file or value hara cannot use). Bad input prints one line that names the file and the problem;
``--debug`` (anywhere on the command line) shows the traceback as well.
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Sequence

import click

from hara.cli import (  # noqa: F401  (each module adds its commands to app)
    anticipation,
    capture,
    features,
    info,
    io,
    label_tool,
    labels,
    live,
    meta,
    predict,
    recognition,
    reduce,
    scene,
    simulate,
    view,
)
from hara.cli.app import app
from hara.errors import HaraInputError

EXIT_BAD_INPUT = 2

__all__ = ["app", "main"]


# --------------------------------------------------------------------------------------
# entry point


def one_line(message: str) -> str:
    """A refusal as the one line the README promises, whatever a library put in its message."""
    return " ".join(line.strip() for line in message.splitlines() if line.strip())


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
        click.echo(f"hara: error: {one_line(str(exc))}", err=True)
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
