"""Shared fixtures: small recordings built through the public API, and small simulated sessions."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hara.recording import Recording
from hara_testing import make_recording, simulated_sessions


@pytest.fixture
def recording() -> Recording:
    return make_recording()


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of two simulated sessions (see :func:`hara_testing.simulated_sessions`), simulated once
    for all test processes and runs; each process gets its own copy, so tests may write beside it."""
    folder = tmp_path_factory.getbasetemp() / "sim"
    if not folder.exists():
        shutil.copytree(simulated_sessions(), folder)
    return folder


@pytest.fixture(scope="session")
def sim_split(sim_dir: Path):  # noqa: ANN201
    from hara.data.datasets import build_split

    return build_split(sim_dir, cache_dir=sim_dir / ".hara-cache")
