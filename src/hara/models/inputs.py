# Interface used by the LSTM recognizers (issue 7): keep it stable.
"""What a recognizer reads: its *input kind*, and the inputs of each kind.

===========  ======================================  =========================================
kind         inputs (one row per sample time)         made by
===========  ======================================  =========================================
``svm684``   :class:`SvmInputs`, (S, 684) float32     :func:`hara.features.svm_features`
``svm432``   :class:`SvmInputs`, (S, 432) float32     the same with ``gaze=False``
``sequence`` :class:`hara.features.SequenceInputs`    :func:`hara.features.sequence_inputs`
===========  ======================================  =========================================

A dataset (:class:`hara.evaluation.datasets.Dataset`) gives them with ``dataset.inputs(kind)``;
a live window or any recording gives them with :func:`inputs_from_recording`, so a model never
knows where its inputs came from. :class:`InputSpec` is what a model file stores about its
inputs (the feature schema, or the objects and joints of the sequences) so that inputs of
another shape are refused with a message that says which part differs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.features import FEATURE_VERSION, FeatureSchema, SequenceInputs, sequence_inputs, svm_features, svm_schema
from hara.recording import Recording

#: The input kinds, in the order of the table above.
INPUT_KINDS: tuple[str, ...] = ("svm684", "svm432", "sequence")


@dataclass(frozen=True)
class SvmInputs:
    """SVM feature vectors of S samples (0 where a value is missing).

    Attributes
    ----------
    values : ndarray of float32, shape (S, D)
        D = 684 (``svm684``) or 432 (``svm432``), columns named by ``schema``.
    schema : FeatureSchema
    """

    values: NDArray[np.float32]
    schema: FeatureSchema

    def __post_init__(self) -> None:
        values = np.asarray(self.values)
        if values.ndim != 2 or values.shape[1] != len(self.schema):
            raise HaraInputError(
                f"SVM inputs must have shape (S, {len(self.schema)}) for the schema {self.schema.name!r}. "
                f"Got {values.shape} instead."
            )
        if values.dtype != np.float32:
            values = values.astype(np.float32)
        object.__setattr__(self, "values", values)

    def __len__(self) -> int:
        return int(self.values.shape[0])

    @property
    def kind(self) -> str:
        return self.schema.name


#: The inputs of any kind.
ModelInputs: TypeAlias = SvmInputs | SequenceInputs

# Fields of SequenceInputs whose first axis is the sample axis.
_SEQUENCE_ROW_FIELDS = ("times_s", "step_times_s", "objects", "objects_valid", "joints", "joints_valid",
                        "gaze", "gaze_valid")
_SEQUENCE_NAME_FIELDS = ("object_names", "joint_names", "pair_joints")


def input_kind_of(inputs: ModelInputs) -> str:
    """The kind of ``inputs``: ``svm684``, ``svm432`` or ``sequence``.

    Raises
    ------
    HaraInputError
        When ``inputs`` is neither :class:`SvmInputs` nor :class:`SequenceInputs`.
    """
    if isinstance(inputs, SvmInputs):
        return inputs.kind
    if isinstance(inputs, SequenceInputs):
        return "sequence"
    raise HaraInputError(
        f"Model inputs must be SvmInputs or SequenceInputs (see hara.models.inputs). Got {type(inputs).__name__} instead."
    )


def check_input_kind(kind: str) -> str:
    """``kind`` if it is one of :data:`INPUT_KINDS`.

    Raises
    ------
    HaraInputError
        Otherwise, naming the kinds.
    """
    if kind not in INPUT_KINDS:
        raise HaraInputError(f"Unknown input kind {kind!r}; the kinds are {', '.join(INPUT_KINDS)}.")
    return kind


def input_count(inputs: ModelInputs) -> int:
    """Number of samples (rows) in ``inputs``."""
    if isinstance(inputs, SvmInputs):
        return len(inputs)
    return int(inputs.times_s.size)


def take_inputs(inputs: ModelInputs, index: npt.ArrayLike) -> ModelInputs:
    """The rows ``index`` of ``inputs`` (an integer index array or a boolean mask), same kind.

    Use it for batches: ``take_inputs(inputs, slice_indices)``.
    """
    rows = np.asarray(index)
    if isinstance(inputs, SvmInputs):
        return SvmInputs(inputs.values[rows], inputs.schema)
    input_kind_of(inputs)
    taken: dict[str, Any] = {name: getattr(inputs, name)[rows] for name in _SEQUENCE_ROW_FIELDS}
    return dataclasses.replace(inputs, **taken)


def concat_inputs(parts: Sequence[ModelInputs]) -> ModelInputs:
    """Rows of several inputs of one kind, one after the other.

    Raises
    ------
    HaraInputError
        When ``parts`` is empty, or the parts differ in kind, schema, objects or joints.
    """
    if not parts:
        raise HaraInputError("Cannot concatenate an empty list of model inputs.")
    first = parts[0]
    kind = input_kind_of(first)
    for part in parts[1:]:
        InputSpec.of(first).require_compatible(InputSpec.of(part), source="the first inputs")
    if isinstance(first, SvmInputs):
        return SvmInputs(np.concatenate([p.values for p in parts]), first.schema)  # type: ignore[union-attr]
    assert kind == "sequence"
    rows: dict[str, Any] = {name: np.concatenate([getattr(p, name) for p in parts]) for name in _SEQUENCE_ROW_FIELDS}
    return dataclasses.replace(first, **rows)


def inputs_from_recording(kind: str, recording: Recording, sample_times_s: npt.ArrayLike) -> ModelInputs:
    """The inputs of ``kind`` at sample times of a recording or a live window.

    Parameters
    ----------
    kind : {"svm684", "svm432", "sequence"}
    recording : Recording
        A whole session or a live window (the last second or so, see
        :data:`hara.features.LIVE_WINDOW_S`).
    sample_times_s : array_like, shape (S,)
        Seconds from the session start.

    Raises
    ------
    HaraInputError
        For an unknown kind or bad sample times.
    """
    check_input_kind(kind)
    if kind == "sequence":
        return sequence_inputs(recording, sample_times_s)
    features = svm_features(recording, sample_times_s, gaze=kind == "svm684")
    return SvmInputs(features.values.astype(np.float32), features.schema)


def schema_of_kind(kind: str) -> FeatureSchema | None:
    """The feature schema of an SVM kind; None for ``sequence``."""
    check_input_kind(kind)
    return None if kind == "sequence" else svm_schema(gaze=kind == "svm684")


@dataclass(frozen=True)
class InputSpec:
    """What a model was trained on, as stored in its file.

    Attributes
    ----------
    kind : str
        One of :data:`INPUT_KINDS`.
    feature_version : str
        :data:`hara.features.FEATURE_VERSION` of the code that made the inputs.
    schema : FeatureSchema or None
        The columns, for the SVM kinds.
    object_names, joint_names : tuple of str
        The scene's objects and skeleton joints, for ``sequence`` (their order is the item order).
    steps : int
        Time steps per sequence (0 for the SVM kinds).
    """

    kind: str
    feature_version: str = FEATURE_VERSION
    schema: FeatureSchema | None = None
    object_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    steps: int = 0

    @classmethod
    def of(cls, inputs: ModelInputs) -> InputSpec:
        """The spec of some inputs."""
        kind = input_kind_of(inputs)
        if isinstance(inputs, SvmInputs):
            return cls(kind=kind, feature_version=inputs.schema.version, schema=inputs.schema)
        return cls(kind=kind, object_names=tuple(inputs.object_names), joint_names=tuple(inputs.joint_names),
                   steps=int(inputs.step_times_s.shape[1]))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data for a model file."""
        return {
            "kind": self.kind,
            "feature_version": self.feature_version,
            "schema": None if self.schema is None else self.schema.to_dict(),
            "object_names": list(self.object_names),
            "joint_names": list(self.joint_names),
            "steps": self.steps,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> InputSpec:
        """The inverse of :meth:`to_dict`.

        Raises
        ------
        HaraInputError
            When a key is missing or has the wrong type.
        """
        try:
            kind = check_input_kind(str(data["kind"]))
            schema = None if data.get("schema") is None else FeatureSchema.from_dict(data["schema"])
            names = [data.get("object_names", []), data.get("joint_names", [])]
            if not all(isinstance(n, list) and all(isinstance(s, str) for s in n) for n in names):
                raise TypeError("object_names and joint_names must be lists of strings")
            steps = data.get("steps", 0)
            if isinstance(steps, bool) or not isinstance(steps, int):
                raise TypeError("steps must be an integer")
            return cls(kind=kind, feature_version=str(data["feature_version"]), schema=schema,
                       object_names=tuple(names[0]), joint_names=tuple(names[1]), steps=steps)
        except (KeyError, TypeError) as exc:
            raise HaraInputError(f"The input description is incomplete or malformed ({exc}).") from None

    def require_compatible(self, other: InputSpec, *, source: str = "the model") -> None:
        """Check that inputs described by ``other`` fit what this spec describes.

        Raises
        ------
        HaraInputError
            Naming the first difference: the kind, the feature version, a column, the
            objects, the joints or the number of steps.
        """
        if other.kind != self.kind:
            raise HaraInputError(f"{source} reads {self.kind!r} inputs; these are {other.kind!r}.")
        if other.feature_version != self.feature_version:
            raise HaraInputError(
                f"{source} was trained on features of version {self.feature_version!r}; these are "
                f"{other.feature_version!r}. Train the model again with this hara."
            )
        if self.schema is not None and other.schema is not None:
            self.schema.require_same(other.schema, source=source)
        for what, ours, theirs in (("objects", self.object_names, other.object_names),
                                   ("skeleton joints", self.joint_names, other.joint_names)):
            if ours != theirs:
                raise HaraInputError(f"{source} was trained on a scene with the {what} {list(ours)}; "
                                     f"these inputs have {list(theirs)}.")
        if self.steps != other.steps and other.steps:
            raise HaraInputError(f"{source} reads sequences of {self.steps} steps; these have {other.steps}.")


__all__ = [
    "INPUT_KINDS", "InputSpec", "ModelInputs", "SvmInputs", "check_input_kind", "concat_inputs", "input_count",
    "input_kind_of", "inputs_from_recording", "schema_of_kind", "take_inputs",
]

