"""The quick way of reading Pupil's gaze datums agrees with the careful one, which says what is wrong."""

from __future__ import annotations

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_pupil import datum, gaze_datums, msgpack_values

from hara.capture.pupil.protocol import (
    EYE0_TOPIC,
    GazeDatum,
    PupilDecodeError,
    _gaze_datum,
    _well_formed_gaze_datum,
    decode_message,
    encode_gaze,
    gaze_payload,
)


@given(gaze_datums(), st.data())
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_the_quick_reader_takes_only_what_the_careful_one_takes_and_reads_it_alike(
        value: GazeDatum, data: st.DataObject) -> None:
    payload = gaze_payload(value)
    for _ in range(data.draw(st.integers(0, 3))):
        key = data.draw(st.sampled_from(sorted(payload)))
        inner = payload.get(key)
        if isinstance(inner, list | dict) and inner and data.draw(st.booleans()):
            slot = data.draw(st.sampled_from(sorted(inner, key=str) if isinstance(inner, dict) else range(len(inner))))
            inner[slot] = data.draw(msgpack_values)
        else:
            payload[key] = data.draw(msgpack_values)
    payload = msgpack.unpackb(msgpack.packb(payload, use_bin_type=True), raw=False, strict_map_key=False)
    quick = _well_formed_gaze_datum(value.topic, payload, None)
    try:
        careful = _gaze_datum(value.topic, payload)
    except PupilDecodeError:
        assert quick is None
        return
    assert quick is None or quick == careful


@given(gaze_datums())
@settings(max_examples=100, deadline=None)
def test_what_pupil_capture_writes_is_read_the_quick_way(value: GazeDatum) -> None:
    payload = msgpack.unpackb(encode_gaze(value)[1], raw=False, strict_map_key=False)
    assert _well_formed_gaze_datum(value.topic, payload, None) == value


@pytest.mark.parametrize("topic", [None, EYE0_TOPIC])
def test_the_host_offset_gives_the_host_time(topic: str | None) -> None:
    value = datum() if topic is None else datum(topic)
    frames = encode_gaze(value)
    decoded = decode_message(frames, host_offset_s=100.25)
    assert decoded is not None and decoded.host_time_s == value.timestamp_s + 100.25
    # The careful way (integer numbers, which Pupil does not write) gives the host time too.
    payload = gaze_payload(value)
    payload["confidence"] = 1
    careful = decode_message([frames[0], msgpack.packb(payload)], host_offset_s=-3.0)
    assert careful is not None and careful.host_time_s == value.timestamp_s - 3.0 and careful.confidence == 1.0
    assert decode_message(frames).host_time_s is None  # type: ignore[union-attr]
