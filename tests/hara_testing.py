"""Small recordings built through the public API, shared by the tests."""

from __future__ import annotations

import fcntl
import hashlib
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hara.labels import Segments
from hara.recording import GazeStream, Recording
from hara.scene import default_scene


def make_recording(frames: int = 240, *, seed: int = 0, rate_hz: float = 120.0) -> Recording:
    """A recording of the thesis scene with random poses, gaze at ~200 Hz and three segments."""
    rng = np.random.default_rng(seed)
    scene = default_scene()
    times = np.arange(frames) / rate_hz
    n_objects, n_joints = len(scene.objects), len(scene.skeleton.joints)
    objects = np.concatenate(
        [rng.uniform(-1, 1, (frames, n_objects, 3)), _unit_quaternions(rng, (frames, n_objects))], axis=2
    )
    joints = np.concatenate(
        [rng.uniform(-1, 1, (frames, n_joints, 3)), _unit_quaternions(rng, (frames, n_joints))], axis=2
    )
    duration = frames / rate_hz
    gaze_times = np.arange(0.0, duration, 1 / 200) + rng.uniform(0, 1e-3, int(np.ceil(duration * 200)))
    gaze = GazeStream(
        gaze_times,
        rng.uniform(-1, 1, (gaze_times.size, 3)),
        rng.uniform(-10, 10, (gaze_times.size, 3)),
        rng.uniform(0.5, 1.0, gaze_times.size),
    )
    labels = Segments.from_labels([0.0, duration / 3, 2 * duration / 3, duration], ["null", "reaching", "placing"])
    return Recording(
        scene=scene,
        times_s=times,
        object_poses=objects,
        joint_poses=joints,
        gaze=gaze,
        labels=labels,
        start_time_unix=1_700_000_000.0,
        source="test",
        metadata={"actor": "tester"},
    )


#: Two sessions of 90 s each: about 1,400 labeled samples at 10 Hz.
SIM_MINUTES, SIM_SESSIONS, SIM_SEED = 3.0, 2, 3


#: Simulated data shared by the test processes (pytest-xdist workers) and kept for later runs.
CACHE = Path(__file__).resolve().parents[1] / ".hara-cache" / "tests"


def source_digest() -> str:
    """A digest of hara's source: cached test data is made again whenever any of it changes."""
    digest = hashlib.sha256()
    for path in sorted((Path(__file__).resolve().parents[1] / "src" / "hara").rglob("*.py")):
        digest.update(path.as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


@contextmanager
def locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (created), so that one process makes what the others then read."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def simulated_sessions(cache: Path = CACHE) -> Path:
    """The folder of the small simulated sessions, simulated once for all test processes and runs.

    It lives under ``cache`` in a folder named by the source digest; the first process to ask
    simulates it while the others wait.
    """
    from hara.sim import simulated_dataset

    folder = cache / f"sim-{SIM_MINUTES:g}min-{SIM_SESSIONS}x-seed{SIM_SEED}-{source_digest()}"
    with locked(cache / ".lock"):
        for stale in cache.glob(f"sim-{SIM_MINUTES:g}min-{SIM_SESSIONS}x-seed{SIM_SEED}-*"):
            if stale != folder:
                shutil.rmtree(stale, ignore_errors=True)
        return simulated_dataset(folder, minutes=SIM_MINUTES, sessions=SIM_SESSIONS, seed=SIM_SEED)


def _unit_quaternions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def run_cli(capsys, *args: object) -> tuple[int, str, str]:  # noqa: ANN001  (pytest's capsys fixture)
    """Run ``hara ARGS...`` in process: the exit status and what it printed to stdout and stderr."""
    from hara.cli import main

    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err
