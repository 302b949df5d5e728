"""What a split and a model's inputs say before training or scoring: summaries, warnings, refusals.

A lab's own data differs from the thesis's in ways that used to pass silently (issue 18):
a test split with labels that training never saw, a training split without a label of the
vocabulary, model inputs that are all missing because no hand or gaze is tracked, gaze
columns that are all empty so that ``svm`` and ``svm_nogaze`` see the same data. These
functions say so, each in one line; the commands print the lines and put them in reports.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.data.datasets import FILES_SPLIT, Dataset, DatasetSplit
from hara.data.inputs import SVM432, ModelInputs
from hara.errors import HaraInputError
from hara.features.schema import svm_schema
from hara.features.sequences import SequenceInputs
from hara.features.svm import SvmFeatures

#: Warn when more than this fraction of a model's input values are missing.
MOSTLY_MISSING = 0.8

#: The fix for inputs that are missing because nothing tracks the hands (said in refusals and warnings).
STAND_IN_FIX = ("name the hand bodies as joint stand-ins in the scene (skeleton.rigid_bodies: {LHand: ID, "
                "RHand: ID}; see docs/own-data.md, 'What the models need')")


def missing_tracking(columns: tuple[str, ...], valid: np.ndarray) -> str:
    """What to check when most features are missing, from which 684-vector columns are never valid.

    ``valid`` (S, D) over ``columns``. Always the tracking (``hara info``); the fix for hands
    that nothing tracks (:data:`STAND_IN_FIX`) only when no hand column is ever valid (a scene
    that already names its hand bodies needs no such advice); and what is missing throughout
    by name (gaze, the head).
    """
    mask = np.asarray(valid, dtype=bool).reshape(-1, len(columns))
    counts: NDArray[np.int64] = mask.sum(axis=0, dtype=np.int64)
    present = [bool(count > 0) for count in counts.tolist()]

    def seen(part: str) -> bool:
        return any(here for name, here in zip(columns, present, strict=True) if f".{part}" in name)

    hints = ["check the tracking with hara info"]
    if not (seen("lhand_dist") or seen("rhand_dist")):
        hints.append(f"no hand is tracked: if the hands are rigid bodies, {STAND_IN_FIX}")
    lacking = [what for part, what in (("gaze_dist", "gaze"), ("head_dist", "head")) if not seen(part)]
    if lacking:
        hints.append(f"the data has no {' and no '.join(lacking)} (their columns stay missing)")
    return "; ".join(hints)


def split_summary(split: DatasetSplit) -> dict[str, Any]:
    """Plain JSON: per side (``train``, ``test``) the session names, sample count and samples per label."""
    return {side: data.describe() for side, data in (("train", split.train), ("test", split.validation))}


def describe_split(split: DatasetSplit) -> dict[str, Any]:
    """``split.how`` with :func:`split_summary` and :func:`split_warnings` added (``train``, ``test``, ``warnings``)."""
    return {**split.how, **split_summary(split), "warnings": split_warnings(split)}


def split_line(how: Mapping[str, Any]) -> str:
    """One line naming the split, its sessions and samples, and the trimming (from :func:`describe_split`)."""
    kind = str(how.get("split", "time"))
    detail = {"time": f"the first {float(how.get('train_fraction', 0.8)):.0%} of each session trains",
              "session": "held out: " + ", ".join(map(str, how.get("validation_sessions", ()))),
              "actor": "held out: actors " + ", ".join(map(str, how.get("validation_actors", ()))),
              FILES_SPLIT: "--train / --test files"}.get(kind, kind)
    sides = []
    for side in ("train", "test"):
        part = how.get(side)
        if isinstance(part, Mapping):
            sides.append(f"{side} {len(part.get('sessions', ()))} sessions / {part.get('samples', 0)} samples")
    trimmed = how.get("trim_background", True)
    trim = "leading and trailing background trimmed" if trimmed else "background kept (not trimmed)"
    return f"split: {kind} ({detail}); {', '.join(sides)}; {trim}" if sides else f"split: {kind} ({detail}); {trim}"


def split_warnings(split: DatasetSplit) -> list[str]:
    """One line each: test labels that training never saw; labels of the vocabulary training lacks."""
    names = split.train.vocabulary.names
    train_counts, test_counts = split.train.label_counts(), split.validation.label_counts()
    warnings = []
    unseen = np.flatnonzero((test_counts > 0) & (train_counts == 0))
    if unseen.size:
        listed = ", ".join(f"{names[i]} ({test_counts[i]} samples)" for i in unseen)
        warnings.append(f"the test split holds labels that training never saw: {listed}; no model can predict "
                        "them (choose the split with --train / --test, or --split session).")
    absent = [int(i) for i in np.flatnonzero(train_counts == 0) if i not in unseen]
    if absent:
        background = split.train.vocabulary.background
        hint = (" (the background is trimmed from each session's ends; --no-trim-background keeps it)"
                if background in {names[i] for i in absent} and split.how.get("trim_background", True) else "")
        warnings.append(f"training has no samples of the labels {', '.join(names[i] for i in absent)} of the "
                        f"vocabulary{hint}.")
    return warnings


def valid_fraction(inputs: ModelInputs) -> float:
    """The fraction of input values present: columns of vectors (the SVM's, ``relations``, ...), or
    sequence items (objects, joints, gaze); 1.0 for inputs of a kind that marks nothing missing."""
    if isinstance(inputs, SequenceInputs):
        masks = (inputs.objects_valid, inputs.joints_valid, inputs.gaze_valid)
        total = sum(mask.size for mask in masks)
        return float(sum(int(mask.sum()) for mask in masks) / total) if total else 0.0
    valid = getattr(inputs, "valid", None)
    if isinstance(valid, np.ndarray):
        return float(valid.mean()) if valid.size else 0.0
    return 1.0


def check_model_inputs(data: Dataset, *, kind: str, model: str, role: str = "training",
                       elsewhere: Dataset | None = None) -> list[str]:
    """Refuse inputs of ``kind`` that are all missing; a warning line when most are (> 80 %).

    Parameters
    ----------
    data : Dataset
        The samples the model trains or is scored on.
    kind : str
        The model's input kind (``svm684``, ``svm432``, ``sequence``, ...).
    model : str
        The model's name, for the messages.
    role : str
        What ``data`` is ("training", "test"), for the messages.
    elsewhere : Dataset, optional
        The other side of the split (for test data: the training samples). When its inputs
        are not all missing, inputs that are all missing in ``data`` are a warning: what
        tracks the hands exists but was lost there, and the scores say what the model makes
        of no inputs.

    Raises
    ------
    HaraInputError
        When no input value of any sample is present (the message names the fix).
    """
    if len(data) == 0:
        return []
    fraction = valid_fraction(data.inputs(kind))
    if fraction == 0.0:
        if elsewhere is not None and len(elsewhere) and valid_fraction(elsewhere.inputs(kind)) > 0.0:
            return [f"every {kind} input of {model} is missing in the {role} data ({len(data)} samples), though "
                    "not elsewhere: the hands (and gaze) were not tracked there; its scores show the model "
                    "without inputs."]
        what = ("the SVM vector picks its objects by the hands and the gaze, and the data tracks neither"
                if kind.startswith("svm") else "no object, joint or gaze is tracked at the sample times")
        raise HaraInputError(f"Every {kind} input of {model} is missing in the {role} data ({what}): {STAND_IN_FIX}.")
    if fraction < 1.0 - MOSTLY_MISSING:
        return [f"{1.0 - fraction:.0%} of the {kind} input values of {model} are missing in the {role} data; if "
                f"the hands are rigid bodies, {STAND_IN_FIX}."]
    return []


def gaze_missing(data: Dataset) -> bool:
    """Whether the gaze columns of the 684 vector are missing in every sample (no gaze in the data)."""
    if len(data) == 0:
        return False
    vectors = data.inputs("svm684")
    assert isinstance(vectors, SvmFeatures)
    gaze_only = np.ones(len(vectors.schema), dtype=bool)
    gaze_only[vectors.schema.indices(svm_schema(gaze=False).columns)] = False
    return not bool(vectors.valid[:, gaze_only].any())


def input_warnings(data: Dataset, *, kind: str, model: str, role: str = "training",
                   elsewhere: Dataset | None = None) -> list[str]:
    """:func:`check_model_inputs`, and for the SVM vectors a line when the data has no gaze.

    Raises
    ------
    HaraInputError
        As :func:`check_model_inputs`.
    """
    warnings = check_model_inputs(data, kind=kind, model=model, role=role, elsewhere=elsewhere)
    if kind in ("svm684", SVM432.name) and gaze_missing(data):
        warnings.append("the data has no gaze: svm and svm_nogaze see the same data (the gaze columns of the "
                        "684 vector are all missing).")
    return warnings


__all__ = ["MOSTLY_MISSING", "STAND_IN_FIX", "check_model_inputs", "describe_split", "gaze_missing",
           "input_warnings", "missing_tracking", "split_line", "split_summary", "split_warnings", "valid_fraction"]
