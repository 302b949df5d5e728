"""Counters of the live loop's messages: how many, how many steps skipped, and latency percentiles."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class LatencyLog:
    """The newest values of one latency, in milliseconds, in a ring allocated once."""

    def __init__(self, capacity: int = 100_000) -> None:
        self._values = np.full(capacity, np.nan)
        self.count = 0

    def add(self, value_ms: float) -> None:
        self._values[self.count % self._values.size] = value_ms
        self.count += 1

    def values(self, last: int | None = None) -> FloatArray:
        """The newest ``last`` values (all kept ones by default), oldest first."""
        kept = min(self.count, self._values.size)
        take = kept if last is None else min(kept, last)
        index = (self.count - take + np.arange(take)) % self._values.size
        return self._values[index]

    def percentiles(self, last: int | None = None) -> dict[str, float]:
        """p50, p90, p99 and max of the newest ``last`` values, ms (NaN when there are none)."""
        values = self.values(last)
        values = values[np.isfinite(values)]
        if not values.size:
            return {"p50": math.nan, "p90": math.nan, "p99": math.nan, "max": math.nan}
        p50, p90, p99 = np.percentile(values, [50, 90, 99])
        return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "max": float(values.max())}


@dataclass
class StreamCounts:
    """One message kind's counters: published, skipped, and its latencies.

    ``latency`` runs from the arrival that completed a window to the return of ``publish``;
    ``delay`` from the arrival of the step's frame (it includes the wait for gaze).
    """

    published: int = 0
    skipped: int = 0
    #: Of the skipped, steps with no frame at or before them (after a gap in motion capture).
    without_frame: int = 0
    latency: LatencyLog = field(default_factory=LatencyLog)
    delay: LatencyLog = field(default_factory=LatencyLog)
    published_at_status: int = 0
    #: Milliseconds of each stage of a step (window, recognize or sample, rollout, features, score, prior; publish).
    stages: dict[str, LatencyLog] = field(default_factory=dict)

    def stage(self, name: str) -> LatencyLog:
        """The log of one stage's times (made on first use, with room for the newest 10,000)."""
        log = self.stages.get(name)
        if log is None:
            log = self.stages[name] = LatencyLog(capacity=10_000)
        return log

    def stage_percentiles(self, last: int | None = None) -> dict[str, dict[str, float]]:
        """p50, p90, p99 and max of each stage over the newest ``last`` steps, ms, in the order stages came."""
        return {name: log.percentiles(last) for name, log in self.stages.items()}


__all__ = ["LatencyLog", "StreamCounts"]
