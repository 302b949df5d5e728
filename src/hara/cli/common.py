"""Options and helpers that several commands share (data and split options, JSON output, progress bars)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

SPLITS = ("time", "session", "actor")


def data_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The options that choose sessions and split them (--data, --split, ... --no-cache)."""
    options = [
        click.option("--data", "data", required=True, multiple=True, type=click.Path(path_type=Path),
                     help="A folder of session files (*.h5), or session files; may be repeated."),
        click.option("--split", type=click.Choice(SPLITS), default=None,
                     help="How to hold out validation samples: the end of every session (time, the thesis's), "
                          "whole sessions, or whole actors. Default: time, or the model's training split."),
        click.option("--train-fraction", type=float, default=None,
                     help="Fraction of each session (time split) or of the sessions (session split) that trains "
                          "[default: 0.8]."),
        click.option("--validation", "validation", multiple=True,
                     help="A session name (session split) or actor (actor split) to hold out; may be repeated."),
        click.option("--rate", "rate_hz", type=float, default=10.0, show_default=True,
                     help="Samples per second of session time."),
        click.option("--cache-dir", type=click.Path(path_type=Path), default=None,
                     help="Feature cache folder [default: .hara-cache in the data folder]."),
        click.option("--no-cache", is_flag=True, help="Compute features afresh and cache nothing."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def json_option(func: Callable[..., Any]) -> Callable[..., Any]:
    """--json FILE ('-': standard output)."""
    return click.option("--json", "json_out", type=click.Path(path_type=Path), default=None,
                        help="Also write the results as JSON to this file ('-': standard output).")(func)


@contextmanager
def progress_bar(desc: str, unit: str = "step") -> Iterator[Callable[[int, int], None]]:
    """A tqdm bar driven by ``progress(done, total)`` callbacks."""
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit=unit, disable=None, leave=False)

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.refresh()

    try:
        yield update
    finally:
        bar.close()


def cache_folder(data: Sequence[Path], cache_dir: Path | None, no_cache: bool) -> Path | None:
    """The feature cache of --cache-dir / --no-cache: by default .hara-cache beside the first data."""
    if no_cache:
        return None
    if cache_dir is not None:
        return cache_dir
    first = data[0]
    return (first if first.is_dir() else first.parent) / ".hara-cache"


def load_split(data: Sequence[Path], *, split: str | None, train_fraction: float | None, validation: Sequence[str],
               rate_hz: float, cache_dir: Path | None, no_cache: bool, default: dict[str, Any] | None = None) -> Any:
    """The training and validation samples the data options ask for; options not given come
    from ``default`` (a model's training split) or the thesis's protocol."""
    from hara.data.datasets import DEFAULT_TRAIN_FRACTION, build_split

    how = default or {}
    chosen = split or str(how.get("split", "time"))
    if split is None and not validation and chosen != "time":
        validation = tuple(how.get("validation_sessions", how.get("validation_actors", ())))
    fraction = train_fraction if train_fraction is not None else float(how.get("train_fraction", DEFAULT_TRAIN_FRACTION))
    with progress_bar("features", "session") as progress:
        return build_split(list(data), split=chosen, train_fraction=fraction, validation=tuple(validation),
                           rate_hz=rate_hz, cache_dir=cache_folder(data, cache_dir, no_cache), progress=progress)
