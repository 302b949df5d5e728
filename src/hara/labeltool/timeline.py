"""The two time strips of the labeling tool: the overview of the whole session and the detail strip.

Both draw segments as images of label colours sampled at pixel columns, so a redraw costs the
strip's width, not the number of segments. A change of position moves only the position's line:
the overview's when it moves by a pixel, and the detail strip's within the middle of the strip
(:data:`RECENTRE_MARGIN`); the strip's seconds are drawn again when the position nears an edge
(it is centred again) or the labels change. The detail strip adds the boundaries in view (a
press within 6 pixels of one drags it), the names of wide segments, and, with a model, rows of
its predicted labels and of its per-class scores.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pyqtgraph as pg
from numpy.typing import NDArray
from PySide6 import QtCore, QtGui, QtWidgets

from hara.labels import LabelVocabulary
from hara.labeltool.model import LOW_CONFIDENCE, LabelEditor
from hara.labeltool.prelabel import PreLabels

#: Pixel columns the strips sample the segments at.
COLUMNS = 1600
_WHITE = np.array([255, 255, 255], dtype=np.uint8)
_MARKER_PEN = (220, 20, 20)
#: The detail strip is centred on the position again when the position comes this close to an edge
#: (a share of the strip's width); until then only its line moves.
RECENTRE_MARGIN = 0.2


def format_time(time_s: float) -> str:
    """Seconds as ``m:ss.s`` (``h:mm:ss`` past an hour)."""
    sign = "-" if time_s < 0 else ""
    total = abs(time_s)
    minutes, seconds = divmod(total, 60.0)
    if minutes >= 60:
        hours, minutes = divmod(minutes, 60)
        return f"{sign}{int(hours)}:{int(minutes):02d}:{seconds:04.1f}"
    return f"{sign}{int(minutes)}:{seconds:04.1f}"


def label_colors_u8(vocabulary: LabelVocabulary) -> NDArray[np.uint8]:
    """The vocabulary's colours as 8-bit RGB, shape (L, 3)."""
    return np.asarray(np.round(vocabulary.colors * 255), dtype=np.uint8)


def column_label_ids(bounds: NDArray[np.float64], ids: NDArray[np.int64], times_s: NDArray[np.float64]) -> NDArray[np.int64]:
    """The label id at each time; -1 outside the segments."""
    index = np.searchsorted(bounds, times_s, side="right") - 1
    inside = (index >= 0) & (index < ids.size)
    return np.where(inside, ids[np.clip(index, 0, ids.size - 1)], -1)


def color_row(label_ids: NDArray[np.int64], colors: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """RGB per column, white where the id is -1, shape (W, 3)."""
    out = colors[np.clip(label_ids, 0, colors.shape[0] - 1)]
    out[label_ids < 0] = _WHITE
    return np.asarray(out, dtype=np.uint8)


class TimeAxis(pg.AxisItem):
    """A time axis labelled m:ss."""

    def tickStrings(self, values: list[float], scale: float, spacing: float) -> list[str]:  # noqa: N802 (Qt's name)
        return [format_time(v).split(".")[0] if spacing >= 1 else format_time(v) for v in values]


class SeekViewBox(pg.ViewBox):
    """A view box whose clicks and drags report times instead of panning."""

    def __init__(self, on_seek: Callable[[float], None], *, on_pan: Callable[[float], None] | None = None,
                 on_wheel: Callable[[int], None] | None = None,
                 on_grab: Callable[[float, float], bool] | None = None,
                 on_drag: Callable[[float, bool], None] | None = None) -> None:
        super().__init__(enableMenu=False)
        self.setMouseEnabled(x=False, y=False)
        self._on_seek, self._on_pan, self._on_wheel = on_seek, on_pan, on_wheel
        self._on_grab, self._on_drag = on_grab, on_drag
        self._grabbed = False

    def mouseClickEvent(self, ev: Any) -> None:  # noqa: N802 (Qt's name)
        if ev.button() == QtCore.Qt.MouseButton.LeftButton:
            ev.accept()
            self._on_seek(self.mapSceneToView(ev.scenePos()).x())

    def mouseDragEvent(self, ev: Any, axis: int | None = None) -> None:  # noqa: N802 (Qt's name)
        if ev.button() != QtCore.Qt.MouseButton.LeftButton:
            return
        ev.accept()
        here = self.mapSceneToView(ev.scenePos()).x()
        if ev.isStart() and self._on_grab is not None:  # a press on a boundary drags the boundary
            pressed = self.mapSceneToView(ev.buttonDownScenePos()).x()
            self._grabbed = self._on_grab(pressed, self.viewPixelSize()[0])
        if self._grabbed and self._on_drag is not None:
            self._on_drag(here, bool(ev.isFinish()))
            self._grabbed = not ev.isFinish()
            return
        if self._on_pan is None:
            self._on_seek(here)
        else:  # the strip follows the mouse like paper under a finger
            self._on_pan(self.mapSceneToView(ev.lastScenePos()).x() - here)

    def wheelEvent(self, ev: Any, axis: int | None = None) -> None:  # noqa: N802 (Qt's name)
        if self._on_wheel is not None:
            ev.accept()
            self._on_wheel(1 if ev.delta() < 0 else -1)


def _strip(view_box: pg.ViewBox) -> pg.PlotWidget:
    plot = pg.PlotWidget(viewBox=view_box, axisItems={"bottom": TimeAxis("bottom")}, background="w")
    plot.hideButtons()
    plot.setMenuEnabled(False)
    plot.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
    for name in ("bottom", "left"):
        plot.getAxis(name).setTextPen("k")
        plot.getAxis(name).setPen((120, 120, 120))
    return plot


class OverviewBar(QtWidgets.QWidget):
    """The whole session's segments in their colours, a row marking low-confidence ones, and the position."""

    def __init__(self, on_seek: Callable[[float], None]) -> None:
        super().__init__()
        self.plot = _strip(SeekViewBox(on_seek))
        self.plot.getAxis("left").setWidth(70)
        self.plot.getAxis("left").setTicks([[(0.5, "session"), (-0.15, "")]])
        self.image = pg.ImageItem(axisOrder="row-major")
        self.unsure = pg.ImageItem(axisOrder="row-major")
        self.ticks = pg.PlotCurveItem(pen=pg.mkPen((30, 30, 30, 110), width=1), connect="pairs")
        self.marker = pg.InfiniteLine(angle=90, movable=False, pen=pg.mkPen(_MARKER_PEN, width=2))
        for item in (self.image, self.unsure, self.ticks, self.marker):
            self.plot.addItem(item)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plot)
        self.setFixedHeight(64)
        self._span = (0.0, 1.0)

    def set_span(self, start_s: float, end_s: float) -> None:
        self._span = (start_s, end_s)
        self.plot.setXRange(start_s, end_s, padding=0.0)
        self.plot.setYRange(-0.3, 1.0, padding=0.0)

    def set_labels(self, editor: LabelEditor) -> None:
        start, end = self._span
        times = start + (np.arange(COLUMNS) + 0.5) * (end - start) / COLUMNS
        bounds, ids = editor.boundaries_s, editor.label_ids
        row = color_row(column_label_ids(bounds, ids, times), label_colors_u8(editor.vocabulary))
        self.image.setImage(row[None], autoLevels=False)
        self.image.setRect(QtCore.QRectF(start, 0.0, end - start, 1.0))
        index = np.clip(np.searchsorted(bounds, times, side="right") - 1, 0, ids.size - 1)
        with np.errstate(invalid="ignore"):
            low = editor.confidence[index] < LOW_CONFIDENCE
        unsure = np.where(low[:, None], np.array([[150, 20, 20]], np.uint8), np.array([[235, 235, 235]], np.uint8))
        self.unsure.setImage(unsure[None].astype(np.uint8), autoLevels=False)
        self.unsure.setRect(QtCore.QRectF(start, -0.3, end - start, 0.25))
        inner = bounds[1:-1]
        if inner.size <= 400:  # beyond that the lines would paint the bar grey
            xs = np.repeat(inner, 2)
            ys = np.tile([0.0, 1.0], inner.size)
            self.ticks.setData(xs, ys)
        else:
            self.ticks.setData([], [])

    def set_position(self, time_s: float) -> None:
        """Move the position's line, when that moves it by half a pixel or more."""
        seconds_per_pixel = (self._span[1] - self._span[0]) / max(self.plot.getViewBox().width(), 1.0)
        if abs(time_s - self.marker.value()) >= 0.5 * seconds_per_pixel:
            self.marker.setValue(time_s)


class DetailStrip(QtWidgets.QWidget):
    """The seconds around the position: segments with draggable boundaries, and a model's rows.

    Parameters
    ----------
    on_seek : callable
        Called with a time clicked.
    on_pan : callable
        Called with seconds to move the position by (a drag of the strip).
    on_zoom : callable
        Called with +1 (wider) or -1 (narrower) from the mouse wheel.
    on_move_boundary : callable
        Called with a boundary's index and the time it was dragged to.
    """

    def __init__(self, on_seek: Callable[[float], None], on_pan: Callable[[float], None],
                 on_zoom: Callable[[int], None], on_move_boundary: Callable[[int, float], None]) -> None:
        super().__init__()
        self.plot = _strip(SeekViewBox(on_seek, on_pan=on_pan, on_wheel=on_zoom, on_grab=self.grab_boundary,
                                       on_drag=self.drag_boundary))
        self.plot.getAxis("left").setWidth(70)
        self._on_move_boundary = on_move_boundary
        self.labels_image = pg.ImageItem(axisOrder="row-major")
        self.model_image = pg.ImageItem(axisOrder="row-major")
        self.scores_image = pg.ImageItem(axisOrder="row-major")
        for item in (self.scores_image, self.model_image, self.labels_image):
            self.plot.addItem(item)
        self.marker = pg.InfiniteLine(angle=90, movable=False, pen=pg.mkPen(_MARKER_PEN, width=3))
        self.marker.setZValue(20)
        self.plot.addItem(self.marker)
        # every boundary in view as one curve (a line item each would cost a redraw per line and frame)
        self.boundaries = pg.PlotCurveItem(pen=pg.mkPen((20, 20, 20), width=2), connect="pairs")
        self.boundaries.setZValue(10)
        self.plot.addItem(self.boundaries)
        self.drag_line = pg.InfiniteLine(angle=90, movable=False, pen=pg.mkPen((0, 90, 200), width=4))
        self.drag_line.setZValue(15)
        self.drag_line.hide()
        self.plot.addItem(self.drag_line)
        self.dragged: int | None = None
        #: The seconds shown, (start, width); None before the first drawing.
        self.drawn: tuple[float, float] | None = None
        self._stale = True  # the labels or the model changed since the strip was drawn
        self._lines_shown: tuple[int, bytes] | None = None
        self._names: list[pg.TextItem] = []
        self._editor: LabelEditor | None = None
        self._prelabels: PreLabels | None = None
        self._scores: NDArray[np.float64] | None = None
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plot)
        self.set_model(None)

    @property
    def rows(self) -> int:
        """Rows of the strip: the labels, and with a model its labels and one row per class."""
        if self._prelabels is None:
            return 1
        return 2 + len(self._prelabels.segments.vocabulary)

    def set_model(self, prelabels: PreLabels | None) -> None:
        """Show (or hide) a model's rows: its labels and its per-class scores (0..1, posteriors where known)."""
        self._prelabels = prelabels
        self._scores = None
        ticks = [(self.rows - 0.5, "labels")]
        if prelabels is not None:
            recognition = prelabels.recognition
            values = recognition.posteriors if recognition.posteriors is not None else recognition.scores
            if recognition.posteriors is None and prelabels.score_kind != "probability":
                low, high = float(values.min()), float(values.max())
                values = (values - low) / max(high - low, 1e-12)
            self._scores = np.clip(values, 0.0, 1.0)
            names = prelabels.segments.vocabulary.names
            ticks += [(self.rows - 1.5, "model")] + [(len(names) - 0.5 - n, name) for n, name in enumerate(names)]
        self.plot.getAxis("left").setTicks([ticks])
        self.plot.setYRange(0.0, float(self.rows), padding=0.0)
        self._stale = True
        self.setFixedHeight(72 + (40 if prelabels is None else 18 * self.rows))
        self.model_image.setVisible(prelabels is not None)
        self.scores_image.setVisible(prelabels is not None)

    def set_labels(self, editor: LabelEditor) -> None:
        self._editor = editor
        self._lines_shown = None
        self._stale = True

    def update_view(self, time_s: float, width_s: float, *, centre: bool = False) -> None:
        """Show ``time_s`` in a strip ``width_s`` wide: only the line moves while ``time_s`` stays off its edges.

        The strip is centred on ``time_s`` again when ``time_s`` comes within :data:`RECENTRE_MARGIN`
        of an edge, the width changed, or ``centre`` is true (a drag of the strip, which follows the
        mouse); it is drawn again where it is when the labels or the model changed.
        """
        if self._editor is None:
            return
        self.marker.setValue(time_s)
        drawn = self.drawn
        keep = (not centre and drawn is not None and drawn[1] == width_s
                and drawn[0] + RECENTRE_MARGIN * width_s <= time_s <= drawn[0] + (1.0 - RECENTRE_MARGIN) * width_s)
        if keep and not self._stale:
            return
        start = drawn[0] if keep and drawn is not None else time_s - 0.5 * width_s
        end = start + width_s
        self.drawn, self._stale = (start, width_s), False
        self.plot.setXRange(start, end, padding=0.0)
        times = start + (np.arange(COLUMNS) + 0.5) * width_s / COLUMNS
        editor, rows = self._editor, self.rows
        ids = column_label_ids(editor.boundaries_s, editor.label_ids, times)
        self.labels_image.setImage(color_row(ids, label_colors_u8(editor.vocabulary))[None], autoLevels=False)
        self.labels_image.setRect(QtCore.QRectF(start, rows - 1.0, width_s, 1.0))
        if self._prelabels is not None and self._scores is not None:
            self._draw_model(times, start, width_s)
        self._draw_boundaries(start, end)
        self._draw_names(start, end)

    def _draw_model(self, times: NDArray[np.float64], start: float, width_s: float) -> None:
        assert self._prelabels is not None and self._scores is not None
        recognition = self._prelabels.recognition
        colors = label_colors_u8(self._prelabels.segments.vocabulary)
        index = np.searchsorted(recognition.times_s, times, side="right") - 1
        valid = (index >= 0) & (times <= recognition.times_s[-1] + 0.2)
        ids = np.where(valid, recognition.label_ids[np.clip(index, 0, None)], -1)
        self.model_image.setImage(color_row(ids, colors)[None], autoLevels=False)
        self.model_image.setRect(QtCore.QRectF(start, self.rows - 2.0, width_s, 1.0))
        scores = self._scores[np.clip(index, 0, None)].T  # (L, W): class 0 first
        tint = 255.0 - scores[..., None] * (255.0 - colors[:, None, :].astype(np.float64))
        tint[:, ~valid] = 255.0
        # row-major images run upwards in y, and class 0 is listed on top
        self.scores_image.setImage(np.asarray(tint[::-1], dtype=np.uint8), autoLevels=False)
        self.scores_image.setRect(QtCore.QRectF(start, 0.0, width_s, float(scores.shape[0])))

    def _draw_boundaries(self, start: float, end: float) -> None:
        assert self._editor is not None
        bounds = self._editor.boundaries_s
        first, last = np.searchsorted(bounds, [start - 1.0, end + 1.0])
        inner = bounds[max(first, 1):min(last, bounds.size - 1)]
        key = (self._editor.revision, inner.tobytes())
        if key == self._lines_shown:  # the same boundaries as last time: the curve stays
            return
        self._lines_shown = key
        self.boundaries.setData(np.repeat(inner, 2), np.tile([0.0, float(self.rows)], inner.size))

    def grab_boundary(self, time_s: float, seconds_per_pixel: float) -> bool:
        """Start dragging the inner boundary within 6 pixels of ``time_s``; False when there is none."""
        if self._editor is None:
            return False
        index = self._editor.nearest_boundary(time_s)
        if index is None or abs(self._editor.boundaries_s[index] - time_s) > 6 * seconds_per_pixel:
            return False
        self.dragged = index
        self.drag_line.setValue(float(self._editor.boundaries_s[index]))
        self.drag_line.show()
        return True

    def drag_boundary(self, time_s: float, finished: bool) -> None:
        """Follow the mouse with the dragged boundary; on release, move it there."""
        self.drag_line.setValue(time_s)
        if finished and self.dragged is not None:
            index, self.dragged = self.dragged, None
            self.drag_line.hide()
            self._lines_shown = None
            self._stale = True
            self._on_move_boundary(index, time_s)

    def _draw_names(self, start: float, end: float) -> None:
        assert self._editor is not None
        editor = self._editor
        bounds = np.clip(editor.boundaries_s, start, end)
        wide = np.flatnonzero(np.diff(bounds) >= 0.07 * (end - start))[:24]
        while len(self._names) < wide.size:
            text = pg.TextItem(color=(20, 20, 20), anchor=(0.5, 0.5))
            text.setZValue(5)
            self.plot.addItem(text)
            self._names.append(text)
        y = self.rows - 0.5
        for n, item in enumerate(self._names):
            if n < wide.size:
                k = int(wide[n])
                item.setText(editor.vocabulary.names[int(editor.label_ids[k])])
                item.setPos(0.5 * (bounds[k] + bounds[k + 1]), y)
                item.show()
            else:
                item.hide()


class PositionLine(QtWidgets.QWidget):
    """The line above the strips: the time and frame (plain text, every step), then the segment's (rich text).

    The time changes at every step: a plain-text label of fixed width neither lays out rich
    text nor makes the layout move the widgets around it; the segment's text is set only when
    it changes.
    """

    def __init__(self) -> None:
        super().__init__()
        self.position = QtWidgets.QLabel()
        self.position.setTextFormat(QtCore.Qt.TextFormat.PlainText)
        bold = self.position.font()
        bold.setBold(True)
        self.position.setFont(bold)
        metrics = self.position.fontMetrics()
        widest = "0:00:00.0 / 0:00:00.0 · frame 00000000 of 00000000 · "
        self.position.setFixedSize(metrics.horizontalAdvance(widest) + 8, metrics.height() + 6)
        self.segment = QtWidgets.QLabel()
        self.segment.setTextFormat(QtCore.Qt.TextFormat.RichText)
        self.segment.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Fixed)
        self.segment.setFixedHeight(self.position.height())
        layout = QtWidgets.QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(0)
        layout.addWidget(self.position)
        layout.addWidget(self.segment, stretch=1)

    def show_position(self, text: str) -> None:
        self.position.setText(text)

    def show_segment(self, rich_text: str) -> None:
        if rich_text != self.segment.text():
            self.segment.setText(rich_text)

    def text(self) -> str:
        """Both parts, as shown."""
        return self.position.text() + self.segment.text()


def swatch_icon(rgb: tuple[float, float, float], size: int = 14) -> QtGui.QIcon:
    """A square of one colour, for the label list."""
    pixmap = QtGui.QPixmap(size, size)
    pixmap.fill(QtGui.QColor.fromRgbF(*rgb))
    return QtGui.QIcon(pixmap)
