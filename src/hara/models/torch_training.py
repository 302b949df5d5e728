"""Training PyTorch classifiers: configurations, the loop, learning curves, weights as bytes.

Shared by the simple and the structural LSTM (:mod:`hara.models.lstm`,
:mod:`hara.models.lstm_structural`). A network here is any ``torch.nn.Module`` whose
``forward`` takes a batch, a dict of tensors whose first axis is the sample axis, and
returns logits of shape (B, L).

Two configurations (thesis 4.2 and 6.3.2, DESIGN.md 6):

``thesis``
    RMSprop (Keras defaults: rho 0.9, epsilon 1e-7), learning rate 1e-3, batch 512,
    cross-entropy, early stopping after 10 epochs without validation-loss improvement,
    raw inputs.
``improved``
    AdamW (learning rate 3e-3, weight decay 1e-4) halved when the validation macro F1 stalls
    for 3 epochs, gradient norm clipped at 1, balanced class weights in the loss, inputs
    normalized with training statistics, a validity flag beside every item, object sizes
    beside the object properties, quaternions on one hemisphere, dropout 0.2 before the
    softmax layer; in the structural model also object-gaze pairs, pairs described by their
    relation (offset, distance, relative rotation, position to the gaze ray) instead of both
    absolute poses, random horizontal shifts of the training sequences (0.3 m), each item
    type's outputs merged by their sum and their maximum (the thesis: the sum) and a hidden
    ReLU layer of 64 units before the softmax layer; the thesis's patience of 10 epochs,
    counted on the validation macro F1 (see below).

Any configuration can train an ensemble (``members`` > 1): networks with seeds ``seed``,
``seed + 1``, ..., each with its own held-out blocks, whose class probabilities are averaged.
The improved configuration trains one network. Measured 2026-12-14 with the structural
model before its sum-and-maximum merge and hidden layer, on the simulated datasets of seeds
1-3 (those of ``hara demo --seeds 3``): three members reached macro F1 0.773, 0.696, 0.697
where the first member alone reached 0.749, 0.693, 0.648, for three times the training time.

Why the improved configuration stops on macro F1 (2026-12-13): with balanced class weights
the validation loss is dominated by a few confident mistakes on the rare classes and starts
to rise after a handful of epochs while validation accuracy and macro F1 still climb for
tens of epochs (default simulated dataset, seed 1: ``lstm_improved`` stopping on the loss
kept epoch 4 of 14, validation accuracy 0.52, while epoch 14 reached 0.65). Stopping,
keeping the best weights and halving the learning rate on the validation macro F1 (the
metric the models are judged by, on samples held out of the training data) follows the
measure that matters; the thesis configuration keeps the thesis's loss criterion.

Why the improved structural model merges by sum and maximum and has a hidden layer
(2026-12-14): a sum dilutes the one item being handled among all the others of its type, and a
softmax straight on the sums can only weigh them linearly; with both changes the default
simulated datasets of seeds 1-5 reached macro F1 0.754, 0.762, 0.752, 0.727, 0.727 (mean
0.744 +- 0.016) instead of 0.749, 0.693, 0.648, 0.647, 0.757 (0.699 +- 0.053), the SVM on the
same data 0.773 +- 0.026 (``benchmarks/bench_lstm_simulated.py``).

Determinism: everything random (initialization, shuffling, dropout) draws from the global
torch generator seeded inside :func:`seeded`, which restores the caller's generator state and
deterministic-algorithm setting afterwards; on the CPU a fixed thread count makes the
arithmetic repeatable too.
"""

from __future__ import annotations

import copy
import io
import math
import os
import re
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from tqdm.auto import tqdm

from hara.data.metrics import frame_metrics
from hara.errors import HaraInputError

Batch = dict[str, torch.Tensor]

#: The configuration names.
CONFIG_NAMES: tuple[str, ...] = ("thesis", "improved")
#: What early stopping can follow.
STOP_METRICS: tuple[str, ...] = ("loss", "macro_f1")


@dataclass(frozen=True)
class LstmConfig:
    """How an LSTM recognizer prepares its inputs and is trained.

    Attributes
    ----------
    name : str
        ``"thesis"``, ``"improved"`` or a custom name.
    optimizer : {"rmsprop", "adamw"}
    learning_rate : float
    weight_decay : float
        Decoupled weight decay (AdamW only).
    batch_size : int
    max_epochs : int
    patience : int
        Stop after this many epochs without a better validation score (``stop_metric``);
        the weights of the best epoch are kept.
    stop_metric : {"loss", "macro_f1"}
        What early stopping, the kept weights and the learning-rate schedule follow: the
        lowest validation loss (the thesis) or the highest validation macro F1.
    lr_patience : int
        Halve the learning rate after this many epochs without improvement (0: never).
    gradient_clip_norm : float
        Clip the gradient's global norm to this (0: no clipping).
    class_weights : bool
        Weight the loss by inverse class frequency (sklearn's "balanced").
    normalize_inputs : bool
        Standardize poses and gaze with the training set's mean and deviation.
    validity_inputs : bool
        Add a 0/1 "observed" flag to every item (objects, joints, gaze).
    object_sizes : bool
        Add each object's size (3, metres) to its properties.
    canonical_quaternions : bool
        Flip quaternions to ``qw >= 0`` (the same rotation) so the sign is no noise.
    object_gaze_pairs : bool
        Structural model only: also pair every object with the gaze ray (a seventh shared
        LSTM of 16 units).
    relations : bool
        Structural model only: append to each pair how its items relate (offset, distance,
        relative rotation; for object and gaze: the object's place relative to the ray).
    pair_poses : bool
        Structural model only: pairs carry both items' poses (the thesis); False leaves
        only their constant parts, flags and relations, so pairs describe relations alone.
    shift_m : float
        Structural model only, in training: move each training sequence as a whole by a
        random horizontal offset, uniform in [-shift_m, shift_m] metres per axis (0: never).
    dropout : float
        Dropout before the dense layer (0: none).
    pooling : {"sum", "sum_max"}
        Structural model only: how the outputs of one item type are merged: summed (the
        thesis), or the sum and the element-wise maximum side by side.
    head_units : int
        Structural model only: a hidden dense layer (ReLU) of this size before the softmax
        (0: none, the thesis).
    validation_fraction : float
        Share of the training samples held out, in blocks of ``validation_block`` samples,
        to decide early stopping when no validation set is given.
    validation_block : int
    members : int
        Train this many networks, each with its own seed and its own held-out blocks, and
        average their class probabilities (1: one network, the thesis).
    threads : int
        CPU threads torch may use (0: leave torch's setting).
    """

    name: str = "thesis"
    optimizer: Literal["rmsprop", "adamw"] = "rmsprop"
    learning_rate: float = 1e-3
    weight_decay: float = 0.0
    batch_size: int = 512
    max_epochs: int = 200
    patience: int = 10
    stop_metric: Literal["loss", "macro_f1"] = "loss"
    lr_patience: int = 0
    gradient_clip_norm: float = 0.0
    class_weights: bool = False
    normalize_inputs: bool = False
    validity_inputs: bool = False
    object_sizes: bool = False
    canonical_quaternions: bool = False
    object_gaze_pairs: bool = False
    relations: bool = False
    pair_poses: bool = True
    shift_m: float = 0.0
    dropout: float = 0.0
    pooling: Literal["sum", "sum_max"] = "sum"
    head_units: int = 0
    validation_fraction: float = 0.2
    validation_block: int = 100
    members: int = 1
    threads: int = 2

    def __post_init__(self) -> None:
        problems = []
        if self.optimizer not in ("rmsprop", "adamw"):
            problems.append(f"optimizer must be 'rmsprop' or 'adamw', not {self.optimizer!r}")
        for name in ("batch_size", "max_epochs", "validation_block", "members"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                problems.append(f"{name} must be a whole number >= 1, not {value!r}")
        if self.stop_metric not in STOP_METRICS:
            problems.append(f"stop_metric must be 'loss' or 'macro_f1', not {self.stop_metric!r}")
        if self.pooling not in ("sum", "sum_max"):
            problems.append(f"pooling must be 'sum' or 'sum_max', not {self.pooling!r}")
        for name in ("patience", "lr_patience", "threads", "head_units"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                problems.append(f"{name} must be a whole number >= 0, not {value!r}")
        if not (isinstance(self.learning_rate, (int, float)) and self.learning_rate > 0):
            problems.append(f"learning_rate must be positive, not {self.learning_rate!r}")
        if not (isinstance(self.dropout, (int, float)) and 0 <= self.dropout < 1):
            problems.append(f"dropout must lie in [0, 1), not {self.dropout!r}")
        for name in ("weight_decay", "gradient_clip_norm", "shift_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= 0):
                problems.append(f"{name} must be >= 0, not {value!r}")
        if not (isinstance(self.validation_fraction, (int, float)) and 0 < self.validation_fraction < 1):
            problems.append(f"validation_fraction must lie between 0 and 1, not {self.validation_fraction!r}")
        if problems:
            raise HaraInputError(f"Invalid LSTM configuration {self.name!r}: {'; '.join(problems)}.")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LstmConfig:
        """The inverse of :meth:`to_dict`; unknown keys are refused.

        Raises
        ------
        HaraInputError
            For an unknown key or an invalid value.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise HaraInputError(f"Unknown LSTM configuration keys {unknown}; the keys are {sorted(known)}.")
        return cls(**dict(data))


THESIS_CONFIG = LstmConfig()
IMPROVED_CONFIG = LstmConfig(
    name="improved",
    optimizer="adamw",
    learning_rate=3e-3,
    weight_decay=1e-4,
    stop_metric="macro_f1",
    lr_patience=3,
    gradient_clip_norm=1.0,
    class_weights=True,
    normalize_inputs=True,
    validity_inputs=True,
    object_sizes=True,
    canonical_quaternions=True,
    object_gaze_pairs=True,
    relations=True,
    pair_poses=False,
    shift_m=0.3,
    dropout=0.2,
    pooling="sum_max",
    head_units=64,
)


def lstm_config(config: str | LstmConfig | Mapping[str, Any]) -> LstmConfig:
    """A configuration by name (``"thesis"``, ``"improved"``), as given, or from a dict.

    Raises
    ------
    HaraInputError
        For an unknown name or invalid values.
    """
    if isinstance(config, LstmConfig):
        return config
    if isinstance(config, str):
        presets = {"thesis": THESIS_CONFIG, "improved": IMPROVED_CONFIG}
        if config not in presets:
            raise HaraInputError(f"Unknown LSTM configuration {config!r}; the configurations are thesis, improved.")
        return presets[config]
    if isinstance(config, Mapping):
        return LstmConfig.from_dict(config)
    raise HaraInputError(f"An LSTM configuration must be a name or a mapping. Got {type(config).__name__} instead.")


@dataclass
class History:
    """Per-epoch learning curves (thesis Figure 6.4).

    Training loss and accuracy are running means over the epoch's batches (as Keras reports
    them); validation values are computed after each epoch with the weights of that epoch.

    Attributes
    ----------
    train_loss, train_accuracy, val_loss, val_accuracy, val_macro_f1 : list of float
        One value per epoch; accuracy is the fraction of correctly labeled samples; macro F1
        is the mean F1 over the classes present in the validation labels or predictions.
    learning_rate : list of float
        The learning rate used in each epoch.
    epoch_s : list of float
        Wall time of each epoch's training pass (without the validation pass), seconds.
    best_epoch : int
        Index of the epoch whose weights were kept (lowest validation loss, or highest
        validation macro F1 with ``stop_metric="macro_f1"``).
    stopped_early : bool
        Whether training stopped before ``max_epochs``.
    """

    train_loss: list[float] = field(default_factory=list)
    train_accuracy: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    val_accuracy: list[float] = field(default_factory=list)
    val_macro_f1: list[float] = field(default_factory=list)
    learning_rate: list[float] = field(default_factory=list)
    epoch_s: list[float] = field(default_factory=list)
    best_epoch: int = -1
    stopped_early: bool = False

    @property
    def epochs(self) -> int:
        return len(self.train_loss)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> History:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


def choose_device(device: str | None = None) -> torch.device:
    """``device`` if given, else the first CUDA GPU when there is one, else the CPU."""
    if device:
        return torch.device(device)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


@contextmanager
def seeded(seed: int, *, threads: int = 0) -> Iterator[None]:
    """Run a block with torch seeded, deterministic algorithms on and a fixed thread count.

    The global generator state, the deterministic-algorithm flag and the thread count are
    restored on exit, so nothing leaks to the caller.
    """
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    was_warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    was_threads = torch.get_num_threads()
    was_cudnn = (torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark)
    # cuBLAS is repeatable only with a fixed workspace; it must be set before its first use.
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    devices = list(range(torch.cuda.device_count())) if torch.cuda.is_available() else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = True, False
        if threads:
            torch.set_num_threads(threads)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(was_deterministic, warn_only=was_warn_only)
            torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = was_cudnn
            torch.set_num_threads(was_threads)


def balanced_class_weights(labels: NDArray[np.int64], classes: int) -> NDArray[np.float32]:
    """``n / (classes * count)`` per class (scikit-learn's "balanced"); 0 for absent classes."""
    counts = np.bincount(labels, minlength=classes).astype(np.float64)
    present = counts > 0
    weights = np.zeros(classes)
    weights[present] = labels.size / (present.sum() * counts[present])
    return weights.astype(np.float32)


def holdout_blocks(count: int, *, fraction: float, block: int, seed: int) -> NDArray[np.bool_]:
    """A validation mask over ``count`` time-ordered samples, chosen in contiguous blocks.

    Neighbouring samples (100 ms apart) are nearly identical, so a random per-sample split
    would leak; whole blocks of ``block`` samples go to validation instead, about
    ``fraction`` of them, at least one and never all.
    """
    blocks = max(1, math.ceil(count / block))
    rng = np.random.default_rng(seed)
    chosen = min(blocks - 1, max(1, round(fraction * blocks))) if blocks > 1 else 0
    val_blocks = np.zeros(blocks, dtype=bool)
    val_blocks[rng.choice(blocks, size=chosen, replace=False)] = True
    mask = np.repeat(val_blocks, block)[:count]
    if not mask.any():  # a single block: hold out its last part
        mask[count - max(1, round(fraction * count)):] = True
    return mask


def take_batch(batch: Mapping[str, torch.Tensor], rows: torch.Tensor | slice) -> Batch:
    """Rows of every tensor of a batch."""
    return {name: tensor[rows] for name, tensor in batch.items()}


def batch_to(batch: Mapping[str, torch.Tensor], device: torch.device) -> Batch:
    return {name: tensor.to(device, non_blocking=True) for name, tensor in batch.items()}


def _batch_size(batch: Mapping[str, torch.Tensor]) -> int:
    return int(next(iter(batch.values())).shape[0])


def rnn_backend(device: torch.device) -> Any:
    """A context for LSTMs on ``device``: on the CPU, ATen's own LSTM rather than oneDNN's,
    which is about 1.4 times slower for these small, many-sequence LSTMs (forward and backward)."""
    enabled = device.type != "cpu" and torch.backends.mkldnn.enabled
    return torch.backends.mkldnn.flags(enabled=enabled, deterministic=None, allow_tf32=None, fp32_precision=None)


@torch.no_grad()
def predict_logits(network: nn.Module, inputs: Mapping[str, torch.Tensor], *, batch_size: int = 4096,
                   device: torch.device | None = None) -> torch.Tensor:
    """Logits (S, L) of a network for all samples, on the CPU, in evaluation mode."""
    device = device or next(network.parameters()).device
    network.eval()
    count = _batch_size(inputs)
    with rnn_backend(device):
        parts = [network(batch_to(take_batch(inputs, slice(start, start + batch_size)), device)).float().cpu()
                 for start in range(0, count, batch_size)]
    return torch.cat(parts) if parts else torch.zeros((0, 0))


def macro_f1_score(truth: torch.Tensor, predicted: torch.Tensor, classes: int) -> float:
    """Mean F1 over the classes that occur in ``truth`` or ``predicted`` (0 for none): the
    macro F1 of :func:`hara.data.metrics.frame_metrics` on int64 label index tensors."""

    return frame_metrics(truth.reshape(-1).cpu().numpy(), predicted.reshape(-1).cpu().numpy(), classes).macro_f1


def _evaluate(network: nn.Module, inputs: Batch, labels: torch.Tensor, loss_fn: nn.Module,
              device: torch.device, classes: int) -> tuple[float, float, float]:
    logits = predict_logits(network, inputs, device=device)
    labels = labels.cpu()
    predicted = logits.argmax(dim=1)
    loss = float(loss_fn(logits, labels))
    accuracy = float((predicted == labels).float().mean())
    return loss, accuracy, macro_f1_score(labels, predicted, classes)


def fit_network(
    network: nn.Module,
    train_inputs: Mapping[str, torch.Tensor],
    train_labels: torch.Tensor,
    val_inputs: Mapping[str, torch.Tensor],
    val_labels: torch.Tensor,
    *,
    config: LstmConfig,
    classes: int,
    device: torch.device | None = None,
    progress: bool = True,
    epoch_bar: bool = True,
    description: str = "training",
    on_epoch: Callable[[int, History], None] | None = None,
) -> History:
    """Train ``network`` in place and keep the weights of its best validation epoch.

    Call it inside :func:`seeded` for repeatable results.

    Parameters
    ----------
    network : torch.nn.Module
        ``network(batch) -> logits (B, classes)``.
    train_inputs, val_inputs : dict of str to Tensor
        Tensors whose first axis is the sample axis (S or V).
    train_labels, val_labels : Tensor of int64, shape (S,) and (V,)
    config : LstmConfig
    classes : int
        Size of the label vocabulary.
    device : torch.device, optional
        Where to train; default :func:`choose_device`.
    progress : bool
        Show tqdm progress bars: the epochs (with ``epoch_bar``) and the batches of the running epoch.
    epoch_bar : bool
        Whether the epochs get a bar of their own (False when the caller reports epochs).
    description : str
        The progress bar's label.
    on_epoch : callable, optional
        ``on_epoch(epochs_done, history)`` after each epoch.

    Returns
    -------
    History
    """
    device = device or choose_device()
    network.to(device)
    train = batch_to(train_inputs, device)
    val = batch_to(val_inputs, device)
    labels = train_labels.to(device)
    weight = None
    if config.class_weights:
        weight = torch.from_numpy(balanced_class_weights(train_labels.cpu().numpy(), classes)).to(device)
    loss_fn = nn.CrossEntropyLoss(weight=weight)
    val_loss_fn = nn.CrossEntropyLoss(weight=None if weight is None else weight.cpu())
    if config.optimizer == "rmsprop":
        optimizer: torch.optim.Optimizer = torch.optim.RMSprop(
            network.parameters(), lr=config.learning_rate, alpha=0.9, eps=1e-7)
    else:
        optimizer = torch.optim.AdamW(network.parameters(), lr=config.learning_rate,
                                      weight_decay=config.weight_decay)
    scheduler = None
    if config.lr_patience:
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, mode="min" if config.stop_metric == "loss" else "max", factor=0.5,
            patience=config.lr_patience)
    history = History()
    count = _batch_size(train)
    # The score to minimize: the loss, or the negated macro F1.
    best_score, best_state, waited = math.inf, copy.deepcopy(network.state_dict()), 0
    epochs = tqdm(range(config.max_epochs), desc=description, unit="epoch", disable=not (progress and epoch_bar),
                  leave=False)
    with rnn_backend(device):
        for epoch in epochs:
            network.train()
            start = time.perf_counter()
            order = torch.randperm(count, device="cpu").to(device)
            loss_sum = torch.zeros((), device=device)
            correct = torch.zeros((), device=device, dtype=torch.int64)
            batches = tqdm(range(0, count, config.batch_size), desc=f"{description} epoch {epoch + 1}",
                           unit="batch", disable=not progress, leave=False)
            for first in batches:
                rows = order[first:first + config.batch_size]
                batch = take_batch(train, rows)
                target = labels[rows]
                logits = network(batch)
                loss = loss_fn(logits, target)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if config.gradient_clip_norm:
                    nn.utils.clip_grad_norm_(network.parameters(), config.gradient_clip_norm)
                optimizer.step()
                loss_sum += loss.detach() * rows.numel()
                correct += (logits.detach().argmax(dim=1) == target).sum()
            history.train_loss.append(float(loss_sum) / count)  # waits for the device to finish the epoch
            history.train_accuracy.append(float(correct) / count)
            history.epoch_s.append(time.perf_counter() - start)
            history.learning_rate.append(float(optimizer.param_groups[0]["lr"]))
            val_loss, val_accuracy, val_f1 = _evaluate(network, val, val_labels, val_loss_fn, device, classes)
            history.val_loss.append(val_loss)
            history.val_accuracy.append(val_accuracy)
            history.val_macro_f1.append(val_f1)
            epochs.set_postfix(loss=f"{history.train_loss[-1]:.3f}", val_loss=f"{val_loss:.3f}",
                               val_acc=f"{val_accuracy:.3f}", val_f1=f"{val_f1:.3f}")
            if not math.isfinite(val_loss):
                break
            score = val_loss if config.stop_metric == "loss" else -val_f1
            if score < best_score:
                best_score, best_state, waited = score, copy.deepcopy(network.state_dict()), 0
                history.best_epoch = epoch
            else:
                waited += 1
            if scheduler is not None:
                scheduler.step(val_loss if config.stop_metric == "loss" else val_f1)
            if waited >= config.patience:
                history.stopped_early = True
            if on_epoch is not None:
                on_epoch(epoch + 1, history)
            if history.stopped_early:
                break
    epochs.close()
    network.load_state_dict(best_state)
    network.eval()
    return history


def plot_learning_curves(history: History | Sequence[History], path: str | Path, *, title: str = "") -> Path:
    """Loss and accuracy per epoch, training and validation, as a PNG (thesis Figure 6.4).

    Two panels side by side: loss (left) and accuracy (right), each with the training and
    the validation curve (and the validation macro F1, dashed, in the accuracy panel when
    recorded); a dotted line marks the epoch whose weights were kept. Several histories
    (the members of an ensemble) are drawn over each other in the same colours.

    Returns
    -------
    Path
        The written file.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    path = Path(path)
    histories = [history] if isinstance(history, History) else list(history)
    alpha = 1.0 if len(histories) == 1 else 0.6
    figure = Figure(figsize=(10, 4), layout="constrained")
    for axes, key, label in zip(figure.subplots(1, 2), ("loss", "accuracy"), ("loss", "accuracy"), strict=True):
        for member, run in enumerate(histories):
            epochs = np.arange(1, run.epochs + 1)
            named = member == 0  # one legend entry per curve kind
            axes.plot(epochs, getattr(run, f"train_{key}"), label="training" if named else None,
                      color="tab:blue", alpha=alpha)
            axes.plot(epochs, getattr(run, f"val_{key}"), label="validation" if named else None,
                      color="tab:orange", alpha=alpha)
            if key == "accuracy" and len(run.val_macro_f1) == run.epochs:
                axes.plot(epochs, run.val_macro_f1, label="validation macro F1" if named else None,
                          color="tab:green", linestyle="--", alpha=alpha)
            if run.best_epoch >= 0:
                axes.axvline(run.best_epoch + 1, color="grey", linestyle=":", linewidth=1)
        axes.set_xlabel("epoch")
        axes.set_ylabel(label)
        axes.set_title(f"model {label}" + (f" ({len(histories)} members)" if len(histories) > 1 else ""))
        axes.grid(True, alpha=0.3)
        axes.legend()
    if title:
        figure.suptitle(title)
    figure.savefig(path, dpi=100)
    return path


def state_to_bytes(network: nn.Module) -> bytes:
    """The network's weights (its ``state_dict``, on the CPU) as ``torch.save`` bytes."""
    buffer = io.BytesIO()
    torch.save({name: tensor.detach().cpu() for name, tensor in network.state_dict().items()}, buffer)
    return buffer.getvalue()


def _torch_refusal(exc: Exception) -> str:
    """The reason in torch's refusal, in one line, without its advice to load the file anyway
    (``weights_only=False``), which would run whatever code the file holds."""
    text = " ".join(str(exc).split())
    reason = re.search(r"WeightsUnpickler error: (.*?)(?: Check the documentation| Please use|$)", text)
    if reason is None:
        return text[:200] or type(exc).__name__
    found = re.search(r"GLOBAL (\S+) was not an allowed global", reason.group(1))
    if found is not None:
        return (f"they hold a {found.group(1)}, and only plain tensors are loaded, since anything else could run "
                "code")
    return f"not a torch weights file: {reason.group(1).strip()}"


def load_state_bytes(network: nn.Module, data: bytes, *, source: str = "the model file") -> None:
    """Load weights written by :func:`state_to_bytes`, with ``weights_only=True`` (no code runs).

    Raises
    ------
    HaraInputError
        When the bytes are not a weights file or do not fit the network.
    """
    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for bad bytes; say which file, keep the cause
        raise HaraInputError(f"{source}: the network weights cannot be read ({_torch_refusal(exc)}).") from exc
    if not isinstance(state, dict):
        raise HaraInputError(f"{source}: the network weights are not a state dict.")
    try:
        network.load_state_dict(state)
    except RuntimeError as exc:
        raise HaraInputError(f"{source}: the network weights do not fit the network ({exc}).") from exc


__all__ = [
    "CONFIG_NAMES", "IMPROVED_CONFIG", "STOP_METRICS", "THESIS_CONFIG", "History", "LstmConfig",
    "balanced_class_weights", "choose_device", "fit_network", "holdout_blocks", "load_state_bytes", "lstm_config",
    "macro_f1_score", "plot_learning_curves", "predict_logits", "seeded", "state_to_bytes",
]
