"""Small simulated sessions, made once per test run and shared by tests/models and tests/evaluation."""

from __future__ import annotations

from pathlib import Path

import pytest

#: Two sessions of 90 s each: about 1,400 labeled samples at 10 Hz.
SIM_MINUTES, SIM_SESSIONS, SIM_SEED = 3.0, 2, 3


def simulated_sessions(base: Path) -> Path:
    """The session folder, simulated on first use (both conftests share it through the base temp dir)."""
    folder = base / f"hara-sim-{SIM_MINUTES:g}min-{SIM_SESSIONS}x-seed{SIM_SEED}"
    done = folder / ".complete"
    if not done.exists():
        from hara.recording_file import write_recording
        from hara.sim import simulate

        folder.mkdir(parents=True, exist_ok=True)
        for index, recording in enumerate(simulate(minutes=SIM_MINUTES, sessions=SIM_SESSIONS, seed=SIM_SEED)):
            write_recording(folder / f"session_{index:03d}.h5", recording, force=True)
        done.touch()
    return folder


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_sessions(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="session")
def sim_split(sim_dir: Path):  # noqa: ANN201
    from hara.evaluation.datasets import build_split

    return build_split(sim_dir, cache_dir=sim_dir / ".hara-cache")
