"""The labeling tool's window: scene view, overview bar, detail strip, label list, keys, playback, sessions.

A session opens from its file's header (scene, labels, span): the overview, the detail strip,
the labels and every edit work at once, while a :class:`~hara.labeltool.loader.FrameLoader`
reads the frames (and pre-labels them with a model) in the background; the scene view says
"loading frames" until they arrive. Every key of :data:`hara.labeltool.keys.KEYS` is a ``QAction`` that calls ``do_<action>``, so
the help overlay, the tests (which trigger actions and press keys) and a user go through the
same code. Edits go to the session's :class:`~hara.labeltool.model.LabelEditor`; a timer ticks
its autosaver four times a second, so every edit is in the journal within about 1.25 s.
"""

from __future__ import annotations

import html
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from hara.errors import HaraInputError
from hara.labeltool import JOURNAL_POLICIES, SCENE_VIEWS
from hara.labeltool.keys import KEYS, help_html
from hara.labeltool.loader import FrameLoader, LoadedFrames
from hara.labeltool.scene_geometry import frame_index, header_frame_index, header_frame_period_s, scene_frame
from hara.labeltool.scene_view import SceneView2D, SceneView3D, make_scene_view, scene_view_kind
from hara.labeltool.session import LabelSession, PreLabeler
from hara.labeltool.timeline import DetailStrip, OverviewBar, PositionLine, format_time, swatch_icon
from hara.recording import Recording
from hara.recording_file import RecordingHeader
from hara.viz.colors import SKELETON_COLOR

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
#: Widths of the detail strip to choose from, seconds (60 s to start, as in the thesis's tool).
WIDTHS_S = (5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0)
AUTOSAVE_TICK_MS = 250
PLAYBACK_TICK_MS = 15
#: How often the window looks whether the frames being read in the background have arrived.
FRAMES_POLL_MS = 20


class LabelWindow(QtWidgets.QMainWindow):
    """Label one session or each session of a folder.

    Parameters
    ----------
    paths : sequence of Path
        The session files, in the order PageDown walks them.
    prelabeler : callable, optional
        Makes a model's pre-labels for a session's recording when it is first opened (on the loading
        thread, once the frames are read); they become the labels of a session without any and not
        yet edited (P takes them for one that has labels).
    journal_policy : {"ask", "restore", "discard"}
        What to do with unsaved edits found on opening a session.
    view : {"auto", "3d", "2d"}
        The scene view (auto: 3D where OpenGL works).

    Raises
    ------
    HaraInputError
        For an unknown journal policy or view, the 3D view where OpenGL does not work, or a first
        session whose header cannot be read (its frames are read later: :meth:`wait_for_frames`).
    start_s : float, optional
        The position to open the first session at.
    ask_on_close : bool
        Ask whether to save unsaved sessions on closing; without asking, their journals are kept.
    autosave : bool
        Write the autosave journals (off for a screenshot, which must leave no unsaved edits behind).
    """

    def __init__(self, paths: Sequence[Path], *, prelabeler: PreLabeler | None = None, journal_policy: str = "ask",
                 view: str = "auto", start_s: float | None = None, ask_on_close: bool = True,
                 autosave: bool = True) -> None:
        super().__init__()
        if journal_policy not in JOURNAL_POLICIES:
            raise HaraInputError(f"Unknown journal policy {journal_policy!r}; the choices are "
                                 f"{', '.join(JOURNAL_POLICIES)}.")
        if view not in SCENE_VIEWS:
            raise HaraInputError(f"Unknown scene view {view!r}; the choices are {', '.join(SCENE_VIEWS)}.")
        self.scene_kind = scene_view_kind(view)
        self.paths = [Path(p) for p in paths]
        self.prelabeler, self.journal_policy, self.view_choice = prelabeler, journal_policy, view
        self.ask_on_close, self.autosave_enabled = ask_on_close, autosave
        self.sessions: dict[Path, LabelSession] = {}
        self.index = 0
        self.position_s = 0.0
        self.speed = 1.0
        self.playing = False
        self.width_s = 60.0
        self.last_message = ""
        self.key_actions: dict[str, QtGui.QAction] = {}
        self._play_clock = time.monotonic()
        self._vocabulary_shown: object = None
        self._recording: Recording | None = None
        self._header: RecordingHeader | None = None
        self._loader: FrameLoader | None = None
        self._frames_problem: BaseException | None = None
        self._frames_timer = QtCore.QTimer(self)
        self._frames_timer.setInterval(FRAMES_POLL_MS)
        self._frames_timer.timeout.connect(self._poll_frames)
        self._build()
        self._build_actions()
        self._play_timer = QtCore.QTimer(self)
        self._play_timer.setInterval(PLAYBACK_TICK_MS)
        self._play_timer.timeout.connect(self._play_tick)
        self._autosave_timer = QtCore.QTimer(self)
        self._autosave_timer.setInterval(AUTOSAVE_TICK_MS)
        self._autosave_timer.timeout.connect(self.autosave)
        try:
            self.open_session(0, time_s=start_s)
        except BaseException:
            self.deleteLater()  # a session that cannot be opened leaves no window behind
            raise
        if autosave:
            self._autosave_timer.start()

    # ----------------------------------------------------------------------------------
    # Layout

    def _build(self) -> None:
        central = QtWidgets.QWidget()
        self.setCentralWidget(central)
        outer = QtWidgets.QVBoxLayout(central)
        outer.setContentsMargins(6, 6, 6, 2)
        top = QtWidgets.QHBoxLayout()
        self.scene_holder = QtWidgets.QVBoxLayout()
        self.scene_view: SceneView3D | SceneView2D | None = None
        self.scene_placeholder = QtWidgets.QLabel()
        self.scene_placeholder.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
        self.scene_placeholder.setStyleSheet("QLabel { color: #555; background: #f6f6f8; font-size: 15px; }")
        self.scene_holder.addWidget(self.scene_placeholder)
        top.addLayout(self.scene_holder, stretch=1)
        side = QtWidgets.QVBoxLayout()
        side.addWidget(QtWidgets.QLabel("<b>Labels</b> (keys 0-9)"))
        self.label_list = QtWidgets.QListWidget()
        self.label_list.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        self.label_list.setFixedWidth(190)
        self.label_list.itemClicked.connect(lambda item: self.do_set_label(self.label_list.row(item)))
        side.addWidget(self.label_list)
        add = QtWidgets.QPushButton("Add label… (Ctrl+L)")
        add.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        add.clicked.connect(lambda: self.do_add_label())
        side.addWidget(add)
        keys = QtWidgets.QLabel("<small>? or F1: all keys</small>")
        side.addWidget(keys)
        top.addLayout(side)
        outer.addLayout(top, stretch=1)
        self.info = PositionLine()
        outer.addWidget(self.info)
        self.overview = OverviewBar(self.seek)
        outer.addWidget(self.overview)
        self.detail = DetailStrip(self.seek, self._pan, self.do_zoom, self._boundary_dragged)
        outer.addWidget(self.detail)
        self.stats_label = QtWidgets.QLabel()
        self.saved_label = QtWidgets.QLabel()
        self.statusBar().addPermanentWidget(self.stats_label)
        self.statusBar().addPermanentWidget(self.saved_label)
        self.help_overlay = QtWidgets.QLabel(central)
        self.help_overlay.setTextFormat(QtCore.Qt.TextFormat.RichText)
        self.help_overlay.setText(help_html())
        self.help_overlay.setAlignment(QtCore.Qt.AlignmentFlag.AlignTop | QtCore.Qt.AlignmentFlag.AlignLeft)
        self.help_overlay.setStyleSheet("QLabel { background: rgba(255, 255, 255, 238); border: 1px solid #888; "
                                        "padding: 14px; color: #111; }")
        self.help_overlay.hide()
        self.resize(1500, 950)

    def _build_actions(self) -> None:
        for key in KEYS:
            name = key.action if key.argument is None else f"{key.action}:{key.argument}"
            action = QtGui.QAction(key.help, self)
            action.setShortcuts([QtGui.QKeySequence(s) for s in key.sequences])
            action.setShortcutContext(QtCore.Qt.ShortcutContext.WindowShortcut)
            handler: Callable[..., None] = getattr(self, f"do_{key.action}")
            action.triggered.connect(lambda _=False, h=handler, a=key.argument: h() if a is None else h(a))
            self.addAction(action)
            self.key_actions[name] = action

    def resizeEvent(self, event: QtGui.QResizeEvent) -> None:  # noqa: N802 (Qt's name)
        super().resizeEvent(event)
        central = self.centralWidget()
        if central is not None:
            self.help_overlay.setGeometry(central.rect().adjusted(40, 30, -40, -30))

    # ----------------------------------------------------------------------------------
    # Sessions

    @property
    def session(self) -> LabelSession:
        return self.sessions[self.paths[self.index]]

    def open_session(self, index: int, *, time_s: float | None = None) -> None:
        """Show session ``index`` of :attr:`paths` from its header; its frames follow (its edits stay when shown again).

        Raises
        ------
        HaraInputError
            When the session's header cannot be read (the frames' problems come with them).
        """
        path = self.paths[index]
        session = self.sessions.get(path)
        first_time = session is None
        header: RecordingHeader | None
        if session is None:
            session, header = LabelSession.open_header(path)
            self._settle_journal(session)
            self.sessions[path] = session  # kept from now on, with its edits, when another session is shown
        else:
            header = session.header
        self.index = index
        self._header = header
        self._recording = None
        self._frames_problem = None
        prelabeler = self.prelabeler if first_time else None
        self._loader = FrameLoader(path, prelabeler)
        self._frames_timer.start()
        self._show_scene(None, "pre-labeling with the model once the frames are read …" if prelabeler else "")
        self.overview.set_span(session.start_s, session.end_s)
        self.detail.set_model(session.prelabels)
        self._vocabulary_shown = None
        self.labels_changed()
        self.seek(session.start_s if time_s is None else time_s)

    def _show_scene(self, recording: Recording | None, note: str = "") -> None:
        """Put the scene view of ``recording`` in place, or the placeholder saying the frames are loading."""
        if self.scene_view is not None:
            self.scene_holder.removeWidget(self.scene_view)
            self.scene_view.deleteLater()
            self.scene_view = None
        if recording is None:
            self.scene_placeholder.setText(f"loading frames of {self.session.name} …<br><small>{note}</small>")
            self.scene_placeholder.show()
            return
        self.scene_placeholder.hide()
        self.scene_view = make_scene_view(recording, self.scene_kind)
        self.scene_holder.addWidget(self.scene_view)

    @property
    def frames_loaded(self) -> bool:
        """Whether the current session's frames are here (or could not be read)."""
        return self._loader is None

    @property
    def recording(self) -> Recording:
        """The current session's frames, waiting for them if they are still being read.

        Raises
        ------
        HaraInputError
            When they cannot be read.
        """
        self._take_frames()
        if self._recording is None:
            raise self._frames_problem or HaraInputError(f"{self.session.path}: the frames could not be read.")
        return self._recording

    def wait_for_frames(self) -> None:
        """Wait until the frames (and the model's pre-labels) are read and shown, for a screenshot or a script.

        Raises
        ------
        HaraInputError
            When the frames cannot be read or the model refuses the session (as opening did before
            frames were read in the background).
        """
        self._take_frames()
        if self._frames_problem is not None:
            raise self._frames_problem

    def _poll_frames(self) -> None:
        if self._loader is None or self._loader.done():
            self._take_frames()

    def _take_frames(self) -> None:
        """Take what the loader read (waiting for it), once: the scene view, the model's pre-labels."""
        loader, self._loader = self._loader, None
        if loader is None:
            return
        self._frames_timer.stop()
        try:
            loaded = loader.result()
        except HaraInputError as exc:
            self._frames_problem = exc
            self.scene_placeholder.setText(f"the frames cannot be read:<br><small>{html.escape(str(exc))}</small>")
            self.show_message(str(exc))
            return
        self._recording = loaded.recording
        self._show_scene(loaded.recording)
        self._take_prelabels(loaded)
        self.labels_changed()
        self.redraw()

    def _take_prelabels(self, loaded: LoadedFrames) -> None:
        session = self.session
        if loaded.prelabel_problem is not None:
            self._frames_problem = loaded.prelabel_problem
            self.show_message(str(loaded.prelabel_problem))
        if loaded.prelabels is None:
            return
        if session.has_file_labels or session.editor.edit_count:  # a person's labels are never replaced unasked
            session.prelabels = loaded.prelabels
            self.show_message(f"{session.name} has labels: the model's are shown beneath them; "
                              "P takes the model's labels")
        else:
            self.show_message(session.apply_prelabels(loaded.prelabels))
        self.detail.set_model(session.prelabels)

    def _settle_journal(self, session: LabelSession) -> bool:
        """Restore or discard unsaved edits found on opening; True when restored."""
        if session.journal_problem:
            self.show_message(session.journal_problem)
        if session.journal is None:
            return False
        restore = self.journal_policy == "restore"
        if self.journal_policy == "ask":
            when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(session.journal.written_unix))
            box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Question, "Unsaved labels",
                                        f"{session.name} has unsaved labels from {when} "
                                        f"({len(session.journal.segments)} segments). Restore them?", parent=self)
            keep = box.addButton("Restore", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
            box.addButton("Discard", QtWidgets.QMessageBox.ButtonRole.DestructiveRole)
            box.setDefaultButton(keep)
            box.exec()
            restore = box.clickedButton() is keep
        if restore:
            self.show_message(session.restore_journal())
        else:
            session.discard_journal()
        return restore

    def autosave(self) -> None:
        """Write the journal of every session with a change not yet in it (the timer calls this)."""
        for session in self.sessions.values():
            try:
                session.autosaver.tick()
            except HaraInputError as exc:
                self.show_message(str(exc))
        self._update_status()

    # ----------------------------------------------------------------------------------
    # Position and drawing

    def seek(self, time_s: float, *, centre: bool = False) -> None:
        """Move the position (clamped to the session) and redraw; ``centre`` the detail strip on it."""
        session = self.session
        self.position_s = min(max(float(time_s), session.start_s), session.end_s)
        self.redraw(centre=centre)

    def _pan(self, seconds: float) -> None:
        """A drag of the detail strip: the position moves, and the strip with it like paper under a finger."""
        self.seek(self.position_s + seconds, centre=True)

    @property
    def frame(self) -> int:
        """The frame at the position (from the header's mean frame period until the frames are here)."""
        if self._recording is not None:
            return frame_index(self._recording.times_s, self.position_s)
        return header_frame_index(self._header, self.position_s)

    @property
    def _n_frames(self) -> int:
        if self._recording is not None:
            return len(self._recording)
        return self._header.n_frames if self._header is not None else 0

    def redraw(self, *, centre: bool = False) -> None:
        """Draw everything that depends on the position (``centre``: the detail strip centred on it)."""
        editor, t = self.session.editor, self.position_s
        self.overview.set_position(t)
        self.detail.update_view(t, self.width_s, centre=centre)
        k = editor.segment_at(t)
        label_id = int(editor.label_ids[k])
        color = SKELETON_COLOR if label_id == editor.vocabulary.background_id else editor.vocabulary.color(label_id)
        if self.scene_view is not None and self._recording is not None and len(self._recording):
            self.scene_view.show_frame(scene_frame(self._recording, self.frame), color)
        confidence = editor.confidence[k]
        sure = "" if confidence != confidence else f" · confidence {confidence:.2f}"
        swatch = QtGui.QColor.fromRgbF(*editor.vocabulary.color(label_id)).name()
        state = "playing" if self.playing else "paused"
        self.info.show_position(f"{format_time(t)} / {format_time(self.session.end_s)} · frame {self.frame + 1} of "
                                f"{self._n_frames} · ")
        self.info.show_segment(f"segment {k + 1} of {len(editor)}: <span style='background:{swatch}'>&nbsp;&nbsp;"
                               f"&nbsp;</span> <b>{html.escape(editor.vocabulary.names[label_id])}</b>{sure} · {state} "
                               f"{self.speed:g}x · detail {self.width_s:g} s")

    def labels_changed(self) -> None:
        """Redraw what shows the segments after an edit."""
        editor = self.session.editor
        self.overview.set_labels(editor)
        self.detail.set_labels(editor)
        if self._vocabulary_shown != editor.vocabulary:
            self._vocabulary_shown = editor.vocabulary
            self.label_list.clear()
            for n, name in enumerate(editor.vocabulary.names):
                suffix = "  (background)" if n == editor.vocabulary.background_id else ""
                self.label_list.addItem(QtWidgets.QListWidgetItem(swatch_icon(editor.vocabulary.color(n)),
                                                                  f"{n}  {name}{suffix}"))
        self._update_status()

    def _update_status(self) -> None:
        session = self.session
        editor = session.editor
        stats = editor.statistics()
        used = sum(1 for n, c in enumerate(stats.counts) if c and n != editor.vocabulary.background_id)
        self.stats_label.setText(f"{stats.segments} segments · {stats.labeled_fraction:.0%} labeled · "
                                 f"{used} of {len(editor.vocabulary) - 1} labels used")
        if editor.is_saved:
            saved = "saved"
        elif not self.autosave_enabled:
            saved = "<b>unsaved</b> (Ctrl+S saves)"
        elif session.autosaver.pending:
            saved = "<b>unsaved</b> · autosave pending"
        else:
            saved = "<b>unsaved</b> · autosaved (Ctrl+S saves)"
        self.saved_label.setText(saved)
        self.setWindowTitle(f"{session.name} ({self.index + 1}/{len(self.paths)})[*] — hara label")
        self.setWindowModified(not editor.is_saved)

    def show_message(self, text: str) -> None:
        self.last_message = text
        self.statusBar().showMessage(text, 6000)

    def _edit(self, edit: Callable[[], str]) -> None:
        try:
            self.show_message(edit())
        except HaraInputError as exc:  # a refused edit changes nothing; say why and go on
            self.show_message(str(exc))
            return
        self.labels_changed()
        self.redraw()

    def _boundary_dragged(self, index: int, time_s: float) -> None:
        self._edit(lambda: self.session.editor.move_boundary(index, time_s))
        self.redraw()  # a refused move puts the line back

    # ----------------------------------------------------------------------------------
    # Playback and navigation (the keys' actions)

    def do_play(self) -> None:
        self.playing = not self.playing
        if self.playing:
            if self.position_s >= self.session.end_s:
                self.seek(self.session.start_s)
            self._play_clock = time.monotonic()
            self._play_timer.start()
        else:
            self._play_timer.stop()
        self.redraw()

    def _play_tick(self) -> None:
        now = time.monotonic()
        step, self._play_clock = (now - self._play_clock) * self.speed, now
        self.seek(self.position_s + step)
        if self.position_s >= self.session.end_s:
            self.do_play()

    def do_faster(self) -> None:
        self.speed = next((s for s in SPEEDS if s > self.speed), SPEEDS[-1])
        self.redraw()

    def do_slower(self) -> None:
        self.speed = next((s for s in reversed(SPEEDS) if s < self.speed), SPEEDS[0])
        self.redraw()

    def do_step(self, seconds: int) -> None:
        self.seek(self.position_s + seconds)

    def do_frame(self, frames: int) -> None:
        if self._recording is None:  # frames still loading: a step of the mean frame period
            self.seek(self.position_s + frames * header_frame_period_s(self._header))
            return
        times = self._recording.times_s
        if times.size:
            self.seek(float(times[min(max(self.frame + frames, 0), times.size - 1)]))

    def do_home(self, end: int) -> None:
        self.seek(self.session.end_s if end else self.session.start_s)

    def _jump(self, target: float | None, what: str) -> None:
        if target is None:
            self.show_message(f"no {what} in that direction")
        else:
            self.seek(target)

    def do_boundary(self, direction: int) -> None:
        editor = self.session.editor
        target = editor.next_boundary(self.position_s) if direction > 0 else editor.previous_boundary(self.position_s)
        self._jump(target, "boundary")

    def do_unlabeled(self, direction: int) -> None:
        self._jump(self.session.editor.next_unlabeled(self.position_s, backward=direction < 0), "unlabeled segment")

    def do_unsure(self, direction: int) -> None:
        target = self.session.editor.next_low_confidence(self.position_s, backward=direction < 0)
        self._jump(target, "low-confidence segment")

    def do_zoom(self, direction: int) -> None:
        index = min(range(len(WIDTHS_S)), key=lambda n: abs(WIDTHS_S[n] - self.width_s))
        self.width_s = WIDTHS_S[min(max(index + direction, 0), len(WIDTHS_S) - 1)]
        self.redraw()

    def do_session(self, direction: int) -> None:
        target = self.index + direction
        if not 0 <= target < len(self.paths):
            self.show_message("no more sessions in that direction")
            return
        if self.autosave_enabled:
            self.session.autosaver.tick(force=True)
        try:
            self.open_session(target)
        except HaraInputError as exc:
            self.show_message(str(exc))

    # ----------------------------------------------------------------------------------
    # Edits

    def do_split(self) -> None:
        self._edit(lambda: self.session.editor.split(self.position_s))

    def do_merge_previous(self) -> None:
        self._edit(lambda: self.session.editor.merge_previous(self.position_s))

    def do_merge_next(self) -> None:
        self._edit(lambda: self.session.editor.merge_next(self.position_s))

    def do_set_label(self, label_id: int) -> None:
        self._edit(lambda: self.session.editor.set_label(self.position_s, label_id))

    def do_move_boundary(self) -> None:
        self._edit(lambda: self.session.editor.move_nearest_boundary(self.position_s))

    def do_delete_boundary(self) -> None:
        self._edit(lambda: self.session.editor.delete_boundary(self.position_s))

    def do_take_prelabels(self) -> None:
        prelabels = self.session.prelabels
        if prelabels is None:
            self.show_message("no model's labels to take: start with --model or --predictions")
            return
        self._edit(lambda: self.session.apply_prelabels(prelabels))

    def do_undo(self) -> None:
        self._edit(self.session.editor.undo)

    def do_redo(self) -> None:
        self._edit(self.session.editor.redo)

    def add_label(self, name: str) -> None:
        self._edit(lambda: self.session.editor.add_label(name))

    def do_add_label(self) -> None:
        name, ok = QtWidgets.QInputDialog.getText(self, "Add a label", "Name of the new label:")
        if ok:
            self.add_label(name)

    def do_save(self) -> None:
        try:
            self.show_message(self.session.save())
        except HaraInputError as exc:
            self.show_message(str(exc))
        self._update_status()

    def export_csv(self, path: str | Path) -> None:
        self._edit_file(lambda: self.session.export_csv(path))

    def import_csv(self, path: str | Path) -> None:
        self._edit(lambda: self.session.import_csv(path))

    def _edit_file(self, action: Callable[[], str]) -> None:
        try:
            self.show_message(action())
        except (HaraInputError, OSError) as exc:
            self.show_message(str(exc))

    def do_export_csv(self) -> None:
        suggested = str(self.session.path.with_suffix(".labels.csv"))
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Export labels", suggested, "CSV (*.csv)")
        if path:
            self.export_csv(path)

    def do_import_csv(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Import labels", str(self.session.path.parent),
                                                        "CSV (*.csv)")
        if path:
            self.import_csv(path)

    def do_help(self) -> None:
        self.help_overlay.setVisible(not self.help_overlay.isVisible())
        self.help_overlay.raise_()

    def do_close_help(self) -> None:
        self.help_overlay.hide()

    # ----------------------------------------------------------------------------------

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:  # noqa: N802 (Qt's name)
        for session in self.sessions.values() if self.autosave_enabled else ():
            session.autosaver.tick(force=True)
        unsaved = [s for s in self.sessions.values() if not s.editor.is_saved]
        if unsaved and self.ask_on_close:
            names = ", ".join(s.name for s in unsaved)
            answer = QtWidgets.QMessageBox.question(
                self, "Unsaved labels", f"Save the labels of {names}?",
                QtWidgets.QMessageBox.StandardButton.Save | QtWidgets.QMessageBox.StandardButton.Discard
                | QtWidgets.QMessageBox.StandardButton.Cancel, QtWidgets.QMessageBox.StandardButton.Save)
            if answer == QtWidgets.QMessageBox.StandardButton.Cancel:
                event.ignore()
                return
            for session in unsaved:
                if answer == QtWidgets.QMessageBox.StandardButton.Save:
                    session.save()
                else:
                    session.discard_journal()
        self._play_timer.stop()
        self._autosave_timer.stop()
        self._frames_timer.stop()
        event.accept()
