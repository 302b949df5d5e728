"""What `hara info` reports about a recording: duration, tracking quality and label statistics."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hara.labels import Segments
from hara.quality import BodyQuality, recording_quality
from hara.recording import Recording


@dataclass(frozen=True)
class LabelStatistics:
    """One row of thesis Table 3.2.

    Attributes
    ----------
    segments : int
        Number of segments with this label.
    segment_fraction : float
        Share of all segments, 0..1.
    time_fraction : float
        Share of the labeled time, 0..1.
    mean_duration_s : float
        Mean segment duration, seconds (0 when there is none).
    """

    segments: int
    segment_fraction: float
    time_fraction: float
    mean_duration_s: float


@dataclass(frozen=True)
class RecordingInfo:
    """A summary of one recording (the content of ``hara info --json``).

    ``objects`` and ``joints`` hold the raw tracked fraction of the session's time (a finite
    pose); ``quality`` holds per body what :mod:`hara.quality` found, with the fraction of
    frames whose pose is also plausible (no jump's landing, no frozen repeat).
    """

    duration_s: float
    frames: int
    frame_rate_hz: float
    objects: dict[str, float]
    joints: dict[str, float]
    gaze_samples: int
    gaze_valid_fraction: float
    labels: dict[str, LabelStatistics]
    source: str
    gap_count: int = 0
    gap_total_s: float = 0.0
    gap_longest_s: float = 0.0
    quality: dict[str, BodyQuality] = field(default_factory=dict)
    speed_threshold_m_s: float = 0.0
    #: The joints a rigid body stands in for (the scene's ``skeleton.rigid_bodies``): joint -> rigid-body id.
    stand_ins: dict[str, int] = field(default_factory=dict)

    def _body(self, name: str, tracked: float, covered: float) -> dict[str, Any]:
        entry: dict[str, Any] = {"tracked_fraction": tracked}
        if name in self.quality:
            report = self.quality[name].to_json()
            entry["tracked_plausible_fraction"] = report.pop("tracked_plausible_fraction") * covered
            entry["quality"] = report
        return entry

    def to_json(self) -> dict[str, Any]:
        covered = self._covered
        return {
            "duration_s": self.duration_s,
            "frames": self.frames,
            "frame_rate_hz": self.frame_rate_hz,
            # Stretches without any frame (a stream that stopped); not the untracked stretches of one body that
            # an import's report calls gaps (those are in each body's tracked fractions).
            "frame_gaps": {"count": self.gap_count, "total_s": self.gap_total_s, "longest_s": self.gap_longest_s},
            "source": self.source,
            "objects": {name: self._body(name, value, covered) for name, value in self.objects.items()},
            "joints": {name: self._body(name, value, covered) for name, value in self.joints.items()},
            "stand_ins": dict(self.stand_ins),
            "gaze_samples": self.gaze_samples,
            "gaze_valid_fraction": self.gaze_valid_fraction,
            "labels": {
                name: {
                    "segments": row.segments,
                    "segment_fraction": row.segment_fraction,
                    "time_fraction": row.time_fraction,
                    "mean_duration_s": row.mean_duration_s,
                }
                for name, row in self.labels.items()
            },
        }

    @property
    def _covered(self) -> float:
        """The share of the session's time that has frames (gaps have none)."""
        return 1.0 - self.gap_total_s / self.duration_s if self.frames and self.duration_s > 0 else 1.0

    def plausible_fraction(self, name: str) -> float:
        """The share of the session's time where body ``name`` had a plausible pose."""
        return self.quality[name].plausible_fraction * self._covered


def label_statistics(segments: Segments) -> dict[str, LabelStatistics]:
    """Per label of the vocabulary: segment count and share, time share, mean duration."""
    durations = segments.durations_s
    total_time = float(durations.sum())
    total_segments = len(segments)
    table = {}
    for label_id, name in enumerate(segments.vocabulary.names):
        mine = segments.label_ids == label_id
        count = int(mine.sum())
        table[name] = LabelStatistics(
            segments=count,
            segment_fraction=count / total_segments if total_segments else 0.0,
            time_fraction=float(durations[mine].sum()) / total_time if total_time > 0 else 0.0,
            mean_duration_s=float(durations[mine].mean()) if count else 0.0,
        )
    return table


#: Frames farther apart than this many frame periods leave a gap (a stream that stopped).
GAP_FRAME_PERIODS = 3.0


def recording_info(recording: Recording) -> RecordingInfo:
    """Summarize a recording for ``hara info``.

    The tracked fractions are of the session's time: a gap without frames (a stream that
    stopped, a device restarted) counts as untracked, so it shows instead of vanishing.
    """
    steps = np.diff(recording.times_s)
    period = recording.frame_period_s
    gaps = steps[steps > GAP_FRAME_PERIODS * period] - period if steps.size else steps
    covered = 1.0 - float(gaps.sum()) / recording.duration_s if len(recording) and recording.duration_s > 0 else 1.0
    objects = recording.object_tracked_fraction() * covered
    joints = recording.joint_tracked_fraction() * covered
    aligned = recording.aligned_gaze
    gaze_valid = float(aligned.valid.mean()) if len(recording) else 0.0
    labels = label_statistics(recording.labels) if recording.labels is not None else {}
    quality = recording_quality(recording)
    return RecordingInfo(
        duration_s=recording.duration_s,
        frames=len(recording),
        frame_rate_hz=recording.frame_rate_hz if len(recording) > 1 else 0.0,
        objects={name: float(v) for name, v in zip(recording.scene.object_names, objects, strict=True)},
        joints={name: float(v) for name, v in zip(recording.scene.skeleton.joints, joints, strict=True)},
        gaze_samples=len(recording.gaze),
        gaze_valid_fraction=gaze_valid,
        labels=labels,
        source=recording.source,
        gap_count=int(gaps.size),
        gap_total_s=float(gaps.sum()),
        gap_longest_s=float(gaps.max()) if gaps.size else 0.0,
        quality={body.name: body for body in quality.bodies},
        speed_threshold_m_s=quality.speed_threshold_m_s,
        stand_ins={str(joint): int(body) for joint, body in recording.scene.skeleton.rigid_bodies.items()},
    )


def _problems(body: BodyQuality) -> str:
    parts = []
    if body.teleports:
        parts.append(f"{body.teleports} jumps (worst {body.worst_speed_m_s:.0f} m/s)")
    if body.frozen_stretches:
        parts.append(f"{body.frozen_stretches} frozen ({body.frozen_s:.1f} s)")
    if body.id_swaps:
        parts.append(f"{body.id_swaps} id swaps with {', '.join(body.swapped_with)}")
    return ", ".join(parts)


def _tracking_table(info: RecordingInfo) -> list[str]:
    """Raw and plausible tracked share per object (and joints on average), with the problems."""
    width = max([len(n) for n in (*info.objects, *info.joints)] + [23])
    lines = [f"  {'tracked fraction of frames':<{width + 2}}{'raw':>10}{'plausible':>10}   "
             f"problems (jumps faster than {info.speed_threshold_m_s:g} m/s, frozen poses, id swaps)"]

    def row(name: str, raw: float, plausible: float, note: str) -> str:
        return f"    {name:<{width}}  {100 * raw:6.1f} %  {100 * plausible:6.1f} %   {note}".rstrip()

    for name, value in info.objects.items():
        body = info.quality.get(name)
        plausible = info.plausible_fraction(name) if body is not None else value
        lines.append(row(name, value, plausible, _problems(body) if body is not None else ""))
    if info.joints:
        worst = min(info.joints.items(), key=lambda item: item[1])
        joint_plausible = [info.plausible_fraction(n) for n in info.joints if n in info.quality]
        lines.append(row("joints", float(np.mean(list(info.joints.values()))),
                         float(np.mean(joint_plausible)) if joint_plausible else 0.0,
                         f"on average (lowest: {worst[0]} {100 * worst[1]:.1f} %)"))
        for name, value in info.joints.items():
            body = info.quality.get(name)
            if body is not None and body.has_problems:
                lines.append(row(f"  {name}", value, info.plausible_fraction(name), _problems(body)))
    return lines


def format_info(info: RecordingInfo, *, title: str) -> str:
    """The summary as aligned text tables for a terminal."""
    lines = [
        title,
        f"  source          {info.source}",
        f"  duration        {info.duration_s:.1f} s ({info.duration_s / 60:.1f} min)",
        f"  frames          {info.frames} at {info.frame_rate_hz:.1f} Hz",
        f"  gaze            {info.gaze_samples} samples, {100 * info.gaze_valid_fraction:.1f} % of frames valid",
    ]
    if info.stand_ins:
        lines.append("  stand-ins       " + ", ".join(f"{joint} is rigid body {body}"
                                                      for joint, body in info.stand_ins.items()))
    if info.gap_count:
        lines.append(f"  frame gaps      {info.gap_count} without frames, {info.gap_total_s:.1f} s in all "
                     f"(longest {info.gap_longest_s:.1f} s), counted as untracked")
    lines += ["", *_tracking_table(info)]
    if info.labels:
        lines += ["", f"  {'label':<12}{'segments':>10}{'% segments':>12}{'% time':>9}{'mean s':>9}"]
        for name, row in info.labels.items():
            lines.append(
                f"  {name:<12}{row.segments:>10}{100 * row.segment_fraction:>11.1f}%"
                f"{100 * row.time_fraction:>8.1f}%{row.mean_duration_s:>9.2f}"
            )
    else:
        lines += ["", "  no labels"]
    return "\n".join(lines)
