"""The scene at the position: pyqtgraph's OpenGL view where OpenGL works, a 2D top-and-side view otherwise.

Both show the objects as boxes (cylinders as prisms in 3D) in their colours with their names,
the skeleton in the colour of the current label, the gaze ray and the hands' paths over the
last second. Items are made once per session and moved each frame, so a redraw costs what
one frame holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyqtgraph as pg
from numpy.typing import NDArray
from PySide6 import QtCore, QtGui, QtWidgets

from hara.errors import HaraInputError
from hara.labeltool.scene_geometry import SceneFrame, object_mesh, outlines_2d, pose_matrices, scene_extent
from hara.recording import Recording
from hara.viz.colors import GAZE_COLOR
from hara.viz.shapes import BOX_EDGES

_HAND_TRAIL = (0.10, 0.35, 0.85, 0.9)
_SIDE_NAME = {"top": "from above (x, y)", "side": "from the side (x, z)"}


def opengl_works() -> bool:
    """Whether an OpenGL context can be made and used here (not on the offscreen or minimal platform)."""
    app = QtGui.QGuiApplication.instance()
    if not isinstance(app, QtGui.QGuiApplication) or app.platformName() in ("offscreen", "minimal", "vnc"):
        return False
    try:
        import OpenGL.GL  # noqa: F401  (pyqtgraph's OpenGL items need PyOpenGL)
    except ImportError:
        return False
    context = QtGui.QOpenGLContext()
    if not context.create():
        return False
    surface = QtGui.QOffscreenSurface()
    surface.create()
    usable = context.makeCurrent(surface)
    if usable:
        context.doneCurrent()
    return bool(usable)


def _rgba(color: tuple[float, ...], alpha: float | None = None) -> tuple[float, float, float, float]:
    if alpha is None:
        alpha = color[3] if len(color) > 3 else 1.0
    return (color[0], color[1], color[2], alpha)


def _darker(color: tuple[float, ...], factor: float = 0.55) -> tuple[float, float, float, float]:
    return (color[0] * factor, color[1] * factor, color[2] * factor, 1.0)


def _u8(color: tuple[float, ...]) -> tuple[int, ...]:
    return tuple(int(round(255 * c)) for c in color)


def _is_furniture(recording: Recording, index: int) -> bool:
    obj = recording.scene.objects[index]
    return obj.has("plane") and not obj.has("movable")


def _gl_view_window() -> Any:
    """pyqtgraph's 3D view as a ``QOpenGLWindow`` (shown in a window container).

    A ``QOpenGLWidget`` makes Qt compose the whole main window through OpenGL on every frame,
    which software OpenGL (Mesa's llvmpipe under Xvfb) manages a few times a second; a window
    of its own draws only the scene, many times faster.
    """
    from pyqtgraph.opengl.GLViewWidget import GLViewMixin
    from PySide6 import QtOpenGL

    class GLViewWindow(GLViewMixin, QtOpenGL.QOpenGLWindow):  # type: ignore[misc]
        def rect(self) -> QtCore.QRect:  # what pyqtgraph's text items ask a widget for
            return QtCore.QRect(0, 0, self.width(), self.height())

    window = GLViewWindow()
    surface = QtGui.QSurfaceFormat()
    surface.setSwapInterval(0)  # a scrub draws as fast as it can, not at the display's refresh
    surface.setDepthBufferSize(24)  # a window, unlike a QOpenGLWidget, has no depth buffer unless asked
    window.setFormat(surface)
    return window


def _names_item(names: list[str]) -> Any:
    """A GL item that writes every object's name at its point, in one QPainter pass per frame.

    pyqtgraph's ``GLTextItem`` opens a painter per text, which costs more than the rest of the
    scene in software OpenGL.
    """
    from pyqtgraph.opengl.GLGraphicsItem import GLGraphicsItem

    class NamesItem(GLGraphicsItem):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__()
            self.setGLOptions("additive")
            self.names = names
            self.points = np.zeros((len(names), 3))
            self.shown = np.zeros(len(names), dtype=bool)
            self.font = QtGui.QFont("Sans", 9)
            metrics = QtGui.QFontMetrics(self.font)
            # laid out once: a static text draws from its cached layout, where drawText lays it out every frame
            self.texts = [QtGui.QStaticText(name) for name in names]
            for text in self.texts:
                text.prepare(QtGui.QTransform(), self.font)
            self.boxes = [metrics.boundingRect(name) for name in names]  # relative to the baseline's start
            self.line_height = metrics.height()

        def paint(self) -> None:
            self.setupGLState()
            view = self.view()
            viewport = QtGui.QMatrix4x4()
            viewport.viewport(0.0, float(view.height()), float(view.width()), -float(view.height()))
            project = viewport * self.mvpMatrix()
            painter = QtGui.QPainter(view)
            painter.setPen(QtGui.QColor(25, 25, 25))
            painter.setFont(self.font)
            painter.setRenderHint(QtGui.QPainter.RenderHint.TextAntialiasing)
            placed: list[QtCore.QRect] = []
            for n in np.flatnonzero(self.shown).tolist():
                at = project.map(QtGui.QVector3D(*self.points[n].tolist())).toPoint()
                box = self.boxes[n].translated(at)
                while any(box.intersects(other) for other in placed):  # names of objects close together: stacked
                    box.translate(0, self.line_height)
                placed.append(box)
                painter.drawStaticText(box.topLeft(), self.texts[n])
            painter.end()

    return NamesItem()


class SceneView3D(QtWidgets.QWidget):
    """The scene in pyqtgraph's OpenGL view; orbit with the left mouse button, zoom with the wheel."""

    def __init__(self, recording: Recording) -> None:
        super().__init__()
        import pyqtgraph.opengl as gl

        self.kind = "3d"
        self.view: Any = _gl_view_window()
        self.view.setBackgroundColor((246, 246, 248))
        self.container = QtWidgets.QWidget.createWindowContainer(self.view, self)
        self.container.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.container)
        grid = gl.GLGridItem(color=(0, 0, 0, 40))
        grid.setSize(6, 6)
        grid.setSpacing(0.5, 0.5)
        self.view.addItem(grid)
        objects = recording.scene.objects
        # every object's triangles in one mesh, placed in the world each frame (one draw call, where an
        # item per object costs as much again in software OpenGL)
        meshes = [object_mesh(obj) for obj in objects]
        offsets = np.cumsum([0] + [len(vertices) for vertices, _ in meshes])
        self._local = np.concatenate([np.c_[vertices, np.ones(len(vertices))] for vertices, _ in meshes])  # (V, 4)
        self._owner = np.repeat(np.arange(len(objects)), np.diff(offsets))  # object of each vertex
        self._faces = np.concatenate([faces + offsets[n] for n, (_, faces) in enumerate(meshes)])
        self._face_owner = self._owner[self._faces[:, 0]]
        self._face_colors = np.concatenate([face_colors(vertices, faces, _rgba(obj.color, 1.0))
                                            for (vertices, faces), obj in zip(meshes, objects, strict=True)])
        from OpenGL import GL

        # closed, outward-wound meshes: the faces turned away are culled, half the pixels to fill
        self._mesh = gl.GLMeshItem(smooth=False, shader=None, drawEdges=False,
                                   glOptions={GL.GL_DEPTH_TEST: True, GL.GL_BLEND: False, GL.GL_CULL_FACE: True})
        self.view.addItem(self._mesh)
        # all boxes' 12 edges (not the triangles' diagonals) as one item, in each object's darker colour
        self._edge_colors = np.repeat([_darker(obj.color) for obj in objects], 2 * len(BOX_EDGES), axis=0)
        self._edges = gl.GLLinePlotItem(mode="lines", width=1.5, antialias=False)
        self._bones = gl.GLLinePlotItem(mode="lines", width=5.0, antialias=False)
        self._joints = gl.GLScatterPlotItem(size=9.0, pxMode=True)
        # the gaze ray and the hands' paths as one item of segments, each in its colour (an item costs a draw call)
        self._paths = gl.GLLinePlotItem(mode="lines", width=2.5, antialias=False)
        for item in (self._edges, self._bones, self._joints, self._paths):
            item.setGLOptions("opaque")
            self.view.addItem(item)
        self._names = _names_item([obj.name for obj in objects])
        self.view.addItem(self._names)
        low, high = scene_extent(recording)
        centre = 0.5 * (low + high)
        self.view.setCameraPosition(pos=QtGui.QVector3D(float(centre[0]), float(centre[1]), 0.8),
                                    distance=float(0.8 * np.linalg.norm(high - low)), elevation=30, azimuth=-60)

    def show_frame(self, frame: SceneFrame, skeleton_color: tuple[float, float, float]) -> None:
        matrices = pose_matrices(np.nan_to_num(frame.object_poses, nan=0.0))
        tracked = frame.tracked
        world = np.einsum("vij,vj->vi", matrices[self._owner, :3, :], self._local)  # (V, 3)
        shown = tracked[self._face_owner]
        self._mesh.setVisible(bool(shown.any()))
        self._mesh.setMeshData(vertexes=world, faces=self._faces[shown], faceColors=self._face_colors[shown])
        edges = frame.object_corners[:, BOX_EDGES].reshape(-1, 3)  # (N * 24, 3), NaN for the untracked
        keep = np.repeat(tracked, 2 * len(BOX_EDGES))
        _set_lines(self._edges, edges[keep], color=self._edge_colors[keep])
        corners = np.nan_to_num(frame.object_corners, nan=0.0)
        self._names.points = np.concatenate([corners[..., :2].mean(axis=1), corners[..., 2:].max(axis=1) + 0.03],
                                            axis=1)
        self._names.shown = tracked
        _set_lines(self._bones, frame.bones.reshape(-1, 3), color=_rgba(skeleton_color))
        self._joints.setVisible(frame.joints.size > 0)
        if frame.joints.size:
            self._joints.setData(pos=frame.joints, color=_darker(skeleton_color, 0.7))
        paths = [frame.gaze] if frame.gaze is not None else []
        colors = [np.broadcast_to(_rgba(GAZE_COLOR), (len(paths) and 2, 4))]
        for trail in frame.hand_trails:
            paths.append(np.stack([trail[:-1], trail[1:]], axis=1).reshape(-1, 3))  # a strip as its segments
            colors.append(np.broadcast_to(_HAND_TRAIL, (paths[-1].shape[0], 4)))
        points = np.concatenate(paths) if paths else np.zeros((0, 3))
        _set_lines(self._paths, points, color=np.concatenate(colors))
        self.view.update()


def face_colors(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                color: tuple[float, float, float, float]) -> NDArray[np.float64]:
    """RGBA per triangle, lit from above and a little from +x in the object's frame, shape (F, 4).

    Flat colours with a fixed light keep an object's colour recognisable from every side,
    where OpenGL lighting from the camera turns faces seen edge-on nearly black.
    """
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    brightness = 0.78 + 0.2 * normals[:, 2] + 0.08 * normals[:, 0]
    out = np.empty((faces.shape[0], 4))
    out[:, :3] = np.clip(np.asarray(color[:3])[None, :] * brightness[:, None], 0.0, 1.0)
    out[:, 3] = color[3]
    return out


def _set_lines(item: Any, points: NDArray[np.float64], **style: Any) -> None:
    item.setVisible(points.shape[0] >= 2)
    if points.shape[0] >= 2:
        item.setData(pos=points, **style)


class SceneView2D(QtWidgets.QWidget):
    """The scene from above (x, y) and from the side (x, z), in pyqtgraph's 2D plots: for machines without OpenGL."""

    def __init__(self, recording: Recording) -> None:
        super().__init__()
        self.kind = "2d"
        layout = QtWidgets.QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self._plots: dict[str, Any] = {}
        self._polygons: dict[str, list[QtWidgets.QGraphicsPolygonItem]] = {}
        self._lines: dict[str, dict[str, Any]] = {}
        self._names: list[Any] = []
        self._furniture = [_is_furniture(recording, n) for n in range(len(recording.scene.objects))]
        low, high = scene_extent(recording)
        for side, axes in (("top", (0, 1)), ("side", (0, 2))):
            plot = pg.PlotWidget(background="w", title=f"{_SIDE_NAME[side]}, grid 0.5 m")
            plot.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
            plot.setAspectLocked(True)
            plot.hideButtons()
            plot.setMenuEnabled(False)
            plot.getPlotItem().titleLabel.item.setDefaultTextColor(QtGui.QColor(60, 60, 60))
            # a grid of its own instead of the axes': pyqtgraph redraws an axis grid on every frame
            plot.hideAxis("bottom")
            plot.hideAxis("left")
            plot.addItem(_grid_lines(low[list(axes)], high[list(axes)]))
            plot.setXRange(float(low[axes[0]]), float(high[axes[0]]), padding=0.02)
            plot.setYRange(float(low[axes[1]]), float(high[axes[1]]), padding=0.02)
            polygons = []
            for index, obj in enumerate(recording.scene.objects):
                item = QtWidgets.QGraphicsPolygonItem()
                alpha = 0.35 if self._furniture[index] else 0.85
                item.setBrush(QtGui.QBrush(QtGui.QColor(*_u8(_rgba(obj.color, alpha)))))
                item.setPen(pg.mkPen(_u8(_darker(obj.color)), width=1.5, cosmetic=True))
                plot.addItem(item)
                polygons.append(item)
            self._polygons[side] = polygons
            lines = {
                "trail0": pg.PlotCurveItem(pen=pg.mkPen(_u8(_HAND_TRAIL), width=2)),
                "trail1": pg.PlotCurveItem(pen=pg.mkPen(_u8(_HAND_TRAIL), width=2)),
                "bones": pg.PlotCurveItem(connect="pairs"),
                "gaze": pg.PlotCurveItem(pen=pg.mkPen(_u8(GAZE_COLOR), width=2.5, style=QtCore.Qt.PenStyle.DashLine)),
                "joints": QtWidgets.QGraphicsPathItem(),
            }
            lines["joints"].setPen(pg.mkPen(None))
            for item in lines.values():
                item.setZValue(50)
                plot.addItem(item)
            self._lines[side] = lines
            self._plots[side] = plot
            layout.addWidget(plot)
        self._names_text = [obj.name for obj in recording.scene.objects]
        for obj in recording.scene.objects:
            name = pg.TextItem(obj.name, color=(30, 30, 30), anchor=(0.5, 0.5))
            name.setZValue(60)
            self._plots["top"].addItem(name)
            self._names.append(name)

    def show_frame(self, frame: SceneFrame, skeleton_color: tuple[float, float, float]) -> None:
        tracked = frame.tracked
        corners = np.nan_to_num(frame.object_corners, nan=0.0)
        bone_pen = pg.mkPen(_u8(skeleton_color), width=4)
        joint_brush = pg.mkBrush(_u8(_darker(skeleton_color, 0.7)))
        for side, axes in (("top", [0, 1]), ("side", [0, 2])):
            outlines, on_outline = outlines_2d(corners[..., axes])
            # nearer the eye on top: higher objects from above, lower y from the side
            depths = corners[..., 2].max(axis=1) if side == "top" else -corners[..., 1].mean(axis=1)
            for n, item in enumerate(self._polygons[side]):
                item.setVisible(bool(tracked[n]))
                if tracked[n]:
                    points = outlines[n][on_outline[n]]
                    item.setPolygon(QtGui.QPolygonF([QtCore.QPointF(x, y) for x, y in points.tolist()]))
                    item.setZValue(float(depths[n]) - (100.0 if self._furniture[n] else 0.0))
            lines = self._lines[side]
            bones = frame.bones.reshape(-1, 3)[:, axes]
            lines["bones"].setData(bones[:, 0], bones[:, 1], pen=bone_pen)
            dots = QtGui.QPainterPath()
            for x, y in frame.joints[:, axes].tolist():
                dots.addEllipse(QtCore.QPointF(x, y), 0.018, 0.018)
            lines["joints"].setPath(dots)
            lines["joints"].setBrush(joint_brush)
            gaze = frame.gaze[:, axes] if frame.gaze is not None else np.zeros((0, 2))
            lines["gaze"].setData(gaze[:, 0], gaze[:, 1])
            for n in range(2):
                trail = frame.hand_trails[n][:, axes] if n < len(frame.hand_trails) else np.zeros((0, 2))
                lines[f"trail{n}"].setData(trail[:, 0], trail[:, 1])
        view_box = self._plots["top"].getPlotItem().getViewBox()
        placed: list[QtCore.QRectF] = []
        for n in np.argsort(-corners[:, :, 2].max(axis=1)):  # the highest object's name where it is
            name = self._names[n]
            name.setVisible(bool(tracked[n]))
            if not tracked[n]:
                continue
            centre = view_box.mapViewToScene(QtCore.QPointF(*corners[n, :, :2].mean(axis=0).tolist()))
            box = QtCore.QRectF(0, 0, 7.0 * len(self._names_text[n]), 14.0)
            box.moveCenter(centre)
            while any(box.intersects(other) for other in placed):  # objects on top of each other: names stacked
                box.translate(0.0, 14.0)
            placed.append(box)
            name.setPos(view_box.mapSceneToView(box.center()))


def _grid_lines(low: NDArray[np.float64], high: NDArray[np.float64], spacing_m: float = 0.5) -> Any:
    """Grid lines every ``spacing_m`` over a 2D box (padded by a metre), as one curve item."""
    xs = np.arange(np.floor(low[0] / spacing_m) - 2, np.ceil(high[0] / spacing_m) + 3) * spacing_m
    ys = np.arange(np.floor(low[1] / spacing_m) - 2, np.ceil(high[1] / spacing_m) + 3) * spacing_m
    vertical = np.stack([np.repeat(xs, 2), np.tile([ys[0], ys[-1]], xs.size)], axis=1)
    horizontal = np.stack([np.tile([xs[0], xs[-1]], ys.size), np.repeat(ys, 2)], axis=1)
    points = np.concatenate([vertical, horizontal])
    item = pg.PlotCurveItem(points[:, 0], points[:, 1], connect="pairs", pen=pg.mkPen((0, 0, 0, 28), width=1))
    item.setZValue(-200)
    return item


def scene_view_kind(view: str) -> str:
    """The scene view to make: "3d" when asked for or, with ``view="auto"``, when OpenGL works; "2d" otherwise.

    Raises
    ------
    HaraInputError
        When the 3D view is asked for where OpenGL does not work.
    """
    if view == "2d":
        return "2d"
    if opengl_works():
        return "3d"
    if view == "3d":
        platform = QtGui.QGuiApplication.platformName()
        raise HaraInputError(f"--view 3d needs OpenGL, which Qt's {platform!r} platform does not give here; "
                             "use --view 2d, or run under a display (Xvfb with Mesa on a server).")
    return "2d"


def make_scene_view(recording: Recording, kind: str) -> SceneView3D | SceneView2D:
    """The scene view of ``kind`` (from :func:`scene_view_kind`) for ``recording``."""
    return SceneView3D(recording) if kind == "3d" else SceneView2D(recording)
