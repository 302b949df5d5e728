"""Lab Streaming Layer through pylsl: hara's streams as outlets, a lab's streams as the recorder's sources.

See :mod:`hara.capture.lsl` for the layouts, the clocks and the network scope; the layouts
themselves are :mod:`hara.importers.lsl_channels` (pure; the XDF importer reads them too).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, NoReturn, Self

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.capture.pupil.world import IDENTITY_POSE, world_gaze_rays
from hara.capture.recorder import GazeSamples, HeadsetTrack, MocapFrames
from hara.errors import HaraInputError
from hara.importers.lsl_channels import (
    _PUPIL_3D,
    GAZE_CHANNELS,
    GAZE_TYPE,
    MOCAP_RATE_HZ,
    MOCAP_TYPE,
    POSE_COMPONENTS,
    POSE_TYPES,
    _label_columns,
    _padded,
    _pose_names,
    mocap_channel_map,
    mocap_poses,
    pupil_gaze_from_relay,
)
from hara.importers.pupil_export import DEFAULT_FAR_DISTANCE_M
from hara.scene import Scene, box_frame_poses, tracked_frame_poses

FloatArray = NDArray[np.float64]

#: A source without a sample for longer than this is not alive, seconds.
SILENT_AFTER_S = 1.0
_MAX_CHUNK = 1024


def _pylsl() -> Any:
    """The pylsl module, or a HaraInputError that says how to get it."""
    try:
        import pylsl
    except (ImportError, RuntimeError, OSError) as error:  # RuntimeError: pylsl found no liblsl
        raise HaraInputError(f"LSL needs the pylsl package and its liblsl library (pip install pylsl). "
                             f"Loading them failed: {error}") from error
    return pylsl


def lsl_clock() -> float:
    """This machine's LSL clock (``pylsl.local_clock()``), seconds: the time base of LSL timestamps."""
    return float(_pylsl().local_clock())



# ---------------------------------------------------------------------------------------------
# Outlets


def _rows(value: npt.ArrayLike, count: int, single: bool, tail: tuple[int, ...], what: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if single and array.shape == tail:
        return array.reshape(1, *tail)
    if array.shape != (count, *tail):
        raise HaraInputError(f"The {what} must have shape {tail if single else (count, *tail)}. "
                             f"Got {array.shape} instead.")
    return array


def _timestamps(times_s: npt.ArrayLike) -> tuple[FloatArray, bool]:
    times = np.asarray(times_s, dtype=np.float64)
    if times.ndim > 1 or not np.isfinite(times).all():
        raise HaraInputError(f"LSL timestamps must be finite seconds, one per sample. Got {times!r} instead.")
    return times.reshape(-1), times.ndim == 0


class _Closing:
    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


class _Outlet(_Closing):
    """An LSL outlet of float channels with XDF channel metadata."""

    def __init__(self, name: str, stream_type: str, channels: Sequence[dict[str, str]], rate_hz: float,
                 channel_format: str, source_id: str) -> None:
        if not name:
            raise HaraInputError("An LSL stream needs a name. Got '' instead.")
        lsl = _pylsl()
        self.name, self.source_id = name, source_id
        self.channel_labels = tuple(channel["label"] for channel in channels)
        info = lsl.StreamInfo(name, stream_type, len(channels), rate_hz, channel_format, source_id)
        description = info.desc().append_child("channels")
        for channel in channels:
            element = description.append_child("channel")
            for key, text in channel.items():
                element.append_child_value(key, text)
        acquisition = info.desc().append_child("acquisition")
        acquisition.append_child_value("manufacturer", "hara")
        acquisition.append_child_value("model", "hara stand-in")
        self._outlet: Any = lsl.StreamOutlet(info)

    def _push(self, times: FloatArray, samples: NDArray[np.floating[Any]]) -> None:
        if self._outlet is None:
            raise HaraInputError(f"The LSL outlet {self.name!r} is closed.")
        if times.size:
            self._outlet.push_chunk(np.ascontiguousarray(samples), timestamp=times.tolist())

    def wait_for_consumers(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for an inlet to connect; whether one is connected."""
        return self._outlet is not None and bool(self._outlet.wait_for_consumers(timeout_s))

    def close(self) -> None:
        """Withdraw the stream."""
        self._outlet = None


class MocapOutlet(_Outlet):
    """Publishes a scene's motion capture in the layout of the module docstring (as LSL's OptiTrack app).

    ``source_id`` is what inlets recover the stream by after a restart (by default
    ``hara-mocap:<name>:<scene name>``); ``rate_hz`` the nominal frame rate.

    Raises
    ------
    HaraInputError
        When the scene's objects, joints and headset do not have distinct names, or pylsl cannot be loaded.
    """

    def __init__(self, scene: Scene, name: str = "hara-mocap", *, source_id: str | None = None,
                 rate_hz: float = MOCAP_RATE_HZ) -> None:
        self.scene = scene
        channels = [{"label": f"{owner}_{component}", "object": owner, "type": kind,
                     "unit": "meters" if kind.startswith("Position") else "normalized"}
                    for owner in _pose_names(scene)
                    for component, kind in zip(POSE_COMPONENTS, POSE_TYPES, strict=True)]
        super().__init__(name, MOCAP_TYPE, channels, rate_hz, "float32",
                         source_id if source_id is not None else f"hara-mocap:{name}:{scene.name}")

    def push(self, times_s: npt.ArrayLike, object_poses: npt.ArrayLike, joint_poses: npt.ArrayLike, *,
             headset_poses: npt.ArrayLike | None = None) -> None:
        """Send frames.

        Parameters
        ----------
        times_s : float or array_like, shape (n,)
            LSL timestamps: capture times on this machine's LSL clock (:func:`lsl_clock`); to replay
            a recording, ``lsl_clock() + recording.times_s``.
        object_poses : array_like, shape (n, N, 7), or (N, 7) for one frame
            Per scene object, position (m) and quaternion (x, y, z, w); NaN where untracked.
        joint_poses : array_like, shape (n, J, 7), or (J, 7) for one frame
        headset_poses : array_like, shape (n, 7), or (7,), optional
            The headset's poses when the scene has one; untracked when None.

        Raises
        ------
        HaraInputError
            When a shape does not fit the scene, a time is not finite, or the outlet is closed.
        """
        times, single = _timestamps(times_s)
        objects = _rows(object_poses, times.size, single, (len(self.scene.objects), 7), "object poses")
        parts = [tracked_frame_poses(objects, self.scene),  # as tracked: readers compose the frame offsets
                 _rows(joint_poses, times.size, single, (len(self.scene.skeleton.joints), 7), "joint poses")]
        if self.scene.headset_id is not None:
            headset = np.full((times.size, 7), np.nan) if headset_poses is None else headset_poses
            parts.append(_rows(headset, times.size, single, (7,), "headset poses").reshape(-1, 1, 7))
        self._push(times, np.concatenate(parts, axis=1).reshape(times.size, -1).astype(np.float32))


class GazeOutlet(_Outlet):
    """Publishes hara's world-frame gaze (:data:`GAZE_CHANNELS`, float64, irregular rate).

    Pupil's LSL relay publishes gaze in the headset's scene-camera frame (millimetres); this
    stream carries hara's gaze in the world frame, so its channels have labels of their own:
    ``origin_*`` and ``far_point_*`` (metres, ``coordinate_system`` world) and ``confidence``.

    ``source_id`` is by default ``hara-gaze:<name>``.
    """

    def __init__(self, name: str = "hara-gaze", *, source_id: str | None = None) -> None:
        kinds = ("PositionX", "PositionY", "PositionZ", "com.hara.FarPointX", "com.hara.FarPointY",
                 "com.hara.FarPointZ", "Confidence")
        channels = [{"label": label, "eye": "both", "type": kind, "coordinate_system": "world",
                     "unit": "normalized" if kind == "Confidence" else "meters"}
                    for label, kind in zip(GAZE_CHANNELS, kinds, strict=True)]
        super().__init__(name, GAZE_TYPE, channels, 0.0, "double64",
                         source_id if source_id is not None else f"hara-gaze:{name}")

    def push(self, times_s: npt.ArrayLike, origins: npt.ArrayLike, far_points: npt.ArrayLike,
             confidence: npt.ArrayLike) -> None:
        """Send gaze samples: LSL timestamps ``(g,)`` (:func:`lsl_clock`), world-frame origins and far
        points ``(g, 3)`` in metres (``(3,)`` for one sample), confidence ``(g,)``.

        Raises
        ------
        HaraInputError
            When the shapes disagree, a time is not finite, or the outlet is closed.
        """
        times, single = _timestamps(times_s)
        rays = [_rows(value, times.size, single, (3,), what) for value, what in
                ((origins, "gaze origins"), (far_points, "gaze far points"))]
        weights = _rows(np.reshape(confidence, -1) if single else confidence, times.size, False, (), "confidence")
        self._push(times, np.concatenate([*rays, weights.reshape(-1, 1)], axis=1))

# ---------------------------------------------------------------------------------------------
# Inlets


def _channel_field(info: Any, field: str) -> list[str]:
    """One metadata field of every channel (``desc/channels/channel/<field>``), '' where absent."""
    values: list[str] = []
    channel = info.desc().child("channels").child("channel")
    while not channel.empty():
        values.append(str(channel.child_value(field)))
        channel = channel.next_sibling("channel")
    return _padded(values, int(info.channel_count()))


def _resolve(lsl: Any, name: str, timeout_s: float, what: str) -> Any:
    resolver = lsl.ContinuousResolver(forget_after=max(timeout_s, 1.0))
    deadline = time.monotonic() + timeout_s
    while True:
        infos = resolver.results()
        matching = [info for info in infos if info.name() == name]
        if matching:
            return matching[0]
        if time.monotonic() >= deadline:
            break
        time.sleep(0.02)
    seen = sorted({f"{info.name()!r} ({info.type() or 'no type'})" for info in infos})
    hint = (f"Streams seen: {', '.join(seen)}." if seen else "No LSL stream answered at all: is the sending app "
            "running, and does liblsl's configuration (the file LSLAPICFG names, or lsl_api.cfg) reach its computer?")
    raise HaraInputError(f"No LSL stream named {name!r} ({what}) answered within {timeout_s:g} s. {hint}")


def _listing(labels: Sequence[str]) -> str:
    return (", ".join(labels[:12]) or "none labelled") + (", ..." if len(labels) > 12 else "")


class _LslSource(_Closing):
    """A resolved LSL inlet with hara's clock conversion and counters (what both sources share).

    The constructor finds the stream within ``timeout_s`` and reads its full description; then
    :meth:`_open` subscribes and takes liblsl's first clock offset estimate, these answers
    within a second ``timeout_s`` from when it was found.
    """

    def __init__(self, name: str, *, clock: Callable[[], float], timeout_s: float, what: str) -> None:
        lsl = _pylsl()
        self._lsl, self.clock, self.name, self.timeout_s = lsl, clock, name, timeout_s
        found = _resolve(lsl, name, timeout_s, what)
        self._deadline = time.monotonic() + timeout_s
        self._inlet: Any = lsl.StreamInlet(found, max_buflen=30, recover=True)
        if found.channel_format() == lsl.cf_string:
            self._fail(f"The LSL stream {name!r} carries text; hara reads numeric {what} streams.")
        self.info = self._call(lambda left: self._inlet.info(timeout=left))
        self.channel_labels = tuple(_channel_field(self.info, "label"))
        self.nominal_rate_hz = float(self.info.nominal_srate())
        self._counts = {"received": 0, "dropped": 0, "bad": 0}
        self._correction_s, self._last_stamp = 0.0, -math.inf
        self._buffer = np.empty((_MAX_CHUNK, len(self.channel_labels)), dtype=self._inlet.np_dtype)

    def _fail(self, message: str) -> NoReturn:
        self.close()
        raise HaraInputError(message)

    def _call(self, action: Callable[[float], Any]) -> Any:
        try:
            return action(max(self._deadline - time.monotonic(), 0.0))
        except (self._lsl.util.TimeoutError, self._lsl.util.LostError) as error:
            self.close()
            raise HaraInputError(f"The LSL stream {self.name!r} was found but did not answer within "
                                 f"{self.timeout_s:g} s ({error}).") from error

    def _open(self) -> None:
        self._call(lambda left: self._inlet.open_stream(timeout=left))
        self._correction_s = float(self._call(lambda left: self._inlet.time_correction(timeout=left)))
        self._last_arrival_s = self.clock()

    @property
    def alive(self) -> bool:
        """Whether a sample arrived within the last :data:`SILENT_AFTER_S` (opening counts as one)."""
        return self._inlet is not None and self.clock() - self._last_arrival_s <= SILENT_AFTER_S

    def counters(self) -> dict[str, int]:
        """Samples received, frames dropped (gaps in a regular stream's timestamps), bad samples (dropped)."""
        return dict(self._counts)

    def _host_offset_s(self) -> float:
        """``clock() - local_clock()``, from the quickest of three readings."""
        best, offset = math.inf, 0.0
        for _ in range(3):
            before = self.clock()
            lsl_now = self._lsl.local_clock()
            after = self.clock()
            if after - before < best:
                best, offset = after - before, 0.5 * (before + after) - lsl_now
        return offset

    def _pull(self, *, strictly_increasing: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
        """All waiting samples (n, C), their LSL timestamps (n,) and host times (n,), never blocking.

        A sample with a non-finite timestamp, or one older than (or, when ``strictly_increasing``, as
        old as) a sample before it, is bad and dropped.
        """
        chunks, stamps = [np.zeros((0, len(self.channel_labels)))], [np.zeros(0)]
        if self._inlet is not None:
            try:
                while len(stamps) == 1 or len(stamps[-1]) == _MAX_CHUNK:
                    samples, timestamps = self._inlet.pull_chunk(timeout=0.0, max_samples=_MAX_CHUNK,
                                                                 dest_obj=self._buffer, as_numpy=True)
                    chunks.append(np.array(samples, dtype=np.float64).reshape(len(timestamps), self._buffer.shape[1]))
                    stamps.append(np.asarray(timestamps, dtype=np.float64))
                self._correction_s = float(self._inlet.time_correction(timeout=0.0))
            except (self._lsl.util.TimeoutError, self._lsl.util.LostError):
                pass  # no new clock estimate (or the sender is gone for now): keep the last one
        samples_all, times = np.concatenate(chunks), np.concatenate(stamps)
        if times.size:
            self._counts["received"] += times.size
            self._last_arrival_s = self.clock()
        finite = np.where(np.isfinite(times), times, -math.inf)
        before = np.maximum.accumulate(np.concatenate([[self._last_stamp], finite]))[:-1]
        keep = np.isfinite(times) & ((times > before) if strictly_increasing else (times >= before))
        self._counts["bad"] += int(times.size - keep.sum())
        samples_all, times = samples_all[keep], times[keep]
        if times.size:
            self._last_stamp = float(times[-1])
        return samples_all, times, times + self._correction_s + self._host_offset_s()

    def close(self) -> None:
        """Unsubscribe."""
        if self._inlet is not None:
            self._inlet.close_stream()
        self._inlet = None


class LslMocapSource(_LslSource):
    """A motion-capture LSL stream as the recorder's :class:`~hara.capture.recorder.MocapSource`.

    Resolves the stream named ``name`` (the first of that name to answer, where liblsl's
    configuration reaches), maps its channels to the scene (see the module docstring) and hands
    out :class:`MocapFrames`: host times on ``clock``, frame numbers counted on the stream's
    nominal rate (a gap of k frame periods is k - 1 dropped frames), the LSL timestamps as device
    times, and the headset's poses when the scene has a headset.

    Parameters
    ----------
    name : str
    scene : Scene
    clock : callable
        The recorder's clock (seconds, monotonic).
    timeout_s : float
        Longest wait for the stream to be found, and again for its answers (description,
        subscription, liblsl's first clock offset estimate).

    Attributes
    ----------
    channels : MocapChannelMap
        Which channels carry which poses; ``channels.missing`` names what the stream lacks.

    Raises
    ------
    HaraInputError
        When no stream of that name answers within ``timeout_s``, it carries text or none of the
        scene's objects and joints, or pylsl cannot be loaded.
    """

    def __init__(self, name: str, scene: Scene, *, clock: Callable[[], float] = time.monotonic,
                 timeout_s: float = 2.0) -> None:
        super().__init__(name, clock=clock, timeout_s=timeout_s, what="motion capture")
        self.scene = scene
        try:
            self.channels = mocap_channel_map(scene, self.channel_labels, objects=_channel_field(self.info, "object"),
                                              types=_channel_field(self.info, "type"),
                                              units=_channel_field(self.info, "unit"))
        except HaraInputError as error:
            self._fail(str(error))
        if len(self.channels.missing) >= len(scene.objects) + len(scene.skeleton.joints):
            self._fail(f"The LSL stream {name!r} carries none of the objects and joints of scene {scene.name!r} "
                       f"(its channels: {_listing(self.channel_labels)}); hara maps channels '<object>_x' ... "
                       f"'<object>_qw' to scene objects and joints by name.")
        self._last_frame, self._previous_stamp = -1, math.nan
        self._open()

    def poll(self) -> MocapFrames:
        """The frames that arrived since the last call (possibly none); never blocks."""
        samples, stamps, host = self._pull(strictly_increasing=True)
        steps = np.ones(stamps.size, dtype=np.int64)
        if stamps.size and self.nominal_rate_hz > 0:
            with np.errstate(invalid="ignore"):
                periods = np.diff(stamps, prepend=self._previous_stamp) * self.nominal_rate_hz
            steps = np.where(periods >= 1.5, np.rint(periods), 1.0).astype(np.int64)
            self._counts["dropped"] += int((steps - 1).sum())
        numbers = self._last_frame + np.cumsum(steps)
        if numbers.size:
            self._last_frame, self._previous_stamp = int(numbers[-1]), float(stamps[-1])
        objects, joints, headset = mocap_poses(samples, self.channels)
        objects = box_frame_poses(objects, self.scene)  # tracked frames -> box frames (the scene's offsets)
        return MocapFrames(host_times_s=host, frame_numbers=numbers, device_times_s=stamps, object_poses=objects,
                           joint_poses=joints, headset_poses=headset)


class LslGazeSource(_LslSource):
    """A gaze LSL stream as the recorder's :class:`~hara.capture.recorder.GazeSource`.

    hara's world-frame gaze (:class:`GazeOutlet`) is handed out as it arrives. Pupil's relay
    (camera-frame gaze, :data:`PUPIL_RELAY_CHANNELS`) is placed in the world as
    :class:`hara.capture.sources.PupilGaze` places Pupil Capture's: through the headset's pose at
    each sample's time (from the track :meth:`poll` gets) and the scene's ``eye_in_headset``; a
    sample newer than the track's newest pose waits for it (at most ``wait_s``), one that cannot
    be placed is dropped and counted (``unplaced``); a scene without a headset takes the gaze as
    being in the world frame already (only ``eye_in_headset`` applies).

    Parameters
    ----------
    name, clock, timeout_s
        As for :class:`LslMocapSource`.
    scene : Scene, optional
        Needed for Pupil's relay.
    wait_s : float
        Longest wait of a Pupil sample for the headset's pose, seconds.
    far_distance_m : float
        Distance of the far point along a ray made from Pupil's gaze, metres.

    Attributes
    ----------
    frame : {"world", "pupil-camera"}
        What the stream carries.

    Raises
    ------
    HaraInputError
        When no stream of that name answers within ``timeout_s``, its channels are neither layout,
        it is Pupil's relay and no scene is given, or pylsl cannot be loaded.
    """

    def __init__(self, name: str, *, clock: Callable[[], float] = time.monotonic, timeout_s: float = 2.0,
                 scene: Scene | None = None, wait_s: float = 0.5,
                 far_distance_m: float = DEFAULT_FAR_DISTANCE_M) -> None:
        super().__init__(name, clock=clock, timeout_s=timeout_s, what="gaze")
        self.scene, self.wait_s, self.far_distance_m = scene, wait_s, far_distance_m
        self._columns = _label_columns(self.channel_labels, GAZE_CHANNELS)
        self._counts["unplaced"] = 0
        if self._columns.min() >= 0:
            self.frame = "world"
        elif _label_columns(self.channel_labels, _PUPIL_3D).min() >= 0:
            self.frame = "pupil-camera"
            if scene is None:
                self._fail(f"The LSL stream {name!r} carries Pupil's camera-frame gaze (Pupil Capture's LSL relay); "
                           f"placing it in the world needs the scene (its headset and eye_in_headset calibration).")
        else:
            self._fail(f"The LSL stream {name!r} carries neither hara's world-frame gaze (channels "
                       f"{', '.join(GAZE_CHANNELS)}) nor Pupil's relay gaze (confidence, gaze_point_3d_x, ..., "
                       f"gaze_normal1_z); its channels: {_listing(self.channel_labels)}.")
        self._pending = (np.zeros((0, len(self.channel_labels))), np.zeros(0), np.zeros(0))
        self._open()

    def poll(self, headset: HeadsetTrack) -> GazeSamples:
        """Samples that arrived since the last call; of Pupil's relay those the headset track can
        place (or that waited ``wait_s``), the newer ones stay for a later call. Never blocks."""
        samples, stamps, host = self._pull(strictly_increasing=False)
        if self.frame == "world":
            values = samples[:, self._columns]
            return GazeSamples(host, values[:, 0:3], values[:, 3:6], values[:, 6], device_times_s=stamps)
        assert self.scene is not None  # a camera-frame stream needs one (checked when opened)
        samples, stamps, host = (np.concatenate([old, new]) for old, new in zip(self._pending, (samples, stamps, host),
                                                                                 strict=True))
        if self.scene.headset_id is None:
            ready, poses = np.ones(host.size, dtype=bool), np.tile(IDENTITY_POSE, (host.size, 1))
        else:
            ready = (host <= headset.newest_s) | (host < self.clock() - self.wait_s)
            poses = headset.at(host)
        self._pending = (samples[~ready], stamps[~ready], host[~ready])
        gaze = pupil_gaze_from_relay(samples[ready], host[ready], self.channel_labels, source=self.name)
        origins, far_points = world_gaze_rays(gaze, poses[ready], self.scene.eye_in_headset,
                                              far_distance_m=self.far_distance_m)
        placed = np.isfinite(origins).all(axis=1) & np.isfinite(far_points).all(axis=1)
        self._counts["unplaced"] += int(np.count_nonzero(~placed))
        return GazeSamples(host[ready][placed], origins[placed], far_points[placed], gaze.confidence[placed],
                           device_times_s=stamps[ready][placed])
