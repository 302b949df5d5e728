"""`hara live` and `hara listen` end to end over 127.0.0.1: the replay equals predict, slow subscribers, the stand-in.

Every process binds to 127.0.0.1 on ports picked free for the test, runs for a bounded time
(--duration, timeouts) and is stopped by the test.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zmq
from live_testing import THESIS_SCENE, free_port, live_session, quick_model

from hara.features import uniform_sample_times
from hara.live.messages import SCHEMA_VERSION
from hara.live.publish import Publisher, Subscriber
from hara.models import load_model
from hara.recognition import recognize, smoother_for_model
from hara.recording import Recording
from hara_testing import run_cli


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_cli")


@pytest.fixture(scope="module")
def session(folder: Path) -> tuple[Recording, Path]:
    return live_session(folder, duration_s=30.0, seed=1)


@pytest.fixture(scope="module")
def model_file(folder: Path) -> Path:
    return quick_model(folder)[1]


def hara(*args: object) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "hara", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def finish(process: subprocess.Popen[bytes], timeout: float = 30.0) -> tuple[int, str, str]:
    if process.poll() is None and timeout <= 0:
        process.send_signal(signal.SIGTERM)
    try:
        out, err = process.communicate(timeout=max(timeout, 10.0))
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return int(process.returncode), out.decode(), err.decode()


def collect(subscriber: Subscriber, process: subprocess.Popen[bytes], *, limit_s: float) -> list[tuple[str, dict]]:
    """Messages until the process has ended and nothing more comes (at most ``limit_s``)."""
    messages: list[tuple[str, dict]] = []
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        received = subscriber.receive(0.5)
        if received is not None:
            messages.append(received)
        elif process.poll() is not None:
            break
    return messages


@pytest.mark.slow
def test_a_replay_as_fast_as_possible_publishes_what_predict_writes(session, model_file, folder):
    recording, path = session
    address = f"tcp://127.0.0.1:{free_port()}"
    with Subscriber(address, receive_high_water_mark=100_000) as subscriber:
        process = hara("live", "--model", model_file, "--replay", path, "--speed", 0, "--publish", address,
                       "--wait-for-subscriber", 30, "--hwm", 100_000, "--anticipation-rate", 1, "--quiet",
                       "--stats", folder / "replay-stats.json")
        messages = collect(subscriber, process, limit_s=120.0)
    code, out, err = finish(process)
    assert code == 0, err
    assert "published 300 recognition, 30 anticipation" in out
    topics = {topic for topic, _ in messages}
    assert topics == {"hara.recognition", "hara.anticipation", "hara.status"}
    assert all(payload["schema"] == SCHEMA_VERSION and payload["topic"] == topic for topic, payload in messages)
    recognized = [payload for topic, payload in messages if topic == "hara.recognition"]
    model = load_model(model_file)
    times = uniform_sample_times(recording, 10.0)
    expected = recognize(model, recording, times, smoother=smoother_for_model(model).online(score_kind=model.score_kind))
    names = list(model.vocabulary_.names)
    np.testing.assert_array_equal([m["session_time_s"] for m in recognized], times)
    scores = np.array([[m["scores"][name] for name in names] for m in recognized])
    np.testing.assert_allclose(scores, expected.scores, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal([names.index(m["label"]) for m in recognized], expected.label_ids)
    assert [m["label_id"] for m in recognized] == list(expected.label_ids)
    stats = json.loads((folder / "replay-stats.json").read_text())
    assert stats["recognition"]["published"] == 300 and stats["recognition"]["skipped"] == 0
    assert stats["peak_rss_mb"] > 0 and stats["cpu_s"] > 0
    # ... and what `hara predict --smooth online` writes for the session, frame for frame.
    from hara.cli.app import app
    from hara.predictions import read_predictions

    if "predict" not in app.commands:
        pytest.skip("hara predict is not there yet")
    code, _, err = run_cli_subprocess("predict", "--model", model_file, path, "--out", folder / "predicted",
                                      "--smooth", "online")
    assert code == 0, err
    predicted = read_predictions(folder / "predicted" / f"{path.stem}.predictions.h5").recognition
    assert predicted is not None
    np.testing.assert_array_equal(predicted.times_s, [m["session_time_s"] for m in recognized])
    np.testing.assert_allclose(predicted.scores, scores, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(predicted.label_ids, [m["label_id"] for m in recognized])
    np.testing.assert_allclose(predicted.confidence, [m["confidence"] for m in recognized], rtol=1e-9)


def run_cli_subprocess(*args: object) -> tuple[int, str, str]:
    return finish(hara(*args), timeout=120.0)


@pytest.mark.slow
def test_a_subscriber_that_reads_nothing_for_5_s_does_not_hold_the_loop_up(session, model_file, folder):
    _, path = session
    address = f"tcp://127.0.0.1:{free_port()}"
    slow = zmq.Context.instance().socket(zmq.SUB)
    slow.setsockopt(zmq.RCVHWM, 1)
    slow.setsockopt(zmq.RCVBUF, 4096)
    slow.setsockopt(zmq.LINGER, 0)
    slow.setsockopt(zmq.SUBSCRIBE, b"hara.")
    slow.connect(address)
    try:
        process = hara("live", "--model", model_file, "--replay", path, "--speed", 1, "--duration", 7,
                       "--publish", address, "--json", "--hwm", 2, "--wait-for-subscriber", 30, "--quiet",
                       "--stats", folder / "slow-stats.json")
        time.sleep(5.0 + 2.0)  # start-up, then 5 s and more of reading nothing
        received = []
        while slow.poll(1000, zmq.POLLIN):
            received.append(slow.recv_multipart())
    finally:
        slow.close(0)
    code, out, err = finish(process)
    assert code == 0, err
    stats = json.loads((folder / "slow-stats.json").read_text())
    recognition = stats["recognition"]
    # The loop kept its rate: every step of the 7 s was computed or (on a busy machine) skipped as stale.
    assert recognition["published"] + recognition["skipped"] >= 60
    assert recognition["published"] >= 35 and stats["uptime_s"] < 9.0
    assert all(frames[1][:1] == b"{" for frames in received)  # --json
    steps = [json.loads(frames[1])["step"] for frames in received if frames[0] == b"hara.recognition"]
    # What reached it came in order; what ZeroMQ could not queue for it is lost to it alone (the
    # publisher drops at its high-water mark: test_live_publish sends enough to see that).
    assert steps and steps == sorted(steps) and len(steps) <= recognition["published"]


@pytest.mark.slow
def test_the_stand_in_motive_into_hara_live_and_a_source_that_stops(session, model_file, folder):
    _, path = session
    command, data, pupil = free_port(2), free_port(2), free_port()  # UDP ports; Pupil Capture never starts
    address = f"tcp://127.0.0.1:{free_port()}"
    server = hara("serve", "natnet", "--from", path, "--command-port", command, "--data-port", data, "--duration", 60)
    statuses: list[dict[str, Any]] = []
    arrivals: list[float] = []
    try:
        time.sleep(1.0)
        with Subscriber(address) as subscriber:
            live = hara("live", "--model", model_file, "--natnet", "127.0.0.1", "--command-port", command,
                        "--data-port", data, "--pupil", f"127.0.0.1:{pupil}", "--scene", THESIS_SCENE,
                        "--publish", address, "--anticipation-rate", 2, "--duration", 16, "--quiet",
                        "--stats", folder / "natnet-stats.json")
            deadline = time.monotonic() + 40.0
            stopped_at = None
            while time.monotonic() < deadline and live.poll() is None:
                received = subscriber.receive(0.5)
                if received is None:
                    continue
                topic, payload = received
                if topic == "hara.recognition" and stopped_at is None:
                    arrivals.append(time.monotonic())
                elif topic == "hara.status":
                    statuses.append(payload)
                if stopped_at is None and len(arrivals) >= 2 and arrivals[-1] - arrivals[0] >= 5.0:
                    server.send_signal(signal.SIGTERM)  # Motive goes away
                    stopped_at = time.monotonic()
    finally:
        finish(server, timeout=0)
    code, out, err = finish(live)
    assert code == 0, err
    rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    assert 6.0 <= rate <= 11.0  # about the set 10 Hz (a busy machine skips a few steps)
    alive = [s["sources"]["mocap"]["alive"] for s in statuses]
    assert alive[0] is True and alive[-1] is False  # the stop is reported
    assert all(s["sources"]["gaze"]["alive"] is False for s in statuses)  # Pupil Capture never answered
    assert any("mocap silent" in event for s in statuses for event in s["events"])
    stats = json.loads((folder / "natnet-stats.json").read_text())
    assert stats["source"] == "natnet 127.0.0.1" and stats["anticipation"]["published"] > 0


def test_hara_listen_prints_one_message_a_line(capsys):
    with Publisher("tcp://127.0.0.1:*") as publisher:
        stop = threading.Event()

        def publish() -> None:
            step = 0
            while not stop.is_set():
                publisher.send("hara.status", json.dumps({"schema": 1, "step": step}).encode())
                publisher.send("hara.recognition", json.dumps({"schema": 1, "step": step}).encode())
                step += 1
                stop.wait(0.05)

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        try:
            code, out, err = run_cli(capsys, "listen", publisher.address, "--topic", "hara.status", "--count", 3,
                                     "--duration", 20)
        finally:
            stop.set()
            thread.join(5.0)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 3 and all(line.startswith("hara.status {") for line in lines)
    assert json.loads(lines[0].partition(" ")[2])["schema"] == 1


def test_hara_listen_stops_after_its_duration(capsys):
    code, out, _ = run_cli(capsys, "listen", f"tcp://127.0.0.1:{free_port()}", "--duration", 0.3)
    assert code == 0 and out == ""


def bad_input(capsys, *args: object) -> str:  # noqa: ANN001
    code, _, err = run_cli(capsys, *args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("hara: error: ")
    return lines[-1]


def test_bad_input_gets_one_line_and_exit_status_2(capsys, session, model_file, folder):
    recording, path = session
    model = ("--model", model_file)
    assert "Say where frames come from: --replay SESSION.h5, --natnet HOST or --simulate" in bad_input(
        capsys, "live", *model)
    assert "Say where frames come from" in bad_input(capsys, "live", *model, "--replay", path, "--simulate")
    assert "--pupil goes with --natnet" in bad_input(capsys, "live", *model, "--replay", path, "--pupil", "127.0.0.1")
    assert "--model takes the recognizer and at most one anticipation scorer. Got 3" in bad_input(
        capsys, "live", *model, *model, *model, "--replay", path)
    assert "A publish address is tcp://HOST:PORT" in bad_input(capsys, "live", *model, "--replay", path, "--publish",
                                                               "127.0.0.1:5556")
    assert str(folder / "missing.h5") in bad_input(capsys, "live", *model, "--replay", folder / "missing.h5")
    assert str(path) in bad_input(capsys, "live", "--model", path, "--replay", path)  # a session is no model
    assert "the folder" in bad_input(capsys, "live", *model, "--replay", path, "--stats", folder / "no" / "s.json")
    from hara.recording_file import write_recording

    write_recording(folder / "one.h5", recording.window(0.0, 0.005))
    assert "the session has 1 frames; a replay needs at least 2" in bad_input(capsys, "live", *model, "--replay",
                                                                              folder / "one.h5")
    with Publisher("tcp://127.0.0.1:*") as taken:
        assert "cannot publish there" in bad_input(capsys, "live", *model, "--replay", path, "--publish",
                                                   taken.address)
    command, data = free_port(2), free_port(2)
    assert "no answer from Motive within 0.3 s" in bad_input(
        capsys, "live", *model, "--natnet", "127.0.0.1", "--command-port", command, "--data-port", data,
        "--connect-timeout", 0.3, "--publish", f"tcp://127.0.0.1:{free_port()}")
    assert "A publish address is tcp://HOST:PORT" in bad_input(capsys, "listen", "localhost:5556")


def test_a_short_replay_in_process_writes_strict_stats(capsys, session, model_file, folder):
    _, path = session
    stats_path = folder / "short-stats.json"
    code, out, err = run_cli(capsys, "live", "--model", model_file, "--replay", path, "--speed", 0, "--duration", 1,
                             "--anticipation-rate", 0, "--smooth", "none", "--publish",
                             f"tcp://127.0.0.1:{free_port()}", "--quiet", "--stats", stats_path)
    assert code == 0, err
    assert out.startswith("published ") and "0 anticipation" in out
    stats = json.loads(stats_path.read_text(), parse_constant=lambda name: pytest.fail(f"JSON constant {name}"))
    assert stats["anticipation"] is None and stats["recognition"]["published"] > 0
    assert stats["source"] == f"replay {path}" and stats["final_status"]["schema"] == SCHEMA_VERSION
