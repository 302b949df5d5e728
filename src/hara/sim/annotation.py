"""The simulated annotator: the planned segments as labels, with the annotator's jitter.

Segments of the script become labels (neighbours with the same label joined, slivers of
under a microsecond dropped), and each inner boundary moves by Gaussian noise, never past a
neighbour's middle. A :class:`LabelTracker` takes the planned segments as they come and
tells which labels are final so far, so a session made in chunks carries its labels along;
the labels of a finished session are the same as from all segments at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from hara.labels import LabelVocabulary, Segments

FloatArray = NDArray[np.float64]

#: Segments this short (seconds) are dropped.
SLIVER_S = 1e-6


class LabelTracker:
    """The labels of one session, as final as the planned segments so far allow.

    Parameters
    ----------
    jitter_s : float
        Standard deviation of the boundary noise, seconds (0 for none).
    rng : numpy.random.Generator
        Draws one number per inner boundary, in time order.
    vocabulary : LabelVocabulary, optional
    """

    def __init__(self, jitter_s: float, rng: np.random.Generator, vocabulary: LabelVocabulary | None = None) -> None:
        self.jitter_s = jitter_s
        self.rng = rng
        self.vocabulary = vocabulary or LabelVocabulary()
        # The newest segment waits: it is the last one, whose end moves to the session's end.
        self._waiting: tuple[float, float, str] | None = None
        self._previous_end: float | None = None
        self._kept_label: int | None = None
        self._kept_end = 0.0
        self._run_starts: list[float] = []
        self._run_ids: list[int] = []
        self._end: float | None = None
        self._moved: list[float] = []  # final boundaries with jitter, from the first

    def add(self, segments: Sequence[tuple[float, float, str]]) -> None:
        """Take the next planned segments ``(start_s, end_s, label)``, in time order."""
        for segment in segments:
            if self._waiting is not None:
                self._take(self._waiting[1], self._waiting[2])
            else:
                self._previous_end = self._kept_end = segment[0]
            self._waiting = segment
        self._move_final_boundaries()

    def finish(self, end_s: float) -> None:
        """No more segments: the last one ends at ``end_s``, the session's end."""
        if self._waiting is not None:
            self._take(end_s, self._waiting[2])
            self._waiting = None
        self._end = self._kept_end
        self._move_final_boundaries()

    def _take(self, end_s: float, label: str) -> None:
        assert self._previous_end is not None
        kept = end_s - self._previous_end > SLIVER_S
        self._previous_end = end_s
        if not kept:
            return
        label_id = self.vocabulary.id(label)
        if label_id != self._kept_label:
            self._run_starts.append(self._kept_end)
            self._run_ids.append(label_id)
        self._kept_label, self._kept_end = label_id, end_s

    def _boundaries(self) -> FloatArray:
        """Exact boundaries known so far: the run starts, and the end once finished."""
        return np.array(self._run_starts + ([] if self._end is None else [self._end]), dtype=np.float64)

    def _move_final_boundaries(self) -> None:
        bounds = self._boundaries()
        if bounds.size and not self._moved:
            self._moved.append(float(bounds[0]))
        # Inner boundary k moves once both of its segments are final, that is bound k + 1 is known.
        inner = np.arange(len(self._moved), bounds.size - 1)
        if inner.size and self.jitter_s > 0:
            durations = np.diff(bounds)
            room = 0.45 * np.minimum(durations[inner - 1], durations[inner])
            self._moved.extend(bounds[inner] + np.clip(self.jitter_s * self.rng.standard_normal(inner.size), -room, room))
        elif inner.size:
            self._moved.extend(bounds[inner])
        if self._end is not None and len(self._moved) < bounds.size:
            self._moved.append(float(bounds[-1]))

    def labels(self) -> Segments | None:
        """The final labels so far, with the annotator's jitter; None while none is final."""
        return self._segments(np.array(self._moved, dtype=np.float64))

    def exact_labels(self) -> Segments | None:
        """The same segments as :meth:`labels`, without jitter."""
        return self._segments(self._boundaries()[: len(self._moved)])

    def _segments(self, bounds: FloatArray) -> Segments | None:
        if bounds.size < 2:
            return None
        return Segments(bounds, np.array(self._run_ids[: bounds.size - 1], dtype=np.int64), self.vocabulary)
