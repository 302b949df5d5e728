"""Live recognition and anticipation over loopback: `hara serve both --from SESSION` into `hara live`.

Streams a simulated session (Motive and Pupil Capture stand-ins, real time, looped) into
`hara live --natnet 127.0.0.1 --pupil 127.0.0.1` for ``--minutes`` minutes, on 127.0.0.1 and
free ports only, with a subscriber reading every topic, and reports: latency percentiles of
each message kind (from the arrival of the packet that completed the window to the message
on the socket, as `hara live --stats` measures it), achieved rates and skipped steps, frames
dropped, the live process's CPU time as a share of one core, and its memory (resident) at
minute 1 and at the end, with the peak; and each stage of a step (`hara.status`'s
``stages_ms``). ``--busy`` keeps the other core busy with a spinning process.

    .venv/bin/python benchmarks/bench_live.py --minutes 10 [--busy]
    .venv/bin/python benchmarks/bench_live.py --minutes 2 --model svm.hara-model --anticipation-rate 1
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import msgpack
import zmq

SCENE = Path(__file__).resolve().parents[1] / "src" / "hara" / "data" / "thesis_scene.yaml"


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def hara(*args: object) -> list[str]:
    return [sys.executable, "-m", "hara", *map(str, args)]


def prepare(folder: Path, model: Path | None, minutes: float) -> tuple[Path, Path]:
    """The session to serve, and the model (a quick hgb on simulated data unless one is given)."""
    from hara.recording_file import write_recording
    from hara.sim import simulate_session

    session = folder / "served.h5"
    write_recording(session, simulate_session(duration_s=minutes * 60.0, seed=11))
    if model is not None:
        return session, model
    from hara.data import build_split
    from hara.models import create
    from hara.sim import simulated_dataset

    data = simulated_dataset(folder / "data", minutes=4.0, sessions=2, seed=3)
    path = folder / "hgb.hara-model"
    create("hgb").fit(build_split(data).train).save(path)
    return session, path


def memory_mb(pid: int) -> dict[str, float]:
    """Resident and peak resident memory of a process, MB (Linux /proc)."""
    values = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = int(rest.split()[0]) / 1024.0
    return values


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(args: argparse.Namespace) -> dict[str, object]:
    folder = Path(tempfile.mkdtemp(prefix="bench_live_"))
    session, model = prepare(folder, args.model, args.session_minutes)
    command, data, pupil = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_STREAM)
    address = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    duration = args.minutes * 60.0
    server = subprocess.Popen(hara("serve", "both", "--from", session, "--command-port", command, "--data-port", data,
                                   "--port", pupil, "--duration", duration + 60), stderr=subprocess.DEVNULL)
    stats_path = folder / "stats.json"
    subscriber = zmq.Context.instance().socket(zmq.SUB)
    subscriber.setsockopt(zmq.SUBSCRIBE, b"hara.")
    subscriber.connect(address)
    received: dict[str, int] = {}
    transport_ms: list[float] = []
    samples: dict[str, dict[str, float]] = {}
    busy = None
    if args.busy:  # a process that keeps the other core busy for the whole run
        busy = subprocess.Popen([sys.executable, "-c", f"import time\nend = time.time() + {duration + 90}\n"
                                 "while time.time() < end: pass"])
    try:
        time.sleep(3.0)
        live = subprocess.Popen(hara("live", "--model", model, "--natnet", "127.0.0.1", "--command-port", command,
                                     "--data-port", data, "--pupil", f"127.0.0.1:{pupil}", "--scene", SCENE,
                                     "--publish", address, "--anticipation-rate", args.anticipation_rate,
                                     "--duration", duration, "--stats", stats_path, "--quiet"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        started = time.monotonic()
        while live.poll() is None and time.monotonic() - started < duration + 60:
            if subscriber.poll(200, zmq.POLLIN):
                topic, payload = subscriber.recv_multipart()
                message = msgpack.unpackb(payload)
                received[topic.decode()] = received.get(topic.decode(), 0) + 1
                if topic == b"hara.recognition":
                    transport_ms.append((time.time() - message["wall_time_s"]) * 1000.0)
            elapsed = time.monotonic() - started
            if "minute 1" not in samples and elapsed >= 60.0:
                samples["minute 1"] = memory_mb(live.pid) | {"cpu_s": cpu_s(live.pid), "at_s": elapsed}
            if elapsed >= duration - 2.0 and live.poll() is None:
                samples["end"] = memory_mb(live.pid) | {"cpu_s": cpu_s(live.pid), "at_s": elapsed}
        out, err = live.communicate(timeout=30)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait(10)
        server.terminate()
        server.wait(10)
        subscriber.close(0)
    if live.returncode != 0:
        raise SystemExit(f"hara live failed ({live.returncode}): {err.strip().splitlines()[-1:]}")
    stats = json.loads(stats_path.read_text())
    return {"stats": stats, "received": received, "memory": samples, "transport_ms": sorted(transport_ms),
            "summary_line": out.strip()}


def percentile(values: list[float], q: float) -> float:
    return values[min(len(values) - 1, int(q / 100.0 * len(values)))] if values else float("nan")


def report(result: dict[str, object], args: argparse.Namespace) -> None:
    stats = result["stats"]
    assert isinstance(stats, dict)
    uptime = stats["uptime_s"]
    print(f"# hara live over loopback, {args.minutes:g} min{' with a busy process on the other core' if args.busy else ''}, {platform.node()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load average at the end {os.getloadavg()[0]:.2f}")
    print()
    print("| message | published | rate (Hz) | skipped | latency p50 / p90 / p99 / max (ms) | delay p50 / p99 (ms) |")
    print("|---|---|---|---|---|---|")
    for kind in ("recognition", "anticipation"):
        part = stats[kind]
        if part is None:
            continue
        lat, delay = part["latency_ms"], part["delay_ms"]
        print(f"| {kind} | {part['published']} | {part['published'] / uptime:.2f} | {part['skipped']} | "
              f"{lat['p50']:.1f} / {lat['p90']:.1f} / {lat['p99']:.1f} / {lat['max']:.1f} | "
              f"{delay['p50']:.1f} / {delay['p99']:.1f} |")
    print()
    print("| message | stage | p50 ms | p90 ms | p99 ms | max ms |")
    print("|---|---|---|---|---|---|")
    for kind in ("recognition", "anticipation"):
        part = stats[kind]
        for stage, values in ((part or {}).get("stages_ms") or {}).items():
            print(f"| {kind} | {stage} | {values['p50']:.2f} | {values['p90']:.2f} | {values['p99']:.2f} | "
                  f"{values['max']:.2f} |")
    final = stats["final_status"]["sources"]
    transport = result["transport_ms"]
    assert isinstance(transport, list)
    print()
    print(f"frames {stats['frames']} (Motive dropped {final['mocap']['counters'].get('dropped', 0)}), gaze samples "
          f"{stats['gaze_samples']}; status messages {stats['status_messages']}; unsent {stats['unsent']}; "
          f"subscriber received {result['received']}; socket to subscriber p50 {percentile(transport, 50):.2f} ms, "
          f"p99 {percentile(transport, 99):.2f} ms")
    memory = result["memory"]
    assert isinstance(memory, dict)
    print(f"CPU {stats['cpu_s']:.1f} s in {uptime:.0f} s = {100 * stats['cpu_s'] / uptime:.0f} % of one core; "
          f"peak memory {stats['peak_rss_mb']:.0f} MB")
    for name, sample in memory.items():
        print(f"  memory at {name} ({sample['at_s']:.0f} s): resident {sample.get('VmRSS', float('nan')):.1f} MB, "
              f"peak {sample.get('VmHWM', float('nan')):.1f} MB, CPU so far {sample['cpu_s']:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0, help="How long hara live runs.")
    parser.add_argument("--session-minutes", type=float, default=5.0, help="Length of the served (looped) session.")
    parser.add_argument("--model", type=Path, default=None, help="A model file [default: a quick hgb].")
    parser.add_argument("--anticipation-rate", type=float, default=10.0)
    parser.add_argument("--busy", action="store_true", help="Keep the other core busy with a spinning process.")
    parser.add_argument("--json", type=Path, default=None, help="Also write the raw results here.")
    args = parser.parse_args()
    result = run(args)
    report(result, args)
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
