"""Opening from the header: the window is usable while the frames (and a model's pre-labels) are read on a thread."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyqtgraph")
pytest.importorskip("pytestqt")

import hara.labeltool.loader as loader_module  # noqa: E402
from hara.errors import HaraInputError  # noqa: E402
from hara.labeltool.loader import FrameLoader  # noqa: E402
from hara.labeltool.prelabel import header_span, prelabel_with_model, session_span  # noqa: E402
from hara.labeltool.session import LabelSession  # noqa: E402
from hara.labeltool.window import LabelWindow  # noqa: E402
from hara.models import load_model  # noqa: E402
from hara.recording_file import (  # noqa: E402
    RecordingWriter,
    read_recording,
    read_recording_header,
    write_recording,
)


@pytest.fixture
def held_frames(monkeypatch):
    """The loader's file reads wait until the test sets the event it returns."""
    release = threading.Event()
    real = loader_module.read_recording

    def slow_read(path):
        assert release.wait(30), "the test never released the frames"
        return real(path)

    monkeypatch.setattr(loader_module, "read_recording", slow_read)
    yield release
    release.set()  # a failed test leaves no reader waiting


def make_window(qtbot, paths, **options) -> LabelWindow:
    window = LabelWindow(paths, journal_policy="discard", view="2d", ask_on_close=False, autosave=False, **options)
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    return window


def test_the_window_is_usable_before_the_frames_arrive(qtbot, sessions, held_frames):
    path = sessions / "a_take.h5"
    window = make_window(qtbot, [path])
    qtbot.wait(100)
    assert not window.frames_loaded and window.scene_view is None
    assert window.scene_placeholder.isVisible() and "loading frames of a_take.h5" in window.scene_placeholder.text()
    editor = window.session.editor
    assert np.array_equal(editor.boundaries_s, read_recording_header(path).labels.boundaries_s)
    window.seek(10.0)
    assert window.frame == 1200  # from the header's frame period: 120 Hz from 0 s
    window.do_frame(1)
    assert window.position_s == pytest.approx(10.0 + 1 / 120)
    window.do_split()
    assert 10.0 + 1 / 120 in editor.boundaries_s
    assert "frame 1202 of 4800" in window.info.text() and "[*]" in window.windowTitle()
    held_frames.set()
    qtbot.waitUntil(lambda: window.frames_loaded, timeout=10000)
    assert window.scene_view is not None and window.scene_view.kind == "2d" and not window.scene_placeholder.isVisible()
    assert 10.0 + 1 / 120 in editor.boundaries_s and editor.edit_count == 1  # the edit made meanwhile stays
    assert window.frame == 1201 and len(window.recording) == 4800


def test_the_screenshot_path_waits_for_the_frames(qtbot, sessions, held_frames):
    window = make_window(qtbot, [sessions / "a_take.h5"])
    threading.Timer(0.15, held_frames.set).start()  # not a Qt timer: the GUI thread blocks in the wait
    window.wait_for_frames()  # blocks until the reader is done: nothing is left for a later event
    assert window.frames_loaded and window.scene_view is not None and len(window.recording) == 4800


def test_pre_labels_arriving_after_an_edit_do_not_replace_it(qtbot, sessions, quick_model, held_frames):
    model = load_model(quick_model)
    recording = read_recording(sessions / "a_take.h5")
    blank = sessions / "blank.h5"
    write_recording(blank, dataclasses.replace(recording, labels=None))
    window = make_window(qtbot, [blank], prelabeler=lambda rec: prelabel_with_model(model, rec))
    editor = window.session.editor
    assert len(editor) == 1
    window.seek(5.0)
    window.do_split()
    held_frames.set()
    window.wait_for_frames()
    assert editor.boundaries_s.tolist() == [0.0, 5.0, 40.0]  # the person's edit, not the model's segments
    assert window.session.prelabels is not None and window.detail.rows == 10
    assert "P takes the model's labels" in window.last_message
    window.do_take_prelabels()
    assert np.array_equal(editor.boundaries_s, window.session.prelabels.segments.boundaries_s)


def test_frames_that_cannot_be_read_are_said_in_the_window(qtbot, sessions, monkeypatch):
    def broken(path):
        raise HaraInputError(f"{path}: the recording is damaged (mocap/object_poses: bad chunk).")

    monkeypatch.setattr(loader_module, "read_recording", broken)
    window = make_window(qtbot, [sessions / "a_take.h5"])
    qtbot.waitUntil(lambda: window.frames_loaded, timeout=5000)
    assert "the frames cannot be read" in window.scene_placeholder.text() and "bad chunk" in window.last_message
    window.seek(10.0)
    window.do_split()  # the labels are still editable
    assert window.session.editor.edit_count == 1
    with pytest.raises(HaraInputError, match="the recording is damaged"):
        window.wait_for_frames()
    with pytest.raises(HaraInputError, match="bad chunk"):
        _ = window.recording


def test_the_loader_raises_the_threads_error_as_it_came(tmp_path, monkeypatch):
    monkeypatch.setattr(loader_module, "read_recording", lambda path: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        FrameLoader(tmp_path / "x.h5").result(timeout_s=5)
    release = threading.Event()
    monkeypatch.setattr(loader_module, "read_recording", lambda path: release.wait(30))
    waiting = FrameLoader(tmp_path / "x.h5")
    with pytest.raises(HaraInputError, match=r"x.h5: the frames are not read after 0.05 s"):
        waiting.result(timeout_s=0.05)
    release.set()


def test_the_header_gives_the_span_the_frames_give(sessions):
    recording = read_recording(sessions / "b_take.h5")
    unlabeled = sessions / "unlabeled.h5"
    write_recording(unlabeled, dataclasses.replace(recording, labels=None))
    from_frames = session_span(read_recording(unlabeled))
    assert header_span(read_recording_header(unlabeled)) == from_frames  # exactly: the pre-labels fit the editor
    assert from_frames == pytest.approx((0.0, 30.0), abs=1e-9)
    session, header = LabelSession.open_header(unlabeled)
    assert (session.start_s, session.end_s) == from_frames and header.n_frames == 3600 and len(session.editor) == 1


def test_a_session_without_frames_or_labels_is_refused(sessions):
    empty = sessions / "empty.h5"
    RecordingWriter(empty, read_recording(sessions / "b_take.h5").scene, source="simulator").close(None)
    with pytest.raises(HaraInputError, match=r"empty.h5: The session has no frames to label"):
        LabelSession.open_header(empty)


def test_pre_labeling_runs_on_a_daemon_thread_after_the_read(tmp_path, monkeypatch):
    monkeypatch.setattr(loader_module, "read_recording", lambda path: "the frames")
    seen = []

    def prelabeler(recording):
        seen.append((recording, threading.current_thread().daemon))
        return "the pre-labels"

    loaded = FrameLoader(tmp_path / "x.h5", prelabeler).result(timeout_s=5)
    assert seen == [("the frames", True)]  # closing the window does not wait for a model
    assert (loaded.recording, loaded.prelabels, loaded.prelabel_problem) == ("the frames", "the pre-labels", None)
    refused = FrameLoader(tmp_path / "x.h5", lambda rec: (_ for _ in ()).throw(HaraInputError("other labels"))).result(5)
    assert refused.prelabels is None and str(refused.prelabel_problem) == "other labels"
    with pytest.raises(KeyError):
        FrameLoader(tmp_path / "x.h5", lambda rec: {}["missing"]).result(timeout_s=5)
