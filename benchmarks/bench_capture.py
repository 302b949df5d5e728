"""Live capture over loopback: the stand-ins (`hara serve`) into `hara record`, frames and gaze sent and received.

Runs `hara serve natnet` (and with ``--pupil`` `hara serve both`) streaming the simulated lab,
and `hara record` for ``--minutes`` minutes, on 127.0.0.1 and free ports only, then reports
per run: frames sent and written, dropped frames (gaps in frame numbers), gaze samples, the
recorder's CPU time as a share of one core and its peak memory (from the kernel's resource
usage of the child process), with another core kept busy when ``--load`` is given.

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
import time
from pathlib import Path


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


def run(minutes: float, speed: float, *, load: bool, pupil: bool) -> dict[str, float]:
    command, data, gaze_port = free_ports(3)
    duration = minutes * 60.0
    out = Path(tempfile.mkdtemp()) / "bench.h5"
    serve = ["both", "--port", gaze_port] if pupil else ["natnet"]
    server = subprocess.Popen(hara("serve", *serve, "--simulate", "--speed", speed, "--command-port", command,
                                   "--data-port", data), stderr=subprocess.PIPE, text=True)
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
    wall = time.monotonic() - started
    summary = recorder.stdout.read() if recorder.stdout else ""
    server.send_signal(signal.SIGTERM)
    _, server_err = server.communicate(timeout=30)
    if loader is not None:
        loader.terminate()
    sent = [int(m) for m in re.findall(r"NatNet: (\d+) frames sent", server_err)]
    info = json.loads(subprocess.run(hara("info", out, "--json"), capture_output=True, text=True, check=True).stdout)
    dropped = re.search(r"(\d+) dropped", summary)
    return {
        "minutes": minutes, "speed": speed, "frames_written": info["frames"],
        "frames_expected": round(duration * 120 * speed), "frames_sent_total": sent[-1] if sent else -1,
        "dropped": int(dropped.group(1)) if dropped else -1, "gaze_samples": info["gaze_samples"],
        "cpu_share": (usage.ru_utime + usage.ru_stime) / wall, "peak_mb": usage.ru_maxrss / 1024.0,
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
    print("| minutes | speed | frames written | frames expected | dropped | gaze samples | recorder CPU (one core) "
          "| recorder peak MB |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {row['minutes']:g} | {row['speed']:g} | {row['frames_written']} | {row['frames_expected']} | "
          f"{row['dropped']} | {row['gaze_samples']} | {100 * row['cpu_share']:.1f} % | {row['peak_mb']:.0f} |")


if __name__ == "__main__":
    main()
