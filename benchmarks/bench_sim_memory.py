"""Peak memory of ``hara simulate`` against session length: flat, since sessions are made in chunks.

Run with ``.venv/bin/python benchmarks/bench_sim_memory.py`` (``--minutes 5 30 120`` by default).
Each case runs ``hara simulate --minutes M --sessions 1`` in a fresh process and reads that
process's own peak resident memory (``ru_maxrss`` from ``os.wait4``) and its wall time. The
goal (issue 15) is at most 1 GB for any length; before the chunked simulator, 120 minutes
peaked at 5.5 GB.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_RUN_CLI = "import sys; from hara.cli import main; sys.exit(main(sys.argv[1:]))"


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def run_case(minutes: float, seed: int) -> dict[str, float]:
    """Simulate one session of ``minutes`` in a fresh process: its wall time, peak memory, file size."""
    with tempfile.TemporaryDirectory(prefix="hara-bench-sim-") as folder:
        command = [sys.executable, "-c", _RUN_CLI, "simulate", "--minutes", f"{minutes:g}", "--sessions", "1",
                   "--seed", str(seed), "--out", folder]
        start = time.perf_counter()
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(process.pid, 0)
        wall = time.perf_counter() - start
        process.returncode = os.waitstatus_to_exitcode(status)
        if process.returncode != 0:
            raise SystemExit(f"hara simulate --minutes {minutes:g} failed with exit code {process.returncode}")
        size = sum(path.stat().st_size for path in Path(folder).glob("*.h5"))
    # ru_maxrss is in kibibytes on Linux.
    return {"wall_s": wall, "peak_mb": usage.ru_maxrss / 1024.0, "file_mb": size / 2**20}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[5.0, 30.0, 120.0],
                        help="session lengths to simulate (default 5 30 120)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"machine: {_cpu_name()} ({platform.machine()}), {os.cpu_count()} CPUs; python {platform.python_version()}")
    print("`hara simulate --minutes M --sessions 1`, one fresh process per row\n")
    print("| minutes | wall time | peak memory (RSS) | file size |")
    print("|---:|---:|---:|---:|")
    for minutes in args.minutes:
        row = run_case(minutes, args.seed)
        print(f"| {minutes:g} | {row['wall_s']:.1f} s | {row['peak_mb']:.0f} MB | {row['file_mb']:.0f} MB |",
              flush=True)


if __name__ == "__main__":
    main()
