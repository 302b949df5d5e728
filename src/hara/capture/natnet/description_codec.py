"""Reading and writing the payload of ``NAT_MODELDEF`` for NatNet 3.0 to 4.x.

Layout: uint32 count, then per description an int32 type code, from 4.1 on the uint32 byte count
of the description, and the description:

    0 marker set     name NUL, [n], n x name NUL
    1 rigid body     name NUL, int32 id, int32 parent id, 3 float32 offset, 4.2+: 4 float32 orientation
                     offset, [m], m x 3 float32 marker positions, m x int32 active labels,
                     4.0+: m x marker name NUL
    2 skeleton       name NUL, int32 id, [b], b x rigid-body description
    3 force plate    int32 id, serial NUL, float32 width, length, 3 float32 origin, 12 x 12 float32
                     calibration, 4 x 3 float32 corners, int32 plate type, int32 channel data type,
                     [c], c x channel name NUL
    4 device         int32 id, name NUL, serial NUL, int32 device type, int32 channel data type,
                     [c], c x channel name NUL
    5 camera         name NUL, 3 float32 position, 4 float32 orientation
    6 asset          name NUL, int32 asset type, int32 id, [r], r x rigid-body description,
                     [m], m x (name NUL, int32 id, 3 float32 position, float32 size, int16 params)

From 4.1 on an unknown type code is skipped by its byte count; before, it is an error.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from hara.capture.natnet._wire import (
    F32_RECORD,
    I32,
    I32_RECORD,
    U32,
    VEC3,
    VEC3_RECORD,
    VEC4,
    NatNetEncodeError,
    Reader,
    cstring,
    pack,
)
from hara.capture.natnet.descriptions import (
    DESCRIPTION_TYPES,
    AssetDescription,
    CameraDescription,
    Description,
    DeviceDescription,
    ForcePlateDescription,
    MarkerDescription,
    MarkerSetDescription,
    ModelDefinitions,
    RigidBodyDescription,
    SkeletonDescription,
)
from hara.capture.natnet.version import NatNetVersion

_BODY_HEAD = struct.Struct("<ii3f")
_PLATE_HEAD = struct.Struct("<ff3f")
_TWO_I32 = struct.Struct("<ii")
_MARKER_TAIL = struct.Struct("<i3ffh")
_CAMERA = struct.Struct("<3f4f")


# -- decoding --------------------------------------------------------------------------------------


def _f32(values: Sequence[float]) -> NDArray[np.float32]:
    return np.array(values, dtype=np.float32)


def _names(r: Reader, what: str) -> tuple[str, ...]:
    return tuple(r.cstring(what) for _ in range(r.count(what + "s", 1)))


def _marker_set(r: Reader, version: NatNetVersion) -> MarkerSetDescription:
    return MarkerSetDescription(r.cstring("a marker-set name"), _names(r, "marker name"))


def _rigid_body(r: Reader, version: NatNetVersion) -> RigidBodyDescription:
    name = r.cstring("a rigid-body name")
    body_id, parent_id, *offset = r.unpack(_BODY_HEAD, "a rigid-body description")
    orientation = (0.0, 0.0, 0.0, 1.0)
    if version.has_rigid_body_orientation_offset:
        orientation = r.unpack(VEC4, "a rigid-body orientation offset")
    n = r.count("rigid-body markers", 16)
    positions = r.records(VEC3_RECORD, n, "rigid-body marker positions").astype(np.float32)
    labels = r.records(I32_RECORD, n, "rigid-body marker labels").astype(np.int32)
    names = (
        tuple(r.cstring("a rigid-body marker name") for _ in range(n)) if version.has_rigid_body_marker_names else ()
    )
    return RigidBodyDescription(
        name,
        body_id,
        parent_id=parent_id,
        offset=_f32(offset),
        orientation_offset=_f32(orientation),
        marker_positions=positions,
        marker_active_labels=labels,
        marker_names=names,
    )


def _skeleton(r: Reader, version: NatNetVersion) -> SkeletonDescription:
    name = r.cstring("a skeleton name")
    skeleton_id = r.i32("a skeleton id")
    bones = tuple(_rigid_body(r, version) for _ in range(r.count("skeleton bones", 21)))
    return SkeletonDescription(name, skeleton_id, bones)


def _force_plate(r: Reader, version: NatNetVersion) -> ForcePlateDescription:
    plate_id = r.i32("a force-plate id")
    serial = r.cstring("a force-plate serial number")
    width, length, *origin = r.unpack(_PLATE_HEAD, "a force-plate description")
    calibration = r.records(F32_RECORD, 144, "a force-plate calibration matrix").astype(np.float32).reshape(12, 12)
    corners = r.records(F32_RECORD, 12, "force-plate corners").astype(np.float32).reshape(4, 3)
    plate_type, channel_data_type = r.unpack(_TWO_I32, "a force-plate description")
    names = _names(r, "force-plate channel name")
    return ForcePlateDescription(
        plate_id,
        serial,
        width=width,
        length=length,
        origin=_f32(origin),
        calibration_matrix=calibration,
        corners=corners,
        plate_type=plate_type,
        channel_data_type=channel_data_type,
        channel_names=names,
    )


def _device(r: Reader, version: NatNetVersion) -> DeviceDescription:
    device_id = r.i32("a device id")
    name = r.cstring("a device name")
    serial = r.cstring("a device serial number")
    device_type, channel_data_type = r.unpack(_TWO_I32, "a device description")
    names = _names(r, "device channel name")
    return DeviceDescription(
        device_id,
        name,
        serial_number=serial,
        device_type=device_type,
        channel_data_type=channel_data_type,
        channel_names=names,
    )


def _camera(r: Reader, version: NatNetVersion) -> CameraDescription:
    name = r.cstring("a camera name")
    values = r.unpack(_CAMERA, "a camera description")
    return CameraDescription(name, _f32(values[:3]), _f32(values[3:]))


def _asset(r: Reader, version: NatNetVersion) -> AssetDescription:
    name = r.cstring("an asset name")
    asset_type, asset_id = r.unpack(_TWO_I32, "an asset description")
    bodies = tuple(_rigid_body(r, version) for _ in range(r.count("asset rigid bodies", 21)))
    markers = []
    for _ in range(r.count("asset markers", 23)):
        marker_name = r.cstring("an asset marker name")
        marker_id, x, y, z, size, params = r.unpack(_MARKER_TAIL, "an asset marker description")
        markers.append(MarkerDescription(marker_name, marker_id, position=_f32((x, y, z)), size=size, params=params))
    return AssetDescription(name, asset_id, asset_type=asset_type, rigid_bodies=bodies, markers=tuple(markers))


_DECODERS: dict[int, Callable[[Reader, NatNetVersion], Description]] = {
    0: _marker_set,
    1: _rigid_body,
    2: _skeleton,
    3: _force_plate,
    4: _device,
    5: _camera,
    6: _asset,
}


def decode_model_definitions(r: Reader, version: NatNetVersion) -> ModelDefinitions:
    """The :class:`ModelDefinitions` in ``r``, the payload of a ``NAT_MODELDEF`` packet."""
    sized = version.has_section_byte_counts
    descriptions = []
    for _ in range(r.count("descriptions", 8 if sized else 4)):
        type_code = r.i32("a description type")
        description_end = r.section_end(sized, "description")
        decoder = _DECODERS.get(type_code)
        if decoder is None:
            if not sized:
                raise r.fail(f"has a description of unknown type {type_code} at offset {r.pos - 4}")
            r.pos = description_end  # a newer kind of description: its byte count lets us step over it
            continue
        descriptions.append(decoder(r, version))
        r.check_section_end(description_end, f"type-{type_code} description")
    if r.pos != r.end:
        raise r.fail(f"has {r.end - r.pos} unexpected bytes after its last description at offset {r.pos}")
    return ModelDefinitions(tuple(descriptions))


# -- encoding --------------------------------------------------------------------------------------


def _names_bytes(names: tuple[str, ...], what: str) -> bytes:
    return U32.pack(len(names)) + b"".join(cstring(name, what) for name in names)


def _rigid_body_bytes(d: RigidBodyDescription, version: NatNetVersion) -> bytes:
    parts = [
        cstring(d.name, "rigid-body name"),
        pack(_BODY_HEAD, (d.id, d.parent_id, *d.offset.tolist()), "rigid body"),
    ]
    if version.has_rigid_body_orientation_offset:
        parts.append(VEC4.pack(*d.orientation_offset.tolist()))
    parts.append(U32.pack(len(d.marker_positions)))
    parts.append(np.ascontiguousarray(d.marker_positions, dtype="<f4").tobytes())
    parts.append(np.ascontiguousarray(d.marker_active_labels, dtype="<i4").tobytes())
    if version.has_rigid_body_marker_names:
        parts.extend(cstring(name, "rigid-body marker name") for name in d.marker_names)
    return b"".join(parts)


def _description_bytes(d: Description, version: NatNetVersion) -> bytes:
    if isinstance(d, MarkerSetDescription):
        return cstring(d.name, "marker-set name") + _names_bytes(d.marker_names, "marker name")
    if isinstance(d, RigidBodyDescription):
        return _rigid_body_bytes(d, version)
    if isinstance(d, SkeletonDescription):
        head = cstring(d.name, "skeleton name") + pack(I32, (d.id,), "skeleton id") + U32.pack(len(d.bones))
        return head + b"".join(_rigid_body_bytes(bone, version) for bone in d.bones)
    if isinstance(d, ForcePlateDescription):
        return b"".join(
            [
                pack(I32, (d.id,), "force-plate id"),
                cstring(d.serial_number, "force-plate serial number"),
                pack(_PLATE_HEAD, (d.width, d.length, *d.origin.tolist()), "force plate"),
                np.ascontiguousarray(d.calibration_matrix, dtype="<f4").tobytes(),
                np.ascontiguousarray(d.corners, dtype="<f4").tobytes(),
                pack(_TWO_I32, (d.plate_type, d.channel_data_type), "force plate"),
                _names_bytes(d.channel_names, "force-plate channel name"),
            ]
        )
    if isinstance(d, DeviceDescription):
        return b"".join(
            [
                pack(I32, (d.id,), "device id"),
                cstring(d.name, "device name"),
                cstring(d.serial_number, "device serial number"),
                pack(_TWO_I32, (d.device_type, d.channel_data_type), "device"),
                _names_bytes(d.channel_names, "device channel name"),
            ]
        )
    if isinstance(d, CameraDescription):
        return cstring(d.name, "camera name") + VEC3.pack(*d.position.tolist()) + VEC4.pack(*d.orientation.tolist())
    if isinstance(d, AssetDescription):
        parts = [
            cstring(d.name, "asset name"),
            pack(_TWO_I32, (d.asset_type, d.id), "asset"),
            U32.pack(len(d.rigid_bodies)),
        ]
        parts.extend(_rigid_body_bytes(body, version) for body in d.rigid_bodies)
        parts.append(U32.pack(len(d.markers)))
        for m in d.markers:
            parts.append(cstring(m.name, "asset marker name"))
            parts.append(pack(_MARKER_TAIL, (m.id, *m.position.tolist(), m.size, m.params), "asset marker"))
        return b"".join(parts)
    raise NatNetEncodeError(f"ModelDefinitions holds descriptions only. Got a {type(d).__name__} instead.")


def encode_model_definitions(definitions: ModelDefinitions, version: NatNetVersion) -> bytes:
    """The payload of a ``NAT_MODELDEF`` packet; parts the version cannot carry are left out."""
    parts = [U32.pack(len(definitions.descriptions))]
    for description in definitions.descriptions:
        body = _description_bytes(description, version)
        parts.append(I32.pack(DESCRIPTION_TYPES[type(description)]))
        if version.has_section_byte_counts:
            parts.append(U32.pack(len(body)))
        parts.append(body)
    return b"".join(parts)
