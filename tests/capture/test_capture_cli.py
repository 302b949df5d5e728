"""`hara serve` + `hara record` over loopback: the recorded session holds what the stand-in sent.

Every process binds to 127.0.0.1 on ports picked free for the test, runs for a bounded time
and is stopped by the test.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hara.recording_file import read_recording
from hara.sim import simulate_session

pytestmark = pytest.mark.slow


def free_ports(count: int) -> list[int]:
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    try:
        for sock in sockets:
            sock.bind(("127.0.0.1", 0))
        return [sock.getsockname()[1] for sock in sockets]
    finally:
        for sock in sockets:
            sock.close()


def hara(*args: object, **kwargs: object) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "hara", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, **kwargs)  # type: ignore[call-overload]


def stop(process: subprocess.Popen[bytes], timeout: float = 10.0) -> tuple[str, str]:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=timeout)
    return out.decode(), err.decode()


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("serve") / "served.h5"
    from hara.recording_file import write_recording

    write_recording(path, simulate_session(duration_s=20.0, seed=7))
    return path


def test_record_from_the_stand_in_motive_gets_its_frames(session, tmp_path):
    command, data = free_ports(2)
    server = hara("serve", "natnet", "--from", session, "--command-port", command, "--data-port", data,
                  "--duration", 30)
    try:
        time.sleep(1.0)
        out = tmp_path / "recorded.h5"
        recorder = subprocess.run([sys.executable, "-m", "hara", "record", "--natnet", "127.0.0.1", "--command-port",
                                   str(command), "--data-port", str(data), "--duration", "4", "--out", str(out),
                                   "--scene", str(Path(__file__).resolve().parents[2] / "src/hara/data/thesis_scene.yaml")],
                                  capture_output=True, timeout=30)
        assert recorder.returncode == 0, recorder.stderr.decode()
        assert "wrote" in recorder.stdout.decode() and "0 dropped" in recorder.stdout.decode()
    finally:
        stop(server)
    recorded, served = read_recording(out), read_recording(session)
    assert len(recorded) == pytest.approx(4 * 120, rel=0.05)
    assert np.all(np.diff(recorded.times_s) > 0)
    # The poses are the served session's, as float32, frames in order from some frame on.
    first = recorded.object_poses[0]
    start = int(np.argmin(np.nanmax(np.abs(served.object_poses - first), axis=(1, 2))))
    rows = (start + np.arange(len(recorded))) % len(served)
    np.testing.assert_array_equal(recorded.object_poses, served.object_poses[rows].astype(np.float32))
    np.testing.assert_array_equal(recorded.joint_poses, served.joint_poses[rows].astype(np.float32))
    info = json.loads(subprocess.run([sys.executable, "-m", "hara", "info", str(out), "--json"], capture_output=True,
                                     timeout=60, check=True).stdout)
    assert info["frames"] == len(recorded)


def wait_for(path: Path, text: str, timeout_s: float = 30.0) -> None:
    """Wait until the file (a process's stderr) holds ``text``."""
    deadline = time.monotonic() + timeout_s
    while text not in path.read_text(errors="replace"):
        assert time.monotonic() < deadline, f"{text!r} not seen in {path.read_text(errors='replace')!r}"
        time.sleep(0.1)


def test_a_stand_in_restarted_mid_recording_is_survived_and_the_gap_shows(session, tmp_path):
    command, data = free_ports(2)
    out, log = tmp_path / "gap.h5", tmp_path / "record.log"
    server = hara("serve", "natnet", "--from", session, "--command-port", command, "--data-port", data)
    with log.open("w") as stderr:
        recorder = subprocess.Popen([sys.executable, "-m", "hara", "record", "--natnet", "127.0.0.1", "--command-port",
                                     str(command), "--data-port", str(data), "--duration", "12", "--out", str(out)],
                                    stdout=subprocess.PIPE, stderr=stderr)
    try:
        wait_for(log, "connected to")
        time.sleep(2.0)
        stop(server)
        time.sleep(2.5)  # Motive is away
        server = hara("serve", "natnet", "--from", session, "--command-port", command, "--data-port", data)
        recorder.wait(timeout=40)
        assert recorder.returncode == 0, log.read_text()
    finally:
        stop(server)
        if recorder.poll() is None:
            recorder.kill()
    said = log.read_text().lower()
    assert "reconnect" in said or said.count("connected to") >= 2
    recorded = read_recording(out)
    gaps = np.diff(recorded.times_s)
    assert gaps.max() > 2.0  # the gap is in the file, not filled
    assert recorded.times_s[-1] > recorded.times_s[np.argmax(gaps)] + 1.0  # and recording went on after it
    info = json.loads(subprocess.run([sys.executable, "-m", "hara", "info", str(out), "--json"], capture_output=True,
                                     timeout=60, check=True).stdout)
    assert info["frame_gaps"]["count"] >= 1 and info["frame_gaps"]["longest_s"] > 2.0 and "gaps" not in info
    assert max(v["tracked_fraction"] for v in info["objects"].values()) < 0.9  # the gap counts as untracked


def test_serve_both_into_record_gives_mocap_and_gaze_at_their_rates(session, tmp_path):
    command, data, pupil = free_ports(3)
    out = tmp_path / "both.h5"
    server = hara("serve", "both", "--from", session, "--command-port", command, "--data-port", data, "--port", pupil)
    try:
        time.sleep(1.5)
        recorder = subprocess.run([sys.executable, "-m", "hara", "record", "--natnet", "127.0.0.1", "--command-port",
                                   str(command), "--data-port", str(data), "--pupil", f"127.0.0.1:{pupil}",
                                   "--duration", "10", "--out", str(out)], capture_output=True, timeout=60)
        assert recorder.returncode == 0, recorder.stderr.decode()
    finally:
        stop(server)
    info = json.loads(subprocess.run([sys.executable, "-m", "hara", "info", str(out), "--json"], capture_output=True,
                                     timeout=60, check=True).stdout)
    assert info["frames"] == pytest.approx(10 * 120, rel=0.01)
    assert info["duration_s"] == pytest.approx(10.0, abs=0.2)
    served = read_recording(session)
    confident = served.gaze.confidence > 0.6
    served_rate = np.count_nonzero(confident) / served.duration_s
    assert info["gaze_samples"] / info["duration_s"] == pytest.approx(served_rate, rel=0.1)
    recorded = read_recording(out)
    assert recorded.aligned_gaze.valid.mean() > 0.8
    import h5py

    with h5py.File(out, "r") as root:  # each stream keeps its own clock beside the session's
        numbers, device = root["mocap/frame_numbers"][()], root["mocap/device_times_s"][()]
        pupil_times = root["gaze/device_times_s"][()]
    assert np.all(np.diff(numbers) == 1) and np.allclose(np.diff(device), 1 / 120, atol=1e-6)
    offset = pupil_times - recorded.gaze.times_s
    assert np.ptp(offset) < 0.01  # one clock offset between Pupil's clock and the session's
    # The scene came from Motive's model definitions: every body, as boxes.
    assert recorded.scene.object_names == served.scene.object_names
    for args in (("features", out, "--out", tmp_path / "f.h5"), ("snapshot", out, "--time", 5, "--out", tmp_path / "s.png")):
        done = subprocess.run([sys.executable, "-m", "hara", *map(str, args)], capture_output=True, timeout=120)
        assert done.returncode == 0, done.stderr.decode()
    assert (tmp_path / "f.h5").stat().st_size > 0 and (tmp_path / "s.png").stat().st_size > 0
    # Labeled afterwards, the recorded session goes through view, train and evaluate like any other.
    end = np.floor(recorded.times_s[-1] * 1000) / 1000
    (tmp_path / "labels.csv").write_text(f"start_s,end_s,label\n0,4,null\n4,7,reaching\n7,{end:.3f},placing\n")
    model = tmp_path / "m.hara-model"
    for args in (("labels", "import", out, tmp_path / "labels.csv"), ("view", out, "--save", tmp_path / "v.rrd"),
                 ("train", "--model", "hgb", "--param", "max_iter=5", "--data", out, "--no-trim-background",
                  "--out", model),
                 ("evaluate", "--model", model, "--data", out, "--no-trim-background", "--json", tmp_path / "e.json")):
        done = subprocess.run([sys.executable, "-m", "hara", *map(str, args)], capture_output=True, timeout=300)
        assert done.returncode == 0, (args[0], done.stderr.decode())
    assert (tmp_path / "v.rrd").stat().st_size > 0
    assert 0.0 <= json.loads((tmp_path / "e.json").read_text())["recognition"]["hgb"]["macro_f1"] <= 1.0


def test_lab_streaming_layer_outlets_of_the_stand_in_record_like_natnet(session, tmp_path):
    pytest.importorskip("pylsl")
    config = Path(__file__).with_name("lsl_api.cfg")  # resolution kept on this machine (127.0.0.1 only)
    env = {**os.environ, "LSLAPICFG": str(config)}
    command, data = free_ports(2)
    server = subprocess.Popen([sys.executable, "-c", (
        "import sys; from hara.cli import main; sys.exit(main(sys.argv[1:]))"), "serve", "natnet", "--from",
        str(session), "--lsl", "--command-port", str(command), "--data-port", str(data)], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out = tmp_path / "lsl.h5"
    scene = Path(__file__).resolve().parents[2] / "src/hara/data/thesis_scene.yaml"
    try:
        time.sleep(2.0)
        recorder = subprocess.run([sys.executable, "-m", "hara", "record", "--lsl", "hara-mocap", "--lsl", "hara-gaze",
                                   "--scene", str(scene), "--duration", "4", "--out", str(out)], env=env,
                                  capture_output=True, timeout=60)
        assert recorder.returncode == 0, recorder.stderr.decode()
    finally:
        stop(server)
    recorded, served = read_recording(out), read_recording(session)
    assert len(recorded) == pytest.approx(4 * 120, rel=0.05) and recorded.times_s[0] >= 0
    assert len(recorded.gaze) > 0.5 * 4 * len(served.gaze) / served.duration_s
    first = recorded.object_poses[0]
    start = int(np.argmin(np.nanmax(np.abs(served.object_poses - first), axis=(1, 2))))
    rows = (start + np.arange(len(recorded))) % len(served)
    np.testing.assert_array_equal(recorded.object_poses, served.object_poses[rows].astype(np.float32))
