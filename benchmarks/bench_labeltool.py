"""The labeling tool's speed, and the edits a session needs from scratch and from a model's pre-labels (issue 17).

    .venv/bin/python benchmarks/bench_labeltool.py [--cache DIR] [--minutes 60] [--view auto|3d|2d]
    xvfb-run -a -s "-screen 0 1920x1200x24" .venv/bin/python benchmarks/bench_labeltool.py   # the 3D view, Mesa

Without a display Qt runs offscreen (the 2D scene view); under Xvfb the 3D view renders with
Mesa's software OpenGL. Measured:

1. opening a --minutes session (432,000 frames for 60 min; simulated once into --cache) from a
   cold page cache (``posix_fadvise(POSIX_FADV_DONTNEED)`` on the file before each run; no root
   needed) to a usable, painted window (goal <= 3 s), then to its frames read (on a thread) and
   shown, with the longest pause of the event loop meanwhile; and the session file read on its own;
2. redraws per second while scrubbing: the position moves 0.1 s at a time and each step waits until
   Qt has painted what changed and the 3D frame is on the screen (goal >= 30), with the CPU time
   per redraw; and the same with every widget of the window repainted at each step;
3. one edit on 2,000 segments (split, relabel, merge, move, delete, undo; goal <= 10 ms);
4. saving the labels into the 60-minute session file (the atomic copy-and-rename of write_labels);
5. the edits needed to label a held-out simulated session, scripted through the window's own
   actions (seek, then the key's action, or a boundary drag): from scratch (one background
   segment: split at every true boundary, label every segment that is not background) and from
   a model's pre-labels (a boundary within --tolerance of a true one is kept, one further off is
   dragged there, a spurious one deleted, a missing one split, then every wrong label set), for
   each --tolerance (0: every boundary exactly where the truth has it, as from scratch).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from PySide6 import QtCore

if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def settle(app, milliseconds: float = 0.0) -> None:  # noqa: ANN001
    from PySide6 import QtCore

    end = time.perf_counter() + milliseconds / 1000
    app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents)
    while time.perf_counter() < end:
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)


def close(app, window) -> None:  # noqa: ANN001
    """Close and delete a window now (its OpenGL resources go while the application lives)."""
    from PySide6 import QtCore

    window.close()
    window.deleteLater()
    QtCore.QCoreApplication.sendPostedEvents(None, QtCore.QEvent.Type.DeferredDelete)
    settle(app)


def long_session(cache: Path, minutes: float) -> Path:
    from hara.sim import write_simulated_session

    path = cache / f"session_{minutes:g}min.h5"
    if not path.exists():
        started = time.perf_counter()
        print(f"simulating a {minutes:g}-minute session into {path} (once) ...", flush=True)
        write_simulated_session(path.with_suffix(".partial"), duration_s=60.0 * minutes, seed=17, force=True)
        path.with_suffix(".partial").rename(path)
        print(f"  done in {time.perf_counter() - started:.0f} s", flush=True)
    return path


def drop_from_page_cache(path: Path) -> None:
    """Make the next read of ``path`` come from the disk: ``posix_fadvise(DONTNEED)`` on the whole file (no root needed).

    The kernel drops only clean pages, so the file is synced first; its pages of other processes go too.
    """
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
        os.posix_fadvise(descriptor, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(descriptor)


def scene_swaps(window) -> list[int]:  # noqa: ANN001
    """A counter of the frames the 3D view has put on the screen (stays 0 for the 2D view)."""
    from hara.labeltool.scene_view import SceneView3D

    swapped = [0]
    if isinstance(window.scene_view, SceneView3D):  # the OpenGL view draws in a window of its own
        window.scene_view.view.frameSwapped.connect(lambda: swapped.__setitem__(0, swapped[0] + 1))
    return swapped


def bench_read(path: Path, runs: int) -> dict[str, float]:
    """The session file read on its own (read_recording), from the disk and from the page cache."""
    from hara.recording_file import read_recording

    cold, warm = [], []
    for _ in range(runs):
        drop_from_page_cache(path)
        started = time.perf_counter()
        frames = len(read_recording(path))
        cold.append(time.perf_counter() - started)
        started = time.perf_counter()
        read_recording(path)
        warm.append(time.perf_counter() - started)
    return {"frames": frames, "read_cold_s": statistics.median(cold), "read_warm_s": statistics.median(warm),
            "read_cold_max_s": max(cold)}


def bench_open(app, path: Path, view: str, runs: int) -> dict[str, float]:  # noqa: ANN001
    """Open the window on ``path`` from a cold page cache, ``runs`` times.

    Usable: the window is shown and painted with the overview, the detail strip and the labels,
    and takes edits (the frames are being read on a thread). Frames: the frames are read, the
    scene view made and its first frame painted. Meanwhile the event loop keeps turning; its
    longest pause is how long the window could not answer a key while the frames were read.
    """
    from hara.labeltool.window import LabelWindow

    usable, loaded, stalls, taking = [], [], [], []
    for _ in range(runs):
        drop_from_page_cache(path)
        started = time.perf_counter()
        window = LabelWindow([path], view=view, journal_policy="discard", ask_on_close=False, autosave=False)
        window.resize(1600, 1000)
        window.show()
        window.repaint()
        settle(app)
        usable.append(time.perf_counter() - started)
        pauses, last = [0.0], time.perf_counter()
        while not window.frames_loaded:
            app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 10)
            now = time.perf_counter()
            pauses.append(now - last)
            last = now
            time.sleep(0.002)  # an idle event loop: the reading thread has the GIL when it wants it
        taking.append(pauses.pop())  # the turn that took the frames: the scene view made and drawn
        stalls.append(max(pauses))
        swapped = scene_swaps(window)
        window.redraw()
        window.repaint()
        settle(app)
        deadline = time.perf_counter() + 2.0
        while swapped[0] == 0 and window.scene_kind == "3d" and time.perf_counter() < deadline:
            app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 5)
        loaded.append(time.perf_counter() - started)
        kind = window.scene_kind
        close(app, window)
    return {"usable_s": statistics.median(usable), "usable_max_s": max(usable), "loaded_s": statistics.median(loaded),
            "loaded_max_s": max(loaded), "stall_ms": 1000 * max(stalls),
            "taking_ms": 1000 * statistics.median(taking), "view": kind}


def bench_scrub(app, path: Path, view: str, rounds: int, steps: int = 300) -> dict[str, list[float] | str]:  # noqa: ANN001
    """Redraws per second while the position moves 0.1 s at a time, ``rounds`` times.

    Each step waits until Qt has painted what changed and, in 3D, the step's frame is on the
    screen. CPU: milliseconds of this process's CPU time per step (the software OpenGL
    rasterizes in it), less sensitive to the other work of a shared machine than the rate.
    """
    from hara.labeltool.window import LabelWindow

    window = LabelWindow([path], view=view, journal_policy="discard", ask_on_close=False, autosave=False)
    window.wait_for_frames()
    window.resize(1600, 1000)
    window.show()
    window.repaint()
    settle(app, 300)
    swapped = scene_swaps(window)
    middle = window.session.start_s + min(600.0, 0.5 * (window.session.end_s - window.session.start_s))
    rates: dict[str, list[float]] = {"scrub": [], "scrub_cpu_ms": [], "whole": []}
    for rounds_done in range(rounds):
        for whole in (False, True):
            times = middle + 0.1 * np.arange(steps) + 40.0 * (2 * rounds_done + whole)
            started, cpu = time.perf_counter(), time.process_time()
            for t in times:
                before = swapped[0]
                window.seek(float(t))
                if whole:
                    window.repaint()  # every widget, synchronously, changed or not
                app.processEvents()  # Qt paints what changed
                if window.scene_kind == "3d":  # and the 3D frame of this step reaches the screen
                    deadline = time.perf_counter() + 1.0
                    while swapped[0] == before and time.perf_counter() < deadline:
                        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 5)
            elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
            if whole:
                rates["whole"].append(times.size / elapsed)
            else:
                rates["scrub"].append(times.size / elapsed)
                rates["scrub_cpu_ms"].append(1000 * cpu / times.size)
    kind = window.scene_kind
    close(app, window)
    return rates | {"view": kind}


def bench_edits(count: int = 2000, rounds: int = 300) -> dict[str, float]:
    from hara.labels import LabelVocabulary, Segments
    from hara.labeltool.model import EditRefused, LabelEditor

    rng = np.random.default_rng(0)
    bounds = np.concatenate([[0.0], np.sort(rng.uniform(0, 3600, count - 1)), [3600.0]])
    editor = LabelEditor(Segments(bounds, rng.integers(0, 8, count), LabelVocabulary()))
    per_kind: dict[str, list[float]] = {}
    edits = {
        "split": lambda t: editor.split(t + 1e-4),
        "set label": lambda t: editor.set_label(t, (int(editor.label_ids[editor.segment_at(t)]) + 1) % 8),
        "merge": editor.merge_next,
        "move boundary": lambda t: editor.move_nearest_boundary(t + 0.002),
        "delete boundary": editor.delete_boundary,
        "undo": lambda t: editor.undo(),
    }
    for t in rng.uniform(1, 3599, rounds):
        for name, edit in edits.items():
            started = time.perf_counter()
            try:
                edit(float(t))
            except EditRefused:
                continue
            per_kind.setdefault(name, []).append(time.perf_counter() - started)
    return {name: 1000 * max(values) for name, values in per_kind.items()} | {
        "median (all)": 1000 * statistics.median(v for values in per_kind.values() for v in values)}


def bench_save(path: Path) -> float:
    from hara.recording_file import read_recording, write_labels

    labels = read_recording(path).labels
    assert labels is not None
    started = time.perf_counter()
    write_labels(path, labels)
    return time.perf_counter() - started


# --------------------------------------------------------------------------------------
# Edit counts, through the window's actions


def matched_boundaries(have: np.ndarray, want: np.ndarray, reach_s: float) -> list[tuple[int, int]]:
    """Pairs (index in have, index in want) of boundaries within ``reach_s``, nearest first, order kept."""
    pairs = sorted(((abs(h - w), i, j) for i, h in enumerate(have) for j, w in enumerate(want) if abs(h - w) <= reach_s))
    chosen: list[tuple[int, int]] = []
    used_have, used_want = set(), set()
    for _, i, j in pairs:
        if i in used_have or j in used_want:
            continue
        if any((i - a) * (j - b) <= 0 for a, b in chosen):  # crossing an accepted pair
            continue
        chosen.append((i, j))
        used_have.add(i)
        used_want.add(j)
    return chosen


def label_through_the_window(window, truth, *, tolerance_s: float, reach_s: float = 3.0) -> tuple[int, float]:  # noqa: ANN001
    """Edit the window's labels towards ``truth`` with its own actions; returns (edits, frame agreement)."""
    editor = window.session.editor
    before = editor.edit_count
    inner_truth = truth.boundaries_s[1:-1]
    inner = editor.boundaries_s[1:-1].copy()
    pairs = matched_boundaries(inner, inner_truth, reach_s)
    kept = {i for i, _ in pairs}
    for i in sorted(set(range(inner.size)) - kept, reverse=True):  # spurious boundaries, last first
        window.seek(float(inner[i]))
        window.do_delete_boundary()
    moves = [(float(inner[i]), float(inner_truth[j])) for i, j in pairs if abs(inner[i] - inner_truth[j]) > tolerance_s]
    # boundaries off by more than the tolerance are dragged onto the true one: those going right from the
    # right end, those going left from the left end, so that none is stopped by a neighbour not yet moved
    moves = sorted((m for m in moves if m[1] > m[0]), reverse=True) + sorted(m for m in moves if m[1] < m[0])
    for old, new in moves:
        index = int(np.flatnonzero(editor.boundaries_s == old)[0])
        window._boundary_dragged(index, new)
    for j in sorted(set(range(inner_truth.size)) - {j for _, j in pairs}):  # missing ones
        window.seek(float(inner_truth[j]))
        window.do_split()
    for k in range(len(editor)):  # then every segment whose label is wrong
        middle = 0.5 * (editor.boundaries_s[k] + editor.boundaries_s[k + 1])
        wanted = int(truth.label_ids_at(middle))
        if editor.label_ids[k] != wanted:
            window.seek(float(middle))
            window.do_set_label(wanted)
    frames = window.recording.times_s
    agreement = float(np.mean(editor.segments().label_ids_at(frames) == truth.label_ids_at(frames)))
    return editor.edit_count - before, agreement


def bench_edit_counts(app, cache: Path, tolerances_s: list[float]) -> dict[str, float]:  # noqa: ANN001
    import dataclasses

    from hara.data import build_split
    from hara.labels import Segments
    from hara.labeltool.prelabel import prelabel_with_model
    from hara.labeltool.window import LabelWindow
    from hara.models import create, load_model
    from hara.recording_file import read_recording, write_recording
    from hara.sim import simulate_session, simulated_dataset

    train = simulated_dataset(cache / "train", minutes=12.0, sessions=4, seed=5)
    model_file = cache / "hgb.hara-model"
    if not model_file.exists():
        create("hgb").fit(build_split(train).train).save(model_file)
    model = load_model(model_file)
    held_out = cache / "held_out.h5"
    if not held_out.exists():
        write_recording(held_out, simulate_session(duration_s=300.0, seed=99, session_index=2))
    recording = read_recording(held_out)
    truth = recording.labels
    assert truth is not None
    blank = cache / "blank.h5"
    write_recording(blank, dataclasses.replace(recording, labels=Segments.single(truth.boundaries_s[0],
                                                                                 truth.boundaries_s[-1])), force=True)
    frames = recording.times_s
    results: dict[str, float] = {"segments": len(truth), "duration_s": recording.duration_s}
    runs = [("scratch", None, 0.0)] + [("pre-labels", lambda rec: prelabel_with_model(model, rec), tolerance)
                                       for tolerance in tolerances_s]
    for name, prelabeler, tolerance in runs:
        window = LabelWindow([blank], view="2d", journal_policy="discard", prelabeler=prelabeler, ask_on_close=False,
                             autosave=False)
        window.wait_for_frames()  # the model's pre-labels come with the frames
        edits, agreement = label_through_the_window(window, truth, tolerance_s=tolerance)
        key = name if prelabeler is None else f"{name} {tolerance:g}"
        results[f"{key} edits"], results[f"{key} agreement"] = edits, agreement
        if window.session.prelabels is not None:
            pre = window.session.prelabels.segments
            results["model agreement"] = float(np.mean(pre.label_ids_at(frames) == truth.label_ids_at(frames)))
            results["model segments"] = len(pre)
        close(app, window)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "hara-bench-labeltool")
    parser.add_argument("--minutes", type=float, default=60.0, help="Length of the session opened and scrubbed.")
    parser.add_argument("--view", choices=("auto", "3d", "2d"), default="auto")
    parser.add_argument("--runs", type=int, default=5, help="Cold opens and scrubbing rounds to take the median of.")
    parser.add_argument("--tolerance", type=float, nargs="+", default=[0.0, 0.1, 0.3],
                        help="A pre-labeled boundary this close to a true one is kept as it is, seconds "
                             "(0: every boundary is put exactly on the true one).")
    parser.add_argument("--skip-counts", action="store_true", help="Leave out the edit counts (they train a model).")
    parser.add_argument("--scrub-only", action="store_true", help="Only the scrubbing redraws (no opening, edits, save).")
    args = parser.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)

    from hara.labeltool.app import application

    app = application()  # as hara label makes it (OpenGL contexts shared: the bench opens many windows)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Qt platform "
          f"{app.platformName()}, Python {platform.python_version()}")
    path = long_session(args.cache, args.minutes)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (1, 5, 15 min) before the runs")
    if args.scrub_only:
        scrub = bench_scrub(app, path, args.view, args.runs)
        print(f"scrubbing redraws {statistics.median(scrub['scrub']):.1f} /s, runs "
              f"{', '.join(f'{v:.1f}' for v in scrub['scrub'])}; CPU {statistics.median(scrub['scrub_cpu_ms']):.1f} ms "
              f"per redraw; {scrub['view']} view; load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} after")
        return
    read = bench_read(path, args.runs)
    opened = bench_open(app, path, args.view, args.runs)
    scrub = bench_scrub(app, path, args.view, args.runs)
    print(f"\nopen a {args.minutes:g}-minute session ({read['frames']:,} frames, {path.stat().st_size / 1e6:.0f} MB), "
          f"{opened['view']} view; median of {args.runs} runs, each from a cold page cache "
          "(posix_fadvise DONTNEED on the file)")
    print(f"  read the file alone      {read['read_cold_s']:7.2f} s   (max {read['read_cold_max_s']:.2f}; "
          f"{read['read_warm_s']:.2f} s from the page cache)")
    print(f"  to a usable window       {opened['usable_s']:7.2f} s   (max {opened['usable_max_s']:.2f}; goal <= 3 s: "
          "overview, detail strip, labels, edits)")
    print(f"  to the frames shown      {opened['loaded_s']:7.2f} s   (max {opened['loaded_max_s']:.2f}; read on a "
          f"thread: the event loop paused at most {opened['stall_ms']:.0f} ms while they were read, and "
          f"{opened['taking_ms']:.0f} ms to take them and make the scene view)")
    rates = ", ".join(f"{v:.1f}" for v in scrub["scrub"])
    print(f"  scrubbing redraws        {statistics.median(scrub['scrub']):7.1f} /s  (goal >= 30; 0.1 s steps, what "
          f"changed is painted; runs: {rates})")
    print(f"    ... CPU per redraw     {statistics.median(scrub['scrub_cpu_ms']):7.1f} ms  (this process, software "
          "OpenGL included; the X server's not)")
    print(f"    ... whole window       {statistics.median(scrub['whole']):7.1f} /s  (every widget repainted at each step)")
    print(f"  save labels (atomic)     {bench_save(path):7.2f} s")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} after")
    print("\none edit on 2,000 segments, worst of 300 (ms; goal <= 10)")
    for name, value in bench_edits().items():
        print(f"  {name:22s}  {value:7.3f}")
    if args.skip_counts:
        return
    counts = bench_edit_counts(app, args.cache, args.tolerance)
    print(f"\nedits to label a held-out simulated session ({counts['duration_s']:.0f} s, {counts['segments']:.0f} "
          "true segments) through the window's actions")
    rows = [("from scratch (one background segment)", "scratch")] + [
        (f"from the model's labels, kept within {t:g} s", f"pre-labels {t:g}") for t in args.tolerance]
    for text, key in rows:
        print(f"  {text:47s} {counts[key + ' edits']:5.0f} edits, frame agreement {counts[key + ' agreement']:.3f}")
    print(f"  (the model's labels alone: {counts['model segments']:.0f} segments, frame agreement "
          f"{counts['model agreement']:.3f})")


if __name__ == "__main__":
    main()
