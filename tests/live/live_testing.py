"""What the live tests share: a small simulated session (in a file) and a quick model trained on simulated data."""

from __future__ import annotations

import socket
from pathlib import Path

from hara.models.base import Recognizer
from hara.recording import Recording

#: The thesis scene file, which the stand-in's simulated sessions use.
THESIS_SCENE = Path(__file__).resolve().parents[2] / "src" / "hara" / "data" / "thesis_scene.yaml"


def live_session(folder: Path, *, duration_s: float = 30.0, seed: int = 1) -> tuple[Recording, Path]:
    """A simulated session, written to ``folder/session.h5`` and read back (as a replay reads it)."""
    from hara.recording_file import read_recording, write_recording
    from hara.sim import simulate_session

    path = folder / "session.h5"
    write_recording(path, simulate_session(duration_s=duration_s, seed=seed))
    return read_recording(path), path


def quick_model(folder: Path) -> tuple[Recognizer, Path]:
    """A small hgb model trained on two simulated minutes, saved to ``folder/hgb.hara-model``."""
    from hara.data import build_split
    from hara.models import create
    from hara.sim import simulated_dataset

    data = simulated_dataset(folder / "data", minutes=1.0, sessions=2, seed=3)
    model = create("hgb", max_iter=8, max_leaf_nodes=8).fit(build_split(data).train)
    path = folder / "hgb.hara-model"
    model.save(path)
    return model, path


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


__all__ = ["THESIS_SCENE", "free_port", "live_session", "quick_model"]
