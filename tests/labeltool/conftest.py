"""The labeling tool's tests run Qt on its offscreen platform (no display needed), with simulated sessions."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # before anything imports Qt


@pytest.fixture(scope="session")
def simulated_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two labeled simulated sessions of 40 s and 30 s, made once."""
    from hara.recording_file import write_recording
    from hara.sim import simulate_session

    folder = tmp_path_factory.mktemp("labeltool-sessions")
    write_recording(folder / "a_take.h5", simulate_session(duration_s=40.0, seed=1))
    write_recording(folder / "b_take.h5", simulate_session(duration_s=30.0, seed=2, session_index=1))
    return folder


@pytest.fixture
def sessions(simulated_folder: Path, tmp_path: Path) -> Path:
    """A fresh copy of the two sessions for a test that edits and saves."""
    return Path(shutil.copytree(simulated_folder, tmp_path / "sessions"))


@pytest.fixture(scope="session")
def quick_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small gradient-boosted model trained on two simulated 30 s sessions, saved to a file."""
    from hara.data import build_split
    from hara.models import create
    from hara.sim import simulated_dataset

    folder = simulated_dataset(tmp_path_factory.mktemp("labeltool-train"), minutes=1.0, sessions=2, seed=3)
    model = create("hgb", max_iter=8, max_leaf_nodes=8).fit(build_split(folder).train)
    path = folder / "hgb.hara-model"
    model.save(path)
    return path
