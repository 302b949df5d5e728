"""`hara features`: the SVM feature vectors of sessions, cached per session."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app
from hara.errors import HaraInputError

#: Below this share of valid values (of all samples and columns) `hara features` warns: most are missing.
MOSTLY_VALID = 0.5


@app.command("features")
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="The HDF5 feature file to write (e.g. features.h5).")
@click.option("--rate", "rate_hz", type=float, default=10.0, show_default=True,
              help="Samples per second of session time, from each session's first frame.")
@click.option("--cache-dir", type=click.Path(path_type=Path), default=None,
              help="Folder of the per-session cache (default: .hara-cache next to OUT).")
@click.option("--no-cache", is_flag=True, help="Compute every session afresh and cache nothing.")
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
def features(
    sessions: tuple[Path, ...], out: Path, rate_hz: float, cache_dir: Path | None, no_cache: bool, force: bool
) -> None:
    """Compute the SVM feature vectors of SESSIONS and write them to OUT.

    Per session OUT holds the sample times, the 684 vector with its validity mask
    (missing values are 0 and marked invalid), the label ids at the sample times, and
    the names of all columns (e.g. gaze1.props.movable, lhand3.ref2.dist.d500), with the
    columns that form the 432 vector without gaze. Read it with
    hara.features.store.read_feature_file. A session's features are cached and computed
    again only when its file or the feature version changes. Warns in one line when fewer
    than half of all values are valid (untracked hands or objects, no gaze).
    """
    from tqdm import tqdm

    from hara.features.store import session_features, write_feature_file

    if out.exists() and not force:
        raise HaraInputError(f"{out}: already exists; pass --force to overwrite it.")
    if not out.parent.is_dir():
        raise HaraInputError(f"{out}: the folder {out.parent} does not exist.")
    for session in sessions:
        if not session.exists():
            raise HaraInputError(f"{session}: no such file.")
        if session.resolve() == out.resolve():
            raise HaraInputError(f"{out}: is also a session to read; choose another --out.")
    cache = None if no_cache else (cache_dir if cache_dir is not None else out.parent / ".hara-cache")
    results, cached = [], 0
    for session in tqdm(sessions, desc="features", unit="session", disable=None):
        result, from_cache = session_features(session, rate_hz=rate_hz, cache_dir=cache)
        results.append(result)
        cached += from_cache
    values = sum(r.features.valid.size for r in results)
    valid = sum(int(r.features.valid.sum()) for r in results) / values if values else 0.0
    from hara.data.checks import STAND_IN_FIX, missing_tracking

    if valid == 0.0:
        raise HaraInputError(f"every feature value of {', '.join(str(s) for s in sessions)} is missing (the vector "
                             f"picks its objects by the hands and the gaze, and nothing tracks them); nothing was written. If the hands are rigid bodies, "
                             f"{STAND_IN_FIX}.")
    write_feature_file(out, results, rate_hz=rate_hz, force=force)
    samples = sum(r.times_s.size for r in results)
    click.echo(f"wrote features of {len(results)} sessions ({samples} samples at {rate_hz:g} Hz, "
               f"{cached} from the cache) to {out}")
    if valid < MOSTLY_VALID:
        import numpy as np

        from hara.cli.common import warn

        hint = missing_tracking(results[0].features.schema.columns, np.concatenate([r.features.valid for r in results]))
        warn(f"only {100 * valid:.1f} % of the feature values are valid (the rest are missing and become 0 for "
             f"the models); {hint}.")
