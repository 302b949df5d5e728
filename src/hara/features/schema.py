"""Names of the SVM vector's columns (thesis Table 4.1, decoded in DESIGN.md 5).

The 684 vector has nine primary slots, ``gaze1..3`` (the objects nearest the gaze ray),
``lhand1..3`` and ``rhand1..3`` (nearest each hand). Each slot has 76 columns::

    {slot}.props.{property}                 8   the primary's 0/1 properties
    {slot}.{feature}, .d250, .d500, .d1000  20  feature in angle, gaze_dist, head_dist,
                                                lhand_dist, rhand_dist, with temporal changes
    {slot}.ref{k}.props.{property}          8   for each of the 3 nearest other objects:
    {slot}.ref{k}.dist[.dXXX]               4   corner distance and its changes,
    {slot}.ref{k}.angle[.dXXX]              4   angle between top normals and its changes

The 432 vector (no gaze) keeps the six hand slots and drops every ``gaze_dist`` column:
6 x (8 + 16 + 3 x 16) = 432. A model records :attr:`FeatureSchema.columns` and
:data:`FEATURE_VERSION` so that it can check it is given what it was trained on.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.features.frames import LAGS_S
from hara.scene import PROPERTIES

#: Changes whenever any feature's definition or the vector's layout changes; caches and
#: model files compare it.
FEATURE_VERSION = "hara-features-1"

#: Primary slot groups, in vector order: nearest to the gaze ray, the left hand, the right hand.
PRIMARY_GROUPS: tuple[str, ...] = ("gaze", "lhand", "rhand")
PRIMARIES_PER_GROUP = 3
REFERENCES_PER_PRIMARY = 3
#: Per-primary features, in vector order.
OBJECT_FEATURE_NAMES: tuple[str, ...] = ("angle", "gaze_dist", "head_dist", "lhand_dist", "rhand_dist")
#: Per-reference features, in vector order.
PAIR_FEATURE_NAMES: tuple[str, ...] = ("dist", "angle")
#: Column suffixes of the temporal changes, one per lag of :data:`LAGS_S`.
CHANGE_SUFFIXES: tuple[str, ...] = tuple(f"d{round(lag * 1000)}" for lag in LAGS_S)


@dataclass(frozen=True)
class FeatureSchema:
    """The names of a feature matrix's columns and the feature version they belong to.

    Attributes
    ----------
    name : str
        ``"svm684"`` or ``"svm432"`` (``"svm"`` and the length).
    columns : tuple of str
        One name per column, in column order.
    version : str
        :data:`FEATURE_VERSION` of the code that made the features.
    """

    name: str
    columns: tuple[str, ...]
    version: str = FEATURE_VERSION

    def __len__(self) -> int:
        return len(self.columns)

    def index(self, column: str) -> int:
        """Position of ``column``.

        Raises
        ------
        HaraInputError
            When the schema has no such column.
        """
        try:
            return self.columns.index(column)
        except ValueError:
            raise HaraInputError(
                f"The feature schema {self.name!r} has no column {column!r}; columns look like "
                f"{self.columns[0]!r}."
            ) from None

    def indices(self, columns: Iterable[str]) -> NDArray[np.int64]:
        """Positions of several columns, shape (K,); raises like :meth:`index`."""
        lookup = {name: i for i, name in enumerate(self.columns)}
        out = []
        for column in columns:
            if column not in lookup:
                self.index(column)
            out.append(lookup[column])
        return np.array(out, dtype=np.int64)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for a model file or JSON."""
        return {"name": self.name, "version": self.version, "columns": list(self.columns)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FeatureSchema:
        """The inverse of :meth:`to_dict`.

        Raises
        ------
        HaraInputError
            When a key is missing or has the wrong type.
        """
        columns = data.get("columns")
        if (not isinstance(data.get("name"), str) or not isinstance(data.get("version"), str)
                or not isinstance(columns, Sequence) or not all(isinstance(c, str) for c in columns)):
            raise HaraInputError(
                "A feature schema needs 'name' and 'version' (strings) and 'columns' (a list of strings). "
                f"Got the keys {sorted(data)} instead."
            )
        return cls(name=data["name"], columns=tuple(columns), version=data["version"])

    def require_same(self, other: FeatureSchema, *, source: str = "the model") -> None:
        """Check that features made with ``other`` fit a model trained with this schema.

        Raises
        ------
        HaraInputError
            When the versions or the columns differ; the message names the first difference.
        """
        if other.version != self.version:
            raise HaraInputError(
                f"{source} was trained on features of version {self.version!r}; these are {other.version!r}."
            )
        if other.columns != self.columns:
            mismatch = next(
                (i for i, (a, b) in enumerate(zip(self.columns, other.columns, strict=False)) if a != b),
                min(len(self.columns), len(other.columns)),
            )
            expected = self.columns[mismatch] if mismatch < len(self.columns) else "(end)"
            got = other.columns[mismatch] if mismatch < len(other.columns) else "(end)"
            raise HaraInputError(
                f"{source} was trained on {len(self.columns)} feature columns; these have {len(other.columns)}, "
                f"and column {mismatch} is {got!r} instead of {expected!r}."
            )


def slot_names(*, gaze: bool = True) -> tuple[str, ...]:
    """The primary slots in vector order: ``gaze1..3`` (with gaze), ``lhand1..3``, ``rhand1..3``."""
    groups = PRIMARY_GROUPS if gaze else PRIMARY_GROUPS[1:]
    return tuple(f"{group}{k}" for group in groups for k in range(1, PRIMARIES_PER_GROUP + 1))


def _with_changes(base: str) -> list[str]:
    return [base] + [f"{base}.{suffix}" for suffix in CHANGE_SUFFIXES]


@lru_cache(maxsize=2)
def svm_schema(*, gaze: bool = True) -> FeatureSchema:
    """The columns of the 684 vector (``gaze=True``) or of the 432 vector without gaze."""
    features = OBJECT_FEATURE_NAMES if gaze else tuple(f for f in OBJECT_FEATURE_NAMES if f != "gaze_dist")
    columns: list[str] = []
    for slot in slot_names(gaze=gaze):
        columns += [f"{slot}.props.{prop}" for prop in PROPERTIES]
        for feature in features:
            columns += _with_changes(f"{slot}.{feature}")
        for k in range(1, REFERENCES_PER_PRIMARY + 1):
            columns += [f"{slot}.ref{k}.props.{prop}" for prop in PROPERTIES]
            for feature in PAIR_FEATURE_NAMES:
                columns += _with_changes(f"{slot}.ref{k}.{feature}")
    return FeatureSchema(name=f"svm{len(columns)}", columns=tuple(columns))
