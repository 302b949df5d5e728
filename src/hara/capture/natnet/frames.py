"""A NatNet frame of motion-capture data as struct-of-arrays dataclasses.

Positions are metres and orientations quaternions ``(x, y, z, w)`` in Motive's world frame, as
NatNet sends them (float32); no axis or unit conversion happens here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import KW_ONLY, dataclass, field
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from hara.capture.natnet._arrays import as_array, check_same_length, dataclass_equal

_T = TypeVar("_T")


def _empty(dtype: type, *tail: int) -> NDArray:
    return np.empty((0, *tail), dtype=dtype)


@dataclass(frozen=True, eq=False, slots=True)
class RigidBodyArrays:
    """The rigid bodies (or one skeleton's bones, or an asset's rigid bodies) of one frame.

    Attributes
    ----------
    ids : ndarray of int32, shape (R,)
        Streaming ids. For skeleton bones NatNet puts the skeleton id in the high 16 bits and the
        bone id in the low 16 bits.
    positions : ndarray of float32, shape (R, 3)
        Metres.
    orientations : ndarray of float32, shape (R, 4)
        Unit quaternions ``(x, y, z, w)``.
    mean_errors : ndarray of float32, shape (R,)
        Mean marker error (measured to solved), metres.
    tracking_valid : ndarray of bool, shape (R,)
        Bit 0 of the body's params: the body was tracked in this frame. NatNet defines no other bit.
    """

    ids: NDArray[np.int32] = field(default_factory=lambda: _empty(np.int32))
    positions: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32, 3))
    orientations: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32, 4))
    mean_errors: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32))
    tracking_valid: NDArray[np.bool_] = field(default_factory=lambda: _empty(np.bool_))

    def __post_init__(self) -> None:
        owner = "RigidBodyArrays"
        object.__setattr__(self, "ids", as_array(self.ids, np.int32, (), owner, "ids"))
        object.__setattr__(self, "positions", as_array(self.positions, np.float32, (3,), owner, "positions"))
        object.__setattr__(self, "orientations", as_array(self.orientations, np.float32, (4,), owner, "orientations"))
        object.__setattr__(self, "mean_errors", as_array(self.mean_errors, np.float32, (), owner, "mean_errors"))
        object.__setattr__(self, "tracking_valid", as_array(self.tracking_valid, np.bool_, (), owner, "tracking_valid"))
        check_same_length(
            owner,
            ids=self.ids,
            positions=self.positions,
            orientations=self.orientations,
            mean_errors=self.mean_errors,
            tracking_valid=self.tracking_valid,
        )

    def __len__(self) -> int:
        return len(self.ids)

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class MarkerArrays:
    """Markers of one frame: the labeled markers, or the markers of an asset.

    Attributes
    ----------
    ids : ndarray of int32, shape (N,)
        Marker ids: for passive markers of an asset with legacy labels the asset (model) id in the
        high 16 bits and the member id in the low 16 bits (see :attr:`model_ids`, :attr:`marker_ids`);
        the active id for active markers; else the point-cloud id.
    positions : ndarray of float32, shape (N, 3)
        Metres.
    sizes : ndarray of float32, shape (N,)
        Marker diameter, metres.
    params : ndarray of uint16, shape (N,)
        Flag bits: 0 occluded, 1 point-cloud solved, 2 model solved (filled), 3 has model,
        4 unlabeled, 5 active, 6 established, 7 measurement.
    residuals : ndarray of float32, shape (N,)
        Marker error residual, metres per ray.
    """

    ids: NDArray[np.int32] = field(default_factory=lambda: _empty(np.int32))
    positions: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32, 3))
    sizes: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32))
    params: NDArray[np.uint16] = field(default_factory=lambda: _empty(np.uint16))
    residuals: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32))

    def __post_init__(self) -> None:
        owner = "MarkerArrays"
        object.__setattr__(self, "ids", as_array(self.ids, np.int32, (), owner, "ids"))
        object.__setattr__(self, "positions", as_array(self.positions, np.float32, (3,), owner, "positions"))
        object.__setattr__(self, "sizes", as_array(self.sizes, np.float32, (), owner, "sizes"))
        object.__setattr__(self, "params", as_array(self.params, np.uint16, (), owner, "params"))
        object.__setattr__(self, "residuals", as_array(self.residuals, np.float32, (), owner, "residuals"))
        check_same_length(
            owner,
            ids=self.ids,
            positions=self.positions,
            sizes=self.sizes,
            params=self.params,
            residuals=self.residuals,
        )

    def __len__(self) -> int:
        return len(self.ids)

    __eq__ = dataclass_equal

    @property
    def model_ids(self) -> NDArray[np.int32]:
        """High 16 bits of the ids, shape (N,)."""
        return self.ids >> 16

    @property
    def marker_ids(self) -> NDArray[np.int32]:
        """Low 16 bits of the ids, shape (N,)."""
        return self.ids & 0xFFFF

    def _flag(self, bit: int) -> NDArray[np.bool_]:
        return (self.params & (1 << bit)) != 0

    @property
    def occluded(self) -> NDArray[np.bool_]:
        return self._flag(0)

    @property
    def point_cloud_solved(self) -> NDArray[np.bool_]:
        return self._flag(1)

    @property
    def model_solved(self) -> NDArray[np.bool_]:
        return self._flag(2)

    @property
    def has_model(self) -> NDArray[np.bool_]:
        return self._flag(3)

    @property
    def unlabeled(self) -> NDArray[np.bool_]:
        return self._flag(4)

    @property
    def active(self) -> NDArray[np.bool_]:
        return self._flag(5)


@dataclass(frozen=True, eq=False, slots=True)
class MarkerSetData:
    """One marker set of a frame: its name and marker positions, float32 metres, shape (M, 3)."""

    name: str
    positions: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32, 3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "positions", as_array(self.positions, np.float32, (3,), "MarkerSetData", "positions"))

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class SkeletonData:
    """One skeleton of a frame: its id and its bones as rigid bodies."""

    id: int
    bones: RigidBodyArrays = field(default_factory=RigidBodyArrays)

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class AssetData:
    """One asset (trained markerset) of a frame, NatNet 4.1+: its id, rigid bodies and markers."""

    id: int
    rigid_bodies: RigidBodyArrays = field(default_factory=RigidBodyArrays)
    markers: MarkerArrays = field(default_factory=MarkerArrays)

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class AnalogData:
    """One force plate or peripheral device of a frame: its id and one float32 array of subframe values per channel."""

    id: int
    channels: tuple[NDArray[np.float32], ...] = ()

    def __post_init__(self) -> None:
        channels = tuple(as_array(c, np.float32, (), "AnalogData", "channels") for c in self.channels)
        object.__setattr__(self, "channels", channels)

    __eq__ = dataclass_equal


def _empty_rigid_bodies() -> RigidBodyArrays:
    return RigidBodyArrays()


def _empty_markers() -> MarkerArrays:
    return MarkerArrays()


def trusted_constructor(cls: type[_T]) -> Callable[..., _T]:
    """A constructor for the slotted dataclass ``cls`` that takes its field values in final form, unchecked.

    The decoders' fast path: what they read from a packet has the right dtypes and shapes by
    construction, so they skip :meth:`__post_init__` (which costs more than decoding a section).
    """
    setters = tuple(getattr(cls, name).__set__ for name in cls.__slots__)  # type: ignore[attr-defined]
    new = object.__new__

    def construct(*values: object) -> _T:
        instance = new(cls)
        for setter, value in zip(setters, values, strict=True):
            setter(instance, value)
        return instance

    return construct


def _read_only(instance: _T) -> _T:
    for name in instance.__slots__:  # type: ignore[attr-defined]
        value = getattr(instance, name)
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return instance


#: Shared empty parts for the sections a frame leaves empty (read-only, so sharing is safe).
NO_RIGID_BODIES = _read_only(RigidBodyArrays())
NO_MARKERS = _read_only(MarkerArrays())
NO_POSITIONS = _empty(np.float32, 3)
NO_POSITIONS.setflags(write=False)


@dataclass(frozen=True, eq=False, slots=True)
class FrameOfData:
    """One frame of motion-capture data (``NAT_FRAMEOFDATA``).

    Attributes
    ----------
    frame_number : int
        Motive's frame number.
    marker_sets : tuple of MarkerSetData
        Marker positions per marker set (one per asset, plus ``"all"``).
    other_markers : ndarray of float32, shape (K, 3)
        The legacy list of unlabeled ("other") marker positions, metres.
    rigid_bodies : RigidBodyArrays
    skeletons : tuple of SkeletonData
    assets : tuple of AssetData
        NatNet 4.1+; always empty in older versions.
    labeled_markers : MarkerArrays
    force_plates, devices : tuple of AnalogData
    timecode, timecode_subframe : int
        SMPTE timecode (hours, minutes, seconds, frames in the bytes of ``timecode``) and subframe.
    timestamp_s : float
        Seconds since Motive started (float64).
    mid_exposure_ticks, data_received_ticks, transmit_ticks : int
        Host high-resolution clock ticks (uint64) at camera mid-exposure, when the camera data
        arrived and when the frame was sent; :attr:`ServerInfo.clock_frequency_hz` converts them.
    precision_timestamp_s, precision_timestamp_fraction : int
        NatNet 4.1+: external (e.g. PTP) timestamp, whole seconds and fraction (uint32 each); 0 when absent.
    params : int
        Frame flag bits (uint16): see :attr:`is_recording`, :attr:`tracked_models_changed`,
        :attr:`is_edit_mode`, :attr:`bitstream_version_changed`.

    A decoded frame owns fresh copies of its arrays, except that its empty sections share one
    read-only empty array each.
    """

    frame_number: int
    _: KW_ONLY
    marker_sets: tuple[MarkerSetData, ...] = ()
    other_markers: NDArray[np.float32] = field(default_factory=lambda: _empty(np.float32, 3))
    rigid_bodies: RigidBodyArrays = field(default_factory=_empty_rigid_bodies)
    skeletons: tuple[SkeletonData, ...] = ()
    assets: tuple[AssetData, ...] = ()
    labeled_markers: MarkerArrays = field(default_factory=_empty_markers)
    force_plates: tuple[AnalogData, ...] = ()
    devices: tuple[AnalogData, ...] = ()
    timecode: int = 0
    timecode_subframe: int = 0
    timestamp_s: float = 0.0
    mid_exposure_ticks: int = 0
    data_received_ticks: int = 0
    transmit_ticks: int = 0
    precision_timestamp_s: int = 0
    precision_timestamp_fraction: int = 0
    params: int = 0

    def __post_init__(self) -> None:
        other = as_array(self.other_markers, np.float32, (3,), "FrameOfData", "other_markers")
        object.__setattr__(self, "other_markers", other)
        for name in ("marker_sets", "skeletons", "assets", "force_plates", "devices"):
            value = getattr(self, name)
            if type(value) is not tuple:
                object.__setattr__(self, name, tuple(value))

    __eq__ = dataclass_equal

    @property
    def is_recording(self) -> bool:
        """Params bit 0: Motive is recording."""
        return bool(self.params & 0x01)

    @property
    def tracked_models_changed(self) -> bool:
        """Params bit 1: the list of tracked models changed; fetch the model definitions again."""
        return bool(self.params & 0x02)

    @property
    def is_edit_mode(self) -> bool:
        """Params bit 2: Motive is in Edit (playback) mode rather than Live."""
        return bool(self.params & 0x04)

    @property
    def bitstream_version_changed(self) -> bool:
        """Params bit 3: the stream switched to the bitstream version a client asked for."""
        return bool(self.params & 0x08)

    @property
    def timecode_parts(self) -> tuple[int, int, int, int, int]:
        """``(hours, minutes, seconds, frames, subframe)`` of the SMPTE timecode."""
        tc = self.timecode
        return (tc >> 24) & 255, (tc >> 16) & 255, (tc >> 8) & 255, tc & 255, self.timecode_subframe
