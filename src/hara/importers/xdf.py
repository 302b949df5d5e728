"""XDF files (LabRecorder, Lab Streaming Layer) with motion-capture and gaze streams, into a session.

A LabRecorder file holds every LSL stream it recorded, each with its channels' labels and
metadata in ``desc/channels``. One motion-capture stream (type ``MoCap``, or named by ``mocap``)
becomes the session's frames; one gaze stream (type ``Gaze``, or named by ``gaze``) its gaze.
The layouts are those of :mod:`hara.capture.lsl` (defined in :mod:`hara.importers.lsl_channels`), so
a file recorded from ``hara serve ... --lsl`` imports back with its poses bit-exact (float32):

- motion capture: 7 channels per rigid body, ``<body>_x, _y, _z, _qx, _qy, _qz, _qw`` (any case),
  or the XDF MoCap metadata ``object`` and ``type`` (PositionX ... OrientationA, A the scalar);
  positions in metres, centimetres or millimetres by each channel's ``unit``. Bodies map onto the
  scene's objects and joints as in the other pose importers (by name, id, or a mapping file). A
  body ``headset`` (hara's outlets stream it when the scene has one) places Pupil gaze and is not
  stored. NaN or a zero quaternion is untracked.
- gaze: hara's world-frame channels (``origin_*``, ``far_point_*``, ``confidence``), or Pupil
  Capture's LSL relay (camera-frame ``gaze_point_3d``, eye centres and normals, ``confidence``;
  ``norm_pos`` optional), which is placed in the world through the headset's track and the
  scene's ``eye_in_headset``, as :func:`hara.importers.pupil.import_pupil` does.

Clocks: pyxdf's clock synchronization (``synchronize_clocks=True``): per stream, the ClockOffset
chunks LabRecorder measured are fitted by pyxdf's robust linear fit of offset against time and the
fit is added to that stream's timestamps, so all streams are on the recording computer's clock.
No jitter removal (``dejitter_timestamps=False``): frame times are the recorded ones. Session
time 0 is the motion-capture stream's first sample.
"""

from __future__ import annotations

import dataclasses
import logging
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError, library_message
from hara.geometry import transform_points
from hara.importers.bodies import BodyMapping, PoseTracks, SourceBody, check_positions, convert_up_axis, map_bodies
from hara.importers.lsl_channels import (
    _PUPIL_3D,
    GAZE_CHANNELS,
    GAZE_TYPE,
    HEADSET_NAME,
    MOCAP_TYPE,
    POSE_COMPONENTS,
    POSE_TYPES,
    _label_columns,
    _padded,
    _position_scale,
    _untracked_to_nan,
    pupil_gaze_from_relay,
)
from hara.importers.pupil import HEADSET_MAX_GAP_FRAMES
from hara.importers.pupil_export import DEFAULT_FAR_DISTANCE_M, gaze_rays_in_camera
from hara.importers.report import Assumption, ImportReport, ImportResult
from hara.importers.session import check_frame_times
from hara.recording import GazeStream, Recording
from hara.scene import Scene
from hara.timing import poses_at_times

FloatArray = NDArray[np.float64]

#: ``gaze=NO_GAZE`` imports the motion capture only.
NO_GAZE = "none"


@dataclass(frozen=True)
class XdfStream:
    """One numeric stream of an XDF file, on the file's synchronized clock.

    Attributes
    ----------
    name, type : str
    labels, objects, types, units : tuple of str
        Per channel, its ``desc/channels`` metadata ('' where absent).
    samples : ndarray, shape (n, C)
    times_s : ndarray, shape (n,)
        pyxdf's clock-synchronized timestamps, seconds.
    nominal_rate_hz : float
    described : int
        How many channels ``desc/channels`` describes (C when it describes them all).
    text : bool
        A text stream (event markers): its samples are not read, shape (n, 0).
    """

    name: str
    type: str
    labels: tuple[str, ...]
    objects: tuple[str, ...]
    types: tuple[str, ...]
    units: tuple[str, ...]
    samples: FloatArray
    times_s: FloatArray
    nominal_rate_hz: float
    described: int
    text: bool = False

    @property
    def title(self) -> str:
        return f"{self.name!r} ({self.type or 'no type'})"


def _text(info: Mapping[str, Any], key: str) -> str:
    value = info.get(key)
    return str(value[0]).strip() if isinstance(value, list) and value and value[0] is not None else ""


def _channel_dicts(info: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    desc = info.get("desc")
    desc = desc[0] if isinstance(desc, list) and desc else None
    channels = desc.get("channels") if isinstance(desc, dict) else None
    channels = channels[0] if isinstance(channels, list) and channels else None
    found = channels.get("channel") if isinstance(channels, dict) else None
    return [c for c in found if isinstance(c, dict)] if isinstance(found, list) else []


class _PyxdfWarnings(logging.Handler):
    """Collects what pyxdf logs while it reads a file, for the import report instead of stderr."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if "Segments and clock-segments differ" not in message:  # expected without jitter removal
            self.messages.append(message)


#: What pyxdf raises for a damaged file: cut-off or garbled chunks (struct, EOF, index and value
#: errors), a header or footer that is not XML (ParseError), a bad gzip stream (zlib.error), a
#: chunk length too large to hold (MemoryError, OverflowError).
PYXDF_ERRORS = (OSError, ValueError, KeyError, IndexError, EOFError, RuntimeError, TypeError, AttributeError,
                struct.error, ElementTree.ParseError, zlib.error, MemoryError, OverflowError)



def _load(source: Path) -> tuple[list[dict[str, Any]], tuple[str, ...]]:
    import pyxdf

    logger = logging.getLogger("pyxdf")
    collected, propagate = _PyxdfWarnings(), logger.propagate
    logger.addHandler(collected)
    logger.propagate = False
    try:
        loaded, _ = pyxdf.load_xdf(str(source), synchronize_clocks=True, dejitter_timestamps=False,
                                   handle_clock_resets=True)
    except PYXDF_ERRORS as error:
        raise HaraInputError(f"{source}: pyxdf cannot read this XDF file ({library_message(error)}).") from error
    finally:
        logger.removeHandler(collected)
        logger.propagate = propagate
    return loaded, tuple(dict.fromkeys(collected.messages))


def read_xdf_streams(path: str | Path) -> tuple[tuple[XdfStream, ...], tuple[str, ...]]:
    """The streams of an XDF file, clock-synchronized by pyxdf (text streams without their samples),
    and the warnings pyxdf gave while reading it (a damaged or cut-off file: what it read up to there).

    Raises
    ------
    HaraInputError
        When the file is missing or not an XDF file pyxdf can read.
    """
    source = Path(path)
    if not source.is_file():
        raise HaraInputError(f"{source}: no such file.")
    with source.open("rb") as handle:
        magic = handle.read(4)
    if magic != b"XDF:" and not magic.startswith(b"\x1f\x8b"):  # .xdfz: gzip-compressed XDF
        raise HaraInputError(f"{source}: is not an XDF file (it does not start with 'XDF:', nor is it gzip-compressed).")
    loaded, warnings = _load(source)
    streams = []
    for raw in loaded:
        info = raw["info"]
        text = _text(info, "channel_format") == "string"
        count = 0 if text else int(_text(info, "channel_count") or 0)
        channels = _channel_dicts(info)
        fields = {key: tuple(_padded([_text(c, key) for c in channels], count))
                  for key in ("label", "object", "type", "unit")}
        with np.errstate(invalid="ignore"):  # a damaged float32 may be a signalling NaN: NaN (missing) all the same
            samples = np.zeros((len(raw["time_stamps"]), 0)) if text else \
                np.asarray(raw["time_series"], dtype=np.float64).reshape(-1, count)
        streams.append(XdfStream(
            name=_text(info, "name"), type=_text(info, "type"), labels=fields["label"], objects=fields["object"],
            types=fields["type"], units=fields["unit"], samples=samples,
            times_s=np.asarray(raw["time_stamps"], dtype=np.float64).reshape(-1),
            nominal_rate_hz=float(_text(info, "nominal_srate") or 0.0), described=count if text else len(channels),
            text=text))
    return tuple(streams), warnings


def _pick(streams: Sequence[XdfStream], name: str | None, kind: str, source: Path) -> XdfStream | None:
    listing = ", ".join(s.title for s in streams) or "none"
    if name is not None:
        named = [s for s in streams if s.name == name]
        if not named:
            raise HaraInputError(f"{source}: has no stream named {name!r}; its streams: {listing}.")
        if len(named) > 1:
            raise HaraInputError(f"{source}: holds {len(named)} streams named {name!r}; hara cannot tell them apart.")
        stream = named[0]
        if stream.text:
            raise HaraInputError(f"{source}: the stream {stream.title} carries text; hara reads numeric streams.")
    else:
        typed = [s for s in streams if s.type.lower() == kind.lower() and not s.text]
        if len(typed) > 1:
            option = "--mocap" if kind == MOCAP_TYPE else "--gaze"
            raise HaraInputError(f"{source}: holds {len(typed)} {kind} streams ({', '.join(s.title for s in typed)}); "
                                 f"name one with {option}.")
        if not typed:
            return None
        stream = typed[0]
    hint = " Pass --gaze none to import the motion capture only." if kind == GAZE_TYPE else ""
    if stream.described != stream.samples.shape[1]:
        raise HaraInputError(f"{source}: the stream {stream.title} has {stream.samples.shape[1]} channels but its "
                             f"metadata (desc/channels) describes {stream.described}; hara needs each channel's label.{hint}")
    if not stream.times_s.size:
        raise HaraInputError(f"{source}: the stream {stream.title} holds no samples.{hint}")
    if not np.isfinite(stream.times_s).all():
        raise HaraInputError(f"{source}: the stream {stream.title} has a timestamp that is not a number, at sample "
                             f"{int(np.flatnonzero(~np.isfinite(stream.times_s))[0])}.{hint}")
    return stream


def _body_columns(stream: XdfStream, source: Path) -> tuple[dict[str, list[int]], FloatArray, list[str]]:
    """Per body (in channel order) its 7 channels, the per-channel factor to metres, the unused channels."""
    owners: dict[str, list[int]] = {}
    scale = np.ones(len(stream.labels))
    unused = []
    for channel, label in enumerate(stream.labels):
        owner, _, component = label.rpartition("_")
        if stream.objects[channel] and stream.types[channel] in POSE_TYPES:
            owner, slot = stream.objects[channel], POSE_TYPES.index(stream.types[channel])
        elif owner and component.lower() in POSE_COMPONENTS:
            slot = POSE_COMPONENTS.index(component.lower())
        else:
            unused.append(label or f"channel {channel}")
            continue
        if slot < 3:
            scale[channel] = _position_scale(stream.units[channel], label)
        columns = owners.setdefault(owner, [-1] * 7)
        if columns[slot] >= 0:
            raise HaraInputError(f"{source}: the channels {stream.labels[columns[slot]]!r} and {label!r} of the "
                                 f"stream {stream.title} both carry {POSE_COMPONENTS[slot]!r} of {owner!r}.")
        columns[slot] = channel
    for owner, columns in owners.items():
        lacking = [c for c, col in zip(POSE_COMPONENTS, columns, strict=True) if col < 0]
        if lacking:
            raise HaraInputError(f"{source}: the stream {stream.title} carries body {owner!r} without its "
                                 f"{', '.join(lacking)} channels; hara needs all 7 (x, y, z, qx, qy, qz, qw).")
    if not owners:
        raise HaraInputError(f"{source}: the stream {stream.title} has no pose channels (labels '<body>_x' ... "
                             f"'<body>_qw', or XDF MoCap object/type metadata); its channels: "
                             f"{', '.join(stream.labels[:12]) or 'none labelled'}.")
    return owners, scale, unused


def _body(name: str, scene: Scene) -> SourceBody:
    parts = name.replace(":", "_").rsplit("_", 1)
    bone = len(parts) == 2 and parts[1] in scene.skeleton.joints and name not in scene.object_names
    return SourceBody(name, kind="bone" if bone else "rigid body", where="desc/channels")


@dataclass(frozen=True)
class _Gaze:
    stream: GazeStream
    assumptions: tuple[Assumption, ...]
    notes: tuple[str, ...]


def _headset_track(headset: FloatArray | None, recording: Recording, stream: XdfStream,
                   source: Path) -> tuple[FloatArray, str]:
    if headset is not None:
        return headset, f"the mocap stream's body {HEADSET_NAME!r}"
    scene = recording.scene
    stand_ins = [j for j, body in scene.skeleton.rigid_bodies.items() if body == scene.headset_id]
    if scene.headset_id is None or not stand_ins:
        raise HaraInputError(
            f"{source}: the stream {stream.title} is Pupil's camera-frame gaze, and nothing tracks the headset: "
            f"stream a body {HEADSET_NAME!r}, or give the scene a gaze headset (gaze.headset: ID) with a joint "
            f"standing in for it (skeleton.rigid_bodies: {{Head: ID}}).")
    return recording.joint_poses[:, scene.skeleton.joints.index(stand_ins[0])], f"joint {stand_ins[0]}"


def _gaze(stream: XdfStream, recording: Recording, headset: FloatArray | None, start_s: float, source: Path,
          far_distance_m: float) -> _Gaze:
    times = stream.times_s - start_s
    back = np.flatnonzero(np.diff(times) < 0)
    if back.size:
        index = int(back[0]) + 1
        raise HaraInputError(f"{source}: the timestamps of the stream {stream.title} go back at sample {index} "
                             f"({stream.times_s[index]:.6f} s after {stream.times_s[index - 1]:.6f} s).")
    world = _label_columns(stream.labels, GAZE_CHANNELS)
    if world.min() >= 0:
        values = stream.samples[:, world]
        gaze = GazeStream(times, values[:, 0:3].copy(), values[:, 3:6].copy(), values[:, 6].copy())
        frame = Assumption("gaze frame", "the world frame, metres, as streamed", "hara's gaze channels", "")
        return _Gaze(gaze, (frame,), ())
    if _label_columns(stream.labels, _PUPIL_3D).min() < 0:
        raise HaraInputError(
            f"{source}: the stream {stream.title} carries neither hara's world-frame gaze ({', '.join(GAZE_CHANNELS)}) "
            f"nor Pupil's relay gaze (confidence, gaze_point_3d_x, ..., gaze_normal1_z); its channels: "
            f"{', '.join(stream.labels[:12]) or 'none labelled'}. Pass --gaze none to import the motion capture only.")
    pupil = pupil_gaze_from_relay(stream.samples, times, stream.labels, source=stream.name)
    track, what = _headset_track(headset, recording, stream, source)
    max_gap = HEADSET_MAX_GAP_FRAMES * recording.frame_period_s
    at = poses_at_times(recording.times_s, track.reshape(-1, 1, 7), times, max_gap_s=max_gap)[:, 0]
    origins_cam, far_cam = gaze_rays_in_camera(pupil, far_distance_m=far_distance_m)
    calibration = np.asarray(recording.scene.eye_in_headset, dtype=np.float64)
    origins = transform_points(at, transform_points(calibration, origins_cam))
    far_points = transform_points(at, transform_points(calibration, far_cam))
    unplaced = ~np.isfinite(at).all(axis=1)
    assumptions = (
        Assumption("gaze frame", "Pupil's headset world camera (x right, y down, z forward), millimetres -> metres",
                   "the channels of Pupil Capture's LSL relay", ""),
        Assumption("headset", f"{what}, calibration eye_in_headset {list(recording.scene.eye_in_headset)}",
                   f"interpolated across gaps up to {1000 * max_gap:.0f} ms", "the scene's gaze section"),
    )
    notes = (f"{int(unplaced.sum())} gaze samples where the headset was not tracked kept as dropouts",) \
        if unplaced.any() else ()
    return _Gaze(GazeStream(times, origins, far_points, pupil.confidence.copy()), assumptions, notes)


def import_xdf(path: str | Path, *, scene: Scene, mapping: BodyMapping | None = None, mocap: str | None = None,
               gaze: str | None = None, up: str = "z", drop_unmapped: bool = False,
               far_distance_m: float = DEFAULT_FAR_DISTANCE_M) -> ImportResult:
    """A session from an XDF file's motion-capture stream and (when it has one) its gaze stream.

    Parameters
    ----------
    path : path
        The ``.xdf`` file.
    scene : Scene
        The session's scene; the stream's bodies map onto its objects and joints.
    mapping : BodyMapping, optional
        Body name -> scene object or joint, for bodies whose names differ from the scene's.
    mocap, gaze : str, optional
        The streams' names; by default the one stream of type ``MoCap`` (``Gaze``). ``gaze="none"``
        imports no gaze.
    up : {"z", "y"}
        The stream's up axis (hara's outlets stream z up; Motive's own frame is y up).
    drop_unmapped : bool
        Leave out bodies that match nothing in the scene instead of refusing the file.
    far_distance_m : float
        Distance of the far point along rays made from Pupil's gaze, metres.

    Raises
    ------
    HaraInputError
        When the file is not XDF, has no (or an unknown) motion-capture stream, a stream's channels
        and metadata disagree, timestamps are not numbers or go back, a stream is empty, or a body
        cannot be mapped.
    """
    source = Path(path)
    streams, warnings = read_xdf_streams(source)
    stream = _pick(streams, mocap, MOCAP_TYPE, source)
    if stream is None:
        raise HaraInputError(f"{source}: has no motion-capture stream (type {MOCAP_TYPE!r}); its streams: "
                             f"{', '.join(s.title for s in streams) or 'none'}. Name one with --mocap.")
    gaze_stream = None if gaze == NO_GAZE else _pick(streams, gaze, GAZE_TYPE, source)
    stamps = check_frame_times(stream.times_s, source=f"{source}, stream {stream.name!r}")
    owners, scale, unused = _body_columns(stream, source)
    values = stream.samples * scale
    poses = np.stack([_untracked_to_nan(convert_up_axis(values[:, cols], up)) for cols in owners.values()], axis=1)
    names = list(owners)
    check_positions(poses[..., :3], names, source=f"{source}, stream {stream.name!r}")
    headset = None
    dropped = [f"channel {label} (not a pose channel)" for label in unused]
    unmapped_headset = HEADSET_NAME in owners and (mapping is None or HEADSET_NAME not in mapping.entries)
    if unmapped_headset:
        headset = poses[:, names.index(HEADSET_NAME)]
        keep = [i for i, name in enumerate(names) if name != HEADSET_NAME]
        poses, names = poses[:, keep], [names[i] for i in keep]
        dropped.append(f"body {HEADSET_NAME!r} (places the gaze; sessions keep no headset track)")
    times = stamps - stamps[0]
    tracks = PoseTracks(times, tuple(_body(name, scene) for name in names), poses)
    mapped = map_bodies(tracks, scene, mapping, drop_unmapped=drop_unmapped, source=f"{source}, stream {stream.name!r}")
    recording = Recording(scene=scene, times_s=times, object_poses=mapped.object_poses,
                          joint_poses=mapped.joint_poses, source="import")
    rate = stream.nominal_rate_hz or (float((times.size - 1) / times[-1]) if times.size > 1 and times[-1] > 0 else 0.0)
    assumptions = [
        Assumption("clock", "pyxdf's clock synchronization (each stream's ClockOffset chunks, robust linear fit), "
                   "no jitter removal", "LabRecorder's clock offsets", ""),
        Assumption("time zero", f"the first sample of {stream.name!r}, {stamps[0]:.6f} s on the recording's clock",
                   "hara's convention", ""),
        Assumption("mocap stream", stream.title, "given" if mocap is not None else f"the one {MOCAP_TYPE} stream",
                   "--mocap"),
        Assumption("length units", "from each channel's unit (none: metres)", "desc/channels", ""),
        Assumption("up axis", f"{up} up" + (", rotated to z up" if up == "y" else ""),
                   "given" if up != "z" else "hara's outlets stream z up", "--up"),
    ]
    notes = [f"pyxdf: {message}" for message in warnings]
    notes += [f"gaze: none ({'--gaze none' if gaze == NO_GAZE else f'no {GAZE_TYPE} stream'})"] \
        if gaze_stream is None else []
    if gaze_stream is not None:
        placed = _gaze(gaze_stream, recording, headset, float(stamps[0]), source, far_distance_m)
        recording = dataclasses.replace(recording, gaze=placed.stream)
        assumptions.append(Assumption("gaze stream", gaze_stream.title, "given" if gaze is not None
                                      else f"the one {GAZE_TYPE} stream", "--gaze"))
        assumptions += placed.assumptions
        outside = (placed.stream.times_s < 0) | (placed.stream.times_s > times[-1])
        notes.append(f"{len(placed.stream)} gaze samples" + (f", {int(outside.sum())} outside the frames (kept)"
                                                             if outside.any() else ""))
        notes += placed.notes
    others = [s.title for s in streams if s is not stream and s is not gaze_stream]
    dropped += [f"stream {title} (not imported)" for title in others]
    report = ImportReport(importer="xdf", source=str(source), frames=int(times.size), frame_rate_hz=rate,
                          assumptions=tuple(assumptions), mapped=mapped.mapped, untracked=mapped.untracked,
                          dropped=tuple(dropped) + mapped.dropped, notes=tuple(notes))
    return ImportResult(dataclasses.replace(recording, metadata={"import.xdf": report.summary()}), report)
