"""The live messages on the wire (schema 1, msgpack or JSON) and the ZeroMQ publisher over 127.0.0.1."""

from __future__ import annotations

import json
import math
import time

import msgpack
import numpy as np
import pytest
import zmq

from hara.errors import HaraInputError
from hara.live.messages import (
    SCHEMA_VERSION,
    AnticipatedFuture,
    AnticipationMessage,
    Inputs,
    RecognitionMessage,
    SourceStatus,
    StatusMessage,
    StreamStatus,
    decode,
    encode,
    softmax_confidence,
)
from hara.live.publish import Publisher, Subscriber, check_address

LABELS = ("null", "reaching", "placing")


def recognition() -> RecognitionMessage:
    return RecognitionMessage(session_time_s=12.3, wall_time_s=1.8e9, step=123, model="hgb", labels=LABELS,
                              label_id=1, confidence=0.7, scores=(0.2, 0.7, 0.1), score_kind="probability",
                              posteriors=(0.1, 0.85, 0.05), inputs=Inputs(mocap=True, gaze=False), skipped=2,
                              latency_ms=3.5)


def anticipation() -> AnticipationMessage:
    times = 12.3 + np.array([0.1, 0.2])
    reaching = AnticipatedFuture(label="reaching", label_id=1, score=0.6, object="cup", hand="RHand", times_s=times,
                                 hand_positions=np.array([[0.1, 0.2, 0.9], [0.15, 0.2, np.nan]]),
                                 object_positions=None, object_orientations=None)
    placing = AnticipatedFuture(label="placing", label_id=2, score=0.3, object="cup", hand="RHand", times_s=times,
                                hand_positions=np.zeros((2, 3)), object_positions=np.ones((2, 3)),
                                object_orientations=np.tile([0.0, 0.0, 0.0, 1.0], (2, 1)))
    return AnticipationMessage(session_time_s=12.3, wall_time_s=1.8e9, step=123, model="hgb", horizon_s=1.0,
                               futures=(reaching, placing), inputs=Inputs(mocap=True, gaze=True))


def status() -> StatusMessage:
    source = SourceStatus(alive=False, rate_hz=0.0, received=10, silent_s=math.inf, counters={"dropped": 1})
    stream = StreamStatus(rate_hz=10.0, published=5, skipped=1, latency_ms={"p50": 1.0, "p99": math.nan})
    return StatusMessage(session_time_s=-math.inf, wall_time_s=1.8e9, uptime_s=1.0, model="hgb",
                         fallback_active=False, mocap=source, gaze=None, recognition=stream, anticipation=None,
                         unsent=0, events=("mocap silent for 1.5 s",))


@pytest.mark.parametrize("encoding", ["msgpack", "json"])
def test_every_message_goes_through_either_encoding_with_its_schema(encoding):
    for message in (recognition(), anticipation(), status()):
        payload = decode(encode(message.payload(), encoding))
        assert payload["schema"] == SCHEMA_VERSION and payload["topic"] == message.topic
        assert payload == message.payload()  # plain values only: NaN and infinities are None
    rec = decode(encode(recognition().payload(), encoding))
    assert rec["label"] == "reaching" and rec["scores"] == {"null": 0.2, "reaching": 0.7, "placing": 0.1}
    assert rec["posteriors"]["reaching"] == 0.85 and rec["inputs"] == {"mocap": True, "gaze": False}
    ant = decode(encode(anticipation().payload(), encoding))
    first, second = ant["top"]
    assert first["rank"] == 1 and first["hand_trajectory"] == [[0.1, 0.2, 0.9], [0.15, 0.2, None]]
    assert first["object_trajectory"] is None and second["object_orientations"][0] == [0.0, 0.0, 0.0, 1.0]
    assert first["times_s"] == pytest.approx([12.4, 12.5])
    stat = decode(encode(status().payload(), encoding))
    assert stat["session_time_s"] is None and stat["sources"]["mocap"]["silent_s"] is None
    assert stat["recognition"]["latency_ms"] == {"p50": 1.0, "p99": None} and stat["sources"]["gaze"] is None


def test_json_is_strict_and_floats_come_back_exactly():
    text = encode(anticipation().payload(), "json").decode()
    json.loads(text, parse_constant=lambda name: pytest.fail(f"non-standard JSON constant {name}"))
    value = 0.1 + 0.2
    message = RecognitionMessage(**{**recognition().__dict__, "scores": (value, 0.0, 1.0)})
    for encoding in ("msgpack", "json"):
        assert decode(encode(message.payload(), encoding))["scores"]["null"] == value


def test_bad_payloads_and_encodings_are_refused():
    with pytest.raises(HaraInputError, match="A message is neither msgpack nor JSON"):
        decode(b"\xc1\xc1")
    with pytest.raises(HaraInputError, match="A message is neither msgpack nor JSON"):
        decode(b"{not json")
    with pytest.raises(HaraInputError, match="A message must be a map; got list"):
        decode(msgpack.packb([1, 2]))
    with pytest.raises(HaraInputError, match="Unknown message encoding 'xml'"):
        encode({}, "xml")
    assert softmax_confidence([0.0, math.log(3.0)], 1) == pytest.approx(0.75)


@pytest.mark.parametrize("address", ["127.0.0.1:5556", "tcp://127.0.0.1", "tcp://127.0.0.1:0", "tcp://host:70000",
                                     "udp://127.0.0.1:5556"])
def test_bad_addresses_are_refused(address):
    with pytest.raises(HaraInputError, match="A publish address is tcp://HOST:PORT"):
        check_address(address)


def test_good_addresses_pass():
    for address in ("tcp://127.0.0.1:5556", "tcp://127.0.0.1:*", "ipc:///tmp/hara-live", "inproc://live"):
        assert check_address(address) == address


def test_publisher_settings_and_a_taken_address_are_refused():
    with pytest.raises(HaraInputError, match="Unknown message encoding 'yaml'"):
        Publisher("tcp://127.0.0.1:*", encoding="yaml")
    with pytest.raises(HaraInputError, match="The high-water mark must be at least 1 message. Got 0"):
        Publisher("tcp://127.0.0.1:*", high_water_mark=0)
    with Publisher("tcp://127.0.0.1:*") as first:
        with pytest.raises(HaraInputError, match=rf"{first.address}: cannot publish there"):
            Publisher(first.address)


@pytest.mark.parametrize("encoding", ["msgpack", "json"])
def test_a_subscriber_on_loopback_receives_every_topic(encoding):
    with Publisher("tcp://127.0.0.1:*", encoding=encoding) as publisher, \
            Subscriber(publisher.address) as subscriber:
        assert publisher.address.startswith("tcp://127.0.0.1:")
        assert publisher.wait_for_subscriber(5.0)
        for message in (recognition(), anticipation(), status()):
            assert publisher(message)
        received = [subscriber.receive(5.0) for _ in range(3)]
    assert [r[0] for r in received if r] == ["hara.recognition", "hara.anticipation", "hara.status"]
    assert all(r is not None and r[1]["schema"] == SCHEMA_VERSION for r in received)
    assert publisher.sent == 3 and publisher.unsent == 0


def test_a_subscriber_chooses_topics_and_counts_what_does_not_decode():
    with Publisher("tcp://127.0.0.1:*") as publisher, \
            Subscriber(publisher.address, topics=("hara.status",)) as subscriber:
        assert publisher.wait_for_subscriber(5.0)
        publisher(recognition())
        publisher.send("hara.status", b"\xc1 not a message")
        publisher(status())
        topic, payload = subscriber.receive(5.0) or ("", {})
        assert topic == "hara.status" and payload["uptime_s"] == 1.0
        assert subscriber.bad == 1
        assert subscriber.receive(0.2) is None


def test_a_subscriber_that_reads_nothing_never_blocks_the_publisher():
    # The subscriber's queue and socket buffer are tiny and it never reads: once they are full,
    # the publisher's high-water mark drops the messages for it, and sending never waits.
    context = zmq.Context.instance()
    with Publisher("tcp://127.0.0.1:*", high_water_mark=1) as publisher:
        slow = context.socket(zmq.SUB)
        slow.setsockopt(zmq.RCVHWM, 1)
        slow.setsockopt(zmq.RCVBUF, 4096)
        slow.setsockopt(zmq.LINGER, 0)
        slow.setsockopt(zmq.SUBSCRIBE, b"")
        slow.connect(publisher.address)
        try:
            assert publisher.wait_for_subscriber(5.0)
            payload = bytes(64 * 1024)
            started = time.monotonic()
            for _ in range(2000):  # 128 MB, far more than any buffer on the way holds
                publisher.send("hara.recognition", payload)
            elapsed = time.monotonic() - started
            received = 0
            while slow.poll(200, zmq.POLLIN):
                slow.recv_multipart()
                received += 1
        finally:
            slow.close(0)
    assert elapsed < 10.0
    assert publisher.sent + publisher.unsent == 2000
    assert received < 1000  # most were dropped for the slow subscriber
