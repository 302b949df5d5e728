"""The messages `hara live` publishes, and their wire form (schema 1, documented in docs/live.md).

Three topics: ``hara.recognition`` (the activity now, at a fixed rate), ``hara.anticipation``
(the three most likely activities about a second ahead, with the hand and object
trajectories), ``hara.status`` (sources, rates, drops, latency, about once a second). Each
message is a small frozen dataclass; :meth:`payload` is what goes on the wire: a map of
plain values (str, int, float, bool, None, lists, maps) that every message starts with
``"schema": SCHEMA_VERSION``, ``"topic"``, ``"session_time_s"`` and ``"wall_time_s"``.
NaN becomes ``None`` (JSON has no NaN). :func:`encode` writes it as msgpack (the default) or
JSON; :func:`decode` reads either (a JSON payload starts with ``{``, which no msgpack map does).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import msgpack
import numpy as np
import numpy.typing as npt

from hara.errors import HaraInputError

#: The version of the message layout; a consumer checks it before reading anything else.
SCHEMA_VERSION = 1
RECOGNITION_TOPIC = "hara.recognition"
ANTICIPATION_TOPIC = "hara.anticipation"
STATUS_TOPIC = "hara.status"
TOPICS: tuple[str, ...] = (RECOGNITION_TOPIC, ANTICIPATION_TOPIC, STATUS_TOPIC)
ENCODINGS: tuple[str, ...] = ("msgpack", "json")


def _number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _points(values: npt.ArrayLike | None) -> list[list[float | None]] | None:
    """Rows of numbers as lists (NaN as None); None stays None."""
    if values is None:
        return None
    rows = np.asarray(values, dtype=np.float64)
    return [[_number(v) for v in row] for row in rows.tolist()]


@dataclass(frozen=True)
class Inputs:
    """Which inputs a prediction had: a recent motion-capture frame, and gaze at that frame."""

    mocap: bool
    gaze: bool

    def payload(self) -> dict[str, bool]:
        return {"mocap": self.mocap, "gaze": self.gaze}


@dataclass(frozen=True)
class RecognitionMessage:
    """The activity at one step of the fixed-rate grid.

    Attributes
    ----------
    session_time_s : float
        The step's time ``t_k = t_0 + k / rate``, seconds from the session start.
    wall_time_s : float
        When the message was made, seconds since the Unix epoch.
    step : int
        ``k``.
    model : str
        The recognizer that scored it (the fallback's name while it stands in).
    labels : tuple of str
        The vocabulary, in score order.
    label_id : int
        The predicted label: arg-max of the posterior (smoothed) or of the scores.
    confidence : float
        The posterior of the label when smoothed; its probability for a probability model;
        the softmax of the decision values otherwise.
    scores : tuple of float
        The model's per-label scores.
    score_kind : str
        "probability" or "decision".
    posteriors : tuple of float or None
        The online smoother's belief per label, when smoothed.
    inputs : Inputs
    skipped : int
        Steps skipped since the previous message (the loop fell behind and took the newest).
    latency_ms : float
        From the arrival of the frame or sample that completed the window to making this message.
    """

    topic: ClassVar[str] = RECOGNITION_TOPIC
    session_time_s: float
    wall_time_s: float
    step: int
    model: str
    labels: tuple[str, ...]
    label_id: int
    confidence: float
    scores: tuple[float, ...]
    score_kind: str
    posteriors: tuple[float, ...] | None
    inputs: Inputs
    skipped: int = 0
    latency_ms: float = math.nan

    @property
    def label(self) -> str:
        return self.labels[self.label_id]

    def payload(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA_VERSION, "topic": self.topic, "session_time_s": self.session_time_s,
            "wall_time_s": self.wall_time_s, "step": self.step, "model": self.model, "label": self.label,
            "label_id": self.label_id, "confidence": _number(self.confidence),
            "scores": {name: _number(v) for name, v in zip(self.labels, self.scores, strict=True)},
            "score_kind": self.score_kind,
            "posteriors": None if self.posteriors is None else {
                name: _number(v) for name, v in zip(self.labels, self.posteriors, strict=True)},
            "inputs": self.inputs.payload(), "skipped": self.skipped, "latency_ms": _number(self.latency_ms),
        }


@dataclass(frozen=True)
class AnticipatedFuture:
    """One of the best futures: an activity, its score and what moves.

    Attributes
    ----------
    label : str
    label_id : int
    score : float
        The scorer's score of ``label`` for the rolled-out future (a log score when a prior weighs it).
    object : str or None
        The object the activity is about (None for null and reaching nothing in particular).
    hand : str or None
        The moving hand's joint.
    times_s : ndarray, shape (F,)
        Session times of the trajectory steps (after the message's ``session_time_s``).
    hand_positions : ndarray, shape (F, 3), or None
        The hand's positions, world frame, metres.
    object_positions, object_orientations : ndarray, shape (F, 3) and (F, 4), or None
        The moving object's positions and quaternions (x, y, z, w).
    """

    label: str
    label_id: int
    score: float
    object: str | None
    hand: str | None
    times_s: npt.NDArray[np.float64]
    hand_positions: npt.NDArray[np.float64] | None
    object_positions: npt.NDArray[np.float64] | None
    object_orientations: npt.NDArray[np.float64] | None

    def payload(self, rank: int) -> dict[str, Any]:
        return {"rank": rank, "label": self.label, "label_id": self.label_id, "score": _number(self.score),
                "object": self.object, "hand": self.hand, "times_s": [float(t) for t in self.times_s],
                "hand_trajectory": _points(self.hand_positions),
                "object_trajectory": _points(self.object_positions),
                "object_orientations": _points(self.object_orientations)}


@dataclass(frozen=True)
class AnticipationMessage:
    """The best futures from one step of the anticipation grid, best first."""

    topic: ClassVar[str] = ANTICIPATION_TOPIC
    session_time_s: float
    wall_time_s: float
    step: int
    model: str
    horizon_s: float
    futures: tuple[AnticipatedFuture, ...]
    inputs: Inputs
    skipped: int = 0
    latency_ms: float = math.nan

    def payload(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA_VERSION, "topic": self.topic, "session_time_s": self.session_time_s,
            "wall_time_s": self.wall_time_s, "step": self.step, "model": self.model, "horizon_s": self.horizon_s,
            "top": [future.payload(rank) for rank, future in enumerate(self.futures, start=1)],
            "inputs": self.inputs.payload(), "skipped": self.skipped, "latency_ms": _number(self.latency_ms),
        }


@dataclass(frozen=True)
class SourceStatus:
    """One input stream as the status reports it.

    Attributes
    ----------
    alive : bool
        Something arrived within the loop's silence limit.
    rate_hz : float
        Items per second since the previous status.
    received : int
        Items taken into the buffer so far.
    silent_s : float
        Seconds since the newest item arrived (inf before the first).
    counters : Mapping of str to int
        The source's own counters (received, dropped, bad packets, reconnects, ...).
    """

    alive: bool
    rate_hz: float
    received: int
    silent_s: float
    counters: Mapping[str, int] = field(default_factory=dict)

    def payload(self) -> dict[str, Any]:
        return {"alive": self.alive, "rate_hz": _number(self.rate_hz), "received": self.received,
                "silent_s": _number(self.silent_s), "counters": dict(self.counters)}


@dataclass(frozen=True)
class StreamStatus:
    """One message kind as the status reports it: achieved rate, counts, latency percentiles (ms)."""

    rate_hz: float
    published: int
    skipped: int
    latency_ms: Mapping[str, float]
    #: Per stage of a step (window, recognize / sample, rollout, features, score, prior, publish): p50, p90, p99, max.
    stages_ms: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    def payload(self) -> dict[str, Any]:
        return {"rate_hz": _number(self.rate_hz), "published": self.published, "skipped": self.skipped,
                "latency_ms": {k: _number(v) for k, v in self.latency_ms.items()},
                "stages_ms": {stage: {k: _number(v) for k, v in values.items()}
                              for stage, values in self.stages_ms.items()}}


@dataclass(frozen=True)
class StatusMessage:
    """How the live loop is doing (about once a second, and once at the end)."""

    topic: ClassVar[str] = STATUS_TOPIC
    session_time_s: float
    wall_time_s: float
    uptime_s: float
    model: str
    fallback_active: bool
    mocap: SourceStatus
    gaze: SourceStatus | None
    recognition: StreamStatus
    anticipation: StreamStatus | None
    unsent: int
    events: tuple[str, ...] = ()

    def payload(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA_VERSION, "topic": self.topic, "session_time_s": _number(self.session_time_s),
            "wall_time_s": self.wall_time_s, "uptime_s": self.uptime_s, "model": self.model,
            "fallback_active": self.fallback_active,
            "sources": {"mocap": self.mocap.payload(), "gaze": None if self.gaze is None else self.gaze.payload()},
            "recognition": self.recognition.payload(),
            "anticipation": None if self.anticipation is None else self.anticipation.payload(),
            "unsent": self.unsent, "events": list(self.events),
        }


#: What the live loop publishes.
Message = RecognitionMessage | AnticipationMessage | StatusMessage


def encode(payload: Mapping[str, Any], encoding: str = "msgpack") -> bytes:
    """A message payload as bytes: msgpack (default) or compact JSON.

    Raises
    ------
    HaraInputError
        For an unknown encoding.
    """
    if encoding == "msgpack":
        return bytes(msgpack.packb(payload, use_bin_type=True))
    if encoding == "json":
        return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode("utf-8")
    raise HaraInputError(f"Unknown message encoding {encoding!r}; the encodings are {', '.join(ENCODINGS)}.")


def decode(data: bytes) -> dict[str, Any]:
    """A payload from :func:`encode` (either encoding) as a dict.

    Raises
    ------
    HaraInputError
        When the bytes are neither a msgpack map nor a JSON object.
    """
    try:
        value = json.loads(data) if data[:1] == b"{" else msgpack.unpackb(data, raw=False)
    except (ValueError, msgpack.UnpackException) as exc:
        raise HaraInputError(f"A message is neither msgpack nor JSON ({exc}).") from None
    if not isinstance(value, dict):
        raise HaraInputError(f"A message must be a map; got {type(value).__name__}.")
    return value


def softmax_confidence(scores: Sequence[float], label_id: int) -> float:
    """The softmax of decision values at ``label_id`` (what a decision model's confidence is)."""
    values = np.asarray(scores, dtype=np.float64)
    shifted = np.exp(values - values.max())
    return float(shifted[label_id] / shifted.sum())


__all__ = ["ANTICIPATION_TOPIC", "ENCODINGS", "RECOGNITION_TOPIC", "SCHEMA_VERSION", "STATUS_TOPIC", "TOPICS",
           "AnticipatedFuture", "AnticipationMessage", "Inputs", "Message", "RecognitionMessage", "SourceStatus",
           "StatusMessage", "StreamStatus", "decode", "encode", "softmax_confidence"]
