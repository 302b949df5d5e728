"""`hara live --lsl MOCAP --lsl GAZE`: Lab Streaming Layer streams as the live source, on this machine only.

As tests/capture/test_lsl.py does, this module names tests/capture/lsl_api.cfg in LSLAPICFG before
pylsl is imported (queries to 127.0.0.1 only, no multicast, a session of its own) and hands the
same to the `hara live` it starts; stream names are unique per run; every wait is bounded.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import uuid
from pathlib import Path
from typing import Any

import pytest
from live_testing import THESIS_SCENE, finish, free_port

from hara.live.publish import Subscriber

CONFIG = Path(__file__).resolve().parents[1] / "capture" / "lsl_api.cfg"
if "pylsl" in sys.modules and os.environ.get("LSLAPICFG") != str(CONFIG):
    pytest.skip("pylsl was imported before this module under another liblsl configuration; these tests run only "
                "under the machine-only tests/capture/lsl_api.cfg", allow_module_level=True)
os.environ["LSLAPICFG"] = str(CONFIG)  # before pylsl is imported, so that liblsl's first use reads it
try:
    importlib.import_module("pylsl")
except (ImportError, RuntimeError, OSError) as error:
    pytest.skip(f"pylsl cannot load liblsl: {error}", allow_module_level=True)


@pytest.mark.slow
def test_lab_streaming_layer_streams_feed_hara_live_with_gaze_and_it_records_them(session, model_file, tmp_path):
    import subprocess

    from hara.cli.capture import LslPublisher
    from hara.recording_file import read_recording

    recording, _ = session
    run = uuid.uuid4().hex[:8]
    names = (f"hara-live-test-mocap-{run}", f"hara-live-test-gaze-{run}")
    address = f"tcp://127.0.0.1:{free_port()}"
    outlets = LslPublisher(recording, speed=1.0, mocap_name=names[0], gaze_name=names[1]).start()
    messages: list[tuple[str, dict[str, Any]]] = []
    try:
        with Subscriber(address) as subscriber:
            live = subprocess.Popen(
                [sys.executable, "-m", "hara", "live", "--model", str(model_file), "--lsl", names[0], "--lsl", names[1],
                 "--scene", str(THESIS_SCENE), "--publish", address, "--anticipation-rate", "0", "--duration", "6",
                 "--quiet", "--record", str(tmp_path / "lsl.h5"), "--stats", str(tmp_path / "stats.json")],
                env={**os.environ, "LSLAPICFG": str(CONFIG)}, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            while live.poll() is None:
                received = subscriber.receive(0.2)
                if received is not None:
                    messages.append(received)
                if len(messages) > 10_000:
                    break
            code, out, err = finish(live, timeout=60.0)
    finally:
        outlets.stop()
    assert code == 0, err
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["source"] == f"lsl {names[0]}, {names[1]}"
    assert stats["frames"] == pytest.approx(6 * 120, rel=0.1) and stats["gaze_samples"] > 6 * 50
    recognized = [p for topic, p in messages if topic == "hara.recognition"]
    assert len(recognized) >= 40  # about 6 s at 10 Hz
    assert all(p["inputs"]["mocap"] for p in recognized)
    assert sum(p["inputs"]["gaze"] for p in recognized) >= 0.5 * len(recognized)  # the gaze stream's, where valid
    statuses = [p for topic, p in messages if topic == "hara.status"]
    assert statuses and all(s["sources"]["gaze"]["alive"] for s in statuses[1:])
    recorded = read_recording(tmp_path / "lsl.h5")
    assert len(recorded) == stats["frames"] and len(recorded.gaze) == stats["gaze_samples"]
    assert stats["record"]["frames"] == stats["frames"]


def test_lsl_refusals(capsys, model_file):
    from hara_testing import run_cli

    def refused(*args: object) -> str:
        code, _, err = run_cli(capsys, "live", "--model", model_file, *args)
        assert code == 2, err
        return err.strip().splitlines()[-1]

    assert "give --scene SCENE.yaml with --lsl" in refused("--lsl", "m")
    assert "at most one gaze stream. Got 3" in refused("--lsl", "a", "--lsl", "b", "--lsl", "c", "--scene",
                                                       THESIS_SCENE)
    assert "name the gaze stream with a second --lsl" in refused("--lsl", "a", "--pupil", "127.0.0.1", "--scene",
                                                                 THESIS_SCENE)
    assert "one of them" in refused("--lsl", "a", "--natnet", "127.0.0.1", "--scene", THESIS_SCENE)
    missing = f"hara-live-test-none-{uuid.uuid4().hex[:8]}"
    assert missing in refused("--lsl", missing, "--scene", THESIS_SCENE, "--connect-timeout", 0.5, "--publish",
                              f"tcp://127.0.0.1:{free_port()}")
