"""The window, driven through its own keys and actions with pytest-qt (offscreen platform)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyqtgraph")
pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402

from hara.labeltool.journal import journal_path, read_journal  # noqa: E402
from hara.labeltool.keys import KEYS, help_markdown  # noqa: E402
from hara.labeltool.prelabel import prelabel_with_model  # noqa: E402
from hara.labeltool.window import LabelWindow  # noqa: E402
from hara.models import load_model  # noqa: E402
from hara.recording_file import read_recording, write_recording  # noqa: E402

Key = QtCore.Qt.Key
SHIFT = QtCore.Qt.KeyboardModifier.ShiftModifier
CTRL = QtCore.Qt.KeyboardModifier.ControlModifier


def open_window(qtbot, paths, **options) -> LabelWindow:
    options.setdefault("journal_policy", "restore")
    options.setdefault("view", "2d")
    window = LabelWindow(paths, ask_on_close=False, **options)
    qtbot.addWidget(window)
    window.wait_for_frames()  # the frames (and a model's pre-labels) arrive from a thread
    window.show()
    qtbot.waitExposed(window)
    window.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is window, timeout=3000)  # shortcuts need it
    return window


def press(qtbot, window, key, modifier=QtCore.Qt.KeyboardModifier.NoModifier):
    qtbot.keyClick(window, key, modifier)


@pytest.fixture
def window(qtbot, sessions):
    return open_window(qtbot, sorted(sessions.glob("*.h5")))


def test_editing_by_keys_split_merge_relabel_move_delete_undo_redo(qtbot, window):
    editor = window.session.editor
    original = editor.segments()
    window.seek(10.0)
    k = editor.segment_at(10.0)
    count = len(editor)
    press(qtbot, window, Key.Key_S)
    assert len(editor) == count + 1 and 10.0 in editor.boundaries_s and "split at 10.000 s" in window.last_message
    press(qtbot, window, Key.Key_4)
    assert editor.label_ids[k + 1] == 4 and editor.vocabulary.names[4] == "drinking"
    press(qtbot, window, Key.Key_M)  # the drinking half goes back into the segment before the split
    assert len(editor) == count and editor.label_ids[k] == original.label_ids[k]
    press(qtbot, window, Key.Key_Z, CTRL)
    assert len(editor) == count + 1
    press(qtbot, window, Key.Key_M, SHIFT)  # into the next segment instead: it takes that one's label
    assert len(editor) == count and editor.label_ids[k + 1] == original.label_ids[k + 1]
    assert editor.boundaries_s[k + 1] == 10.0
    press(qtbot, window, Key.Key_Z, CTRL)
    window.seek(10.4)
    press(qtbot, window, Key.Key_B)  # the nearest boundary (the split at 10 s) comes here
    assert 10.4 in editor.boundaries_s and 10.0 not in editor.boundaries_s
    press(qtbot, window, Key.Key_Delete)
    assert 10.4 not in editor.boundaries_s
    while editor.can_undo:
        press(qtbot, window, Key.Key_Z, CTRL)
    assert np.array_equal(editor.boundaries_s, original.boundaries_s)
    assert np.array_equal(editor.label_ids, original.label_ids) and editor.is_saved
    press(qtbot, window, Key.Key_Z, CTRL | SHIFT)  # redo the split
    assert len(editor) == count + 1
    press(qtbot, window, Key.Key_Y, CTRL)
    assert editor.label_ids[k + 1] == 4
    assert window.isWindowModified() and "[*]" in window.windowTitle()


def test_a_refused_edit_says_why_and_changes_nothing(qtbot, window):
    window.seek(window.session.start_s)
    before = window.session.editor.state
    press(qtbot, window, Key.Key_M)
    assert window.session.editor.state == before and "this is the first one" in window.last_message


def test_playback_and_navigation_keys(qtbot, window):
    editor = window.session.editor
    window.seek(5.0)
    press(qtbot, window, Key.Key_Right)
    assert window.position_s == pytest.approx(6.0)
    press(qtbot, window, Key.Key_Left, SHIFT)
    assert window.position_s == 0.0  # clamped at the start
    press(qtbot, window, Key.Key_Period)
    assert window.frame == 1
    press(qtbot, window, Key.Key_Right, CTRL)
    assert window.position_s == editor.boundaries_s[1]
    press(qtbot, window, Key.Key_Left, CTRL)
    assert window.position_s == 0.0
    press(qtbot, window, Key.Key_U)
    assert editor.label_ids[editor.segment_at(window.position_s)] == editor.vocabulary.background_id
    press(qtbot, window, Key.Key_End)
    assert window.position_s == window.session.end_s
    press(qtbot, window, Key.Key_Home)
    press(qtbot, window, Key.Key_Minus)
    assert window.width_s == 120.0
    press(qtbot, window, Key.Key_Equal)
    press(qtbot, window, Key.Key_Equal)
    assert window.width_s == 30.0
    press(qtbot, window, Key.Key_BracketRight)
    assert window.speed == 2.0
    press(qtbot, window, Key.Key_Space)
    started = time.monotonic()
    qtbot.wait(400)
    press(qtbot, window, Key.Key_Space)
    elapsed = time.monotonic() - started
    assert not window.playing and 0.5 * elapsed < window.position_s <= 2.0 * elapsed + 0.1
    press(qtbot, window, Key.Key_BracketLeft)
    press(qtbot, window, Key.Key_BracketLeft)
    assert window.speed == 0.5


def test_every_key_has_an_action_and_the_help_lists_them(qtbot, window):
    for key in KEYS:
        name = key.action if key.argument is None else f"{key.action}:{key.argument}"
        assert [s.toString() for s in window.key_actions[name].shortcuts()], name
    press(qtbot, window, Key.Key_F1)
    assert window.help_overlay.isVisible() and "split the segment here" in window.help_overlay.text()
    press(qtbot, window, Key.Key_Escape)
    assert not window.help_overlay.isVisible()
    press(qtbot, window, Key.Key_Question, SHIFT)
    assert window.help_overlay.isVisible()
    window.key_actions["help"].trigger()
    assert not window.help_overlay.isVisible()
    assert "| S | split the segment here |" in help_markdown()


def drag(widget, start: QtCore.QPointF, end: QtCore.QPointF, steps: int = 5) -> None:
    """A real mouse drag (press, moves with the button held, release) on a widget."""
    left = QtCore.Qt.MouseButton.LeftButton
    none = QtCore.Qt.MouseButton.NoButton
    plain = QtCore.Qt.KeyboardModifier.NoModifier
    events = [(QtCore.QEvent.Type.MouseButtonPress, start, left, left)]
    for k in range(1, steps + 1):
        events.append((QtCore.QEvent.Type.MouseMove, start + (end - start) * (k / steps), none, left))
    events.append((QtCore.QEvent.Type.MouseButtonRelease, end, left, none))
    for kind, point, button, buttons in events:
        event = QtGui.QMouseEvent(kind, point, widget.mapToGlobal(point), button, buttons, plain)
        QtWidgets.QApplication.sendEvent(widget, event)
        QtWidgets.QApplication.processEvents()


def view_point(plot, x: float, y: float) -> QtCore.QPointF:
    """Where the view coordinates (x, y) of a plot are on its viewport, pixels."""
    scene_point = plot.getPlotItem().getViewBox().mapViewToScene(QtCore.QPointF(x, y))
    return QtCore.QPointF(plot.mapFromScene(scene_point))


def test_dragging_a_boundary_in_the_detail_strip_moves_it(qtbot, window):
    window.seek(15.0)
    editor = window.session.editor
    index = editor.nearest_boundary(15.0)
    old = float(editor.boundaries_s[index])
    target = 0.5 * (old + float(editor.boundaries_s[index + 1]))
    plot = window.detail.plot
    drag(plot.viewport(), view_point(plot, old, 0.5), view_point(plot, target, 0.5))
    assert editor.boundaries_s[index] == pytest.approx(target, abs=0.1) and "boundary moved" in window.last_message
    assert window.position_s == 15.0  # a boundary drag does not scroll
    window.do_undo()
    drag(plot.viewport(), view_point(plot, 15.0, 0.5), view_point(plot, 17.0, 0.5))  # away from boundaries: pans
    assert editor.boundaries_s[index] == old and window.position_s == pytest.approx(13.0, abs=0.1)


def test_clicking_the_overview_seeks(qtbot, window):
    plot = window.overview.plot
    view_box = plot.getPlotItem().getViewBox()
    scene_point = view_box.mapViewToScene(QtCore.QPointF(25.0, 0.5))
    widget_point = plot.mapFromScene(scene_point)
    qtbot.mouseClick(plot.viewport(), QtCore.Qt.MouseButton.LeftButton, pos=widget_point)
    assert window.position_s == pytest.approx(25.0, abs=0.2)


def test_sessions_of_a_folder_keep_their_edits(qtbot, window):
    assert window.windowTitle().startswith("a_take.h5 (1/2)")
    window.seek(3.0)
    press(qtbot, window, Key.Key_S)
    first = window.session
    press(qtbot, window, Key.Key_PageDown)
    assert window.session.name == "b_take.h5" and window.windowTitle().startswith("b_take.h5 (2/2)")
    assert window.position_s == window.session.start_s and len(window.recording) == 3600
    press(qtbot, window, Key.Key_PageDown)
    assert "no more sessions" in window.last_message
    press(qtbot, window, Key.Key_PageUp)
    assert window.session is first and 3.0 in first.editor.boundaries_s and not first.editor.is_saved


def test_save_and_autosave(qtbot, window):
    session = window.session
    window.seek(7.5)
    press(qtbot, window, Key.Key_S)
    press(qtbot, window, Key.Key_7)
    # the journal always equals the tool's state once the autosave interval has passed
    qtbot.waitUntil(lambda: journal_path(session.path).exists()
                    and read_journal(journal_path(session.path)).revision == session.editor.revision, timeout=2000)
    assert read_journal(journal_path(session.path)).segments.labels == session.editor.segments().labels
    assert "unsaved" in window.saved_label.text()
    press(qtbot, window, Key.Key_S, CTRL)
    assert read_recording(session.path).labels.labels == session.editor.segments().labels
    assert not journal_path(session.path).exists() and window.saved_label.text() == "saved"
    assert not window.isWindowModified()


def test_reopening_offers_the_journal(qtbot, sessions, monkeypatch):
    paths = sorted(sessions.glob("*.h5"))
    first = open_window(qtbot, paths)
    first.seek(12.0)
    first.do_split()
    first.do_set_label(5)
    first.close()  # without saving: the journal keeps the edits
    edited = first.session.editor.segments()
    assert journal_path(paths[0]).exists()
    shown = []
    # the dialog's default answer is "Restore"
    monkeypatch.setattr(QtWidgets.QMessageBox, "exec", lambda box: (shown.append(box.text()),
                                                                     box.defaultButton().click()))
    again = open_window(qtbot, paths, journal_policy="ask")
    assert shown and "has unsaved labels" in shown[0]
    assert again.session.editor.segments().labels == edited.labels and not again.session.editor.is_saved
    again.do_undo()  # restoring was one edit: undo gives the file's labels
    assert again.session.editor.segments().labels == read_recording(paths[0]).labels.labels
    again.do_redo()
    again.close()
    discarded = open_window(qtbot, paths, journal_policy="discard")
    assert discarded.session.editor.is_saved and not journal_path(paths[0]).exists()


def test_vocabulary_and_csv_from_the_tool(qtbot, window, tmp_path):
    window.add_label("wiping")
    assert window.label_list.count() == 9 and "8  wiping" in window.label_list.item(8).text()
    window.seek(2.0)
    k = window.session.editor.segment_at(2.0)
    window.do_set_label(8)
    assert window.session.editor.segments().labels[k] == "wiping"
    window.export_csv(tmp_path / "out.csv")
    assert "wiping" in (tmp_path / "out.csv").read_text()
    window.do_undo()
    window.import_csv(tmp_path / "out.csv")
    assert window.session.editor.segments().labels[k] == "wiping"
    window.import_csv(tmp_path / "missing.csv")
    assert "no such labels file" in window.last_message


def test_pre_labeling_from_a_model(qtbot, sessions, quick_model):
    model = load_model(quick_model)
    labeled = sorted(sessions.glob("*.h5"))[0]
    recording = read_recording(labeled)
    blank = sessions / "blank.h5"
    write_recording(blank, dataclasses.replace(recording, labels=None))
    expected = prelabel_with_model(model, recording)
    window = open_window(qtbot, [blank], prelabeler=lambda rec: prelabel_with_model(model, rec))
    editor = window.session.editor
    assert np.array_equal(editor.boundaries_s, expected.segments.boundaries_s)
    assert np.allclose(editor.confidence, expected.confidence)
    assert "pre-labeled by hgb" in window.last_message and window.detail.rows == 2 + 8
    window.seek(window.session.start_s)
    target = editor.next_low_confidence(window.session.start_s)
    press(qtbot, window, Key.Key_L)
    if target is None:
        assert "no low-confidence segment" in window.last_message
    else:
        assert window.position_s == target, window.last_message
    k = editor.segment_at(window.position_s)
    press(qtbot, window, Key(Key.Key_0.value + int(editor.label_ids[k])))  # accept the model's label
    assert editor.confidence[k] == 1.0 and "labeled" in window.last_message
    editor.undo()
    editor.undo()
    assert len(editor) == 1 and editor.is_saved  # the session's one background segment is one undo away


def test_a_labeled_session_keeps_its_labels_until_p_takes_the_models(qtbot, sessions, quick_model):
    model = load_model(quick_model)
    path = sorted(sessions.glob("*.h5"))[0]
    window = open_window(qtbot, [path], prelabeler=lambda rec: prelabel_with_model(model, rec))
    editor = window.session.editor
    assert editor.segments().labels == read_recording(path).labels.labels and editor.is_saved
    assert "P takes the model's labels" in window.last_message and window.detail.rows == 10
    press(qtbot, window, Key.Key_P)
    assert np.array_equal(editor.boundaries_s, window.session.prelabels.segments.boundaries_s)
    press(qtbot, window, Key.Key_Z, CTRL)
    assert editor.segments().labels == read_recording(path).labels.labels


def test_scrubbing_moves_the_lines_and_redraws_the_strip_only_near_its_edges(qtbot, window):
    from hara.labeltool.timeline import RECENTRE_MARGIN

    detail, overview = window.detail, window.overview
    window.do_zoom(-1)  # 30 s wide, so that the 40 s session leaves room to scroll
    window.seek(20.0)
    start, width = detail.drawn
    assert (start, width) == (5.0, 30.0) and detail.marker.value() == 20.0
    image_before = detail.labels_image.image.copy()
    window.seek(24.0)  # inside the middle of the strip: only the line moves
    assert detail.drawn == (5.0, 30.0) and detail.marker.value() == 24.0
    assert np.array_equal(detail.labels_image.image, image_before)
    window.seek(5.0 + (1 - RECENTRE_MARGIN) * 30.0 + 0.5)  # near the right edge: centred again
    assert detail.drawn == (14.5, 30.0)
    window.seek(25.0)
    assert detail.drawn == (14.5, 30.0)
    window.do_split()  # an edit draws the strip again where it is
    assert detail.drawn == (14.5, 30.0) and 25.0 in window.session.editor.boundaries_s
    assert 25.0 in detail.boundaries.getData()[0]  # the new boundary is drawn
    window.seek(25.0 + 0.01)  # a hundredth of a second is less than a pixel of the 40 s overview
    assert overview.marker.value() == 25.0
    window.seek(30.0)
    assert overview.marker.value() == 30.0
