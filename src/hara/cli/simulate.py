"""`hara simulate`: labeled sessions from the simulated lab."""

from __future__ import annotations

from pathlib import Path

import click
from tqdm import tqdm

from hara.cli.app import app
from hara.errors import HaraInputError


@app.command()
@click.option("--minutes", type=click.FloatRange(min=0.1), default=10.0, show_default=True,
              help="Minutes of activity in all, split evenly over the sessions.")
@click.option("--sessions", type=click.IntRange(min=1), default=1, show_default=True,
              help="Number of session files.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed; the same seed gives the same files.")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the session files (session_000.h5, ...); created when missing.")
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Scenario YAML changing the scene, actors, activity mix, noise or gaze lead.")
@click.option("--force", is_flag=True, help="Overwrite session files that already exist.")
def simulate(minutes: float, sessions: int, seed: int, out_dir: Path, scenario_file: Path | None, force: bool) -> None:
    """Write SESSIONS simulated, labeled sessions with MINUTES of activity in all.

    An actor walks between two tables and reaches, places, pours, drinks, opens, closes and
    scrubs, following random instructions as in the thesis's recordings; motion capture at
    120 Hz and gaze at about 200 Hz with realistic noise, dropouts and blinks. Each session
    is simulated and written in chunks of 10 s, so memory stays flat however long it is.
    """
    from hara.sim import Scenario, load_scenario, write_simulated_session

    scenario = load_scenario(scenario_file) if scenario_file is not None else Scenario()
    paths = [out_dir / f"session_{index:03d}.h5" for index in range(sessions)]
    existing = [p for p in paths if p.exists()]
    if existing and not force:
        raise HaraInputError(f"{existing[0]}: already exists; pass --force to overwrite it.")
    if out_dir.exists() and not out_dir.is_dir():
        raise HaraInputError(f"{out_dir}: is a file, not a folder.")
    out_dir.mkdir(parents=True, exist_ok=True)
    duration_s = minutes * 60.0 / sessions
    with tqdm(total=round(minutes * 60.0), unit="s", desc="simulating") as progress:
        for index, path in enumerate(paths):
            frames = write_simulated_session(
                path,
                duration_s=duration_s,
                seed=seed,
                scenario=scenario,
                session_index=index,
                force=force,
                on_chunk=lambda chunk: progress.update(round(chunk.end_s) - round(chunk.start_s)),
            )
            progress.write(f"wrote {path} ({frames / scenario.frame_rate_hz / 60:.1f} min, {frames} frames)")
