"""Fixtures the end-to-end live tests share: one simulated session file and one quick model, made once."""

from __future__ import annotations

from pathlib import Path

import pytest
from live_testing import live_session, quick_model

from hara.recording import Recording


@pytest.fixture(scope="session")
def live_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_files")


@pytest.fixture(scope="session")
def session(live_files: Path) -> tuple[Recording, Path]:
    """A 30 s simulated session (seed 1), read back from its file, and the file."""
    return live_session(live_files, duration_s=30.0, seed=1)


@pytest.fixture(scope="session")
def model_file(live_files: Path) -> Path:
    """A quick hgb model's file (:func:`live_testing.quick_model`)."""
    return quick_model(live_files)[1]
