"""The simple LSTM recognizer (thesis 4.2, Figure 4.1a) and what both LSTM recognizers share.

Per time step the concatenation of all objects (pose 7 + properties 8), all joints (pose 7
+ one-hot joint id) and gaze (origin 3 + far point 3), 11 steps 100 ms apart, through three
stacked LSTM(32) layers; the last step's output goes to a dense softmax over the labels.

==========================  =========================================================
name                        model
==========================  =========================================================
``lstm``                    the simple LSTM; ``config="thesis"`` (default) or ``"improved"``
``lstm_improved``           the same with ``config="improved"`` as the default
==========================  =========================================================

The configurations are those of :mod:`hara.models.torch_training`. Training stops early on
validation loss; by default (``stop_on="holdout"``) the validation samples are blocks held
out of the training data, so the evaluation data is never looked at; ``stop_on="validation"``
uses the validation data given to :meth:`fit`, as the thesis did.

>>> from hara.models import create
>>> model = create("lstm", config="improved", seed=1).fit(train)  # doctest: +SKIP
>>> model.plot_learning_curves("lstm.png")                           # doctest: +SKIP
"""

from __future__ import annotations

import math
import time
from abc import abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from hara.data.inputs import SEQUENCE, InputKind, ModelInputs
from hara.errors import HaraInputError
from hara.features.sequences import SequenceInputs
from hara.models.base import FloatArray, IntArray, ModelState, ProgressCallback, Recognizer, register
from hara.models.lstm_inputs import (
    ItemEncoder,
    keras_dense_init,
    keras_lstm_init,
    object_properties,
    sequence_tensors,
)
from hara.models.torch_training import (
    History,
    LstmConfig,
    choose_device,
    fit_network,
    holdout_blocks,
    load_state_bytes,
    lstm_config,
    plot_learning_curves,
    predict_logits,
    seeded,
    state_to_bytes,
    take_batch,
)
from hara.scene import default_scene

#: Optional packages this module needs (read by the model registry without importing it).
REQUIRES = ("torch",)

STOP_ON: tuple[str, ...] = ("holdout", "validation")


class StackedLstmClassifier(nn.Module):
    """``layers`` stacked LSTMs of ``hidden`` units, the last step's output, a dense layer.

    ``forward(batch)`` reads ``batch["sequences"]`` of shape (B, T, D) and returns logits
    (B, classes) (softmax is part of the loss). This is the whole simple model on any
    sequences, e.g. the synthetic trajectories of :mod:`hara.sim.sanity`.
    """

    def __init__(self, input_size: int, classes: int, *, hidden: int = 32, layers: int = 3,
                 dropout: float = 0.0) -> None:
        super().__init__()
        self.lstm = nn.LSTM(input_size, hidden, num_layers=layers, batch_first=True)
        self.dropout = nn.Dropout(dropout)
        self.dense = nn.Linear(hidden, classes)
        keras_lstm_init(self.lstm)
        keras_dense_init(self.dense)

    def classify(self, sequences: torch.Tensor) -> torch.Tensor:
        output, _ = self.lstm(sequences)
        return self.dense(self.dropout(output[:, -1]))

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.classify(batch["sequences"])


class EnsembleNetwork(nn.Module):
    """Several trained networks as one: ``forward(batch)`` returns the logarithm of their mean
    class probabilities, so its softmax is the average of the members' softmax outputs."""

    def __init__(self, members: Sequence[nn.Module]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        log_probabilities = torch.stack([torch.log_softmax(member(batch), dim=1) for member in self.members])
        return torch.logsumexp(log_probabilities, dim=0) - math.log(len(self.members))


class SimpleLstmNetwork(nn.Module):
    """The simple model on pose batches: item vectors concatenated per step, then
    :class:`StackedLstmClassifier` (the column order of :meth:`SequenceInputs.simple`)."""

    def __init__(self, encoder: ItemEncoder, objects: int, joints: int, classes: int, *, hidden: int = 32,
                 layers: int = 3, dropout: float = 0.0) -> None:
        super().__init__()
        self.encoder = encoder
        width = objects * encoder.object_width + joints * encoder.joint_width + encoder.gaze_width
        self.core = StackedLstmClassifier(width, classes, hidden=hidden, layers=layers, dropout=dropout)

    def step_vectors(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The per-step input vectors, shape (B, T, D)."""
        # No shift augmentation here: without relational pairs the absolute positions are all
        # the simple model has (shifting them cost it about 0.02 macro F1 and doubled the spread).
        items = self.encoder(batch)
        lead = items.objects.shape[:2]
        return torch.cat([items.objects.reshape(*lead, -1), items.joints.reshape(*lead, -1),
                          items.gaze.reshape(*lead, -1)], dim=-1)

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.core.classify(self.step_vectors(batch))


def scene_sizes(object_names: tuple[str, ...]) -> np.ndarray | None:
    """Object sizes (N, 3) in metres when the objects are those of the default (thesis) scene.

    The sequence inputs carry properties but not sizes; for another scene the sizes are
    unknown here and the ``object_sizes`` option is left out (recorded in ``training_``).
    """
    scene = default_scene()
    if tuple(object_names) != tuple(scene.object_names):
        return None
    return scene.sizes


def network_architecture(config: LstmConfig, *, objects: int, joints: int, pair_joints: tuple[int, ...],
                         classes: int, object_sizes: bool) -> dict[str, Any]:
    """The plain-JSON description of a network that a model file stores and rebuilds from."""
    keys = ("normalize_inputs", "validity_inputs", "canonical_quaternions", "object_gaze_pairs", "relations",
            "pair_poses", "shift_m", "dropout", "pooling", "head_units", "members")
    described = {key: getattr(config, key) for key in keys}
    described["normalize"] = described.pop("normalize_inputs")
    described["validity"] = described.pop("validity_inputs")
    return {"objects": objects, "joints": joints, "pair_joints": [int(i) for i in pair_joints], "classes": classes,
            "object_sizes": bool(object_sizes), **described}


def build_encoder(architecture: dict[str, Any], properties: np.ndarray | None = None,
                  sizes: np.ndarray | None = None) -> ItemEncoder:
    """The item encoder of an architecture; without ``properties`` (loading a model) the
    constant parts are placeholders that the stored weights overwrite."""
    objects = int(architecture["objects"])
    if properties is None:
        properties = np.zeros((objects, 8), dtype=np.float32)
        sizes = np.zeros((objects, 3)) if architecture["object_sizes"] else None
    return ItemEncoder(properties, int(architecture["joints"]), sizes=sizes,
                       normalize=bool(architecture["normalize"]), validity=bool(architecture["validity"]),
                       canonical_quaternions=bool(architecture["canonical_quaternions"]),
                       shift_m=float(architecture.get("shift_m", 0.0)))


class TorchSequenceRecognizer(Recognizer):
    """What the LSTM recognizers share: parameters, training, scores, model files.

    Parameters
    ----------
    config : str or dict
        ``"thesis"`` or ``"improved"`` (see :mod:`hara.models.torch_training`), or the fields
        of an :class:`~hara.models.torch_training.LstmConfig`.
    seed : int
        Seeds initialization, shuffling and the hold-out; the same seed, data and thread
        count give the same model.
    max_epochs : int or None
        Overrides the configuration's epoch limit.
    stop_on : {"holdout", "validation"}
        Where early stopping looks (see the module docstring).
    device : str
        ``""`` (default): a CUDA GPU when there is one, else the CPU; or a torch device name.
    progress_bar : bool
        Show tqdm bars during training: epochs (unless :meth:`fit` is given a ``progress``
        callback, which then reports the epochs) and the batches of the running epoch.
    curves : str
        When not empty, the learning curves are written to this PNG after training.
    threads : int or None
        Overrides the configuration's CPU thread count (results repeat for one count).
    """

    input_kind: ClassVar[InputKind] = SEQUENCE
    score_kind: ClassVar[str] = "probability"
    default_config: ClassVar[str] = "thesis"

    def __init__(self, *, config: str | dict[str, Any] | None = None, seed: int = 0, max_epochs: int | None = None,
                 stop_on: str = "holdout", device: str = "", progress_bar: bool = True, curves: str = "",
                 threads: int | None = None) -> None:
        self.config = config
        self.seed = seed
        self.max_epochs = max_epochs
        self.stop_on = stop_on
        self.device = device
        self.progress_bar = progress_bar
        self.curves = curves
        self.threads = threads

    # ----------------------------------------------------------------------------------
    # Parameters

    def _resolved_config(self) -> LstmConfig:
        config = lstm_config(self.default_config if self.config is None else self.config)
        overrides = {key: value for key, value in (("max_epochs", self.max_epochs), ("threads", self.threads))
                     if value is not None}
        return LstmConfig(**{**config.to_dict(), **overrides}) if overrides else config

    def _check_params(self) -> None:
        self._resolved_config()
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise HaraInputError(f"The seed of {self.name!r} must be a whole number. Got {self.seed!r} instead.")
        if self.stop_on not in STOP_ON:
            raise HaraInputError(f"stop_on of {self.name!r} must be one of {', '.join(STOP_ON)}. "
                                 f"Got {self.stop_on!r} instead.")

    # ----------------------------------------------------------------------------------
    # The network (per model)

    @abstractmethod
    def _build_network(self, architecture: dict[str, Any], encoder: ItemEncoder) -> nn.Module:
        """The untrained network for an architecture description (plain JSON data)."""

    # ----------------------------------------------------------------------------------
    # Training

    def _fit(self, inputs: ModelInputs, label_ids: IntArray, *,
             validation: tuple[ModelInputs, IntArray] | None, progress: ProgressCallback | None) -> None:
        assert isinstance(inputs, SequenceInputs)
        config = self._resolved_config()
        if self.stop_on == "validation" and validation is None:
            raise HaraInputError(f"{self.name!r} with stop_on='validation' needs validation data for early stopping.")
        started = time.perf_counter()
        targets = torch.from_numpy(np.searchsorted(self.classes_, label_ids).astype(np.int64))
        tensors = sequence_tensors(inputs)
        given: tuple[dict[str, torch.Tensor], torch.Tensor] | None = None
        if self.stop_on == "validation":
            assert validation is not None
            val_inputs, val_labels = validation
            assert isinstance(val_inputs, SequenceInputs)
            self.input_spec_.require_compatible(type(self.input_spec_).of(val_inputs), source="The training data")
            known = np.isin(val_labels, self.classes_)  # labels never trained on cannot count in the loss
            given = (take_batch(sequence_tensors(val_inputs), torch.from_numpy(np.flatnonzero(known))),
                     torch.from_numpy(np.searchsorted(self.classes_, val_labels[known]).astype(np.int64)))
        architecture = network_architecture(
            config, objects=len(inputs.object_names), joints=len(inputs.joint_names),
            pair_joints=tuple(inputs.pair_joints), classes=int(self.classes_.size),
            object_sizes=config.object_sizes and scene_sizes(inputs.object_names) is not None)
        sizes = scene_sizes(inputs.object_names) if architecture["object_sizes"] else None
        device = choose_device(self.device or None)
        callback = _EpochCallback(progress, config.max_epochs, config.members)
        networks, histories, runs = [], [], []
        for member in range(config.members):
            # Member m: seed + m for its initialization, shuffling and held-out blocks.
            seed = self.seed + member
            if given is None:
                held = holdout_blocks(targets.numel(), fraction=config.validation_fraction,
                                      block=config.validation_block, seed=seed)
                train_rows, val_rows = torch.from_numpy(np.flatnonzero(~held)), torch.from_numpy(np.flatnonzero(held))
                train_tensors, train_targets = take_batch(tensors, train_rows), targets[train_rows]
                val_tensors, val_targets = take_batch(tensors, val_rows), targets[val_rows]
            else:
                (train_tensors, train_targets), (val_tensors, val_targets) = (tensors, targets), given
            description = self.name if config.members == 1 else f"{self.name} {member + 1}/{config.members}"
            with seeded(seed, threads=config.threads if device.type == "cpu" else 0):
                encoder = build_encoder(architecture, object_properties(inputs), sizes)
                if config.normalize_inputs:
                    encoder.fit_statistics(train_tensors)
                network = self._build_network(architecture, encoder)
                history = fit_network(network, train_tensors, train_targets, val_tensors, val_targets,
                                      config=config, classes=int(self.classes_.size), device=device,
                                      progress=self.progress_bar, epoch_bar=progress is None,
                                      description=description, on_epoch=callback)
            callback.member_done(history.epochs)
            networks.append(network.cpu().eval())
            histories.append(history)
            best = history.val_macro_f1[history.best_epoch] if history.best_epoch >= 0 else None
            runs.append({"seed": seed, "n_fit": int(train_targets.numel()), "n_early_stopping": int(val_targets.numel()),
                         "epochs": history.epochs, "best_epoch": history.best_epoch, "best_val_macro_f1": best})
        self.network_ = networks[0] if len(networks) == 1 else EnsembleNetwork(networks).eval()
        self.architecture_ = architecture
        self.config_ = config
        self.history_ = histories[0]
        self.member_histories_ = histories
        self.training_ = {
            "config": config.to_dict(),
            "stop_on": self.stop_on,
            "n_fit": runs[0]["n_fit"],
            "n_early_stopping": runs[0]["n_early_stopping"],
            "object_sizes": bool(architecture["object_sizes"]) if config.object_sizes else None,
            "device": str(device),
            "epochs": histories[0].epochs,
            "best_epoch": histories[0].best_epoch,
            "fit_s": time.perf_counter() - started,
            "history": histories[0].to_dict(),
        }
        if config.members > 1:
            # The first member's numbers stand above (one network's run); all of them here.
            self.training_["members"] = runs
        if self.curves:
            self.plot_learning_curves(self.curves)

    def plot_learning_curves(self, path: str | Path) -> Path:
        """The learning curves of the training run as a PNG (thesis Figure 6.4)."""
        self._require_fitted()
        return plot_learning_curves(self.member_histories_, path,
                                    title=f"{self.name} ({self._resolved_config().name})")

    # ----------------------------------------------------------------------------------
    # Prediction

    def _scores(self, inputs: ModelInputs) -> FloatArray:
        assert isinstance(inputs, SequenceInputs)
        device = choose_device(self.device or None)
        network = self.network_.to(device)
        try:
            logits = predict_logits(network, sequence_tensors(inputs), device=device)
        finally:
            self.network_ = network.cpu()
        return torch.softmax(logits.double(), dim=1).numpy()

    # ----------------------------------------------------------------------------------
    # Files

    def _get_state(self) -> ModelState:
        # The history lives in the state too: callers may replace ``training_`` (hara train does).
        return ModelState(config={"architecture": self.architecture_, "lstm_config": self.config_.to_dict(),
                                  "history": self.history_.to_dict(),
                                  "member_histories": [history.to_dict() for history in self.member_histories_]},
                          blobs={"weights": state_to_bytes(self.network_)})

    def _set_state(self, state: ModelState, *, source: str) -> None:
        if "weights" not in state.blobs:
            raise HaraInputError(f"{source}: the model file lacks the network weights (blobs/weights).")
        architecture = state.config["architecture"]
        if int(architecture["classes"]) != self.classes_.size:
            raise HaraInputError(f"{source}: the network has {architecture['classes']} outputs for "
                                 f"{self.classes_.size} classes.")
        if int(architecture["objects"]) != len(self.input_spec_.object_names) or \
                int(architecture["joints"]) != len(self.input_spec_.joint_names):
            raise HaraInputError(f"{source}: the network's objects and joints do not match its input description.")
        members = architecture.get("members", 1)
        if isinstance(members, bool) or not isinstance(members, int) or members < 1:
            raise HaraInputError(f"{source}: the network's member count must be a whole number >= 1, not {members!r}.")
        # Weights are checked only after building every member: first make sure the blob can hold them
        # (a count of 100,000,000 members would otherwise build networks for hours).
        first = self._build_network(architecture, build_encoder(architecture))
        member_bytes = sum(tensor.numel() * tensor.element_size() for tensor in first.state_dict().values())
        if members * member_bytes > len(state.blobs["weights"]):
            raise HaraInputError(f"{source}: the network weights hold {len(state.blobs['weights'])} bytes, too few "
                                 f"for {members} members of {member_bytes} bytes each.")
        networks = [first, *(self._build_network(architecture, build_encoder(architecture))
                             for _ in range(members - 1))]
        network = networks[0] if members == 1 else EnsembleNetwork(networks)
        load_state_bytes(network, state.blobs["weights"], source=source)
        self.network_ = network.eval()
        self.architecture_ = dict(architecture)
        self.config_ = LstmConfig.from_dict(state.config["lstm_config"])
        self.history_ = History.from_dict(state.config.get("history", {}))
        self.member_histories_ = [History.from_dict(data) for data in state.config.get("member_histories", [])] \
            or [self.history_]


class _EpochCallback:
    """Reports finished epochs, over all members, to the interface's ``progress(done, total)``."""

    def __init__(self, progress: ProgressCallback | None, max_epochs: int, members: int) -> None:
        self.progress = progress
        self.max_epochs = max_epochs
        self.members_left = members
        self.done_before = 0

    def __call__(self, done: int, history: History) -> None:
        if self.progress is None:
            return
        # The running member may still take all of its epochs unless it stopped early.
        running = done if history.stopped_early else self.max_epochs
        self.progress(self.done_before + done, self.done_before + running + (self.members_left - 1) * self.max_epochs)

    def member_done(self, epochs: int) -> None:
        self.done_before += epochs
        self.members_left -= 1


@register("lstm")
class LstmRecognizer(TorchSequenceRecognizer):
    """The simple LSTM (thesis Figure 4.1a); parameters as :class:`TorchSequenceRecognizer`."""

    def _build_network(self, architecture: dict[str, Any], encoder: ItemEncoder) -> nn.Module:
        return SimpleLstmNetwork(encoder, int(architecture["objects"]), int(architecture["joints"]),
                                 int(architecture["classes"]), dropout=float(architecture.get("dropout", 0.0)))


@register("lstm_improved")
class LstmImprovedRecognizer(LstmRecognizer):
    """``lstm`` with the improved configuration as its default."""

    default_config: ClassVar[str] = "improved"


__all__ = ["EnsembleNetwork", "LstmImprovedRecognizer", "LstmRecognizer", "SimpleLstmNetwork", "StackedLstmClassifier",
           "TorchSequenceRecognizer", "build_encoder", "network_architecture", "scene_sizes"]
