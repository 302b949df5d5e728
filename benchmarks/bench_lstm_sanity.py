"""The thesis's sanity check of the simple LSTM (thesis 6.3.2, issue 7).

75,000 synthetic 2D trajectories (:mod:`hara.sim.sanity`), the first half of each
fed to the simple LSTM (3 x LSTM(32), dense softmax(8)) with the thesis configuration
(RMSprop 1e-3, batch 512, early stopping after 10 epochs without validation-loss
improvement) or, with ``--config improved``, the training of the improved configuration
(AdamW 3e-3 with weight decay, the learning rate halved on a plateau, gradient clipping,
stopping on the validation macro F1; its input and ensemble options do not apply to plain
sequences); 80 % train, 20 % validate, as the activity data. Prints macro F1 and accuracy
on the validation part, next to the least-squares fit of the known trajectory shape on the
same data (about the best any model can do at this noise), and writes the learning curves.
The target is macro F1 >= 0.95 (the thesis: 0.96).

Run with ``.venv/bin/python benchmarks/bench_lstm_sanity.py [--seed 0] [--config thesis|improved]
[--curves FILE]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from hara.models.lstm import StackedLstmClassifier
from hara.models.torch_training import (
    CONFIG_NAMES,
    LstmConfig,
    choose_device,
    fit_network,
    lstm_config,
    macro_f1_score,
    plot_learning_curves,
    predict_logits,
    seeded,
)
from hara.sim.sanity import (
    SANITY_TRAIN_FRACTION,
    SANITY_TRAJECTORIES,
    least_squares_classes,
    sanity_trajectories,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--count", type=int, default=SANITY_TRAJECTORIES)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--config", choices=CONFIG_NAMES, default="thesis")
    parser.add_argument("--device", default="")
    parser.add_argument("--curves", default="lstm_sanity_curves.png")
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    sequences, labels = sanity_trajectories(args.count, seed=args.seed)
    split = int(round(SANITY_TRAIN_FRACTION * args.count))
    train = {"sequences": torch.from_numpy(sequences[:split])}
    val = {"sequences": torch.from_numpy(sequences[split:])}
    # Only the training part of a configuration applies; class weights change nothing here
    # (the classes are balanced) and one network is trained.
    config = LstmConfig(**{**lstm_config(args.config).to_dict(), "threads": args.threads, "members": 1})
    device = choose_device(args.device or None)
    started = time.perf_counter()
    with seeded(args.seed, threads=args.threads):
        network = StackedLstmClassifier(2, 8)
        history = fit_network(network, train, torch.from_numpy(labels[:split]), val, torch.from_numpy(labels[split:]),
                              config=config, classes=8, device=device, description="sanity")
    fit_s = time.perf_counter() - started
    predicted = predict_logits(network, val).argmax(dim=1)
    f1 = macro_f1_score(torch.from_numpy(labels[split:]), predicted, 8)
    accuracy = float(np.mean(predicted.numpy() == labels[split:]))
    fitted = torch.from_numpy(least_squares_classes(sequences[split:]))
    reference = {"macro_f1": macro_f1_score(torch.from_numpy(labels[split:]), fitted, 8),
                 "accuracy": float(np.mean(fitted.numpy() == labels[split:]))}
    if args.curves:
        plot_learning_curves(history, args.curves, title="simple LSTM on the synthetic trajectories")
    result = {"macro_f1": f1, "accuracy": accuracy, "epochs": history.epochs, "best_epoch": history.best_epoch + 1,
              "fit_s": fit_s, "mean_epoch_s": float(np.mean(history.epoch_s)), "device": str(device),
              "threads": args.threads, "machine": platform.machine(), "seed": args.seed, "config": args.config,
              "least_squares": reference}
    print(f"sanity ({args.config}): macro F1 {f1:.3f}, accuracy {accuracy:.3f} (target >= 0.95, thesis 0.96; "
          f"least-squares fit of the true shape {reference['macro_f1']:.3f} / {reference['accuracy']:.3f}); "
          f"{history.epochs} epochs (best {history.best_epoch + 1}), {fit_s:.0f} s on {device}, "
          f"{args.threads} threads")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(result, handle, indent=1)


if __name__ == "__main__":
    main()
