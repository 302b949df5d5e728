"""The Pupil client never queues gaze with the clock offset of another clock: it holds it until measured again."""

from __future__ import annotations

import time

import numpy as np
import zmq
from test_pupil import HOST, PUPIL_OFFSET_S, collect, session, wait_until

from hara.capture.pupil import PupilClient, PupilEvent, PupilServer
from hara.capture.pupil.feed import GazeFeed
from hara.cli.capture import LoopedGaze
from hara.recording import Recording

__all__ = ["session"]  # the fixture, shared with test_pupil
JUMPED_S = 9000.0


def test_gaze_after_pupils_clock_jumps_waits_for_the_new_offset(session: Recording) -> None:
    events: list[PupilEvent] = []
    looped = LoopedGaze(GazeFeed.from_recording(session), session.duration_s)
    with PupilServer(looped, port=0, pupil_clock_offset_s=PUPIL_OFFSET_S) as server, \
            PupilClient(port=server.port, min_confidence=0.0, gather_s=0.05, resync_interval_s=60.0,
                        request_timeout_s=0.5, on_event=events.append) as client:
        assert wait_until(lambda: client.alive, 3.0)
        before = collect(client, 0.3)
        old_offset = server.clock_offset_s
        context = zmq.Context()
        try:  # another program sets Pupil's clock (as Pupil Groups or an LSL relay may), Pupil Remote's "T"
            remote = context.socket(zmq.REQ)
            remote.setsockopt(zmq.LINGER, 0)
            remote.setsockopt(zmq.RCVTIMEO, 2000)
            remote.connect(f"tcp://{HOST}:{server.port}")
            remote.send_string(f"T {JUMPED_S}")
            assert remote.recv_string() == "Timesync successful."
            remote.close()
        finally:
            context.term()
        after = collect(client, 0.6)
        new_offset = server.clock_offset_s
    assert abs(new_offset - old_offset) > 1000.0
    jumped = [d for d in after if d.timestamp_s >= JUMPED_S]
    earlier = [d for d in before + after if d.timestamp_s < JUMPED_S]
    assert len(jumped) > 50 and earlier
    # Each datum carries its own clock's offset (the estimates are within a loaded machine's round trip of the
    # truth; the two offsets lie thousands of seconds apart).
    host = np.array([d.host_time_s for d in jumped])
    np.testing.assert_allclose(host, [d.timestamp_s + new_offset for d in jumped], atol=0.05)
    np.testing.assert_allclose([d.host_time_s for d in earlier], [d.timestamp_s + old_offset for d in earlier],
                               atol=0.05)
    assert client.held >= 1 and client.stats().held == client.held
    assert any(e.kind == "clock" and "measuring its clock again" in e.message for e in events)


def test_a_faster_stand_in_keeps_pupils_clock_at_the_hosts_rate(session: Recording) -> None:
    feed = GazeFeed.from_recording(session)
    with PupilServer(feed, port=0, speed=4.0, pupil_clock_offset_s=PUPIL_OFFSET_S) as server, \
            PupilClient(port=server.port, min_confidence=0.0) as client:
        arrivals: list[float] = []
        received = []
        deadline = time.monotonic() + 5.0  # the session's 2 s take 0.5 s at 4x
        while time.monotonic() < deadline:
            batch = client.poll()
            received += batch
            arrivals += [client.clock()] * len(batch)  # polled every 10 ms: an arrival up to that late
            if server.finished and not batch and received:
                break
            time.sleep(0.01)
        true_offset = server.clock_offset_s
    assert len(received) > 100
    stamps = np.array([d.timestamp_s for d in received])
    # Stamped when due: the session's spacing shrunk 4 times, and on the host clock no later than the arrival.
    sent = {round(t, 6) for t in feed.gaze.timestamps_s}
    session_times = server.session_start_s + (stamps - server.session_start_s - PUPIL_OFFSET_S) * 4.0
    assert np.mean([round(t, 6) in sent for t in session_times]) > 0.99
    host = stamps + true_offset
    assert np.all(host <= np.array(arrivals) + 1e-3) and np.median(np.array(arrivals) - host) < 0.05


def test_a_stall_of_the_client_is_no_jump_of_pupils_clock() -> None:
    client = PupilClient(clock_jump_s=0.5)
    assert not client._clock_jumped(0.005, 0.9)  # the datums waited in the socket while the thread stalled
    assert not client._clock_jumped(0.3, 0.0)  # a burst: within clock_jump_s
    assert client._clock_jumped(-0.001, 0.0)  # Pupil's clock went back
    assert client._clock_jumped(7000.0, 0.01)  # or was set ahead
