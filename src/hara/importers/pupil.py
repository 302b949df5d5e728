"""Pupil gaze into a session: clock alignment, and the headset camera frame to the world.

Pupil's 3D gaze is in the headset's world-camera frame and on Pupil's own clock. A sample
reaches hara's world through the headset's rigid body, tracked in the session, and the
calibration transform ``eye_in_headset`` of the scene file::

    p_world = world_from_headset(t) * eye_in_headset * p_camera

with ``world_from_headset(t)`` interpolated at the sample's time. The clock is aligned by
an offset (``pupil_time + offset = session time``), a sync event seen on both clocks (a
time pair or a Pupil annotation), or the wall clock of a raw recording's
``info.player.json`` against the session's start time. Timestamps go into the
:class:`~hara.recording.GazeStream` as they are (after the offset); the recording aligns
gaze to frames when it is loaded.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import transform_points
from hara.importers.pupil_events import (
    FIXATIONS_KEY,
    Fixations,
    fixations_csv,
    in_intervals,
    read_blinks,
    read_fixations,
)
from hara.importers.pupil_export import (
    DEFAULT_FAR_DISTANCE_M,
    DEFAULT_MIN_CONFIDENCE,
    PupilGaze,
    gaze_rays_in_camera,
    read_pupil_gaze_csv,
)
from hara.importers.pupil_raw import (
    PupilRecordingInfo,
    is_pupil_recording,
    read_pldata,
    read_recording_gaze,
    read_recording_info,
)
from hara.importers.report import Assumption, ImportReport, ImportResult
from hara.recording import GazeStream, Recording
from hara.timing import ClockSync, poses_at_times

#: The headset pose is interpolated across gaps of at most this many frame periods.
HEADSET_MAX_GAP_FRAMES = 3.0


@dataclass(frozen=True)
class _Source:
    gaze: PupilGaze
    importer: str
    folder: Path
    info: PupilRecordingInfo | None
    how: str
    skipped: tuple[str, ...]


def _read_source(path: Path, eye: int) -> _Source:
    if path.is_dir() and is_pupil_recording(path) and not (path / "gaze_positions.csv").is_file():
        raw = read_recording_gaze(path, eye=eye)
        return _Source(raw.gaze, "pupil-raw", path, raw.info, raw.how, raw.skipped)
    gaze = read_pupil_gaze_csv(path)
    folder = path if path.is_dir() else path.parent
    info = None
    for parent in (folder, *list(folder.parents)[:3]):  # exports live in RECORDING/exports/NNN/
        if is_pupil_recording(parent):
            info = read_recording_info(parent)
            break
    return _Source(gaze, "pupil-export", folder, info, f"3D gaze of {Path(gaze.source).name}", ())


@dataclass(frozen=True)
class _ExportEvents:
    blinks: NDArray[np.float64]  # (B, 2), Pupil seconds
    blinks_file: Path | None
    fixations: Fixations | None  # session seconds


def _export_events(source: _Source, offset_s: float) -> _ExportEvents:
    """The blinks and fixations of a Pupil Player export folder, where it has them."""
    if source.importer != "pupil-export":
        return _ExportEvents(np.zeros((0, 2)), None, None)
    blinks_file = source.folder / "blinks.csv"
    fixations_file = source.folder / "fixations.csv"
    blinks = read_blinks(blinks_file) if blinks_file.is_file() else np.zeros((0, 2))
    fixations = read_fixations(fixations_file).shifted(offset_s) if fixations_file.is_file() else None
    return _ExportEvents(blinks, blinks_file if blinks_file.is_file() else None, fixations)


def _annotation_time(source: _Source, label: str) -> float:
    csv_path = source.folder / "annotations.csv"
    if csv_path.is_file():
        rows = list(csv.DictReader(io.StringIO(csv_path.read_text(encoding="utf-8-sig"))))
        times = [float(r["timestamp"]) for r in rows if (r.get("label") or "").strip() == label]
    elif (source.folder / "annotation.pldata").is_file():
        _, data, stamps = read_pldata(source.folder / "annotation.pldata")
        times = [float(t) for d, t in zip(data, stamps, strict=True) if d.get("label") == label]
    else:
        raise HaraInputError(f"{source.folder}: no annotations.csv or annotation.pldata to find the sync event in.")
    if len(times) != 1:
        raise HaraInputError(
            f"{source.folder}: the sync annotation {label!r} must occur once; it occurs {len(times)} times."
        )
    return times[0]


def _offset(sync: ClockSync, source: _Source, recording: Recording) -> tuple[float, Assumption]:
    given = [sync.offset_s is not None, sync.pupil_time_s is not None or sync.annotation is not None, sync.wall_clock]
    if sum(given) != 1:
        raise HaraInputError(
            "Say how Pupil's clock maps to the session's, in exactly one way: a clock offset (--clock-offset), "
            "a sync event (--sync PUPIL_T=SESSION_T or annotation:LABEL=SESSION_T), or the wall clock (--clock wall)."
        )
    if sync.offset_s is not None:
        return sync.offset_s, Assumption("clock", f"session time = Pupil time {sync.offset_s:+.6f} s", "given",
                                         "--clock-offset")
    if sync.wall_clock:
        if source.info is None:
            raise HaraInputError(
                f"{source.folder}: no info.player.json here or above it, so Pupil's wall clock is unknown; "
                "use --clock-offset or --sync."
            )
        if recording.start_time_unix <= 0:
            raise HaraInputError("The session's start time is unknown, so the wall clock cannot align the gaze.")
        offset = source.info.pupil_to_unix_s - recording.start_time_unix
        return offset, Assumption(
            "clock", f"session time = Pupil time {offset:+.6f} s",
            "wall clocks: info.player.json against the session's start time", "--clock-offset or --sync")
    assert sync.session_time_s is not None
    if sync.annotation is not None:
        pupil_time = _annotation_time(source, sync.annotation)
        basis = f"the annotation {sync.annotation!r} at Pupil time {pupil_time:.6f} s = session {sync.session_time_s} s"
    else:
        assert sync.pupil_time_s is not None
        pupil_time = sync.pupil_time_s
        basis = f"the sync event Pupil {pupil_time} s = session {sync.session_time_s} s"
    offset = sync.session_time_s - pupil_time
    return offset, Assumption("clock", f"session time = Pupil time {offset:+.6f} s", basis, "--sync")


def _no_headset_message(recording: Recording) -> str:
    """How to name the headset, with this session's tracked joints and objects as the candidates."""
    scene = recording.scene
    joint_seen = np.flatnonzero(np.isfinite(recording.joint_poses).all(axis=2).any(axis=0))
    object_seen = np.flatnonzero(np.isfinite(recording.object_poses).all(axis=2).any(axis=0))
    joints = [scene.skeleton.joints[int(j)] for j in joint_seen]
    objects = [scene.object_names[int(o)] for o in object_seen]
    head_like = [name for name in (*joints, *objects) if re.search(r"head|hat|glasses|pupil|eye", name, re.I)]
    example = head_like[0] if head_like else (joints or objects or ["Head"])[0]
    tracked = ", ".join([*(f"joint {j}" for j in joints), *(f"object {o}" for o in objects)][:8]) or "nothing"
    joint = scene.skeleton.head or "Head"
    if scene.headset_id is None:
        why = f"the scene {scene.name!r} has no gaze headset"
        fix = f"gaze: {{headset: ID}} with skeleton: {{rigid_bodies: {{{joint}: ID}}}}"
    else:
        why = f"no joint of the scene {scene.name!r} stands in for its headset rigid body {scene.headset_id}"
        fix = f"skeleton: {{rigid_bodies: {{{joint}: {scene.headset_id}}}}}"
    return (f"The gaze is in the headset camera's frame, but the session does not say where the headset is ({why}): "
            f"pass --headset {example} (the joint or object the headset is on; tracked in this session: {tracked}), "
            f"or add {fix} to the scene file.")


def _headset_poses(recording: Recording, headset: str | None, times: NDArray[np.float64]) -> tuple[
    NDArray[np.float64], Assumption
]:
    scene = recording.scene
    if headset is None:
        stand_ins = [j for j, body in scene.skeleton.rigid_bodies.items() if body == scene.headset_id]
        if scene.headset_id is None or not stand_ins:
            raise HaraInputError(_no_headset_message(recording))
        headset = stand_ins[0]
        basis = f"the joint standing in for the scene's headset rigid body {scene.headset_id}"
    else:
        basis = "given"
    if headset in scene.skeleton.joints:
        poses = recording.joint_poses[:, [scene.skeleton.joints.index(headset)]]
        what = f"joint {headset}"
    elif headset in scene.object_names:
        poses = recording.object_poses[:, [scene.index(headset)]]
        what = f"object {headset}"
    else:
        raise HaraInputError(
            f"The headset {headset!r} is neither a joint ({', '.join(scene.skeleton.joints)}) nor an object "
            f"({', '.join(scene.object_names)}) of the session."
        )
    max_gap = HEADSET_MAX_GAP_FRAMES * recording.frame_period_s
    at = poses_at_times(recording.times_s, poses, times, max_gap_s=max_gap)[:, 0]
    return at, Assumption(
        "headset", f"{what}, calibration eye_in_headset {list(scene.eye_in_headset)}",
        f"{basis}; interpolated across gaps up to {1000 * max_gap:.0f} ms", "--headset")


def import_pupil(
    path: str | Path,
    recording: Recording,
    *,
    sync: ClockSync,
    headset: str | None = None,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    direction: str = "gaze_point",
    far_distance_m: float = DEFAULT_FAR_DISTANCE_M,
    eye: int = 0,
    replace_gaze: bool = False,
) -> ImportResult:
    """Add Pupil gaze to a session.

    Parameters
    ----------
    path : path
        A Pupil Player export folder (or its ``gaze_positions.csv``), or a raw Pupil Capture
        recording folder.
    recording : Recording
        The session; it must track the headset (see ``headset``).
    sync : ClockSync
        How Pupil's clock maps to the session's.
    headset : str, optional
        Joint or object of the session whose pose is the headset's rigid body; by default
        the joint standing in for the scene's gaze headset.
    min_confidence : float
        Samples below this confidence keep their time and confidence but get NaN rays
        (Pupil Player's default is 0.6).
    direction : {"gaze_point", "normals"}
        Aim the ray at ``gaze_point_3d``, or along the mean gaze normal.
    far_distance_m : float
        Distance of the far point along the ray, metres.
    eye : {0, 1}
        For a raw recording without 3D gaze: the eye whose 3D pupil data is mapped.
    replace_gaze : bool
        Replace gaze the session already has instead of refusing.

    Raises
    ------
    HaraInputError
        For a malformed export, no clock alignment, an unknown headset, gaze already present,
        or no sample inside the session.
    """
    if len(recording.gaze) and not replace_gaze:
        raise HaraInputError(
            f"The session already has {len(recording.gaze)} gaze samples; pass --replace-gaze to replace them."
        )
    if not 0.0 <= min_confidence <= 1.0:
        raise HaraInputError(f"The confidence threshold must lie in 0..1. Got {min_confidence} instead.")
    source = _read_source(Path(path), eye)
    gaze = source.gaze
    offset, clock = _offset(sync, source, recording)
    times = gaze.timestamps_s + offset
    origins_cam, far_cam = gaze_rays_in_camera(gaze, direction=direction, far_distance_m=far_distance_m)
    headset_world, headset_assumption = _headset_poses(recording, headset, times)
    eye_in_headset = np.asarray(recording.scene.eye_in_headset, dtype=np.float64)
    origins = transform_points(headset_world, transform_points(eye_in_headset, origins_cam))
    far_points = transform_points(headset_world, transform_points(eye_in_headset, far_cam))
    low = gaze.confidence < min_confidence
    no_3d = gaze.eyes_used == 0
    no_headset = ~np.isfinite(headset_world).all(axis=1) & ~no_3d
    events = _export_events(source, offset)
    in_blink = in_intervals(gaze.timestamps_s, events.blinks)
    dropouts = low | no_3d | no_headset | in_blink
    origins[dropouts] = np.nan
    far_points[dropouts] = np.nan
    inside = (times >= recording.times_s[0]) & (times <= recording.times_s[-1]) if len(recording) else times < 0
    if not inside.any():
        span = f"{recording.times_s[0]:.3f} to {recording.times_s[-1]:.3f} s" if len(recording) else "empty"
        raise HaraInputError(
            f"{gaze.source}: after the clock alignment the gaze spans {times[0]:.3f} to {times[-1]:.3f} s, "
            f"outside the session ({span}); check the clock offset or sync event."
        )
    stream = GazeStream(times, origins, far_points, np.where(in_blink, 0.0, gaze.confidence))
    kinds = np.bincount(gaze.eyes_used, minlength=4)
    assumptions = [
        clock,
        Assumption("gaze frame", "the headset world camera (x right, y down, z forward), millimetres -> metres",
                   "Pupil's 3D gaze convention", ""),
        headset_assumption,
        Assumption("gaze ray", f"from the eye centre (mean of both eyes when binocular) "
                   f"{'towards gaze_point_3d' if direction == 'gaze_point' else 'along the mean gaze normal'}, "
                   f"far point at {far_distance_m:g} m", "hara's default" if direction == "gaze_point" else "given",
                   "--direction, --far-distance"),
        Assumption("confidence threshold", f"{min_confidence:g}", "Pupil Player's default"
                   if min_confidence == DEFAULT_MIN_CONFIDENCE else "given", "--min-confidence"),
        Assumption("source", source.how, "what the folder holds", "--eye" if source.importer == "pupil-raw" else ""),
    ]
    notes = [
        f"{kinds[3]} binocular, {kinds[1]} eye-0 and {kinds[2]} eye-1 samples, {kinds[0]} without 3D data",
        f"{int(low.sum())} samples below confidence {min_confidence:g} kept as dropouts (NaN rays)",
    ]
    if events.blinks_file is not None:
        assumptions.append(Assumption("blinks", f"gaze invalid (confidence 0, no ray) during the {len(events.blinks)} "
                                      f"blinks of {events.blinks_file.name}", "Pupil Player's blink detector", ""))
        notes.append(f"{int(in_blink.sum())} gaze samples fall in blinks: confidence 0, no ray")
    if events.fixations is not None:
        notes.append(f"{len(events.fixations)} fixations of fixations.csv kept in the session's metadata "
                     f"({FIXATIONS_KEY}, session seconds)")
    if no_headset.any():
        notes.append(f"{int(no_headset.sum())} samples where the headset was not tracked kept as dropouts")
    if (~inside).any():
        notes.append(f"{int((~inside).sum())} samples lie outside the session's frames (kept; they align to none)")
    if gaze.reordered:
        notes.append(f"{gaze.reordered} samples were out of time order in the file; sorted")
    report = ImportReport(
        importer=source.importer,
        source=gaze.source,
        frames=len(gaze),
        frame_rate_hz=gaze.sample_rate_hz,
        assumptions=tuple(assumptions),
        dropped=source.skipped,
        notes=tuple(notes),
    )
    metadata = dict(recording.metadata)
    metadata[f"import.{source.importer.replace('-', '_')}"] = report.summary()
    metadata.pop(FIXATIONS_KEY, None)  # the fixations of the gaze this import replaces
    if events.fixations is not None:
        metadata[FIXATIONS_KEY] = fixations_csv(events.fixations)
    updated = dataclasses.replace(recording, gaze=stream, metadata=metadata)
    return ImportResult(updated, report)
