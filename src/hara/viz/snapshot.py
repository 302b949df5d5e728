"""A still picture of the scene at one time (matplotlib, headless): ``hara snapshot``.

The 3D scene at time T: object boxes and cylinders in the scene's shapes, sizes and colours,
each with its name, the skeleton as lines (a joint that a rigid body stands in for as a named
diamond, with no bones), the hands' (and moving objects') paths over the last second, the gaze
ray, and the anticipated trajectories in their label colours when predictions are given.
The title carries the time and the true (and predicted) label in its colour. With a
``window_s``, a strip below shows the true against the predicted labels over T +/- window.

Figures are made with :class:`matplotlib.figure.Figure` and the Agg canvas, never pyplot,
so nothing global changes and no display is needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Line3DCollection
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.predictions import Predictions
from hara.recording import Recording
from hara.viz.colors import SKELETON_COLOR
from hara.viz.snapshot_scene import (
    anticipated_paths,
    camera_azimuth_deg,
    draw_anticipation,
    draw_gaze,
    draw_ghosts,
    draw_names,
    draw_objects,
    draw_skeleton,
    draw_stand_ins,
    draw_trails,
    object_names,
    set_view,
    stand_in_names,
    trail_paths,
    view_box,
)

DEFAULT_SIZE_PX = (1200, 900)
_DPI = 100


def parse_size_px(text: str) -> tuple[int, int]:
    """``"1200x900"`` -> ``(1200, 900)``.

    Raises
    ------
    HaraInputError
        When the text is not WIDTHxHEIGHT with both between 200 and 8000 pixels.
    """
    parts = text.lower().split("x")
    try:
        width, height = (int(p) for p in parts)
    except ValueError:
        raise HaraInputError(f"The size must be WIDTHxHEIGHT in pixels, e.g. 1200x900. Got {text!r} instead.") from None
    if not (200 <= width <= 8000 and 200 <= height <= 8000):
        raise HaraInputError(f"The size must be between 200 and 8000 pixels per side. Got {text!r} instead.")
    return width, height


def frame_index_at(recording: Recording, time_s: float, *, source: str = "the recording") -> int:
    """The frame nearest to ``time_s``.

    Raises
    ------
    HaraInputError
        When ``time_s`` lies outside the recording's frames; the message gives the valid range.
    """
    times = recording.times_s
    if len(recording) == 0:
        raise HaraInputError(f"{source}: has no frames to draw.")
    if not (np.isfinite(time_s) and times[0] <= time_s <= times[-1]):
        raise HaraInputError(
            f"The time {time_s:g} s lies outside {source}: its frames span {times[0]:.3f} s to {times[-1]:.3f} s."
        )
    after = int(np.searchsorted(times, time_s))
    candidates = [i for i in (after - 1, after) if 0 <= i < times.size]
    return min(candidates, key=lambda i: abs(times[i] - time_s))


@dataclass(frozen=True)
class LabelRuns:
    """Runs of equal labels for a strip: run i spans ``[starts_s[i], ends_s[i])``."""

    starts_s: NDArray[np.float64]
    ends_s: NDArray[np.float64]
    label_ids: NDArray[np.int64]


def segment_runs(segments: Segments, start_s: float, end_s: float) -> LabelRuns:
    """The true label runs within ``[start_s, end_s]`` (empty when they do not overlap)."""
    if end_s <= segments.boundaries_s[0] or start_s >= segments.boundaries_s[-1]:
        return LabelRuns(np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64))
    runs = segments.clipped(start_s, end_s).merged_runs()
    return LabelRuns(runs.starts_s, runs.ends_s, runs.label_ids)


def prediction_runs(times_s: NDArray[np.float64], label_ids: NDArray[np.int64], start_s: float, end_s: float,
                    *, hold_s: float) -> LabelRuns:
    """Runs of the predicted label: each prediction holds until the next (at most ``hold_s``)."""
    keep = np.flatnonzero((times_s >= start_s - hold_s) & (times_s < end_s))
    if keep.size == 0:
        return LabelRuns(np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64))
    times, ids = times_s[keep], label_ids[keep]
    ends = np.minimum(np.append(times[1:], times[-1] + hold_s), times + hold_s)
    change = np.concatenate([[True], (ids[1:] != ids[:-1]) | (times[1:] > ends[:-1] + 1e-9)])
    starts = np.flatnonzero(change)
    last = np.append(starts[1:] - 1, times.size - 1)
    return LabelRuns(
        np.maximum(times[starts], start_s), np.minimum(ends[last], end_s), ids[starts].astype(np.int64)
    )


# --------------------------------------------------------------------------------------
# Drawing


def _title_row(fig: Figure, items: list[tuple[str, tuple[float, float, float] | None]]) -> None:
    """Texts left to right along the top; those with a colour are badges in that colour."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    width_px = fig.get_figwidth() * fig.dpi
    x, y = 0.02, 0.965
    for text, color in items:
        style: dict[str, object] = {"fontsize": 15, "va": "center", "ha": "left"}
        if color is not None:
            luminance = 0.299 * color[0] + 0.587 * color[1] + 0.114 * color[2]
            style.update(fontweight="bold", color="black" if luminance > 0.6 else "white",
                         bbox={"boxstyle": "round,pad=0.35", "facecolor": color, "edgecolor": "none"})
        artist = fig.text(x, y, text, **style)  # type: ignore[arg-type]
        x += artist.get_window_extent(renderer).width / width_px + 0.03


def _draw_strip(ax: Axes, recording: Recording, predictions: Predictions | None, time_s: float,
                window_s: float, vocabulary: LabelVocabulary) -> None:
    start, end = time_s - window_s, time_s + window_s
    rows: list[tuple[str, LabelRuns]] = []
    if recording.labels is not None:
        rows.append(("true", segment_runs(recording.labels, start, end)))
    if predictions is not None and predictions.recognition is not None:
        rec = predictions.recognition
        hold = 2.0 * float(np.median(np.diff(rec.times_s))) if len(rec) > 1 else recording.frame_period_s
        rows.append(("predicted", prediction_runs(rec.times_s, rec.label_ids, start, end, hold_s=hold)))
    used: set[int] = set()
    for row, (_, runs) in enumerate(reversed(rows)):
        for s, e, label_id in zip(runs.starts_s, runs.ends_s, runs.label_ids, strict=True):
            ax.broken_barh([(s, e - s)], (row + 0.1, 0.8), facecolors=vocabulary.color(int(label_id)))
            used.add(int(label_id))
    ax.axvline(time_s, color="black", linewidth=1.5)
    ax.set_xlim(start, end)
    ax.set_ylim(0, max(len(rows), 1))
    ax.set_yticks([i + 0.5 for i in range(len(rows))], [name for name, _ in reversed(rows)])
    ax.set_xlabel("time (s)")
    if not rows:
        ax.text(time_s, 0.5, "no labels or predictions", ha="center", va="center")
    handles = [Patch(facecolor=vocabulary.color(i), label=vocabulary.names[i]) for i in sorted(used)]
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=9, frameon=False)


def render_snapshot(
    recording: Recording,
    time_s: float,
    *,
    predictions: Predictions | None = None,
    window_s: float | None = None,
    size_px: tuple[int, int] = DEFAULT_SIZE_PX,
    trail_s: float = 1.0,
    title: str | None = None,
    source: str = "the recording",
) -> Figure:
    """The scene at ``time_s`` as a matplotlib figure of exactly ``size_px`` pixels.

    Parameters
    ----------
    recording : Recording
    time_s : float
        Seconds from the session start; the nearest frame is drawn.
    predictions : Predictions, optional
        Adds the predicted label and the anticipated trajectories of the latest
        anticipation at or before ``time_s``.
    window_s : float, optional
        Adds a strip of true against predicted labels over ``time_s +/- window_s``.
    size_px : (int, int)
        Width and height of the image, pixels.
    trail_s : float
        How far back the paths of the hands and moving objects reach, seconds (0: none).
    title : str, optional
        Text before the time (the session's name).
    source : str
        Names the recording in error messages.

    Raises
    ------
    HaraInputError
        When ``time_s`` lies outside the recording, ``window_s`` is not positive, or the
        predictions do not fit the session.
    """
    frame = frame_index_at(recording, time_s, source=source)
    if window_s is not None and not window_s > 0:
        raise HaraInputError(f"The window must be a positive number of seconds. Got {window_s!r} instead.")
    vocabulary = recording.labels.vocabulary if recording.labels is not None else (
        predictions.vocabulary if predictions is not None else LabelVocabulary())
    if predictions is not None:
        if predictions.vocabulary != vocabulary:
            raise HaraInputError(
                f"The predictions use the labels {list(predictions.vocabulary.names)}, "
                f"{source} {list(vocabulary.names)}."
            )
        predictions.check_scene(recording.scene.object_names, recording.scene.skeleton.joints, source="the predictions")
    t = float(recording.times_s[frame])

    width, height = size_px
    fig = Figure(figsize=(width / _DPI, height / _DPI), dpi=_DPI)
    FigureCanvasAgg(fig)
    if window_s is not None:
        grid = fig.add_gridspec(2, 1, height_ratios=[5.0, 1.0], left=0.09, right=0.87, top=0.93, bottom=0.07,
                                hspace=0.15)
        ax = fig.add_subplot(grid[0], projection="3d")
        strip = fig.add_subplot(grid[1])
    else:
        ax = fig.add_subplot(fig.add_gridspec(1, 1, left=0.0, right=1.0, top=0.93, bottom=0.0)[0], projection="3d")
        strip = None

    true_id = int(recording.labels.label_ids_at(t)) if recording.labels is not None else None
    skeleton_color = vocabulary.color(true_id) if true_id is not None else SKELETON_COLOR
    actor_color = (skeleton_color[0] * 0.85, skeleton_color[1] * 0.85, skeleton_color[2] * 0.85)
    trails = trail_paths(recording, frame, trail_s, (0.2, 0.2, 0.2))
    futures = anticipated_paths(predictions.anticipation, t, vocabulary) if predictions is not None else []
    low, high = view_box(recording, frame, trails + futures)
    draw_ghosts(ax, recording, frame, trail_s, actor_color, low, high)
    draw_objects(ax, recording, frame, low, high)
    draw_trails(ax, trails)
    draw_skeleton(ax, recording, frame, actor_color)
    draw_stand_ins(ax, recording, frame, actor_color, low, high)
    draw_gaze(ax, recording, frame, low, high)
    draw_anticipation(ax, futures)
    set_view(ax, low, high, camera_azimuth_deg(recording, frame, trail_s))
    draw_names(ax, object_names(recording, frame, low, high) + stand_in_names(recording, frame, actor_color, low, high))
    handles, labels = ax.get_legend_handles_labels()
    if trail_s > 0:
        handles.append(Line2D([], [], color=actor_color, alpha=0.35, linewidth=3.0))
        labels.append(f"earlier poses, last {trail_s:g} s")
    if handles:
        # the fading trail's own handle is nearly invisible: show it solid
        handles = [Line2D([], [], color=h.get_colors()[-1][:3], linewidth=2.2) if isinstance(h, Line3DCollection)
                   else h for h in handles]
        ax.legend(handles, labels, loc="upper right", fontsize=11, framealpha=0.85)

    heading = f"{title}   " if title else ""
    badges: list[tuple[str, tuple[float, float, float] | None]] = [(f"{heading}t = {t:.2f} s", None)]
    if true_id is not None:
        badges.append((f"true: {vocabulary.names[true_id]}", vocabulary.color(true_id)))
    if predictions is not None and predictions.recognition is not None:
        predicted = int(predictions.recognition.label_ids_at(t))
        if predicted >= 0:
            badges.append((f"predicted: {vocabulary.names[predicted]}", vocabulary.color(predicted)))
    _title_row(fig, badges)
    if strip is not None and window_s is not None:
        _draw_strip(strip, recording, predictions, t, window_s, vocabulary)
    return fig


def check_snapshot_path(path: str | Path, *, force: bool = False) -> Path:
    """Refuse a snapshot file name before any work is done.

    Raises
    ------
    HaraInputError
        When ``path`` does not end in ``.png``, exists and ``force`` is False, or its folder
        is missing.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise HaraInputError(f"{path}: a snapshot is a PNG file; the name must end in .png.")
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")
    return path


def save_snapshot(
    path: str | Path,
    recording: Recording,
    time_s: float,
    *,
    force: bool = False,
    predictions: Predictions | None = None,
    window_s: float | None = None,
    size_px: tuple[int, int] = DEFAULT_SIZE_PX,
    trail_s: float = 1.0,
    title: str | None = None,
    source: str = "the recording",
) -> Path:
    """Render :func:`render_snapshot` (same parameters) into a new PNG file.

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, its folder is missing, it does not
        end in ``.png``, or rendering refuses its input.
    """
    path = check_snapshot_path(path, force=force)
    figure = render_snapshot(
        recording, time_s, predictions=predictions, window_s=window_s, size_px=size_px,
        trail_s=trail_s, title=title, source=source,
    )
    figure.savefig(path, dpi=_DPI, format="png")
    return path
