"""Options and helpers that several commands share (data and split options, JSON output, progress bars)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

SPLITS = ("time", "session", "actor")


def data_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The options that choose sessions and split them (--data, --train, --test, --split, ... --no-cache)."""
    options = [
        click.option("--data", "data", multiple=True, type=click.Path(path_type=Path),
                     help="A folder of session files (*.h5), session files, or a glob; may be repeated."),
        click.option("--train", "train", multiple=True,
                     help="Sessions that train (a file, folder or glob); may be repeated. The test sessions are "
                          "--test, or else the rest of --data."),
        click.option("--test", "test", multiple=True,
                     help="Sessions that test (a file, folder or glob); may be repeated. The training sessions are "
                          "--train, or else the rest of --data."),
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
        click.option("--trim-background/--no-trim-background", "trim_background", default=None,
                     help="Drop each session's leading and trailing background before sampling [default: trim, "
                          "the thesis's protocol, or as the model was trained]."),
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
               rate_hz: float, cache_dir: Path | None, no_cache: bool, default: dict[str, Any] | None = None,
               train: Sequence[str] = (), test: Sequence[str] = (), trim_background: bool | None = None) -> Any:
    """The training and test samples the data options ask for; options not given come from
    ``default`` (a model's training split) or the thesis's protocol.

    Prints the split line (stdout) and the split's warnings (stderr, one line each); the
    split's ``how`` holds both (see :func:`hara.data.checks.describe_split`).
    """
    from hara.data.checks import describe_split, split_line
    from hara.data.datasets import DEFAULT_TRAIN_FRACTION, FILES_SPLIT, DatasetSplit, build_split
    from hara.errors import HaraInputError

    how = default or {}
    if (train or test) and (split is not None or validation):
        raise HaraInputError("--train / --test choose the training and test sessions themselves; "
                             "leave out --split and --validation.")
    chosen = split or str(how.get("split", "time"))
    if chosen == FILES_SPLIT and not (train or test or split):
        # The model's --train / --test files; with --data, its sessions other than the training ones test.
        train = tuple(how.get("train_paths", ()))
        test = () if data else tuple(how.get("test_paths", ()))
    elif chosen == FILES_SPLIT:
        chosen = "time"
    if not (data or train or test):
        raise HaraInputError("Name the sessions: --data FOLDER (or files, globs), or --train and --test.")
    if split is None and not validation and chosen not in ("time", FILES_SPLIT):
        validation = tuple(how.get("validation_sessions", how.get("validation_actors", ())))
    fraction = train_fraction if train_fraction is not None else float(how.get("train_fraction", DEFAULT_TRAIN_FRACTION))
    trim = trim_background if trim_background is not None else bool(how.get("trim_background", True))
    anchor = list(data) or [_fixed_part(Path(p)) for p in (*train, *test)]
    with progress_bar("features", "session") as progress:
        result = build_split(list(data), split=chosen, train_fraction=fraction, validation=tuple(validation),
                             rate_hz=rate_hz, cache_dir=cache_folder(anchor, cache_dir, no_cache), progress=progress,
                             train=tuple(train), test=tuple(test), trim=trim)
    described = DatasetSplit(result.train, result.validation, describe_split(result))
    click.echo(split_line(described.how))
    for warning in described.how["warnings"]:
        warn(warning)
    return described


def _fixed_part(path: Path) -> Path:
    """A path, or for a glob pattern its leading folders without wildcards (where the cache goes)."""
    import glob

    if path.exists() or not glob.has_magic(str(path)):
        return path
    fixed = path.parts[: next(i for i, part in enumerate(path.parts) if glob.has_magic(part))]
    return Path(*fixed) if fixed else Path(".")


def warn(message: str) -> None:
    """One warning line on standard error."""
    click.echo(f"hara: warning: {message}", err=True)


def check_inputs(data: Any, *, kind: str, model: str, role: str = "training", elsewhere: Any = None,
                 every: int = 1) -> dict[str, Any]:
    """Refuse a model's inputs that are all missing, warn (one line each) when most are or the data
    has no gaze; returns what reports say about the inputs (kind, valid fraction, gaze, warnings).

    ``elsewhere`` is the other side of the split (see :func:`hara.data.checks.check_model_inputs`);
    ``every`` > 1 checks every so many samples only (for inputs not yet computed).
    """
    import numpy as np

    from hara.data.checks import gaze_missing, input_warnings, valid_fraction

    def probe(samples: Any) -> Any:
        return samples if samples is None or every == 1 else samples.subset(np.arange(0, len(samples), every))

    data, elsewhere = probe(data), probe(elsewhere)
    warnings = input_warnings(data, kind=kind, model=model, role=role, elsewhere=elsewhere)
    for warning in warnings:
        warn(warning)
    fraction = valid_fraction(data.inputs(kind)) if len(data) else 0.0
    return {"kind": kind, "role": role, "valid_fraction": round(fraction, 4), "gaze": not gaze_missing(data),
            "warnings": warnings}
