"""`hara live --rerun-save`: the scene and the predictions streamed into a Rerun file as they come."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import pytest
from live_testing import free_port

from hara.models import load_model
from hara_testing import run_cli


def rrd_rows(path: Path) -> dict[str, int]:
    """Rows of temporal data per entity path in an .rrd, read back with rerun's own reader."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = defaultdict(int)
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.to_record_batch().num_rows
    return dict(rows)


def test_rerun_save_streams_frames_scores_labels_and_futures_into_an_rrd(capsys, session, model_file, tmp_path):
    _, path = session
    out, stats_path = tmp_path / "live.rrd", tmp_path / "stats.json"
    code, stdout, err = run_cli(capsys, "live", "--model", model_file, "--replay", path, "--speed", 0, "--duration", 4,
                                "--anticipation-rate", 2, "--rerun-save", out, "--publish",
                                f"tcp://127.0.0.1:{free_port()}", "--quiet", "--stats", stats_path)
    assert code == 0, err
    assert f"Rerun: saving to {out}" in err
    stats = json.loads(stats_path.read_text())
    recognized, anticipated = stats["recognition"]["published"], stats["anticipation"]["published"]
    assert recognized > 10 and anticipated > 2
    rows = rrd_rows(out)
    labels = load_model(model_file).vocabulary_.names
    assert len(labels) == 8 and {f"/scores/{label}" for label in labels} <= set(rows)
    assert all(rows[f"/scores/{label}"] == recognized for label in labels)  # one row per recognition message
    assert 1 <= rows["/labels/predicted"] <= recognized  # at each change of the label
    assert rows["/world/anticipation/0"] == anticipated  # the best future of every anticipation message
    # The scene as it moved, at most 30 frames a second of the session time covered (the last step's time).
    last_s = (recognized - 1) / 10.0
    assert 0.8 * 30 * last_s <= rows["/world/skeleton"] <= 30 * (last_s + 0.3) + 1
    assert "/world/objects/cup" in rows and rows["/world/gaze"] > 0


def test_rerun_refusals_get_one_line_and_exit_status_2(capsys, session, model_file, tmp_path, monkeypatch):
    _, path = session
    base = ("live", "--model", model_file, "--replay", path, "--publish", f"tcp://127.0.0.1:{free_port()}")

    def refused(*args: object) -> str:
        code, _, err = run_cli(capsys, *base, *args)
        assert code == 2, err
        return err.strip().splitlines()[-1]

    assert "a Rerun recording file must end in .rrd" in refused("--rerun-save", tmp_path / "x.h5")
    (tmp_path / "there.rrd").write_bytes(b"")
    assert "there.rrd: already exists; pass --force" in refused("--rerun-save", tmp_path / "there.rrd")
    assert "the folder" in refused("--rerun-save", tmp_path / "no" / "x.rrd")
    assert "give one of them" in refused("--rerun", "--rerun-save", tmp_path / "y.rrd")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert "no display" in refused("--rerun") and "--rerun-save FILE.rrd" in refused("--rerun")


def viewer_of(session, model_file, **options):  # noqa: ANN001, ANN201
    import rerun as rr

    from hara.live import LiveLoop
    from hara.live.viewer import LiveViewer

    recording, _ = session
    model = load_model(model_file)
    loop = LiveLoop(model, recording.scene, expects_gaze=False)
    loop.add_frames(recording.times_s[:120], recording.object_poses[:120], recording.joint_poses[:120])
    stream = rr.RecordingStream("hara-test", recording_id="viewer-test")
    stream.memory_recording()
    return loop, LiveViewer(stream, loop.buffer, model.vocabulary_, **options)


def recognition(step: int, labels: tuple[str, ...]):  # noqa: ANN201
    from hara.live.messages import Inputs, RecognitionMessage

    scores = tuple(1.0 if i == 0 else 0.0 for i in range(len(labels)))
    return RecognitionMessage(session_time_s=0.1 * step, wall_time_s=0.0, step=step, model="hgb", labels=labels,
                              label_id=0, confidence=1.0, scores=scores, score_kind="probability", posteriors=None,
                              inputs=Inputs(mocap=True, gaze=False))


def test_a_viewer_that_falls_behind_drops_what_does_not_fit_its_queue_and_never_blocks(session, model_file):
    import threading

    loop, viewer = viewer_of(session, model_file, queue_size=2)
    entered, release = threading.Event(), threading.Event()
    logged: list[int] = []

    def slow(message) -> None:  # noqa: ANN001
        entered.set()
        release.wait(10.0)
        logged.append(message.step)

    viewer._log_message = slow  # the logging thread is stuck on the first message
    labels = tuple(loop.model.vocabulary_.names)
    viewer(recognition(0, labels))
    assert entered.wait(10.0)
    for step in range(1, 5):
        viewer(recognition(step, labels))  # two fit the queue, two do not: nothing waits
    assert viewer.dropped == 2
    release.set()
    viewer.close()
    assert logged == [0, 1, 2] and viewer.frames_logged > 0


def test_what_the_viewer_thread_raised_is_raised_by_close(session, model_file):
    loop, viewer = viewer_of(session, model_file, wait_when_behind=True)

    def broken(message) -> None:  # noqa: ANN001
        raise RuntimeError("the viewer broke")

    viewer._log_message = broken
    viewer(recognition(0, tuple(loop.model.vocabulary_.names)))
    with pytest.raises(RuntimeError, match="the viewer broke"):
        viewer.close()
