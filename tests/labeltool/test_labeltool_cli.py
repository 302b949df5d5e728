"""`hara label`: the screenshot of the real window (offscreen, and under Xvfb with the 3D view), bad input."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

pytest.importorskip("PySide6")
pytest.importorskip("pyqtgraph")

from hara.cli import main  # noqa: E402
from hara.labels import LabelVocabulary  # noqa: E402


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def picture_facts(path: Path) -> tuple[float, int, set[tuple[int, int, int]]]:
    """Pixel variance, number of distinct colours, and the colours themselves (8-bit RGB)."""
    pixels = np.round(imread(str(path))[..., :3] * 255).astype(np.int64)
    colors = {tuple(int(c) for c in row) for row in np.unique(pixels.reshape(-1, 3), axis=0)}
    return float(pixels.var()), len(colors), colors


def label_colors_present(colors: set[tuple[int, int, int]]) -> int:
    wanted = {tuple(int(round(255 * c)) for c in rgb) for rgb in LabelVocabulary().colors}
    return len(wanted & colors)


def test_screenshot_offscreen_with_a_model(capsys, sessions, quick_model, tmp_path):
    out = tmp_path / "shot.png"
    status, stdout, err = run(capsys, "label", sessions / "a_take.h5", "--model", quick_model, "--screenshot", out,
                              "--time", "12.5", "--size", "1200x800")
    assert status == 0, err
    assert f"wrote {out} (1200x800, 2d scene view)" in stdout
    variance, count, colors = picture_facts(out)
    assert imread(str(out)).shape[:2] == (800, 1200)
    assert variance > 500 and count > 50
    assert label_colors_present(colors) >= 4  # the segments in their labels' colours


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs Xvfb (apt install xvfb) for OpenGL")
def test_screenshot_under_xvfb_draws_the_3d_view(sessions, tmp_path):
    out = tmp_path / "shot3d.png"
    env = {k: v for k, v in os.environ.items() if k not in ("QT_QPA_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1920x1200x24", sys.executable, "-m", "hara", "label",
                           str(sessions / "a_take.h5"), "--view", "3d", "--screenshot", str(out), "--time", "20"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "3d scene view" in done.stdout
    variance, count, colors = picture_facts(out)
    assert variance > 500 and count > 200 and label_colors_present(colors) >= 4
    scene = np.round(imread(str(out))[:600, :1300, :3] * 255)  # the scene view's corner of the window
    assert scene.reshape(-1, 3).std(axis=0).max() > 10  # objects drawn, not an empty background


_NEXT_SESSION_IN_3D = """
import sys
from PySide6 import QtCore
from hara.labeltool.app import application
from hara.labeltool.window import LabelWindow
app = application()
window = LabelWindow(sys.argv[1:], view="3d", journal_policy="discard", ask_on_close=False, autosave=False)
window.resize(1200, 800)
window.show()
for index in (0, 1):
    if index:
        window.do_session(1)
    window.wait_for_frames()
    window.seek(12.0)
    timer = QtCore.QElapsedTimer()
    timer.start()
    while timer.elapsed() < 400:
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 50)
    picture = window.scene_view.view.grabFramebuffer()
    colors = {picture.pixel(x, y) for x in range(0, picture.width(), 7) for y in range(0, picture.height(), 7)}
    print(window.session.name, len(colors))
window.close()
"""


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs Xvfb (apt install xvfb) for OpenGL")
def test_the_next_session_of_a_folder_draws_in_3d_too(sessions):
    env = {k: v for k, v in os.environ.items() if k not in ("QT_QPA_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1920x1200x24", sys.executable, "-c", _NEXT_SESSION_IN_3D,
                           str(sessions / "a_take.h5"), str(sessions / "b_take.h5")],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    # a scene view made later finds pyqtgraph's shaders (pyqtgraph reports a failed item on stdout)
    assert "Error while drawing" not in done.stdout + done.stderr
    shown = dict(line.split() for line in done.stdout.splitlines() if line.endswith(tuple("0123456789")))
    assert set(shown) == {"a_take.h5", "b_take.h5"} and min(int(v) for v in shown.values()) > 20, shown


def test_bad_input_gets_one_line_and_exit_2(capsys, sessions, tmp_path, quick_model, monkeypatch):
    session = sessions / "a_take.h5"
    cases = [
        (("label", tmp_path / "missing.h5"), "missing.h5: no such session file or folder"),
        (("label", sessions, "--predictions", tmp_path / "p.h5"), "--predictions is for one session file"),
        (("label", session, "--model", quick_model, "--predictions", tmp_path / "p.h5"),
         "Give --model or --predictions, not both"),
        (("label", session, "--screenshot", tmp_path / "shot.jpg"), "shot.jpg: the screenshot must be a .png file"),
        (("label", session, "--screenshot", tmp_path / "nope" / "shot.png"), "does not exist"),
        (("label", session, "--screenshot", tmp_path / "s.png", "--size", "big"), "--size must be WIDTHxHEIGHT"),
        (("label", session, "--screenshot", tmp_path / "s.png", "--time", "999"),
         "--time 999 lies outside a_take.h5 (0 s to 40 s)"),
        (("label", session, "--model", tmp_path / "missing.hara-model"), "missing.hara-model"),
        (("label", session, "--predictions", tmp_path / "missing.h5"), "missing.h5"),
        (("label", session, "--view", "3d", "--screenshot", tmp_path / "s.png"),
         "--view 3d needs OpenGL, which Qt's 'offscreen' platform does not give here"),
    ]
    (tmp_path / "empty").mkdir()
    cases.append((("label", tmp_path / "empty"), "the folder holds no session files"))
    (tmp_path / "notes.h5").write_text("not a session")
    cases.append((("label", tmp_path / "notes.h5", "--screenshot", tmp_path / "s.png"), "not an HDF5 file"))
    for args, message in cases:
        status, _, err = run(capsys, *args)
        assert status == 2, (args, err)
        assert message in err and err.count("\n") == 1 and err.startswith("hara: error: "), (args, err)
    for name in ("QT_QPA_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    status, _, err = run(capsys, "label", session)
    assert status == 2 and "hara label needs a display" in err


def test_predictions_of_another_session_are_refused(capsys, sessions, quick_model, tmp_path):
    from hara.models import load_model
    from hara.predictions import write_predictions
    from hara.recognition import predict_recording
    from hara.recording_file import read_recording

    predictions = predict_recording(load_model(quick_model), read_recording(sessions / "b_take.h5"))
    write_predictions(tmp_path / "b.predictions.h5", predictions)
    status, _, err = run(capsys, "label", sessions / "a_take.h5", "--predictions", tmp_path / "b.predictions.h5",
                         "--screenshot", tmp_path / "s.png")
    assert status == 2 and "the predictions were made for another session" in err
    status, out, err = run(capsys, "label", sessions / "b_take.h5", "--predictions", tmp_path / "b.predictions.h5",
                           "--screenshot", tmp_path / "s.png")
    assert status == 0 and "2d scene view" in out, err
