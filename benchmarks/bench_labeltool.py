"""The labeling tool's speed, and the edits a session needs from scratch and from a model's pre-labels (issue 17).

    .venv/bin/python benchmarks/bench_labeltool.py [--cache DIR] [--minutes 60] [--view auto|3d|2d]
    xvfb-run -a -s "-screen 0 1920x1200x24" .venv/bin/python benchmarks/bench_labeltool.py   # the 3D view, Mesa

Without a display Qt runs offscreen (the 2D scene view); under Xvfb the 3D view renders with
Mesa's software OpenGL. Measured:

1. opening a --minutes session (432,000 frames for 60 min; simulated once into --cache) to a
   usable, painted window (goal <= 3 s), and the session file read on its own;
2. redraws per second while scrubbing: the position moves 0.1 s at a time and each step waits until
   Qt has painted what changed and the 3D frame is on the screen (goal >= 30); and the same with
   every widget of the window repainted at each step;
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


def bench_open_and_scrub(app, path: Path, view: str) -> dict[str, float | str]:  # noqa: ANN001
    from PySide6 import QtCore

    from hara.labeltool.window import LabelWindow
    from hara.recording_file import read_recording

    started = time.perf_counter()
    recording = read_recording(path)
    read_s = time.perf_counter() - started
    frames = len(recording)
    del recording
    started = time.perf_counter()
    window = LabelWindow([path], view=view, journal_policy="discard", ask_on_close=False, autosave=False)
    window.resize(1600, 1000)
    window.show()
    window.repaint()
    settle(app)
    open_s = time.perf_counter() - started
    settle(app, 300)
    from hara.labeltool.scene_view import SceneView3D

    scene = window.scene_view
    swapped = [0]
    if isinstance(scene, SceneView3D):  # the OpenGL view draws in a window of its own
        scene.view.frameSwapped.connect(lambda: swapped.__setitem__(0, swapped[0] + 1))
    middle = window.session.start_s + min(600.0, 0.5 * (window.session.end_s - window.session.start_s))
    rates = {}
    for whole in (False, True):
        times = middle + 0.1 * np.arange(300) + (40.0 if whole else 0.0)
        started = time.perf_counter()
        for t in times:
            before = swapped[0]
            window.seek(float(t))
            if whole:
                window.repaint()  # every widget, synchronously, changed or not
            app.processEvents()  # Qt paints what changed
            if isinstance(scene, SceneView3D):  # and the 3D frame of this step reaches the screen
                deadline = time.perf_counter() + 1.0
                while swapped[0] == before and time.perf_counter() < deadline:
                    app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 5)
        rates[whole] = times.size / (time.perf_counter() - started)
    kind = scene.kind if scene is not None else "none"
    close(app, window)
    return {"frames": frames, "read_s": read_s, "open_s": open_s, "scrub_hz": rates[False],
            "scrub_whole_hz": rates[True], "view": kind}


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
    parser.add_argument("--tolerance", type=float, nargs="+", default=[0.0, 0.1, 0.3],
                        help="A pre-labeled boundary this close to a true one is kept as it is, seconds "
                             "(0: every boundary is put exactly on the true one).")
    parser.add_argument("--skip-counts", action="store_true", help="Leave out the edit counts (they train a model).")
    args = parser.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)

    from PySide6 import QtWidgets

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(["bench_labeltool"])
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Qt platform "
          f"{app.platformName()}, Python {platform.python_version()}")
    path = long_session(args.cache, args.minutes)
    opened = bench_open_and_scrub(app, path, args.view)
    print(f"\nopen a {args.minutes:g}-minute session ({opened['frames']:,} frames), {opened['view']} view")
    print(f"  read the file           {opened['read_s']:7.2f} s")
    print(f"  to a painted window     {opened['open_s']:7.2f} s   (goal <= 3 s)")
    print(f"  scrubbing redraws       {opened['scrub_hz']:7.1f} /s  (goal >= 30; 0.1 s steps, what changed is painted)")
    print(f"    ... whole window      {opened['scrub_whole_hz']:7.1f} /s  (every widget repainted at each step)")
    print(f"  save labels (atomic)    {bench_save(path):7.2f} s   ({path.stat().st_size / 1e6:.0f} MB file)")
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
