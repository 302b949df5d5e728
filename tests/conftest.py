"""Shared fixtures: small recordings built through the public API, and small simulated sessions."""

from __future__ import annotations

from pathlib import Path

import pytest

from hara.recording import Recording
from hara_testing import make_recording, simulated_sessions


@pytest.fixture
def recording() -> Recording:
    return make_recording()


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two simulated sessions (see :func:`hara_testing.simulated_sessions`), made once per test run."""
    return simulated_sessions(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="session")
def sim_split(sim_dir: Path):  # noqa: ANN201
    from hara.evaluation.datasets import build_split

    return build_split(sim_dir, cache_dir=sim_dir / ".hara-cache")
