"""Checks of simulated sessions against the thesis: label statistics and the gaze lead.

Used by the tests and by ``benchmarks/bench_simulate.py --check``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara.geometry import ray_box_distances
from hara.labels import Segments
from hara.recording import Recording
from hara.sim.actions import SimEvent

#: Thesis Table 3.2: label -> (share of segments %, share of time %, mean duration s).
THESIS_TABLE_3_2: dict[str, tuple[float, float, float]] = {
    "null": (26.4, 31.7, 3.0),
    "reaching": (30.6, 22.7, 1.8),
    "placing": (24.6, 18.4, 1.8),
    "pouring": (3.8, 4.1, 2.7),
    "drinking": (2.7, 2.3, 2.1),
    "opening": (3.5, 2.0, 1.4),
    "closing": (3.5, 1.7, 1.2),
    "scrubbing": (4.9, 17.0, 8.6),
}


@dataclass(frozen=True)
class LabelStatistics:
    """Per label: share of segments (%), share of time (%) and mean segment duration (s)."""

    segment_share: dict[str, float]
    time_share: dict[str, float]
    mean_duration_s: dict[str, float]
    segments: int
    total_s: float


def label_statistics(segment_lists: Iterable[Segments]) -> LabelStatistics:
    """Label statistics over whole sessions (leading and trailing null included)."""
    counts: dict[str, int] = {}
    durations: dict[str, float] = {}
    names: Sequence[str] = ()
    for segments in segment_lists:
        names = segments.vocabulary.names
        for label, duration in zip(segments.labels, segments.durations_s, strict=True):
            counts[label] = counts.get(label, 0) + 1
            durations[label] = durations.get(label, 0.0) + float(duration)
    total_count = sum(counts.values())
    total_s = sum(durations.values())
    return LabelStatistics(
        segment_share={n: 100.0 * counts.get(n, 0) / max(total_count, 1) for n in names},
        time_share={n: 100.0 * durations.get(n, 0.0) / max(total_s, 1e-9) for n in names},
        mean_duration_s={n: durations.get(n, 0.0) / counts[n] if counts.get(n) else float("nan") for n in names},
        segments=total_count,
        total_s=total_s,
    )


def statistics_table(stats: LabelStatistics) -> str:
    """A text table of the statistics next to thesis Table 3.2."""
    lines = [
        f"{'label':<10} {'segments %':>16} {'time %':>16} {'mean s':>14}",
        f"{'':<10} {'sim / thesis':>16} {'sim / thesis':>16} {'sim / thesis':>14}",
    ]
    for label, (seg, share, mean) in THESIS_TABLE_3_2.items():
        lines.append(
            f"{label:<10} {stats.segment_share.get(label, 0):7.1f} / {seg:5.1f} "
            f"{stats.time_share.get(label, 0):7.1f} / {share:5.1f} "
            f"{stats.mean_duration_s.get(label, float('nan')):6.2f} / {mean:4.1f}"
        )
    lines.append(f"{stats.segments} segments, {stats.total_s / 60:.1f} min")
    return "\n".join(lines)


def gaze_leads_s(
    recording: Recording,
    events: Sequence[SimEvent],
    *,
    object_poses: NDArray[np.float64] | None = None,
    radius_m: float = 0.10,
    window_s: float = 4.0,
    max_gap_s: float = 0.15,
) -> NDArray[np.float64]:
    """For each reach, the time from the gaze coming within ``radius_m`` of the object to the grasp.

    The gaze "comes within" the object at the start of the last run of valid gaze samples whose
    ray passes within ``radius_m`` of the object's box, that lasts until the grasp; gaps up to
    ``max_gap_s`` (blinks, noise) do not end a run. A reach whose gaze is not near the object
    at the grasp gives 0.

    Parameters
    ----------
    recording : Recording
    events : sequence of SimEvent
        Grasp events that end a reaching are used.
    object_poses : ndarray, shape (T, N, 7), optional
        Object poses to measure against (the noise-free ones); the recording's otherwise.
    """
    poses = recording.object_poses if object_poses is None else object_poses
    sizes = recording.scene.sizes
    gaze = recording.gaze
    valid = gaze.valid(0.5)
    leads = []
    for event in events:
        if event.kind != "grasp" or event.activity != "reaching":
            continue
        in_window = valid & (gaze.times_s <= event.time_s) & (gaze.times_s >= event.time_s - window_s)
        times = gaze.times_s[in_window]
        if times.size == 0:
            continue
        frame = min(int(round(event.time_s * recording.frame_rate_hz)), len(recording) - 1)
        pose = poses[frame, event.object_index]
        distance = ray_box_distances(
            gaze.origins[in_window], gaze.far_points[in_window], pose, sizes[event.object_index]
        )
        near = np.nan_to_num(distance, nan=np.inf) <= radius_m
        near_times = times[near]
        if near_times.size == 0 or event.time_s - near_times[-1] > max_gap_s:
            leads.append(0.0)
            continue
        gaps = np.diff(near_times)
        breaks = np.nonzero(gaps > max_gap_s)[0]
        first = near_times[breaks[-1] + 1] if breaks.size else near_times[0]
        leads.append(event.time_s - float(first))
    return np.array(leads)
