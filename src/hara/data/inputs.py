"""What a recognizer reads: its *input kind*, one object per kind, and the inputs of each kind.

===========  =====================================  ======================  ========
kind         inputs (one row per sample time)        computed by             reach
===========  =====================================  ======================  ========
``svm684``   :class:`~hara.features.SvmFeatures`    :func:`svm_features`    1.0 s
``svm432``   the same without gaze (432 columns)     ``gaze=False``          1.0 s
``sequence`` :class:`~hara.features.SequenceInputs` :func:`sequence_inputs` 1.0 s
``relations`` a column per relation of the scene     :func:`relation_features` 1.0 s
``positions`` positions and 0.25 s velocities        ``kind="positions"``     1.0 s
===========  =====================================  ======================  ========

An :class:`InputKind` knows how to compute its inputs from a recording at sample times
(:meth:`~InputKind.compute`), how to take rows and concatenate them, how to describe them
(:meth:`~InputKind.spec_of`, the :class:`InputSpec` a model file stores) and how far back
before a sample time it reads (:attr:`~InputKind.reach_s`). A model names its kind
(``model.input_kind``), so the window a live source must keep comes from the model:
:func:`input_window` cuts it. A new kind is one subclass and one :func:`register_input_kind`.

A dataset (:class:`hara.data.Dataset`) gives inputs with ``dataset.inputs(kind)``; a live
window or any recording with ``kind.compute(recording, times)``, so a model never knows
where its inputs came from.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from hara.errors import HaraInputError
from hara.features.compiled import svm_features_compiled
from hara.features.frames import LAGS_S
from hara.features.relations import RELATION_LAGS_S, relation_features
from hara.features.schema import FEATURE_VERSION, FeatureSchema, svm_schema
from hara.features.sequences import SEQUENCE_STEP_S, SEQUENCE_STEPS, SequenceInputs, sequence_inputs
from hara.features.svm import SvmFeatures
from hara.recording import GAZE_MAX_GAP_S, GazeStream, Recording

#: The inputs of any kind.
ModelInputs: TypeAlias = SvmFeatures | SequenceInputs

#: How much further back than its inputs read a window starts: the frame at or before the
#: oldest time read lies up to a frame period earlier, and the gaze at that frame is
#: interpolated from a sample up to GAZE_MAX_GAP_S before it (seconds).
WINDOW_MARGIN_S = 0.2


class InputKind(ABC):
    """One kind of model input: computes, slices and describes its inputs.

    Attributes
    ----------
    name : str
        The kind's name in model files and on the command line.
    reach_s : float
        How far before a sample time its inputs read (seconds): the oldest frame read lies
        at or before ``t - reach_s``.
    """

    name: str = ""
    reach_s: float = 0.0
    #: One line for lists of kinds.
    summary: str = ""

    @abstractmethod
    def compute(self, recording: Recording, sample_times_s: npt.ArrayLike) -> ModelInputs:
        """The inputs at ``sample_times_s`` (S,) of a recording or a live window.

        Raises
        ------
        HaraInputError
            For bad sample times.
        """

    @abstractmethod
    def accepts(self, inputs: object) -> bool:
        """Whether ``inputs`` are of this kind."""

    @abstractmethod
    def spec_of(self, inputs: ModelInputs) -> InputSpec:
        """What a model file stores about inputs of this kind."""

    #: The kind these inputs are cheaply made from (see :meth:`derive`), if any.
    derived_from: str | None = None

    def derive(self, source: ModelInputs) -> ModelInputs:
        """These inputs made from inputs of the kind :attr:`derived_from`, for the same samples."""
        raise NotImplementedError(f"{self.name!r} inputs are not made from other inputs")

    def empty(self) -> ModelInputs:
        """Inputs of no samples.

        Raises
        ------
        HaraInputError
            When a kind needs a scene to shape even no samples.
        """
        raise HaraInputError(f"There are no samples to compute {self.name!r} inputs for.")

    def take(self, inputs: ModelInputs, rows: npt.ArrayLike) -> ModelInputs:
        """The rows ``rows`` (an integer index array or a boolean mask) of inputs of this kind."""
        return self._check(inputs).take(rows)

    def concat(self, parts: Sequence[ModelInputs]) -> ModelInputs:
        """Rows of several inputs of this kind, one after the other.

        Raises
        ------
        HaraInputError
            When ``parts`` is empty, or the parts differ in schema, objects or joints.
        """
        if not parts:
            raise HaraInputError(f"Cannot concatenate an empty list of {self.name!r} inputs.")
        checked = [self._check(p) for p in parts]
        return type(checked[0]).concat(checked)  # type: ignore[arg-type]

    def _check(self, inputs: object) -> ModelInputs:
        if not self.accepts(inputs):
            raise HaraInputError(f"These are not {self.name!r} inputs ({describe_inputs(inputs)}).")
        assert isinstance(inputs, (SvmFeatures, SequenceInputs))
        return inputs

    def __repr__(self) -> str:
        return f"<input kind {self.name}>"


class SvmKind(InputKind):
    """The SVM vector: 684 columns with gaze, 432 without (thesis Table 4.1)."""

    reach_s = max(LAGS_S)

    def __init__(self, *, gaze: bool) -> None:
        self.gaze = gaze
        self.schema = svm_schema(gaze=gaze)
        self.name = self.schema.name  # svm684 or svm432
        self.summary = f"the SVM vector of {len(self.schema)} columns{'' if gaze else ' (no gaze)'}"
        self.derived_from = None if gaze else "svm684"

    def compute(self, recording: Recording, sample_times_s: npt.ArrayLike) -> SvmFeatures:
        # The compiled kernels (the NumPy reference, svm_features, where they cannot run); float32 is what models read.
        return svm_features_compiled(recording, sample_times_s, gaze=self.gaze).as_float32()

    def accepts(self, inputs: object) -> bool:
        return isinstance(inputs, SvmFeatures) and inputs.schema.name == self.name

    def spec_of(self, inputs: ModelInputs) -> InputSpec:
        assert isinstance(inputs, SvmFeatures)
        return InputSpec(kind=self.name, feature_version=inputs.schema.version, schema=inputs.schema)

    def derive(self, source: ModelInputs) -> SvmFeatures:
        assert isinstance(source, SvmFeatures) and not self.gaze
        return source.without_gaze()  # a column selection

    def empty(self) -> SvmFeatures:
        return SvmFeatures.from_values(np.zeros((0, len(self.schema)), dtype=np.float32), gaze=self.gaze)


class SequenceKind(InputKind):
    """Per-step poses of every object and joint and the gaze ray, 11 steps over the last second (thesis 4.2)."""

    name = "sequence"
    reach_s = (SEQUENCE_STEPS - 1) * SEQUENCE_STEP_S
    summary = f"{SEQUENCE_STEPS} steps of raw poses and gaze, {SEQUENCE_STEP_S * 1000:.0f} ms apart"

    def compute(self, recording: Recording, sample_times_s: npt.ArrayLike) -> SequenceInputs:
        return sequence_inputs(recording, sample_times_s)

    def accepts(self, inputs: object) -> bool:
        return isinstance(inputs, SequenceInputs)

    def spec_of(self, inputs: ModelInputs) -> InputSpec:
        assert isinstance(inputs, SequenceInputs)
        return InputSpec(kind=self.name, object_names=tuple(inputs.object_names),
                         joint_names=tuple(inputs.joint_names), steps=int(inputs.step_times_s.shape[1]))


class RelationKind(InputKind):
    """A vector with a column for every hand-object and object-object relation of the scene
    (``relations``), or the plain baseline's positions and velocities (``positions``); see
    :mod:`hara.features.relations`. The columns depend on the scene; the model file keeps them."""

    reach_s = max(RELATION_LAGS_S)

    def __init__(self, name: str, summary: str) -> None:
        self.name = name
        self.summary = summary

    def compute(self, recording: Recording, sample_times_s: npt.ArrayLike) -> SvmFeatures:
        return relation_features(recording, sample_times_s, kind=self.name).as_float32()

    def accepts(self, inputs: object) -> bool:
        return isinstance(inputs, SvmFeatures) and inputs.schema.name == self.name

    def spec_of(self, inputs: ModelInputs) -> InputSpec:
        assert isinstance(inputs, SvmFeatures)
        return InputSpec(kind=self.name, feature_version=inputs.schema.version, schema=inputs.schema)


SVM684 = SvmKind(gaze=True)
SVM432 = SvmKind(gaze=False)
SEQUENCE = SequenceKind()
RELATIONS = RelationKind("relations", "every hand-object and object-object relation and its changes over 0.25-1 s")
POSITIONS = RelationKind("positions", "hand and object positions and their 0.25 s velocities (the plain baseline)")

_KINDS: dict[str, InputKind] = {}


def register_input_kind(kind: InputKind) -> InputKind:
    """Make ``kind`` known by its name (model files and ``dataset.inputs(name)`` find it).

    Raises
    ------
    ValueError
        When another kind has the name (a programming error).
    """
    existing = _KINDS.get(kind.name)
    if existing is not None and existing is not kind:
        raise ValueError(f"the input kind name {kind.name!r} is taken by {existing!r}")
    _KINDS[kind.name] = kind
    return kind


for _kind in (SVM684, SVM432, SEQUENCE, RELATIONS, POSITIONS):
    register_input_kind(_kind)


def input_kinds() -> tuple[InputKind, ...]:
    """Every known kind, in registration order."""
    return tuple(_KINDS.values())


def input_kind(kind: InputKind | str) -> InputKind:
    """The kind named ``kind`` (a kind passes through).

    Raises
    ------
    HaraInputError
        For an unknown name, naming the kinds.
    """
    if isinstance(kind, InputKind):
        return kind
    found = _KINDS.get(str(kind))
    if found is None:
        raise HaraInputError(f"Unknown input kind {kind!r}; the kinds are {', '.join(_KINDS)}.")
    return found


def kind_of(inputs: object) -> InputKind:
    """The kind of some inputs.

    Raises
    ------
    HaraInputError
        When no known kind accepts them.
    """
    for kind in _KINDS.values():
        if kind.accepts(inputs):
            return kind
    raise HaraInputError(f"Model inputs must be of a known input kind ({', '.join(_KINDS)}). "
                         f"Got {describe_inputs(inputs)} instead.")


def describe_inputs(inputs: object) -> str:
    if isinstance(inputs, SvmFeatures):
        return f"SVM features of the schema {inputs.schema.name!r}"
    return type(inputs).__name__


def input_window(recording: Recording, time_s: float, reach_s: float) -> Recording:
    """The stretch of ``recording`` that inputs at ``time_s`` read, reaching ``reach_s`` back.

    Inputs computed on it at ``time_s`` equal those of the whole recording: it holds the frames
    and gaze samples from ``reach_s`` plus :data:`WINDOW_MARGIN_S` before ``time_s``, and the gaze
    up to the first valid sample after ``time_s`` (at least ``2 * GAZE_MAX_GAP_S`` of it), which
    decides the interpolation at ``time_s``: after a blink that sample is far away, and without
    it the window would hold the last sample where the whole recording has no gaze.
    """
    gaze = recording.gaze
    start_s, end_s = time_s - reach_s - WINDOW_MARGIN_S, time_s + 2.0 * GAZE_MAX_GAP_S
    window = recording.window(start_s, end_s)
    first = int(np.searchsorted(gaze.times_s, time_s, side="right"))
    block = 32
    while first < len(gaze):  # look ahead a block at a time: a blink lasts some samples, not the session
        rows = slice(first, first + block)
        valid = np.isfinite(gaze.origins[rows]).all(axis=1) & np.isfinite(gaze.far_points[rows]).all(axis=1) \
            & np.isfinite(gaze.times_s[rows]) & (gaze.confidence[rows] > 0.0)
        if valid.any():
            needed = first + int(np.argmax(valid))
            if gaze.times_s[needed] >= end_s:  # beyond the frames' end: the gaze stream reaches further
                rows = slice(int(np.searchsorted(gaze.times_s, start_s, side="left")), needed + 1)
                window = dataclasses.replace(window, gaze=GazeStream(
                    gaze.times_s[rows].copy(), gaze.origins[rows].copy(), gaze.far_points[rows].copy(),
                    gaze.confidence[rows].copy()))
            break
        first += block
    return window


@dataclass(frozen=True)
class InputSpec:
    """What a model was trained on, as stored in its file.

    Attributes
    ----------
    kind : str
        The input kind's name.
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
        """The spec of some inputs.

        Raises
        ------
        HaraInputError
            When they are of no known kind.
        """
        return kind_of(inputs).spec_of(inputs)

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
            When a key is missing or has the wrong type, or the kind is unknown.
        """
        try:
            kind = input_kind(str(data["kind"])).name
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
    "SEQUENCE", "SVM432", "SVM684", "WINDOW_MARGIN_S", "InputKind", "InputSpec", "ModelInputs", "SequenceKind",
    "SvmKind", "input_kind", "input_kinds", "input_window", "kind_of", "register_input_kind",
]
