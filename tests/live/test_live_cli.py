"""`hara live` and `hara listen` end to end over 127.0.0.1: the replay equals predict, slow subscribers, the stand-in.

Every process binds to 127.0.0.1 on ports picked free for the test, runs for a bounded time
(--duration, timeouts) and is stopped by the test.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from live_testing import finish, free_port, hara

from hara.features import uniform_sample_times
from hara.live.messages import SCHEMA_VERSION
from hara.live.publish import Publisher, Subscriber
from hara.models import load_model
from hara.recognition import recognize, smoother_for_model
from hara_testing import run_cli


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_cli")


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
    anticipated = [payload for topic, payload in messages if topic == "hara.anticipation"]
    assert len(anticipated) == 30
    three_callers_agree(anticipated, model, model_file, recording, path, folder)


def three_callers_agree(anticipated: list[dict], model, model_file: Path, recording, path: Path,  # noqa: ANN001
                        folder: Path) -> None:
    """`hara live --replay`, `hara predict --anticipate` and the evaluation's loop: the same futures."""
    from hara.anticipation import Anticipator, anticipate_times
    from hara.predictions import read_predictions

    code, _, err = run_cli_subprocess("predict", "--model", model_file, path, "--out", folder / "anticipated",
                                      "--anticipate", "--every", 1)
    assert code == 0, err
    predicted = read_predictions(folder / "anticipated" / f"{path.stem}.predictions.h5").anticipation
    assert predicted is not None
    times = np.array([m["session_time_s"] for m in anticipated])
    np.testing.assert_array_equal(predicted.times_s, times)
    anticipator = Anticipator(model)
    looped = anticipate_times(anticipator, lambda _: recording, np.zeros(times.size, dtype=np.int64), times)
    names = list(model.vocabulary_.names)
    k = anticipator.top_k  # a step may have fewer futures than k: the files pad with -1 and NaN
    live_ids = np.array([[names.index(f["label"]) for f in m["top"]] + [-1] * (k - len(m["top"])) for m in anticipated])
    live_scores = np.array([[f["score"] for f in m["top"]] + [np.nan] * (k - len(m["top"])) for m in anticipated])
    assert (live_ids >= 0).sum() > len(anticipated)  # more than one future a step
    np.testing.assert_array_equal(looped.ids, live_ids)
    np.testing.assert_allclose(looped.scores, live_scores, rtol=1e-12)
    # A predictions file stores float32.
    np.testing.assert_array_equal(predicted.label_ids, live_ids)
    np.testing.assert_array_equal(predicted.scores, live_scores.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(predicted.trajectories, looped.poses.astype(np.float32).astype(np.float64))
    for row, message in enumerate(anticipated):
        for rank, future in enumerate(message["top"]):
            moved = looped.poses[row, rank]
            if future["object_trajectory"] is not None:
                np.testing.assert_allclose(future["object_trajectory"], moved[:, :3], rtol=1e-12)
                np.testing.assert_allclose(future["object_orientations"], moved[:, 3:], rtol=1e-12)
            elif future["hand_trajectory"] is not None:
                np.testing.assert_allclose(future["hand_trajectory"], moved[:, :3], rtol=1e-12)
            np.testing.assert_allclose(future["times_s"], times[row] + predicted.step_times_s, rtol=1e-12)


def run_cli_subprocess(*args: object) -> tuple[int, str, str]:
    return finish(hara(*args), timeout=120.0)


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
    assert "Say where frames come from: --replay SESSION.h5, --natnet HOST, --lsl NAME or --simulate" in bad_input(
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
    assert "--record goes with --natnet or --lsl" in bad_input(capsys, "live", *model, "--replay", path, "--record",
                                                               folder / "out.h5")
    natnet = ("--natnet", "127.0.0.1", "--command-port", free_port(2), "--connect-timeout", 0.3)
    assert f"{path}: already exists; pass --force" in bad_input(capsys, "live", *model, *natnet, "--record", path)
    assert "the folder" in bad_input(capsys, "live", *model, *natnet, "--record", folder / "no" / "out.h5")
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
    (folder / "samplers.yaml").write_text("samplers:\n  approach: reaching\n")
    assert "the model has no label 'approach'" in bad_input(capsys, "live", *model, "--replay", path,
                                                            "--sampler-map", folder / "samplers.yaml")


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


@pytest.mark.slow
def test_the_fallback_model_recognizes_while_gaze_is_missing_and_hands_back_when_it_returns(session, model_file,
                                                                                            live_files, folder):
    import dataclasses

    from hara.data import build_split
    from hara.models import create
    from hara.recording import GazeStream
    from hara.recording_file import write_recording

    recording, _ = session
    fallback = create("svm_nogaze").fit(build_split(live_files / "data").train)  # the data quick_model trained on
    fallback.save(folder / "nogaze.hara-model")
    g = recording.gaze
    keep = (g.times_s < 10.0) | (g.times_s >= 20.0)  # Pupil gone from 10 s to 20 s
    gappy = dataclasses.replace(recording, gaze=GazeStream(g.times_s[keep], g.origins[keep], g.far_points[keep],
                                                           g.confidence[keep]))
    write_recording(folder / "gappy.h5", gappy)
    address = f"tcp://127.0.0.1:{free_port()}"
    with Subscriber(address, receive_high_water_mark=100_000) as subscriber:
        process = hara("live", "--model", model_file, "--fallback-model", folder / "nogaze.hara-model",
                       "--gaze-timeout", 1.0, "--replay", folder / "gappy.h5", "--speed", 0, "--publish", address,
                       "--wait-for-subscriber", 30, "--hwm", 100_000, "--anticipation-rate", 0, "--quiet")
        messages = collect(subscriber, process, limit_s=120.0)
    code, out, err = finish(process)
    assert code == 0, err
    recognized = {round(p["session_time_s"], 3): p for topic, p in messages if topic == "hara.recognition"}
    assert len(recognized) == 300
    models = [recognized[t]["model"] for t in sorted(recognized)]
    fallback_times = [t for t in sorted(recognized) if recognized[t]["model"] == "svm_nogaze"]
    # Gaze missing for longer than the 1 s timeout from 10 s on: the no-gaze model, then back once gaze is there.
    assert fallback_times[0] == pytest.approx(11.0, abs=0.15) and fallback_times[-1] == pytest.approx(20.0, abs=0.15)
    assert models.count("svm_nogaze") == len(fallback_times) and set(models) == {"hgb", "svm_nogaze"}
    assert all(not recognized[t]["inputs"]["gaze"] for t in fallback_times)
    assert recognized[9.5]["inputs"]["gaze"] and recognized[22.0]["inputs"]["gaze"]
    statuses = [p for topic, p in messages if topic == "hara.status"]
    events = [e for s in statuses for e in s["events"]]
    assert any("gaze missing: recognizing with svm_nogaze" in e for e in events)
    assert any("gaze back: recognizing with hgb" in e for e in events)
