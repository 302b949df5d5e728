"""One interface for every recognizer, a registry of them, and their model files.

A recognizer follows the scikit-learn estimator contract: ``__init__`` only stores its
keyword parameters (every parameter has a default and is an attribute of the same name),
:meth:`Recognizer.fit` validates and learns, fitted attributes end in ``_``, ``fit``
returns ``self``. Around that:

* :attr:`Recognizer.name` — the registry name (``svm``, ``lstm_simple``, ...);
* :attr:`Recognizer.input_kind` — an :class:`~hara.data.inputs.InputKind` (``SVM684``,
  ``SVM432`` or ``SEQUENCE``); the model reads ``dataset.inputs(input_kind)``, and
  ``input_kind.reach_s`` says how much recent data a live window must hold;
* :attr:`Recognizer.score_kind` — ``probability`` (rows sum to 1) or ``decision``;
* :meth:`Recognizer.scores` — (S, L) per-class scores over the training vocabulary's L
  labels, higher = more likely; :meth:`Recognizer.predict` — (S,) label ids;
* :meth:`Recognizer.save` and :func:`load_model` — the model file of
  :mod:`hara.models.container`, which also carries the label vocabulary, the input
  description (feature schema and version) and the hara version.

A subclass implements ``_fit``, ``_scores``, ``_get_state`` and ``_set_state`` and is
registered with ``@register("name")``. The registry finds the models of this package by
reading its modules' source for ``@register("...")`` (nothing to keep in a list, nothing
imported to list them); :func:`create` and :func:`load_model` import a model's module when
it is first asked for. A module declares the optional packages it needs in ``REQUIRES``;
one whose packages are missing (torch, say) is reported, not fatal.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.data.datasets import ProgressCallback
from hara.data.inputs import InputKind, InputSpec, ModelInputs
from hara.errors import HaraInputError
from hara.labels import LabelVocabulary
from hara.models.container import ModelFile, read_model_file, write_model_file
from hara.predictions import SCORE_KINDS
from hara.smoothing import HmmSmoother, start_counts, transition_counts

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@runtime_checkable
class TrainingData(Protocol):
    """What :meth:`Recognizer.fit` reads: :class:`hara.data.Dataset` is one."""

    @property
    def vocabulary(self) -> LabelVocabulary: ...

    @property
    def label_ids(self) -> IntArray: ...

    def inputs(self, kind: InputKind | str) -> ModelInputs: ...

    def __len__(self) -> int: ...


@dataclass
class ModelState:
    """A fitted model's own part of its file (what ``_get_state`` returns and ``_set_state`` reads).

    Attributes
    ----------
    config : dict
        JSON data (small: numbers, strings, lists).
    arrays : dict of str to ndarray
        Numeric arrays (support vectors, tree nodes, ...).
    blobs : dict of str to bytes
        Opaque bytes (e.g. a safetensors file of network weights).
    """

    config: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, NDArray[Any]] = field(default_factory=dict)
    blobs: dict[str, bytes] = field(default_factory=dict)


RecognizerT = TypeVar("RecognizerT", bound="Recognizer")


class Recognizer(ABC):
    """Base of all recognizers; see the module docstring for the contract.

    Fitted attributes (set by :meth:`fit` or :func:`load_model`)
    ----------------------------------------------------------
    vocabulary_ : LabelVocabulary
        The labels of the training data; score columns follow it.
    classes_ : ndarray of int64, shape (K,)
        The label ids seen in training, increasing (K <= L).
    input_spec_ : InputSpec
        What the model reads (kind, feature version, columns or scene items).
    n_train_ : int
        Training samples.
    training_ : dict
        Free JSON information about the training run (split, data folder, fit time, ...).
    label_transitions_ : (ndarray (L, L), ndarray (L,)) or None
        How often each label followed each other, and started a stretch, in the training
        data (the HMM that smooths predictions, :func:`hara.recognition.smoother_for_model`);
        None when the data had no stretches of consecutive samples.
    """

    #: Registry name, set by :func:`register`.
    name: ClassVar[str] = ""
    #: What the model reads (see :mod:`hara.data.inputs`).
    input_kind: ClassVar[InputKind]
    #: ``probability`` or ``decision``.
    score_kind: ClassVar[str] = "decision"

    # ----------------------------------------------------------------------------------
    # Parameters (scikit-learn style: the keyword arguments of __init__)

    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """The names of the keyword parameters of ``__init__``."""
        signature = inspect.signature(cls.__init__)
        return tuple(p.name for p in signature.parameters.values()
                     if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD))

    def get_params(self) -> dict[str, Any]:
        """The parameters as given to ``__init__``."""
        return {name: getattr(self, name) for name in self.param_names()}

    def set_params(self: RecognizerT, **params: Any) -> RecognizerT:
        """Change parameters (before fitting); returns ``self``.

        Raises
        ------
        HaraInputError
            When a name is not a parameter of this model.
        """
        names = self.param_names()
        for key, value in params.items():
            if key not in names:
                raise HaraInputError(f"The model {self.name!r} has no parameter {key!r}; its parameters are "
                                     f"{', '.join(names) or '(none)'}.")
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # ----------------------------------------------------------------------------------
    # Training

    def fit(
        self: RecognizerT,
        dataset: TrainingData,
        *,
        validation: TrainingData | None = None,
        progress: ProgressCallback | None = None,
    ) -> RecognizerT:
        """Train on a dataset; returns ``self``.

        Parameters
        ----------
        dataset : TrainingData
            Training samples: ``dataset.inputs(self.input_kind)`` and ``dataset.label_ids``.
        validation : TrainingData, optional
            Held-out samples for models that stop early (the LSTMs); others ignore it.
        progress : callable, optional
            ``progress(done, total)`` as training advances.

        Raises
        ------
        HaraInputError
            When the parameters are invalid, the dataset is empty, has fewer than two labels,
            label ids outside its vocabulary, or validation data with other labels.
        """
        self._check_params()
        labels = np.asarray(dataset.label_ids, dtype=np.int64)
        vocabulary = dataset.vocabulary
        _check_labels(labels, vocabulary, what="training")
        present = np.unique(labels)
        if present.size < 2:
            raise HaraInputError(
                f"Training needs samples of at least 2 labels; the training data has only "
                f"{vocabulary.names[int(present[0])]!r} ({labels.size} samples)."
            )
        inputs = dataset.inputs(self.input_kind)
        if len(inputs) != labels.size:
            raise HaraInputError(f"The training data has {labels.size} labels but {len(inputs)} input rows.")
        held_out: tuple[ModelInputs, IntArray] | None = None
        if validation is not None:
            if tuple(validation.vocabulary.names) != tuple(vocabulary.names):
                raise HaraInputError(f"The validation data has the labels {list(validation.vocabulary.names)}; "
                                     f"the training data has {list(vocabulary.names)}.")
            validation_labels = np.asarray(validation.label_ids, dtype=np.int64)
            _check_labels(validation_labels, vocabulary, what="validation")
            held_out = (validation.inputs(self.input_kind), validation_labels)
        self.vocabulary_ = vocabulary
        self.classes_ = present
        self.input_spec_ = InputSpec.of(inputs)
        self.n_train_ = int(labels.size)
        self.training_: dict[str, Any] = {}
        self.label_transitions_ = _label_transitions(dataset, len(vocabulary))
        self._fit(inputs, labels, validation=held_out, progress=progress)
        return self

    def _check_params(self) -> None:  # noqa: B027  (optional hook: most models override it)
        """Validate the parameters (called first by :meth:`fit`); raise HaraInputError."""

    @abstractmethod
    def _fit(
        self,
        inputs: ModelInputs,
        label_ids: IntArray,
        *,
        validation: tuple[ModelInputs, IntArray] | None,
        progress: ProgressCallback | None,
    ) -> None:
        """Learn from checked inputs; ``vocabulary_``, ``classes_`` and ``input_spec_`` are set."""

    # ----------------------------------------------------------------------------------
    # Prediction

    def _require_fitted(self) -> None:
        if not hasattr(self, "classes_"):
            raise HaraInputError(f"The model {self.name!r} is not fitted yet; call fit() or load a model file.")

    def check_inputs(self, inputs: ModelInputs | TrainingData) -> ModelInputs:
        """The model inputs of ``inputs`` (a dataset gives ``inputs(self.input_kind)``), checked.

        Raises
        ------
        HaraInputError
            When the model is not fitted, or the inputs are of another kind, feature version,
            schema or scene than the training inputs (the message says which).
        """
        self._require_fitted()
        if isinstance(inputs, TrainingData):
            if tuple(inputs.vocabulary.names) != tuple(self.vocabulary_.names):
                raise HaraInputError(
                    f"The model was trained with the labels {list(self.vocabulary_.names)}; "
                    f"the data has {list(inputs.vocabulary.names)}."
                )
            inputs = inputs.inputs(self.input_kind)
        self.input_spec_.require_compatible(InputSpec.of(inputs), source=f"The model {self.name!r}")
        return inputs

    def scores(self, inputs: ModelInputs | TrainingData) -> FloatArray:
        """Per-class scores, shape (S, L), columns in ``vocabulary_`` order; higher = more likely.

        Labels absent from the training data score lowest (0 for probabilities, one below
        the row's minimum for decision values), so they are never predicted.

        Raises
        ------
        HaraInputError
            As :meth:`check_inputs`.
        """
        checked = self.check_inputs(inputs)
        rows = len(checked)
        labels = len(self.vocabulary_)
        if rows == 0:
            return np.zeros((0, labels))
        known = np.asarray(self._scores(checked), dtype=np.float64)
        if known.shape != (rows, self.classes_.size):
            raise AssertionError(f"{type(self).__name__}._scores returned {known.shape}, "
                                 f"expected {(rows, self.classes_.size)}")
        if self.classes_.size == labels:
            return known
        fill = 0.0 if self.score_kind == "probability" else known.min(axis=1, keepdims=True) - 1.0
        out = np.empty((rows, labels))
        out[:] = fill
        out[:, self.classes_] = known
        return out

    @abstractmethod
    def _scores(self, inputs: ModelInputs) -> FloatArray:
        """Scores of checked inputs, shape (S, K) for the K ``classes_``."""

    def predict(self, inputs: ModelInputs | TrainingData) -> IntArray:
        """Predicted label ids, shape (S,): the arg-max of :meth:`scores`."""
        return predict_from_scores(self.scores(inputs))

    # ----------------------------------------------------------------------------------
    # Files

    @abstractmethod
    def _get_state(self) -> ModelState:
        """The fitted model's own config, arrays and blobs (everything beyond the common part)."""

    @abstractmethod
    def _set_state(self, state: ModelState, *, source: str) -> None:
        """Restore from a file's state; raise HaraInputError (naming ``source``) when inconsistent."""

    def save(self, path: str | Path, *, force: bool = False) -> None:
        """Write the fitted model to a model file (see :mod:`hara.models.container`).

        Raises
        ------
        HaraInputError
            When the model is not fitted, or the file exists and ``force`` is False.
        """
        self._require_fitted()
        state = self._get_state()
        overlap = set(state.arrays) & set(state.blobs)
        if overlap:
            raise AssertionError(f"state names used twice: {sorted(overlap)}")
        config = {
            "model": self.name,
            "params": _jsonable_params(self.get_params(), self.name),
            "vocabulary": {"names": list(self.vocabulary_.names), "background": self.vocabulary_.background},
            "classes": [int(c) for c in self.classes_],
            "inputs": self.input_spec_.to_dict(),
            "score_kind": self.score_kind,
            "n_train": self.n_train_,
            "training": self.training_,
            "state": state.config,
        }
        transitions = getattr(self, "label_transitions_", None)
        if transitions is not None:
            config["label_transitions"] = {"counts": transitions[0].tolist(), "starts": transitions[1].tolist()}
        write_model_file(path, ModelFile(config=config, arrays=state.arrays, blobs=state.blobs), force=force)

    @classmethod
    def load(cls: type[RecognizerT], path: str | Path) -> RecognizerT:
        """Load a model file of this class (or a subclass).

        Raises
        ------
        HaraInputError
            As :func:`load_model`, and when the file holds another model.
        """
        model = load_model(path)
        if not isinstance(model, cls):
            raise HaraInputError(f"{path}: holds the model {model.name!r}, not a {cls.name or cls.__name__!r} model.")
        return model


def _label_transitions(dataset: TrainingData, labels: int) -> tuple[IntArray, IntArray] | None:
    """Transition counts (L, L) and run starts (L,) of the training labels, for smoothing predictions
    later without the data; None when the data has no stretches of consecutive samples (``runs``)."""
    runs = getattr(dataset, "runs", None)
    if not callable(runs):
        return None
    stretches = [np.asarray(dataset.label_ids)[r] for r in runs()]
    return transition_counts(stretches, labels), start_counts(stretches, labels)


def predict_from_scores(scores: npt.ArrayLike) -> IntArray:
    """Arg-max label ids of (S, L) scores, shape (S,)."""
    values = np.asarray(scores, dtype=np.float64)
    return np.argmax(values, axis=1).astype(np.int64) if values.shape[0] else np.zeros(0, dtype=np.int64)


def _check_labels(labels: IntArray, vocabulary: LabelVocabulary, *, what: str) -> None:
    if labels.ndim != 1 or labels.size == 0:
        raise HaraInputError(f"The {what} data has no samples.")
    if labels.min() < 0 or labels.max() >= len(vocabulary):
        raise HaraInputError(f"The {what} label ids must lie in 0..{len(vocabulary) - 1} "
                             f"(the labels {list(vocabulary.names)}).")


def _jsonable_params(params: Mapping[str, Any], name: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, np.generic):
            value = value.item()
        if value is not None and not isinstance(value, (bool, int, float, str, list, tuple, dict)):
            raise HaraInputError(f"The parameter {key!r} of the model {name!r} must be plain data to be saved. "
                                 f"Got {type(value).__name__} instead.")
        out[key] = list(value) if isinstance(value, tuple) else value
    return out


# --------------------------------------------------------------------------------------
# Registry

_REGISTRY: dict[str, type[Recognizer]] = {}
#: Modules that failed to import, with the reason.
_FAILED: dict[str, str] = {}

C = TypeVar("C", bound=type[Recognizer])


def register(name: str) -> Callable[[C], C]:
    """Class decorator: make a recognizer available as ``name``.

    Raises
    ------
    ValueError
        When the name is taken by another class, or the class lacks a valid input kind or
        score kind (programming errors, raised at import).
    """
    def decorate(cls: C) -> C:
        if not isinstance(getattr(cls, "input_kind", None), InputKind):
            raise ValueError(f"{cls.__name__}.input_kind must be an InputKind (hara.data.inputs), "
                             f"not {getattr(cls, 'input_kind', None)!r}")
        if cls.score_kind not in SCORE_KINDS:
            raise ValueError(f"{cls.__name__}.score_kind must be one of {SCORE_KINDS}, not {cls.score_kind!r}")
        existing = _REGISTRY.get(name)
        if existing is not None and existing.__qualname__ != cls.__qualname__:
            raise ValueError(f"the model name {name!r} is taken by {existing.__qualname__}")
        cls.name = name
        _REGISTRY[name] = cls
        return cls
    return decorate


@dataclass(frozen=True)
class _ModelModule:
    """A module of this package that registers models, as read from its source."""

    module: str
    names: tuple[str, ...]
    requires: tuple[str, ...]

    def missing(self) -> tuple[str, ...]:
        """Required packages that are not installed (found without importing them)."""
        return tuple(r for r in self.requires if importlib.util.find_spec(r) is None)


def _read_module(path: Path) -> _ModelModule | None:
    """The names a module registers (``@register("...")`` decorators) and its ``REQUIRES``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: list[str] = []
    requires: tuple[str, ...] = ()
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            for decorator in node.decorator_list:
                if (isinstance(decorator, ast.Call) and isinstance(decorator.func, ast.Name)
                        and decorator.func.id == "register" and decorator.args
                        and isinstance(decorator.args[0], ast.Constant) and isinstance(decorator.args[0].value, str)):
                    names.append(decorator.args[0].value)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "REQUIRES" for t in targets) and node.value is not None:
                requires = tuple(str(v) for v in ast.literal_eval(node.value))
    if not names:
        return None
    return _ModelModule(f"{__package__}.{path.stem}", tuple(names), requires)


_MODULES: list[_ModelModule] | None = None


def _model_modules() -> list[_ModelModule]:
    """The modules of this package that register models (read once)."""
    global _MODULES
    if _MODULES is None:
        found = (_read_module(path) for path in sorted(Path(__file__).parent.glob("*.py"))
                 if not path.name.startswith("_"))
        _MODULES = [m for m in found if m is not None]
    return _MODULES


def _import(module: _ModelModule) -> None:
    missing = module.missing()
    if missing:
        _FAILED[module.module] = f"needs {', '.join(missing)}, which is not installed"
        return
    try:
        importlib.import_module(module.module)
    except ImportError as exc:
        _FAILED[module.module] = str(exc)


def _lookup(name: str) -> type[Recognizer]:
    if name not in _REGISTRY:
        for module in _model_modules():
            if name in module.names:
                _import(module)
    if name not in _REGISTRY:
        missing = "".join(f" ({module} could not be imported: {reason})" for module, reason in unavailable().items())
        raise HaraInputError(f"Unknown model {name!r}; the models are {', '.join(available())}.{missing}")
    return _REGISTRY[name]


def available() -> tuple[str, ...]:
    """Names of all models that can be created here (optional dependencies permitting), sorted.

    Nothing is imported to answer: the names come from the modules' source and the
    registry, and a module's required packages are looked for, not loaded.
    """
    names = set(_REGISTRY)
    for module in _model_modules():
        if not module.missing() and module.module not in _FAILED:
            names.update(module.names)
    return tuple(sorted(names))


def unavailable() -> dict[str, str]:
    """Model modules that cannot be imported here, with the reason (e.g. torch is not installed)."""
    out = {m.module: f"needs {', '.join(m.missing())}, which is not installed" for m in _model_modules() if m.missing()}
    out.update(_FAILED)
    return out


def model_class(name: str) -> type[Recognizer]:
    """The class registered as ``name``.

    Raises
    ------
    HaraInputError
        When there is no such model; the message lists those there are.
    """
    return _lookup(name)


def create(name: str, **params: Any) -> Recognizer:
    """A new, unfitted recognizer ``name`` with the given parameters.

    Raises
    ------
    HaraInputError
        For an unknown model or parameter.
    """
    cls = _lookup(name)
    names = cls.param_names()
    for key in params:
        if key not in names:
            raise HaraInputError(f"The model {name!r} has no parameter {key!r}; its parameters are "
                                 f"{', '.join(names) or '(none)'}.")
    return cls(**params)


def load_model(path: str | Path) -> Recognizer:
    """Load any model file: dispatches on the model name stored in it.

    Raises
    ------
    HaraInputError
        When the file is missing, not a model file, damaged or modified after it was
        written, names an unknown model, was made with another feature version, or its
        parts disagree (labels, classes, arrays); the message names the file.
    """
    path = Path(path)
    contents = read_model_file(path)
    config = contents.config
    source = str(path)
    try:
        name = config["model"]
        if not isinstance(name, str):
            raise TypeError("'model' must be a string")
        cls = _lookup(name)
        params = config["params"]
        if not isinstance(params, dict):
            raise TypeError("'params' must be an object")
        vocabulary = LabelVocabulary(tuple(config["vocabulary"]["names"]), str(config["vocabulary"]["background"]))
        classes = np.asarray(config["classes"], dtype=np.int64)
        spec = InputSpec.from_dict(config["inputs"])
        state = ModelState(config=dict(config.get("state", {})), arrays=dict(contents.arrays),
                           blobs=dict(contents.blobs))
    except HaraInputError as exc:
        raise HaraInputError(f"{path}: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise HaraInputError(f"{path}: the model file's config is incomplete or malformed ({exc!r}).") from exc
    if spec.kind != cls.input_kind.name:
        raise HaraInputError(f"{path}: the model {name!r} reads {cls.input_kind.name!r} inputs, but the file says "
                             f"{spec.kind!r}.")
    from hara.features import FEATURE_VERSION

    if spec.feature_version != FEATURE_VERSION:
        raise HaraInputError(f"{path}: made with features {spec.feature_version!r} (hara "
                             f"{config.get('hara_version')}); this hara computes {FEATURE_VERSION!r}. "
                             "Train the model again.")
    if classes.ndim != 1 or classes.size < 2 or np.any(np.diff(classes) <= 0) or classes.min() < 0 \
            or classes.max() >= len(vocabulary):
        raise HaraInputError(f"{path}: the model's classes {classes.tolist()} do not fit its "
                             f"{len(vocabulary)} labels.")
    try:
        model = create(name, **params)
    except TypeError as exc:
        raise HaraInputError(f"{path}: the model's parameters do not fit {name!r} ({exc}).") from exc
    model.vocabulary_ = vocabulary
    model.classes_ = classes
    model.input_spec_ = spec
    model.n_train_ = int(config.get("n_train", 0))
    model.training_ = dict(config.get("training", {}))
    model.label_transitions_ = None
    if "label_transitions" in config:
        try:
            stored = config["label_transitions"]
            counts = np.asarray(stored["counts"], dtype=np.int64)
            starts = np.asarray(stored["starts"], dtype=np.int64)
            HmmSmoother.from_counts(counts, starts)  # checks the shapes
            if starts.size != len(vocabulary):
                raise HaraInputError(f"they count {starts.size} labels, the model has {len(vocabulary)}")
        except (KeyError, TypeError, ValueError, HaraInputError) as exc:
            raise HaraInputError(f"{path}: the model's label transitions are malformed ({exc}).") from exc
        model.label_transitions_ = (counts, starts)
    try:
        model._set_state(state, source=source)
    except HaraInputError as exc:
        message = str(exc)
        raise HaraInputError(message if message.startswith(source) else f"{source}: {message}") from exc
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise HaraInputError(f"{path}: the model's state is incomplete or inconsistent ({exc!r}).") from exc
    return model


def model_file_info(path: str | Path) -> dict[str, Any]:
    """The config of a model file (verified like :func:`load_model`, but nothing is built)."""
    return read_model_file(path).config


__all__ = [
    "ModelState", "ProgressCallback", "Recognizer", "SCORE_KINDS", "TrainingData", "available", "create",
    "load_model", "model_class", "model_file_info", "predict_from_scores", "register", "unavailable",
]
