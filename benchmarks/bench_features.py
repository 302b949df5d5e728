"""Speed of the feature module against the goals of issue 5, on one core.

    .venv/bin/python benchmarks/bench_features.py [--minutes 125] [--repeats 3]

Prints one table: the 684 vector at 10 Hz for a whole session of 120 Hz data (temporal
changes included), the 684 vector of the newest frame of a live window, one face heatmap,
and for information the 432 vector and the LSTM inputs. Each time is the median of several
runs. The session comes from the simulator when it is importable (``hara.sim``), otherwise
it is synthesized: smooth random object, joint and gaze motion in the thesis scene.
"""

from __future__ import annotations

import os

# Single-threaded BLAS/OpenMP, set before numpy is imported.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from hara.data.inputs import SVM684, WINDOW_MARGIN_S, input_window  # noqa: E402
from hara.features import (  # noqa: E402
    object_heatmap,
    sequence_inputs,
    svm_features,
    uniform_sample_times,
)
from hara.recording import GazeStream, Recording  # noqa: E402
from hara.scene import default_scene  # noqa: E402

RATE_HZ = 120.0


def _smooth(rng: np.random.Generator, times: np.ndarray, shape: tuple[int, ...], scale: float) -> np.ndarray:
    """Sums of a few slow sinusoids per component: smooth, bounded motion, shape (T, *shape)."""
    out = np.zeros((times.size, *shape))
    for _ in range(3):
        freq = rng.uniform(0.02, 0.5, shape)
        phase = rng.uniform(0, 2 * np.pi, shape)
        out += scale / 3 * np.sin(2 * np.pi * freq * times.reshape(-1, *([1] * len(shape))) + phase)
    return out


def _quaternions(rotvec: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    axis = rotvec / np.where(angle > 0, angle, 1.0)
    return np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=-1)


def synthetic_recording(minutes: float, seed: int = 0) -> Recording:
    """A session of the thesis scene with smooth random motion, 120 Hz frames, ~200 Hz gaze."""
    rng = np.random.default_rng(seed)
    scene = default_scene()
    times = np.arange(int(minutes * 60 * RATE_HZ)) / RATE_HZ
    n_objects, n_joints = len(scene.objects), len(scene.skeleton.joints)
    base = rng.uniform([-0.8, -0.8, 0.7], [0.8, 0.8, 1.0], (n_objects, 3))
    positions = base + _smooth(rng, times, (n_objects, 3), 0.3)
    objects = np.concatenate([positions, _quaternions(_smooth(rng, times, (n_objects, 3), 0.8))], axis=-1)
    joint_base = rng.uniform([-0.3, -0.3, 1.0], [0.3, 0.3, 1.6], (n_joints, 3))
    joint_positions = joint_base + _smooth(rng, times, (n_joints, 3), 0.3)
    joints = np.concatenate([joint_positions, _quaternions(_smooth(rng, times, (n_joints, 3), 0.5))], axis=-1)
    gaze_times = np.cumsum(rng.uniform(0.004, 0.006, int(times[-1] * 200) + 10))
    gaze_times = gaze_times[gaze_times < times[-1] + 0.01]
    head = scene.skeleton.index(scene.skeleton.head)
    origins = np.stack([np.interp(gaze_times, times, joint_positions[:, head, c]) for c in range(3)], axis=-1)
    target = _smooth(rng, gaze_times, (3,), 0.8) + np.array([0.0, 0.0, 0.8])
    far_points = origins + 5.0 * (target - origins)
    confidence = np.where(rng.uniform(size=gaze_times.size) < 0.05, 0.0, 0.9)
    return Recording(
        scene=scene,
        times_s=times,
        object_poses=objects,
        joint_poses=joints,
        gaze=GazeStream(gaze_times, origins, far_points, confidence),
        source="benchmark",
    )


def session(minutes: float, *, synthetic: bool) -> tuple[Recording, str]:
    try:
        from hara.sim import simulate_session
    except ImportError:
        synthetic = True
    if synthetic:
        return synthetic_recording(minutes), "synthetic smooth random motion"
    return simulate_session(duration_s=minutes * 60, seed=0), "hara.sim.simulate_session"


def median_time(run: Callable[[], object], repeats: int, *, warm_up: int = 0) -> float:
    for _ in range(warm_up):
        run()
    timings = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        timings.append(time.perf_counter() - start)
    return statistics.median(timings)


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=125.0, help="session length (default 125)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of the whole-session rows (default 3)")
    parser.add_argument("--synthetic", action="store_true", help="synthesize the session even if hara.sim exists")
    args = parser.parse_args()

    print(f"machine: {_cpu_name()} ({platform.machine()}), {os.cpu_count()} CPUs; python {platform.python_version()}, "
          f"numpy {np.__version__}; single-threaded (BLAS/OpenMP threads = 1)")
    start = time.perf_counter()
    recording, origin = session(args.minutes, synthetic=args.synthetic)
    samples = uniform_sample_times(recording, 10.0)
    print(f"session: {origin}, {args.minutes:g} min, {len(recording)} frames at {recording.frame_rate_hz:.0f} Hz, "
          f"{len(recording.scene.objects)} objects, {len(recording.gaze)} gaze samples "
          f"(made in {time.perf_counter() - start:.1f} s); {samples.size} samples at 10 Hz")

    newest = float(recording.times_s[-1])
    window = input_window(recording, newest, SVM684.reach_s)
    scene = recording.scene
    table = scene.index("bigtable")
    hand = scene.skeleton.index(scene.skeleton.right_hand)
    table_pose = recording.object_poses[-1, table]
    hand_point = recording.joint_poses[-1, hand if hand is not None else 0, :3]
    sequence_samples = samples[: samples.size // 10]

    rows = [
        ("684 vector, whole session at 10 Hz", samples.size,
         median_time(lambda: svm_features(recording, samples), args.repeats),
         10.0 if args.minutes == 125 else None),  # the goal is for 125 minutes
        ("432 vector (no gaze), whole session", samples.size,
         median_time(lambda: svm_features(recording, samples, gaze=False), args.repeats), None),
        ("LSTM inputs (11 steps), a tenth of the session", sequence_samples.size,
         median_time(lambda: sequence_inputs(recording, sequence_samples), args.repeats), None),
        (f"684 vector, newest frame of a {SVM684.reach_s + WINDOW_MARGIN_S:g} s live window", 1,
         median_time(lambda: svm_features(window, [newest]), 2000, warm_up=100), 1e-3),
        (f"object heatmap, bigtable top face ({scene.objects[table].size[0] * 100:.0f} x "
         f"{scene.objects[table].size[1] * 100:.0f} cm, 5 cm cells)", 1,
         median_time(lambda: object_heatmap(table_pose, scene.sizes[table], hand_point, faces=("top",)), 2000,
                     warm_up=100), 1e-3),
    ]
    print()
    print(f"{'what':<58} {'samples':>8} {'median':>11} {'goal':>9}  met")
    for what, count, seconds, goal in rows:
        shown = f"{seconds * 1e3:.3f} ms" if seconds < 1 else f"{seconds:.2f} s"
        goal_text = "" if goal is None else (f"{goal * 1e3:g} ms" if goal < 1 else f"{goal:g} s")
        met = "" if goal is None else ("yes" if seconds <= goal else "NO")
        print(f"{what:<58} {count:>8} {shown:>11} {goal_text:>9}  {met}")


if __name__ == "__main__":
    main()
