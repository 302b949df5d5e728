"""Small recordings built through the public API, shared by the tests."""

from __future__ import annotations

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


def simulated_sessions(base: Path) -> Path:
    """The folder of the small simulated sessions under ``base``, simulated on first use."""
    from hara.sim import simulated_dataset

    folder = base / f"hara-sim-{SIM_MINUTES:g}min-{SIM_SESSIONS}x-seed{SIM_SEED}"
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
