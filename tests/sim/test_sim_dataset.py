"""simulated_dataset: a folder of simulated sessions, simulated once and reused."""

from __future__ import annotations

from hara.recording_file import read_recording
from hara.sim import simulated_dataset


def test_a_simulated_folder_is_reused_until_its_parameters_change(tmp_path):
    folder = simulated_dataset(tmp_path / "data", minutes=1.0, sessions=2, seed=5)
    files = sorted(folder.glob("session_*.h5"))
    assert [f.name for f in files] == ["session_000.h5", "session_001.h5"]
    assert read_recording(files[0]).labels is not None
    stamps = [f.stat().st_mtime_ns for f in files]
    assert simulated_dataset(folder, minutes=1.0, sessions=2, seed=5) == folder
    assert [f.stat().st_mtime_ns for f in files] == stamps  # reused, not written again
    assert "seed=5" in (folder / ".hara-simulated").read_text()
    simulated_dataset(folder, minutes=1.0, sessions=1, seed=6)
    assert [f.name for f in sorted(folder.glob("session_*.h5"))] == ["session_000.h5"]  # the stale one is gone
    assert "seed=6" in (folder / ".hara-simulated").read_text()
