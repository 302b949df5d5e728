"""NatNet model definitions (``NAT_MODELDEF``): what the server tracks, in the order it lists them."""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field

import numpy as np
from numpy.typing import NDArray

from hara.capture.natnet._arrays import as_array, as_vector, dataclass_equal
from hara.errors import HaraInputError


def _zeros3() -> NDArray[np.float32]:
    return np.zeros(3, dtype=np.float32)


def _identity() -> NDArray[np.float32]:
    return np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32)


@dataclass(frozen=True, eq=False, slots=True)
class MarkerSetDescription:
    """A marker set: its name and the names of its markers (the order of the frame's marker positions)."""

    name: str
    marker_names: tuple[str, ...] = ()

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class RigidBodyDescription:
    """A rigid body, or a skeleton's bone, or an asset's rigid body.

    Attributes
    ----------
    name : str
    id : int
        Streaming id (the bone index for a skeleton's bones).
    parent_id : int
        Id of the parent body, -1 when there is none.
    offset : ndarray of float32, shape (3,)
        Position relative to the parent, metres.
    orientation_offset : ndarray of float32, shape (4,)
        NatNet 4.2+: orientation relative to the parent, quaternion ``(x, y, z, w)``; identity before.
    marker_positions : ndarray of float32, shape (M, 3)
        The body's markers in its own frame, metres.
    marker_active_labels : ndarray of int32, shape (M,)
        Required active-marker labels, 0 when not set.
    marker_names : tuple of str, length M
        NatNet 4.0+; empty names before.
    """

    name: str
    id: int
    _: KW_ONLY
    parent_id: int = -1
    offset: NDArray[np.float32] = field(default_factory=_zeros3)
    orientation_offset: NDArray[np.float32] = field(default_factory=_identity)
    marker_positions: NDArray[np.float32] = field(default_factory=lambda: np.empty((0, 3), dtype=np.float32))
    marker_active_labels: NDArray[np.int32] = field(default_factory=lambda: np.empty(0, dtype=np.int32))
    marker_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        owner = "RigidBodyDescription"
        object.__setattr__(self, "offset", as_vector(self.offset, 3, owner, "offset"))
        object.__setattr__(
            self, "orientation_offset", as_vector(self.orientation_offset, 4, owner, "orientation_offset")
        )
        positions = as_array(self.marker_positions, np.float32, (3,), owner, "marker_positions")
        labels = as_array(self.marker_active_labels, np.int32, (), owner, "marker_active_labels")
        object.__setattr__(self, "marker_positions", positions)
        object.__setattr__(self, "marker_active_labels", labels)
        # No names means unnamed markers (NatNet before 4.0 sends none).
        names = tuple(self.marker_names) if len(self.marker_names) else ("",) * len(positions)
        object.__setattr__(self, "marker_names", names)
        if not len(names) == len(labels) == len(positions):
            raise HaraInputError(
                f"The markers of a {owner} need one position, active label and name each. Got {len(positions)} "
                f"positions, {len(labels)} labels and {len(names)} names instead."
            )

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class SkeletonDescription:
    """A skeleton: its name, id and bones (rigid-body descriptions whose ids are bone indices)."""

    name: str
    id: int
    bones: tuple[RigidBodyDescription, ...] = ()

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class ForcePlateDescription:
    """A force plate (NatNet 3.0+). Lengths in the units Motive reports; corners in world coordinates.

    ``calibration_matrix`` is float32 (12, 12), ``corners`` float32 (4, 3) clockwise from +x,+y.
    """

    id: int
    serial_number: str
    _: KW_ONLY
    width: float = 0.0
    length: float = 0.0
    origin: NDArray[np.float32] = field(default_factory=_zeros3)
    calibration_matrix: NDArray[np.float32] = field(default_factory=lambda: np.zeros((12, 12), dtype=np.float32))
    corners: NDArray[np.float32] = field(default_factory=lambda: np.zeros((4, 3), dtype=np.float32))
    plate_type: int = 0
    channel_data_type: int = 0
    channel_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        owner = "ForcePlateDescription"
        object.__setattr__(self, "origin", as_vector(self.origin, 3, owner, "origin"))
        for name, shape in (("calibration_matrix", (12, 12)), ("corners", (4, 3))):
            value = as_array(getattr(self, name), np.float32, shape[1:], owner, name)
            if value.shape != shape:
                raise HaraInputError(f"The '{name}' of a {owner} must have shape {shape}. Got {value.shape} instead.")
            object.__setattr__(self, name, value)

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class DeviceDescription:
    """A peripheral device such as an NI-DAQ (NatNet 3.0+)."""

    id: int
    name: str
    _: KW_ONLY
    serial_number: str = ""
    device_type: int = 0
    channel_data_type: int = 0
    channel_names: tuple[str, ...] = ()

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class CameraDescription:
    """A camera: its name, position (float32 (3,), metres) and orientation (float32 (4,), ``(x, y, z, w)``)."""

    name: str
    position: NDArray[np.float32] = field(default_factory=_zeros3)
    orientation: NDArray[np.float32] = field(default_factory=_identity)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", as_vector(self.position, 3, "CameraDescription", "position"))
        object.__setattr__(self, "orientation", as_vector(self.orientation, 4, "CameraDescription", "orientation"))

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class MarkerDescription:
    """A marker of an asset: name, id, initial position (float32 (3,), metres), size (metres), params (bit 0: active)."""

    name: str
    id: int
    _: KW_ONLY
    position: NDArray[np.float32] = field(default_factory=_zeros3)
    size: float = 0.0
    params: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", as_vector(self.position, 3, "MarkerDescription", "position"))

    __eq__ = dataclass_equal


@dataclass(frozen=True, eq=False, slots=True)
class AssetDescription:
    """An asset (trained markerset, ``asset_type`` 1), NatNet 4.1+: its rigid bodies and markers."""

    name: str
    id: int
    _: KW_ONLY
    asset_type: int = 1
    rigid_bodies: tuple[RigidBodyDescription, ...] = ()
    markers: tuple[MarkerDescription, ...] = ()

    __eq__ = dataclass_equal


Description = (
    MarkerSetDescription
    | RigidBodyDescription
    | SkeletonDescription
    | ForcePlateDescription
    | DeviceDescription
    | CameraDescription
    | AssetDescription
)

#: The data-description type code of each description (``Descriptor_*`` in NatNetTypes.h).
DESCRIPTION_TYPES: dict[type, int] = {
    MarkerSetDescription: 0,
    RigidBodyDescription: 1,
    SkeletonDescription: 2,
    ForcePlateDescription: 3,
    DeviceDescription: 4,
    CameraDescription: 5,
    AssetDescription: 6,
}


@dataclass(frozen=True, eq=False, slots=True)
class ModelDefinitions:
    """The server's data descriptions, in the order it sent them; the properties pick one kind."""

    descriptions: tuple[Description, ...] = ()

    def __post_init__(self) -> None:
        descriptions = tuple(self.descriptions)
        for item in descriptions:
            if type(item) not in DESCRIPTION_TYPES:
                raise HaraInputError(f"ModelDefinitions holds descriptions only. Got a {type(item).__name__} instead.")
        object.__setattr__(self, "descriptions", descriptions)

    __eq__ = dataclass_equal

    @property
    def marker_sets(self) -> tuple[MarkerSetDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, MarkerSetDescription))

    @property
    def rigid_bodies(self) -> tuple[RigidBodyDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, RigidBodyDescription))

    @property
    def skeletons(self) -> tuple[SkeletonDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, SkeletonDescription))

    @property
    def force_plates(self) -> tuple[ForcePlateDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, ForcePlateDescription))

    @property
    def devices(self) -> tuple[DeviceDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, DeviceDescription))

    @property
    def cameras(self) -> tuple[CameraDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, CameraDescription))

    @property
    def assets(self) -> tuple[AssetDescription, ...]:
        return tuple(d for d in self.descriptions if isinstance(d, AssetDescription))
