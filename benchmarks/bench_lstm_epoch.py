"""Time of one LSTM training epoch over 60,000 sequences on 2 CPU threads (issue 7).

Run with ``.venv/bin/python benchmarks/bench_lstm_epoch.py``. Inputs have the shapes of the
thesis scene (9 objects, 13 joints, 11 steps) and random poses (the speed does not depend
on the values). Prints one row per model and configuration: seconds per training epoch
(batch 512: forward, backward and optimizer step; wall clock) and the CPU seconds the
process spent on it (on a busy machine the wall time grows, the CPU time much less; with
one thread the CPU time is what a quiet core would take). The target is 60 s or less per
training epoch on 2 cores. The times are those of one network: a configuration with
``members`` > 1 (the improved one: 3) trains that many networks, one after another, so its
whole training takes ``members`` times as many such epochs (the last column).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from hara.features.sequences import PAIR_JOINT_ROLES
from hara.models import model_class
from hara.models.lstm import build_encoder, network_architecture
from hara.models.torch_training import IMPROVED_CONFIG, THESIS_CONFIG, LstmConfig, fit_network, seeded
from hara.scene import default_scene


def random_batch(samples: int, *, seed: int) -> dict[str, torch.Tensor]:
    """Pose tensors of the thesis scene with random values and ~2 % untracked items."""
    scene = default_scene()
    objects, joints, steps = len(scene.objects), len(scene.skeleton.joints), 11
    rng = np.random.default_rng(seed)
    return {
        "object_poses": torch.from_numpy(rng.normal(size=(samples, steps, objects, 7)).astype(np.float32)),
        "object_valid": torch.from_numpy(rng.random((samples, steps, objects)) > 0.02),
        "joint_poses": torch.from_numpy(rng.normal(size=(samples, steps, joints, 7)).astype(np.float32)),
        "joint_valid": torch.from_numpy(rng.random((samples, steps, joints)) > 0.02),
        "gaze": torch.from_numpy(rng.normal(size=(samples, steps, 6)).astype(np.float32)),
        "gaze_valid": torch.from_numpy(rng.random((samples, steps)) > 0.05),
    }


def network(model: str, config: LstmConfig, classes: int) -> torch.nn.Module:
    """The network a recognizer of ``model`` builds for the thesis scene with ``config``."""
    scene = default_scene()
    pair_joints = tuple(scene.skeleton.index(getattr(scene.skeleton, role)) for role in PAIR_JOINT_ROLES)
    architecture = network_architecture(config, objects=len(scene.objects), joints=len(scene.skeleton.joints),
                                        pair_joints=pair_joints, classes=classes, object_sizes=config.object_sizes)
    encoder = build_encoder(architecture, scene.property_matrix.astype(np.float32),
                            scene.sizes if config.object_sizes else None)
    return model_class(model)()._build_network(architecture, encoder)  # type: ignore[attr-defined]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=60_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=2, help="epochs timed per model; the fastest is reported")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--models", nargs="+", default=["lstm", "lstm_structural"], choices=["lstm", "lstm_structural"])
    args = parser.parse_args()
    classes = 8
    train = random_batch(args.samples, seed=0)
    val = random_batch(512, seed=1)  # a token validation pass: the epoch is what is timed
    labels = torch.from_numpy(np.random.default_rng(2).integers(0, classes, args.samples))
    val_labels = torch.from_numpy(np.random.default_rng(3).integers(0, classes, 512))
    device = torch.device(args.device)
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{args.threads} threads, device {device}, {args.samples} sequences, batch 512")
    print(f"{'model':18s} {'config':9s} {'epoch_s':>8s} {'cpu_s':>8s} {'members':>8s} {'x members':>10s}")
    for model in args.models:
        for base in (THESIS_CONFIG, IMPROVED_CONFIG):
            config = LstmConfig(**{**base.to_dict(), "max_epochs": args.epochs, "patience": args.epochs,
                                   "threads": args.threads})
            with seeded(0, threads=args.threads):
                net = network(model, config, classes)
                cpu_start = time.process_time()
                history = fit_network(net, train, labels, val, val_labels, config=config, classes=classes,
                                      device=device, progress=False)
                cpu = (time.process_time() - cpu_start) / history.epochs
            print(f"{model:18s} {config.name:9s} {min(history.epoch_s):8.1f} {cpu:8.1f} {config.members:8d} "
                  f"{config.members * min(history.epoch_s):10.1f}", flush=True)


if __name__ == "__main__":
    main()
