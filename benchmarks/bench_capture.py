"""Live capture over loopback: the stand-ins (`hara serve`) into `hara record`, frames and gaze sent and received.

Runs `hara serve natnet` (and with ``--pupil`` `hara serve both`) streaming the simulated lab,
and `hara record` for ``--minutes`` minutes, on 127.0.0.1 and free ports only, then reports
per run: frames sent and written, dropped frames (gaps in frame numbers), gaze samples, the
recorder's CPU time as a share of one core and its peak memory (from the kernel's resource
usage of the child process), with another core kept busy when ``--load`` is given. Frames sent
are those the recording's frame numbers span; gaze published while recording comes from the
stand-in's status lines (one a second, interpolated), so it is approximate. Gaze below the
recorder's confidence threshold (0.6) is published and not written.

    .venv/bin/python benchmarks/bench_capture.py --minutes 10 --speed 1 --load
    .venv/bin/python benchmarks/bench_capture.py --minutes 3 --speed 10      # a 30-minute session
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO

import h5py
import numpy as np


def free_ports(count: int) -> list[int]:
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    for sock in sockets:
        sock.bind(("127.0.0.1", 0))
    ports = [sock.getsockname()[1] for sock in sockets]
    for sock in sockets:
        sock.close()
    return ports


def busy(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def hara(*args: object) -> list[str]:
    return [sys.executable, "-m", "hara", *map(str, args)]


class ServerLines:
    """The stand-ins' status lines (one a second), read on a thread and kept with their arrival times."""

    def __init__(self, stream: IO[str]) -> None:
        self.counts: list[tuple[float, int, int]] = []  # (monotonic s, frames sent, gaze published)
        self.text: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.text.append(line)
            frames = re.search(r"NatNet: (\d+) frames sent", line)
            gaze = re.search(r"Pupil: (\d+) gaze samples published", line)
            if frames:
                self.counts.append((time.monotonic(), int(frames.group(1)), int(gaze.group(1)) if gaze else 0))

    def sent_between(self, start_s: float, end_s: float) -> tuple[float, float]:
        """Frames and gaze samples sent between two monotonic times (interpolated between status lines)."""
        self._thread.join(10.0)
        times, frames, gaze = (np.array(column, dtype=np.float64) for column in zip(*self.counts, strict=True))
        return (float(np.diff(np.interp([start_s, end_s], times, frames))[0]),
                float(np.diff(np.interp([start_s, end_s], times, gaze))[0]))


def run(minutes: float, speed: float, *, load: bool, pupil: bool) -> dict[str, float]:
    command, data, gaze_port = free_ports(3)
    duration = minutes * 60.0
    out = Path(tempfile.mkdtemp()) / "bench.h5"
    serve = ["both", "--port", gaze_port] if pupil else ["natnet"]
    server = subprocess.Popen(hara("serve", *serve, "--simulate", "--speed", speed, "--command-port", command,
                                   "--data-port", data), stderr=subprocess.PIPE, text=True)
    assert server.stderr is not None
    lines = ServerLines(server.stderr)
    loader = multiprocessing.Process(target=busy, args=(duration + 20.0,)) if load else None
    if loader is not None:
        loader.start()
    time.sleep(8.0)  # the stand-in simulates its session first
    record = ["record", "--natnet", "127.0.0.1", "--command-port", command, "--data-port", data, "--duration",
              duration, "--out", out]
    if pupil:
        record += ["--pupil", f"127.0.0.1:{gaze_port}"]
    started = time.monotonic()
    recorder = subprocess.Popen(hara(*record), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    _, status, usage = os.wait4(recorder.pid, 0)
    ended = time.monotonic()
    summary = recorder.stdout.read() if recorder.stdout else ""
    time.sleep(1.5)  # one more status line after the end
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=30)
    if loader is not None:
        loader.terminate()
    frames_sent, gaze_sent = lines.sent_between(ended - duration, ended)
    info = json.loads(subprocess.run(hara("info", out, "--json"), capture_output=True, text=True, check=True).stdout)
    with h5py.File(out, "r") as session:
        numbers = session["mocap/frame_numbers"][:]
    dropped = re.search(r"(\d+) dropped", summary)
    return {
        "minutes": minutes, "speed": speed, "frames_written": info["frames"],
        "frames_expected": round(duration * 120 * speed),
        "frames_sent": int(numbers[-1] - numbers[0] + 1) if numbers.size else 0,
        "frames_sent_status": frames_sent, "gaze_sent_status": gaze_sent,
        "dropped": int(dropped.group(1)) if dropped else -1, "gaze_samples": info["gaze_samples"],
        "cpu_share": (usage.ru_utime + usage.ru_stime) / (ended - started), "peak_mb": usage.ru_maxrss / 1024.0,
        "exit": os.waitstatus_to_exitcode(status),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="Minutes of recording (wall clock).")
    parser.add_argument("--speed", type=float, default=1.0, help="Stand-in speed (10: ten minutes a minute).")
    parser.add_argument("--load", action="store_true", help="Keep another core busy while recording.")
    parser.add_argument("--pupil", action="store_true", help="Also stream and record gaze (hara serve both).")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, python "
          f"{platform.python_version()}; loopback only; another core busy: {args.load}")
    row = run(args.minutes, args.speed, load=args.load, pupil=args.pupil)
    print("| minutes | speed | frames written / sent (expected) | dropped | gaze written / published (about) "
          "| recorder CPU (one core) | recorder peak MB |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {row['minutes']:g} | {row['speed']:g} | {row['frames_written']} / {row['frames_sent']} "
          f"({row['frames_expected']}) | {row['dropped']} | {row['gaze_samples']} / {row['gaze_sent_status']:.0f} | "
          f"{100 * row['cpu_share']:.1f} % | {row['peak_mb']:.0f} |")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
