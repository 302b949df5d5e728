"""Live recognition and anticipation: ring buffer -> window -> recognize / anticipate -> publish (ZeroMQ).

=====================================================  ================================================
:class:`~hara.live.buffer.LiveBuffer`                  the newest frames and gaze samples, fixed in size
:class:`~hara.live.loop.LiveLoop`                      recognition and anticipation at fixed rates
:func:`~hara.live.sources.replay`                      a session played into a loop (paced, or as fast as possible)
:func:`~hara.live.sources.run_sources`                 live sources (NatNet, Pupil, LSL) polled into a loop
:class:`~hara.live.publish.Publisher`                  ZeroMQ PUB of the messages; :class:`Subscriber` reads them
:mod:`hara.live.messages`                              the messages and their wire form (docs/live.md)
=====================================================  ================================================
"""

from hara.live.buffer import LiveBuffer, window_span
from hara.live.loop import LiveLoop, check_model_fits
from hara.live.messages import (
    ANTICIPATION_TOPIC,
    RECOGNITION_TOPIC,
    SCHEMA_VERSION,
    STATUS_TOPIC,
    AnticipationMessage,
    RecognitionMessage,
    StatusMessage,
    decode,
    encode,
)
from hara.live.publish import DEFAULT_ADDRESS, Publisher, Subscriber
from hara.live.sources import replay, run_sources
from hara.live.stats import LatencyLog

__all__ = [
    "ANTICIPATION_TOPIC", "DEFAULT_ADDRESS", "RECOGNITION_TOPIC", "SCHEMA_VERSION", "STATUS_TOPIC",
    "AnticipationMessage", "LatencyLog", "LiveBuffer", "LiveLoop", "Publisher", "RecognitionMessage",
    "StatusMessage", "Subscriber", "check_model_fits", "decode", "encode", "replay", "run_sources", "window_span",
]
