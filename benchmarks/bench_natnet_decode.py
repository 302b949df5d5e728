"""Speed of ``hara.capture.natnet.decode`` against the goal of issue 15, on one core.

    .venv/bin/python benchmarks/bench_natnet_decode.py [--calls 2000] [--runs 7]

Decodes an encoded NatNet 4.1 frame of 22 rigid bodies and one 21-bone skeleton (the goal: median
<= 50 microseconds), and for information the same frame with the marker sets and labeled markers a
Motive stream of those bodies carries, the 3.0 layout of the goal frame, and the model definitions
of that scene. Every decode is timed on its own; the table pools the calls of all runs.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import gc  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hara.capture.natnet import (  # noqa: E402
    FrameOfData,
    MarkerArrays,
    MarkerSetData,
    MarkerSetDescription,
    ModelDefinitions,
    RigidBodyArrays,
    RigidBodyDescription,
    SkeletonData,
    SkeletonDescription,
    decode,
    encode,
)

GOAL_US = 50.0
N_BODIES, N_BONES, MARKERS_PER_BODY = 22, 21, 4


def _bodies(rng: np.random.Generator, n: int, first_id: int) -> RigidBodyArrays:
    quaternions = rng.normal(size=(n, 4))
    return RigidBodyArrays(
        np.arange(first_id, first_id + n),
        rng.uniform(-2, 2, (n, 3)),
        quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True),
        rng.uniform(0, 1e-3, n),
        np.ones(n, dtype=bool),
    )


def goal_frame(rng: np.random.Generator, *, with_markers: bool = False) -> FrameOfData:
    """22 rigid bodies and a 21-bone skeleton; optionally a marker set per body and their labeled markers."""
    marker_sets: tuple[MarkerSetData, ...] = ()
    labeled = MarkerArrays()
    if with_markers:
        marker_sets = tuple(
            MarkerSetData(f"body_{i}", rng.uniform(-2, 2, (MARKERS_PER_BODY, 3))) for i in range(N_BODIES)
        )
        n = N_BODIES * MARKERS_PER_BODY
        ids = (np.repeat(np.arange(1, N_BODIES + 1), MARKERS_PER_BODY) << 16) | np.tile(np.arange(1, 5), N_BODIES)
        labeled = MarkerArrays(ids, rng.uniform(-2, 2, (n, 3)), np.full(n, 0.014), np.full(n, 0b1010), np.full(n, 1e-4))
    return FrameOfData(
        frame_number=123456,
        marker_sets=marker_sets,
        rigid_bodies=_bodies(rng, N_BODIES, 1),
        skeletons=(SkeletonData(1, _bodies(rng, N_BONES, (1 << 16) | 1)),),
        labeled_markers=labeled,
        timestamp_s=1029.25,
        mid_exposure_ticks=1_416_497_730_518,
        data_received_ticks=1_416_497_745_808,
        transmit_ticks=1_416_497_748_722,
    )


def scene_definitions(rng: np.random.Generator) -> ModelDefinitions:
    bodies = [
        RigidBodyDescription(
            f"body_{i}",
            i + 1,
            marker_positions=rng.uniform(-0.1, 0.1, (MARKERS_PER_BODY, 3)),
            marker_active_labels=np.zeros(MARKERS_PER_BODY),
            marker_names=tuple(f"m{j}" for j in range(MARKERS_PER_BODY)),
        )
        for i in range(N_BODIES)
    ]
    bones = tuple(RigidBodyDescription(f"bone_{i}", i + 1, parent_id=i) for i in range(N_BONES))
    sets = [MarkerSetDescription(f"body_{i}", tuple(f"m{j}" for j in range(MARKERS_PER_BODY))) for i in range(N_BODIES)]
    return ModelDefinitions((*sets, *bodies, SkeletonDescription("actor", 1, bones)))


def time_decode(packet: bytes, version: tuple[int, int], calls: int, runs: int) -> np.ndarray:
    """Microseconds of each decode, all runs pooled."""
    clock = time.perf_counter_ns
    times = np.empty((runs, calls))
    for _ in range(200):
        decode(packet, version)
    gc.disable()
    try:
        for run in range(runs):
            for call in range(calls):
                start = clock()
                decode(packet, version)
                times[run, call] = clock() - start
    finally:
        gc.enable()
    return times.ravel() / 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000, help="decodes per run")
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    cases = [
        ("4.1 frame: 22 rigid bodies + 21-bone skeleton (goal)", encode(goal_frame(rng), (4, 1)), (4, 1), GOAL_US),
        (
            "4.1 frame: the same + 22 marker sets, 88 labeled markers",
            encode(goal_frame(rng, with_markers=True), (4, 1)),
            (4, 1),
            None,
        ),
        ("3.0 frame: 22 rigid bodies + 21-bone skeleton", encode(goal_frame(rng), (3, 0)), (3, 0), None),
        ("4.1 model definitions of that scene", encode(scene_definitions(rng), (4, 1)), (4, 1), None),
    ]
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}; {args.runs} runs x {args.calls} decodes, one at a time"
    )
    print()
    header = f"{'case':<58} {'bytes':>6} {'median us':>10} {'p95 us':>8} {'min us':>8} {'goal':>8}"
    print(header)
    print("-" * len(header))
    failed = False
    for name, packet, version, goal in cases:
        us = time_decode(packet, version, args.calls, args.runs)
        median, p95 = np.percentile(us, [50, 95])
        verdict = ""
        if goal is not None:
            verdict = f"<= {goal:.0f} {'ok' if median <= goal else 'MISSED'}"
            failed |= median > goal
        print(f"{name:<58} {len(packet):>6} {median:>10.1f} {p95:>8.1f} {us.min():>8.1f} {verdict:>8}")
    if failed:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
