"""Starting the labeling tool: the Qt application, the window, and the headless screenshot.

``hara label`` calls :func:`run_label_tool`. Without a display, and only for a screenshot, Qt
runs on its offscreen platform (no OpenGL there: the scene view is the 2D one); under Xvfb
with Mesa, the 3D view renders in software.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from hara.errors import HaraInputError
from hara.labeltool.session import PreLabeler

#: The screenshot's size, pixels.
SCREENSHOT_SIZE = (1600, 1000)


def choose_qt_platform(*, screenshot: bool) -> None:
    """Pick Qt's offscreen platform for a screenshot without a display; refuse the window without one.

    Raises
    ------
    HaraInputError
        When there is no display ($DISPLAY, $WAYLAND_DISPLAY) and no screenshot was asked for.
    """
    if os.environ.get("QT_QPA_PLATFORM"):
        return
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    if not screenshot:
        raise HaraInputError("hara label needs a display ($DISPLAY or $WAYLAND_DISPLAY is not set); "
                             "--screenshot OUT.png draws the window to a file without one.")
    os.environ["QT_QPA_PLATFORM"] = "offscreen"


def application() -> object:
    """The running QApplication, or a new one whose OpenGL contexts share their resources.

    pyqtgraph compiles each OpenGL item's shaders once per process; a scene view made later (the
    next session of a folder) has a context of its own, where those programs exist only if the
    contexts share them.
    """
    from PySide6 import QtCore, QtWidgets

    app = QtWidgets.QApplication.instance()
    if app is not None:
        return app
    QtCore.QCoreApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
    return QtWidgets.QApplication(["hara label"])


def save_screenshot(window: object, out: Path, *, size: tuple[int, int] = SCREENSHOT_SIZE) -> None:
    """Wait for the frames, show ``window`` at ``size``, let it paint, and write it as a PNG.

    Raises
    ------
    HaraInputError
        When the frames cannot be read, the model refuses the session, or the file cannot be written.
    """
    from PySide6 import QtCore, QtGui, QtWidgets

    from hara.labeltool.scene_view import SceneView3D
    from hara.labeltool.window import LabelWindow

    assert isinstance(window, LabelWindow)
    window.wait_for_frames()  # a picture of the whole window, scene included
    window.resize(*size)
    window.show()
    window.redraw()
    timer = QtCore.QElapsedTimer()
    timer.start()
    while timer.elapsed() < 400:  # layouts settle and the OpenGL view draws its first frames
        QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 50)
    picture = window.grab()
    scene = window.scene_view
    if isinstance(scene, SceneView3D):  # the OpenGL view is a window of its own: the grab lacks it
        painter = QtGui.QPainter(picture)
        painter.drawImage(scene.container.mapTo(window, QtCore.QPoint(0, 0)), scene.view.grabFramebuffer())
        painter.end()
    if not picture.save(str(out), "PNG"):
        raise HaraInputError(f"{out}: cannot write the screenshot.")


def run_label_tool(paths: Sequence[Path], *, prelabeler: PreLabeler | None = None, journal_policy: str = "ask",
                   view: str = "auto", start_s: float | None = None, screenshot: Path | None = None,
                   size: tuple[int, int] = SCREENSHOT_SIZE) -> str:
    """Open the window on ``paths`` and run it until closed, or write a screenshot and return.

    Returns
    -------
    str
        What happened, for the command line.

    Raises
    ------
    HaraInputError
        For a session that cannot be read, a start time outside it, no display without
        ``screenshot``, or Qt missing.
    """
    choose_qt_platform(screenshot=screenshot is not None)
    try:
        from PySide6 import QtCore, QtWidgets

        from hara.labeltool.window import LabelWindow
    except ImportError as exc:
        raise HaraInputError(f"hara label needs PySide6 and pyqtgraph ({exc}); install them with "
                             "pip install PySide6-Essentials pyqtgraph.") from exc
    app = application()
    assert isinstance(app, QtWidgets.QApplication)
    policy = "restore" if screenshot is not None and journal_policy == "ask" else journal_policy
    window = LabelWindow(paths, prelabeler=prelabeler, journal_policy=policy, view=view, start_s=start_s,
                         ask_on_close=screenshot is None, autosave=screenshot is None)
    try:
        session = window.session
        if start_s is not None and not session.start_s <= start_s <= session.end_s:
            raise HaraInputError(f"--time {start_s:g} lies outside {session.name} ({session.start_s:g} s to "
                                 f"{session.end_s:g} s).")
        if screenshot is not None:
            save_screenshot(window, screenshot, size=size)
            kind = window.scene_view.kind if window.scene_view is not None else "no"
            return f"wrote {screenshot} ({size[0]}x{size[1]}, {kind} scene view)"
        window.show()
        app.exec()
        saved = sum(s.editor.is_saved for s in window.sessions.values())
        return f"closed; {saved} of {len(window.sessions)} sessions opened are saved"
    finally:
        window.ask_on_close = False
        window.close()
        window.deleteLater()
        # delete the window (and its OpenGL resources) now, while the application still exists
        QtCore.QCoreApplication.sendPostedEvents(None, QtCore.QEvent.Type.DeferredDelete)
        app.processEvents()
