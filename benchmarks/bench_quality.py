"""Time of the tracking-quality analysis (hara.quality) on a long session (issue 18, item 8).

    .venv/bin/python benchmarks/bench_quality.py [--minutes 60] [--repeats 5]

Data: a made-up session of the thesis scene (9 objects, 13 joints) at 120 Hz: random walks
with 0.1 mm noise, a few teleports, frozen stretches, an id swap and untracked stretches.
Prints the median over --repeats runs of :func:`hara.quality.recording_quality`, and, as the
machine's yardstick, the median time of one plain copy of the object and joint poses (a
loaded machine slows both alike).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from hara.quality import recording_quality
from hara.recording import Recording
from hara.scene import default_scene


def session(minutes: float, seed: int = 0) -> Recording:
    rng = np.random.default_rng(seed)
    scene = default_scene()
    frames = int(minutes * 60 * 120)
    times = np.arange(frames) / 120.0

    def walk(bodies: int) -> np.ndarray:
        spread = np.column_stack([0.3 * np.arange(bodies), np.zeros(bodies), np.ones(bodies)])  # 30 cm apart
        positions = spread + np.cumsum(rng.normal(0, 1e-4, (frames, bodies, 3)), axis=0)
        positions += rng.normal(0, 1e-4, (frames, bodies, 3))
        quats = np.array([0.0, 0.0, 0.0, 1.0]) + rng.normal(0, 1e-4, (frames, bodies, 4))
        return np.concatenate([positions, quats], axis=-1)

    objects, joints = walk(len(scene.objects)), walk(len(scene.skeleton.joints))
    for start in rng.integers(0, frames - 200, 40):
        objects[start, rng.integers(0, objects.shape[1]), :3] += 2.0  # one-frame glitches
        objects[start + 50 : start + 80, 2] = objects[start + 50, 2]  # frozen
        joints[start + 100 : start + 150, rng.integers(0, joints.shape[1])] = np.nan  # untracked
    objects[1000:, [3, 4]] = objects[1000:, [4, 3]]  # an id swap
    return Recording(scene, times, objects, joints, source="benchmark")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    recording = session(args.minutes)
    analysis, copies = [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        recording.object_poses.copy()
        recording.joint_poses.copy()
        copies.append(time.perf_counter() - start)
        start = time.perf_counter()
        report = recording_quality(recording)
        analysis.append(time.perf_counter() - start)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {load:.1f}")
    print(f"session: {args.minutes:g} min at 120 Hz, {len(recording)} frames, {len(report.bodies)} bodies, "
          f"{(recording.object_poses.nbytes + recording.joint_poses.nbytes) / 1e6:.0f} MB of poses")
    print(f"recording_quality  median {statistics.median(analysis):.2f} s  (runs: "
          f"{', '.join(f'{t:.2f}' for t in analysis)})")
    print(f"one copy of the poses  median {statistics.median(copies):.2f} s  "
          f"(the analysis costs {statistics.median(analysis) / statistics.median(copies):.1f} copies)")
    found = sum(b.teleports for b in report.bodies), sum(b.frozen_stretches for b in report.bodies)
    print(f"found: {found[0]} jumps, {found[1]} frozen stretches, "
          f"{sum(b.id_swaps for b in report.bodies) // 2} id swaps")


if __name__ == "__main__":
    main()
