"""A short live replay over 127.0.0.1 and its latency line: how `hara demo` ends.

:func:`live_trial` plays a session into a :class:`~hara.live.loop.LiveLoop` at ``speed`` times
real time for a few seconds, publishing recognition (smoothed online) on a ZeroMQ socket bound to
127.0.0.1 with a subscriber in the same process, and returns what it measured: messages
published and received, steps skipped, the achieved rate and the latency percentiles (from
the arrival of the frame or gaze sample that completed a window to the return of the send).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from hara.errors import HaraInputError
from hara.live.loop import LiveLoop
from hara.live.publish import Publisher, Subscriber
from hara.live.sources import replay
from hara.models.base import Recognizer
from hara.recognition import smoother_for_model
from hara.recording import Recording

#: Messages the trial's sockets queue (the subscriber reads after the replay).
_QUEUE = 100_000


@dataclass(frozen=True)
class TrialOutcome:
    """What :func:`live_trial` measured.

    Attributes
    ----------
    session : str
    model : str
    speed : float
    address : str
        Where it published (tcp://127.0.0.1:PORT).
    published, received, skipped : int
        Recognition messages sent, read back by the subscriber, and steps skipped (the loop fell behind).
    elapsed_s : float
        Wall-clock seconds of the replay.
    latency_ms : dict of str to float
        p50, p90, p99 and max of the recognition latency, ms.
    """

    session: str
    model: str
    speed: float
    address: str
    published: int
    received: int
    skipped: int
    elapsed_s: float
    latency_ms: dict[str, float]

    @property
    def rate_hz(self) -> float:
        """Recognition messages per wall-clock second."""
        return self.published / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def line(self) -> str:
        """One line for a terminal."""
        return (f"live replay of {self.session} at {self.speed:g}x through {self.address} ({self.model}): "
                f"{self.published} recognition messages in {self.elapsed_s:.1f} s ({self.rate_hz:.0f} Hz, "
                f"{self.skipped} skipped, {self.received} received); latency p50 {self.latency_ms['p50']:.1f} ms, "
                f"p99 {self.latency_ms['p99']:.1f} ms")


def live_trial(model: Recognizer, recording: Recording, *, speed: float = 5.0, duration_s: float = 3.0,
               session: str = "the session") -> TrialOutcome:
    """Replay ``recording`` live for ``duration_s`` seconds at ``speed`` times real time over 127.0.0.1.

    Raises
    ------
    HaraInputError
        When ``speed`` or ``duration_s`` is not positive, or the recording has fewer than 2 frames.
    """
    if not speed > 0 or not duration_s > 0:
        raise HaraInputError(f"A live trial needs a positive speed and duration. Got speed {speed!r}, duration "
                             f"{duration_s!r} instead.")
    if len(recording) < 2:
        raise HaraInputError(f"A live trial needs a session of at least 2 frames. Got {len(recording)}.")
    smoother = smoother_for_model(model).online(score_kind=model.score_kind)
    with Publisher("tcp://127.0.0.1:*", high_water_mark=_QUEUE) as publisher, \
            Subscriber(publisher.address, topics=("hara.recognition",), receive_high_water_mark=_QUEUE) as subscriber:
        publisher.wait_for_subscriber(2.0)
        loop = LiveLoop(model, recording.scene, smoother=smoother, publish=publisher,
                        expects_gaze=len(recording.gaze) > 0, start_time_unix=recording.start_time_unix)
        loop.warm_up()  # as hara live does: a first run's compilation is no part of the replay
        started = time.monotonic()
        try:
            replay(loop, recording, speed=speed, duration_s=duration_s)
        finally:
            loop.close()
        elapsed = time.monotonic() - started
        received = 0
        while received < loop.recognition.published and subscriber.receive(0.5) is not None:
            received += 1
    return TrialOutcome(session=session, model=model.name, speed=speed, address=publisher.address,
                        published=loop.recognition.published, received=received, skipped=loop.recognition.skipped,
                        elapsed_s=elapsed, latency_ms=loop.recognition.latency.percentiles())


__all__ = ["TrialOutcome", "live_trial"]
