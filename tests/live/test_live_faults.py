"""`hara live` under faults (issue 16), over 127.0.0.1: Motive killed for 5 s, Pupil never started,
a subscriber that reads nothing for 30 s, garbage on the data port. It keeps publishing, reports
each on ``hara.status`` and never crashes.

Every process binds to 127.0.0.1 on ports picked free for the test, runs for a bounded time and
is stopped by the test (SIGTERM, which `hara live` takes as the end of the run).
"""

from __future__ import annotations

import json
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zmq
from live_testing import THESIS_SCENE, finish, free_port, hara, live_session, resident_mb, wait_until

from hara.capture.natnet import NatNetDecodeError, decode, encode
from hara.capture.natnet.client import NatNetClient
from hara.capture.natnet.scene_frames import RecordingFeed
from hara.capture.natnet.server import NatNetServer
from hara.live.publish import DEFAULT_SEND_BUFFER_BYTES, Subscriber
from hara_testing import run_cli


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_faults")


def serve_natnet(path: Path, command: int, data: int) -> Any:
    return hara("serve", "natnet", "--from", path, "--command-port", command, "--data-port", data, "--duration", 90)


@pytest.mark.slow
def test_motive_killed_for_5_s_and_restarted_is_reported_and_recognition_resumes(session, model_file, folder):
    _, path = session
    command, data = free_port(2), free_port(2)
    address = f"tcp://127.0.0.1:{free_port()}"
    server = serve_natnet(path, command, data)
    statuses: list[dict[str, Any]] = []
    recognized: list[tuple[float, dict[str, Any]]] = []
    killed_at = restarted_at = None
    try:
        time.sleep(1.0)
        with Subscriber(address) as subscriber:
            live = hara("live", "--model", model_file, "--natnet", "127.0.0.1", "--command-port", command,
                        "--data-port", data, "--scene", THESIS_SCENE, "--publish", address, "--anticipation-rate", 2,
                        "--duration", 60, "--quiet", "--stats", folder / "restart-stats.json")
            deadline = time.monotonic() + 70.0
            while time.monotonic() < deadline and live.poll() is None:
                received = subscriber.receive(0.2)
                now = time.monotonic()
                if received is not None:
                    topic, payload = received
                    if topic == "hara.recognition":
                        recognized.append((now, payload))
                    elif topic == "hara.status":
                        statuses.append(payload)
                if killed_at is None and len(recognized) >= 2 and now - recognized[0][0] >= 3.0:
                    server.send_signal(signal.SIGKILL)  # Motive goes away without a word
                    server.wait(10)
                    killed_at = now
                elif killed_at is not None and restarted_at is None and now - killed_at >= 5.0:
                    server = serve_natnet(path, command, data)  # ... and comes back on the same ports
                    restarted_at = now
                elif restarted_at is not None and sum(t > restarted_at for t, _ in recognized) >= 30:
                    break  # 3 s of recognition after the restart
            live.send_signal(signal.SIGTERM)
            code, out, err = finish(live)
    finally:
        finish(server, timeout=0)
    assert code == 0, err
    assert killed_at is not None and restarted_at is not None
    before = [p for t, p in recognized if t < killed_at]
    after = [p for t, p in recognized if t > restarted_at]
    assert len(before) >= 20 and len(after) >= 30  # recognition resumed after Motive came back
    assert after[0]["session_time_s"] - before[-1]["session_time_s"] >= 4.5  # ... on the session clock, past the gap
    assert after[0]["skipped"] >= 40  # the steps of the gap are skipped (no frames), not computed from stale data
    assert all(p["inputs"]["mocap"] for p in before + after[1:])  # (the first after the gap may have no frame yet)
    alive = [s["sources"]["mocap"]["alive"] for s in statuses]
    assert alive[0] and False in alive and True in alive[alive.index(False):]  # alive, then down, then back
    events = [event for s in statuses for event in s["events"]]
    assert any("mocap silent" in e for e in events) and any("mocap back" in e for e in events)
    assert statuses[-1]["sources"]["mocap"]["counters"]["reconnects"] >= 1
    assert all(s["recognition"]["rate_hz"] is not None for s in statuses)  # a status a second, also while down
    stats = json.loads((folder / "restart-stats.json").read_text())
    assert stats["recognition"]["published"] == len(recognized)
    assert stats["anticipation"]["published"] >= 10  # anticipation went on too (a step with no frame yet is skipped)


@pytest.mark.slow
def test_pupil_never_started_recognizes_without_gaze_and_says_so(session, model_file, folder):
    _, path = session
    command, data, pupil = free_port(2), free_port(2), free_port()  # nothing ever listens on the Pupil port
    address = f"tcp://127.0.0.1:{free_port()}"
    recorded = folder / "pupil-missing.h5"
    server = serve_natnet(path, command, data)
    messages: list[tuple[str, dict[str, Any]]] = []
    try:
        time.sleep(1.0)
        with Subscriber(address) as subscriber:
            live = hara("live", "--model", model_file, "--natnet", "127.0.0.1", "--command-port", command,
                        "--data-port", data, "--pupil", f"127.0.0.1:{pupil}", "--scene", THESIS_SCENE,
                        "--publish", address, "--anticipation-rate", 2, "--duration", 8, "--quiet",
                        "--record", recorded, "--stats", folder / "pupil-stats.json")
            deadline = time.monotonic() + 40.0
            while time.monotonic() < deadline and live.poll() is None:
                received = subscriber.receive(0.2)
                if received is not None:
                    messages.append(received)
            code, out, err = finish(live)
    finally:
        finish(server, timeout=0)
    assert code == 0, err
    assert "no answer from Pupil Capture" in err
    recognized = [p for topic, p in messages if topic == "hara.recognition"]
    anticipated = [p for topic, p in messages if topic == "hara.anticipation"]
    statuses = [p for topic, p in messages if topic == "hara.status"]
    assert len(recognized) >= 40 and len(anticipated) >= 5  # about 7 s at 10 Hz and 2 Hz
    assert all(p["inputs"] == {"mocap": True, "gaze": False} for p in recognized + anticipated)
    assert all(s["sources"]["gaze"]["alive"] is False and s["sources"]["gaze"]["received"] == 0 for s in statuses)
    assert all(s["sources"]["mocap"]["alive"] for s in statuses[:-1])
    assert any("gaze never arrived" in e for s in statuses for e in s["events"])
    # --record wrote the frames the loop took, as they came (Motive's frame numbers beside them).
    from hara.recording_file import read_recording

    stats = json.loads((folder / "pupil-stats.json").read_text())
    session_file = read_recording(recorded)
    assert len(session_file) == stats["frames"] > 700 and len(session_file.gaze) == 0
    assert stats["record"] == {"path": str(recorded), "frames": stats["frames"], "gaze_samples": 0}


def _undecodable(packet: bytes) -> bool:
    try:
        decode(packet, (4, 1))
    except NatNetDecodeError:
        return True
    return False


def test_garbage_on_the_data_port_is_counted_and_skipped(session, model_file, folder, capsys, monkeypatch):
    recording, _ = session
    clients: list[NatNetClient] = []
    start = NatNetClient.start

    def start_and_keep(self: NatNetClient) -> NatNetClient:
        clients.append(self)
        return start(self)

    monkeypatch.setattr(NatNetClient, "start", start_and_keep)
    rng = np.random.default_rng(0)
    good = encode(RecordingFeed(recording).frame_at(0), (4, 1))
    junk = [bytes(rng.integers(0, 256, int(n), dtype=np.uint8)) for n in rng.integers(1, 300, 60)]
    junk += [good[: int(n)] for n in rng.integers(4, len(good) - 1, 20)]  # truncated frames
    junk = [j for j in junk if _undecodable(j)]
    sent = threading.Event()

    def send_garbage() -> None:
        if not wait_until(lambda: bool(clients) and clients[0].frames_received > 120, 20.0):
            return
        client = clients[0]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            for k, packet in enumerate(junk):  # where unicast frames arrive, and the data socket
                sender.sendto(packet, client.command_address if k % 2 else client.data_address)
                time.sleep(0.005)
        sent.set()

    feed = RecordingFeed(recording, loop=True)
    with NatNetServer(feed, command_port=0, data_port=0) as server:
        thread = threading.Thread(target=send_garbage, daemon=True)
        thread.start()
        stats_path = folder / "garbage-stats.json"
        code, out, err = run_cli(capsys, "live", "--model", model_file, "--natnet", "127.0.0.1", "--command-port",
                                 server.command_port, "--data-port", server.data_port, "--scene", THESIS_SCENE,
                                 "--publish", f"tcp://127.0.0.1:{free_port()}", "--anticipation-rate", 0,
                                 "--duration", 6, "--quiet", "--stats", stats_path)
        thread.join(5.0)
    assert code == 0, err
    assert sent.is_set() and clients[0].last_error is None
    assert "malformed packet" in err
    stats = json.loads(stats_path.read_text())
    mocap = stats["final_status"]["sources"]["mocap"]
    assert mocap["counters"]["bad"] == len(junk) and mocap["alive"]
    # Frames kept coming through the garbage, and recognition kept its rate.
    assert stats["frames"] >= 0.8 * 120 * stats["uptime_s"]
    assert stats["recognition"]["published"] + stats["recognition"]["skipped"] >= 0.8 * 10 * stats["uptime_s"]


@pytest.mark.slow
def test_a_subscriber_that_reads_nothing_for_30_s_neither_slows_the_loop_nor_grows_its_memory(model_file, folder):
    (folder / "long").mkdir(exist_ok=True)
    _, path = live_session(folder / "long", duration_s=40.0, seed=4)
    address = f"tcp://127.0.0.1:{free_port()}"
    context = zmq.Context.instance()
    stuck = context.socket(zmq.SUB)
    for option, value in ((zmq.RCVHWM, 1), (zmq.RCVBUF, 4096), (zmq.LINGER, 0)):
        stuck.setsockopt(option, value)
    stuck.setsockopt(zmq.SUBSCRIBE, b"hara.")
    stuck.connect(address)
    arrivals: list[float] = []
    stop = threading.Event()

    def read_all() -> None:  # a subscriber that keeps up, beside the stuck one
        with Subscriber(address, topics=("hara.recognition",)) as reader:
            while not stop.is_set():
                if reader.receive(0.2) is not None:
                    arrivals.append(time.monotonic())

    reader = threading.Thread(target=read_all, daemon=True)
    reader.start()
    memory: dict[str, float] = {}
    try:
        live = hara("live", "--model", model_file, "--replay", path, "--speed", 1, "--duration", 33,
                    "--publish", address, "--json", "--hwm", 5, "--anticipation-rate", 5, "--rate", 20,
                    "--wait-for-subscriber", 30, "--quiet", "--stats", folder / "stuck-stats.json")
        assert wait_until(lambda: len(arrivals) >= 1, 40.0)
        first = arrivals[0]
        time.sleep(max(0.0, first + 3.0 - time.monotonic()))
        memory["3 s"] = resident_mb(live.pid)
        time.sleep(max(0.0, first + 30.0 - time.monotonic()))  # the stuck subscriber has read nothing for 30 s
        memory["30 s"] = resident_mb(live.pid)
        code, out, err = finish(live, timeout=30.0)
        stuck_received = stuck_bytes = 0
        while stuck.poll(500, zmq.POLLIN):
            stuck_bytes += sum(len(frame) for frame in stuck.recv_multipart())
            stuck_received += 1
    finally:
        stop.set()
        reader.join(5.0)
        stuck.close(0)
    assert code == 0, err
    stats = json.loads((folder / "stuck-stats.json").read_text())
    recognition = stats["recognition"]
    # The loop kept its rate all along: 20 Hz in every 5 s of the 30 s, at the subscriber that keeps up.
    times = np.asarray(arrivals) - first
    counts = np.histogram(times, bins=np.arange(0.0, 30.1, 5.0))[0]
    assert counts.min() >= 0.8 * 20 * 5, counts
    assert recognition["published"] >= 0.9 * 20 * 30 and recognition["skipped"] <= 0.05 * recognition["published"]
    # What the stuck one was not sent was dropped for it (the high-water mark), not queued in the process.
    published = recognition["published"] + stats["anticipation"]["published"] + stats["status_messages"]
    assert stuck_received < 0.5 * published, (stuck_received, stuck_bytes, published)
    # ... at most the high-water mark and the kernel's buffers (the publisher's send buffer, doubled by
    # Linux, and the subscriber's), whatever the published volume.
    assert stuck_bytes <= 2 * DEFAULT_SEND_BUFFER_BYTES + 5 * 4096 + 64 * 1024, stuck_bytes
    assert memory["30 s"] - memory["3 s"] < 20.0, memory
