"""What the live tests share: a small simulated session (in a file) and a quick model trained on simulated data."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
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


def hara(*args: object) -> subprocess.Popen[bytes]:
    """``hara ARGS...`` in a process of its own (stdout and stderr piped)."""
    return subprocess.Popen([sys.executable, "-m", "hara", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def finish(process: subprocess.Popen[bytes], timeout: float = 30.0) -> tuple[int, str, str]:
    """Wait for the process (SIGTERM first when ``timeout`` <= 0; killed after the wait): exit status, stdout, stderr."""
    if process.poll() is None and timeout <= 0:
        process.send_signal(signal.SIGTERM)
    try:
        out, err = process.communicate(timeout=max(timeout, 10.0))
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return int(process.returncode), out.decode(), err.decode()


def resident_mb(pid: int) -> float:
    """A process's resident memory now, MB (VmRSS; NaN where /proc has none)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def wait_until(condition, timeout_s: float, every_s: float = 0.05) -> bool:  # noqa: ANN001
    """Poll ``condition`` until it holds or ``timeout_s`` passed; whether it held."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(every_s)
    return bool(condition())


__all__ = ["THESIS_SCENE", "finish", "free_port", "hara", "live_session", "quick_model", "resident_mb", "wait_until"]
