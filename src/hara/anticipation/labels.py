"""Which of a model's labels each sampler stands for: the thesis's labels by name, a lab's by a map.

The hand-made samplers (thesis 5.1) make futures of eight activities. A model trained on the
thesis's labels scores them by name (``null`` is the vocabulary's background label). A lab
that names its activities otherwise maps its labels onto the samplers in a small YAML file::

    # samplers.yaml: label -> the sampler whose motion it looks like
    samplers:
      approach: reaching
      grasp: reaching        # several labels may share a sampler: each scores its futures
      put_down: placing
      idle: null

Labels that no sampler stands for get futures from the training data instead
(:class:`FallbackSampler`: the data-driven sampler's replayed motion, for those labels only),
or, without training data, are said to be never anticipated (:attr:`LabelSamplers.uncovered`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hara.anticipation.samplers import ACTIVITIES
from hara.anticipation.state import SceneState
from hara.anticipation.trajectories import Trajectories
from hara.errors import HaraInputError
from hara.labels import LabelVocabulary
from hara.yaml_file import at_line, read_yaml

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SamplerMap:
    """A lab's labels mapped onto the thesis's sampler activities.

    Attributes
    ----------
    activity_of : mapping of str to str
        Label name -> one of :data:`~hara.anticipation.samplers.ACTIVITIES`.
    source : str
        Where the map came from, for messages.
    """

    activity_of: Mapping[str, str] = field(default_factory=dict)
    source: str = "the sampler map"

    def __post_init__(self) -> None:
        for label, activity in self.activity_of.items():
            if activity not in ACTIVITIES:
                raise HaraInputError(f"{self.source}: the label {label!r} is mapped to {activity!r}, which is no "
                                     f"sampler; the samplers are {', '.join(ACTIVITIES)}.")

    @classmethod
    def read(cls, path: str | Path) -> SamplerMap:
        """Read a map file (a ``samplers:`` mapping of label to sampler; see the module's example).

        Raises
        ------
        HaraInputError
            When the file is unreadable, not such a mapping, or names an unknown sampler.
        """
        data = read_yaml(path, what="sampler map")
        if not isinstance(data, dict) or not isinstance(data.get("samplers"), dict) or not data["samplers"]:
            raise HaraInputError(f"{path}: a sampler map needs a 'samplers:' mapping of label to sampler "
                                 f"(one of {', '.join(ACTIVITIES)}).")
        mapping: dict[str, str] = {}
        for label, activity in data["samplers"].items():
            name = "null" if activity is None else activity  # YAML reads a bare `null` as nothing
            if not isinstance(label, str) or not isinstance(name, str):
                raise HaraInputError(f"{at_line(path, data['samplers'], label)}: labels and samplers must be names.")
            mapping[label] = name
        return cls(mapping, source=str(path))


@dataclass(frozen=True)
class LabelSamplers:
    """Which labels of a vocabulary each sampler activity's futures are scored as.

    Attributes
    ----------
    labels_of : dict of str to tuple of int
        Sampler activity -> the label ids its futures stand for (those with at least one).
    uncovered : tuple of str
        Labels (not the background) that no sampler stands for.
    """

    labels_of: dict[str, tuple[int, ...]]
    uncovered: tuple[str, ...]

    @classmethod
    def of(cls, vocabulary: LabelVocabulary, sampler_map: SamplerMap | None = None) -> LabelSamplers:
        """The thesis's labels by name (``null``: the background), then the map's labels.

        Raises
        ------
        HaraInputError
            When the map names a label the vocabulary does not have.
        """
        labels_of: dict[str, list[int]] = {activity: [] for activity in ACTIVITIES}
        mapped = dict(sampler_map.activity_of) if sampler_map is not None else {}
        for label in mapped:
            if label not in vocabulary.names:
                assert sampler_map is not None
                raise HaraInputError(f"{sampler_map.source}: the model has no label {label!r}; its labels are "
                                     f"{', '.join(vocabulary.names)}.")
        for index, name in enumerate(vocabulary.names):
            if name in mapped:
                labels_of[mapped[name]].append(index)
            elif name == vocabulary.background:
                labels_of["null"].append(index)
            elif name in labels_of:
                labels_of[name].append(index)
        covered = {i for ids in labels_of.values() for i in ids}
        uncovered = tuple(name for i, name in enumerate(vocabulary.names)
                          if i not in covered and name != vocabulary.background)
        return cls({a: tuple(ids) for a, ids in labels_of.items() if ids}, uncovered)

    def never_anticipated(self, model_name: str) -> str | None:
        """The one-line note on the labels no sampler stands for (None when every label has one)."""
        if not self.uncovered:
            return None
        return (f"note: {model_name!r}: no sampler makes futures of {', '.join(self.uncovered)}, so they are never "
                "anticipated; map them onto samplers with --sampler-map (docs/own-data.md).")

    @property
    def activities(self) -> tuple[str, ...]:
        """The sampler activities that stand for some label, in sampling order."""
        return tuple(self.labels_of)

    def relabel(self, trajectories: Trajectories, vocabulary: LabelVocabulary) -> Trajectories:
        """The futures with their activities replaced by the label names they stand for.

        A future of an activity that stands for several labels is repeated, once per label; a
        future whose activity is already a label name (the data-driven sampler's) is kept.
        """
        names = vocabulary.names
        rows: list[int] = []
        labels: list[str] = []
        for row, activity in enumerate(trajectories.activities):
            ids = self.labels_of.get(activity)
            if ids is None:
                rows.append(row)
                labels.append(activity)
            else:
                rows.extend([row] * len(ids))
                labels.extend(names[i] for i in ids)
        if rows == list(range(len(trajectories))):
            if tuple(labels) == trajectories.activities:
                return trajectories
            return Trajectories(tuple(labels), trajectories.moves, trajectories.object_index, trajectories.hand,
                                trajectories.times_s, trajectories.poses)
        taken = trajectories.take(rows)
        return Trajectories(tuple(labels), taken.moves, taken.object_index, taken.hand, taken.times_s, taken.poses)


class FallbackSampler:
    """A sampler's futures, plus training motion replayed for the labels it has no futures of.

    Parameters
    ----------
    primary : Sampler
        Usually the thesis's samplers.
    library : MotionLibrary
        The data-driven sampler (:class:`~hara.anticipation.datadriven.MotionLibrary`).
    labels : tuple of str
        The labels to take from ``library`` (its other futures and its null are dropped).
    """

    def __init__(self, primary: object, library: object, labels: tuple[str, ...]) -> None:
        self.primary = primary
        self.library = library
        self.labels = frozenset(labels)

    def __call__(self, state: SceneState, rng: np.random.Generator, times_s: FloatArray, horizon_s: float,
                 activities: tuple[str, ...]) -> Trajectories:
        own = self.primary(state, rng, times_s, horizon_s, activities)  # type: ignore[operator]
        replayed = self.library(state, rng, times_s, horizon_s, activities)  # type: ignore[operator]
        keep = [i for i, a in enumerate(replayed.activities) if a in self.labels]
        return Trajectories.concat([own, replayed.take(keep)], times_s)
