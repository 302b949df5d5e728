"""Reading and writing the payload of ``NAT_FRAMEOFDATA`` for NatNet 3.0 to 4.x.

Layout (little-endian, packed), in order; ``[n]`` is a uint32 count and ``{size}`` the uint32 byte
count of the rest of the section, present from NatNet 4.1 on:

    int32 frame number
    marker sets      [n] {size} n x (name NUL, [m], m x 3 float32)
    other markers    [n] {size} n x 3 float32                          (legacy unlabeled list)
    rigid bodies     [n] {size} n x 38-byte record                     (id, xyz, qxyzw, error, params)
    skeletons        [n] {size} n x (int32 id, [b], b x 38-byte record)
    assets (4.1+)    [n] {size} n x (int32 id, [r], r x 38 bytes, [m], m x 26-byte marker record)
    labeled markers  [n] {size} n x 26-byte record                     (id, xyz, size, params, residual)
    force plates     [n] {size} n x (int32 id, [c], c x ([f], f x float32))
    devices          [n] {size} same as force plates
    suffix           uint32 timecode, uint32 subframe, float64 timestamp, 3 x uint64 ticks
                     (mid-exposure, data received, transmit), 4.1+: uint32 precision seconds and
                     fraction; uint16 params; int32 end-of-data tag (0)

Fixed-size records are read with one ``np.frombuffer`` per section (per skeleton or asset), never a
Python loop over bodies or markers.
"""

from __future__ import annotations

import struct

import numpy as np
from numpy.typing import NDArray

from hara.capture.natnet._wire import (
    F32_RECORD,
    I32,
    MARKER_RECORD,
    RIGID_BODY_RECORD,
    U32,
    VEC3_RECORD,
    Reader,
    cstring,
    pack,
)
from hara.capture.natnet.frames import (
    NO_MARKERS,
    NO_POSITIONS,
    NO_RIGID_BODIES,
    AnalogData,
    AssetData,
    FrameOfData,
    MarkerArrays,
    MarkerSetData,
    RigidBodyArrays,
    SkeletonData,
    trusted_constructor,
)
from hara.capture.natnet.version import NatNetVersion

_SUFFIX = struct.Struct("<IIdQQQ")
_SUFFIX_PRECISION = struct.Struct("<IIdQQQII")
_PARAMS = struct.Struct("<H")
_RB_SIZE = RIGID_BODY_RECORD.itemsize
_MARKER_SIZE = MARKER_RECORD.itemsize


# -- decoding --------------------------------------------------------------------------------------

# The 38-byte rigid-body record with the low byte of its params apart: bit 0 of it is "tracking valid".
_RB_FIELDS = np.dtype(
    {
        "names": ["id", "position", "orientation", "mean_error", "flags"],
        "formats": ["<i4", ("<f4", (3,)), ("<f4", (4,)), "<f4", "u1"],
        "offsets": [0, 4, 16, 32, 36],
        "itemsize": _RB_SIZE,
    }
)


_new_rigid_bodies = trusted_constructor(RigidBodyArrays)
_new_markers = trusted_constructor(MarkerArrays)
_new_marker_set = trusted_constructor(MarkerSetData)
_new_skeleton = trusted_constructor(SkeletonData)
_new_asset = trusted_constructor(AssetData)
_new_analog = trusted_constructor(AnalogData)
_new_frame = trusted_constructor(FrameOfData)


def _rigid_bodies(r: Reader, n: int, what: str) -> RigidBodyArrays:
    if n == 0:
        return NO_RIGID_BODIES
    records = r.records(_RB_FIELDS, n, what)
    return _new_rigid_bodies(
        records["id"].astype(np.int32),
        records["position"].astype(np.float32),
        records["orientation"].astype(np.float32),
        records["mean_error"].astype(np.float32),
        (records["flags"] & 1).view(np.bool_),
    )


def _markers(r: Reader, n: int, what: str) -> MarkerArrays:
    if n == 0:
        return NO_MARKERS
    records = r.records(MARKER_RECORD, n, what)
    return _new_markers(
        records["id"].astype(np.int32),
        records["position"].astype(np.float32),
        records["size"].astype(np.float32),
        records["params"].astype(np.uint16),
        records["residual"].astype(np.float32),
    )


def _positions(r: Reader, n: int, what: str) -> NDArray[np.float32]:
    return r.records(VEC3_RECORD, n, what).astype(np.float32) if n else NO_POSITIONS


def _marker_sets(r: Reader, n: int) -> tuple[MarkerSetData, ...]:
    """``n`` marker sets; their positions are copied out in one go and each set gets its rows of that array."""
    names, spans = [], []
    for _ in range(n):
        names.append(r.cstring("a marker-set name"))
        m = r.count("marker-set markers", 12)
        spans.append((r.take(12 * m, "marker positions"), m))
    joined = b"".join([r.buf[start : start + 12 * m] for start, m in spans])
    positions = np.frombuffer(joined, dtype="<f4").reshape(-1, 3).astype(np.float32)
    sets, first = [], 0
    for name, (_, m) in zip(names, spans, strict=True):
        sets.append(_new_marker_set(name, positions[first : first + m]))
        first += m
    return tuple(sets)


def _analog(r: Reader, kind: str) -> AnalogData:
    device_id = r.i32(f"a {kind} id")
    channels = []
    for _ in range(r.count(f"{kind} channels", 4)):
        n_values = r.count(f"{kind} channel values", 4)
        channels.append(r.records(F32_RECORD, n_values, f"{kind} channel values").astype(np.float32))
    return _new_analog(device_id, tuple(channels))


_LAYOUTS: dict[NatNetVersion, tuple[bool, bool, bool]] = {}


def _layout(version: NatNetVersion) -> tuple[bool, bool, bool]:
    """(section byte counts, asset section, precision timestamp) of ``version``, looked up once."""
    layout = _LAYOUTS.get(version)
    if layout is None:
        layout = _LAYOUTS[version] = (
            version.has_section_byte_counts,
            version.has_assets,
            version.has_precision_timestamp,
        )
    return layout


def decode_frame(r: Reader, version: NatNetVersion) -> FrameOfData:
    """The :class:`FrameOfData` in ``r``, the payload of a ``NAT_FRAMEOFDATA`` packet."""
    sized, has_assets, has_precision_timestamp = _layout(version)
    frame_number = r.i32("the frame number")

    n, section = r.section_head(sized, "marker sets", 5)
    marker_sets = _marker_sets(r, n) if n else ()
    r.check_section_end(section, "marker sets")

    n, section = r.section_head(sized, "other markers", 12)
    other_markers = _positions(r, n, "other markers")
    r.check_section_end(section, "other markers")

    n, section = r.section_head(sized, "rigid bodies", _RB_SIZE)
    rigid_bodies = _rigid_bodies(r, n, "rigid bodies")
    r.check_section_end(section, "rigid bodies")

    n, section = r.section_head(sized, "skeletons", 8)
    skeletons = []
    for _ in range(n):
        skeleton_id = r.i32("a skeleton id")
        bones = _rigid_bodies(r, r.count("skeleton bones", _RB_SIZE), "skeleton bones")
        skeletons.append(_new_skeleton(skeleton_id, bones))
    r.check_section_end(section, "skeletons")

    assets = []
    if has_assets:
        n, section = r.section_head(sized, "assets", 12)
        for _ in range(n):
            asset_id = r.i32("an asset id")
            bodies = _rigid_bodies(r, r.count("asset rigid bodies", _RB_SIZE), "asset rigid bodies")
            markers = _markers(r, r.count("asset markers", _MARKER_SIZE), "asset markers")
            assets.append(_new_asset(asset_id, bodies, markers))
        r.check_section_end(section, "assets")

    n, section = r.section_head(sized, "labeled markers", _MARKER_SIZE)
    labeled_markers = _markers(r, n, "labeled markers")
    r.check_section_end(section, "labeled markers")

    n, section = r.section_head(sized, "force plates", 8)
    force_plates = tuple([_analog(r, "force plate") for _ in range(n)]) if n else ()
    r.check_section_end(section, "force plates")

    n, section = r.section_head(sized, "devices", 8)
    devices = tuple([_analog(r, "device") for _ in range(n)]) if n else ()
    r.check_section_end(section, "devices")

    if has_precision_timestamp:
        suffix = r.unpack(_SUFFIX_PRECISION, "the frame suffix")
    else:
        suffix = (*r.unpack(_SUFFIX, "the frame suffix"), 0, 0)
    params = r.unpack(_PARAMS, "the frame params")[0]
    # The suffix ends with an int32 end-of-data tag (0); accept a sender that leaves it out.
    if r.end - r.pos == 4:
        tag = r.u32("the end-of-data tag")
        if tag != 0:
            raise r.fail(f"ends with the end-of-data tag {tag:#x}, not 0")
    elif r.end != r.pos:
        raise r.fail(f"has {r.end - r.pos} unexpected bytes after the frame params at offset {r.pos}")

    return _new_frame(
        frame_number,
        marker_sets,
        other_markers,
        rigid_bodies,
        tuple(skeletons),
        tuple(assets),
        labeled_markers,
        force_plates,
        devices,
        *suffix,
        params,
    )


# -- encoding --------------------------------------------------------------------------------------


def _section(parts: list[bytes], count: int, body: bytes, sized: bool) -> None:
    parts.append(U32.pack(count))
    if sized:
        parts.append(U32.pack(len(body)))
    parts.append(body)


def _rigid_body_bytes(bodies: RigidBodyArrays) -> bytes:
    records = np.empty(len(bodies.ids), dtype=RIGID_BODY_RECORD)
    records["id"] = bodies.ids
    records["position"] = bodies.positions
    records["orientation"] = bodies.orientations
    records["mean_error"] = bodies.mean_errors
    records["params"] = bodies.tracking_valid
    return records.tobytes()


def _marker_bytes(markers: MarkerArrays) -> bytes:
    records = np.empty(len(markers.ids), dtype=MARKER_RECORD)
    records["id"] = markers.ids
    records["position"] = markers.positions
    records["size"] = markers.sizes
    records["params"] = markers.params
    records["residual"] = markers.residuals
    return records.tobytes()


def _vec3_bytes(positions: NDArray[np.float32]) -> bytes:
    return np.ascontiguousarray(positions, dtype="<f4").tobytes()


def _analog_bytes(item: AnalogData) -> bytes:
    parts = [pack(I32, (item.id,), "force plate or device id"), U32.pack(len(item.channels))]
    for channel in item.channels:
        parts.append(U32.pack(len(channel)))
        parts.append(np.ascontiguousarray(channel, dtype="<f4").tobytes())
    return b"".join(parts)


def encode_frame(frame: FrameOfData, version: NatNetVersion) -> bytes:
    """The payload of a ``NAT_FRAMEOFDATA`` packet; parts the version cannot carry are left out."""
    sized = version.has_section_byte_counts
    parts = [pack(I32, (frame.frame_number,), "frame number")]
    body = b"".join(
        cstring(s.name, "marker-set name") + U32.pack(len(s.positions)) + _vec3_bytes(s.positions)
        for s in frame.marker_sets
    )
    _section(parts, len(frame.marker_sets), body, sized)
    _section(parts, len(frame.other_markers), _vec3_bytes(frame.other_markers), sized)
    _section(parts, len(frame.rigid_bodies), _rigid_body_bytes(frame.rigid_bodies), sized)
    body = b"".join(
        pack(I32, (s.id,), "skeleton id") + U32.pack(len(s.bones)) + _rigid_body_bytes(s.bones) for s in frame.skeletons
    )
    _section(parts, len(frame.skeletons), body, sized)
    if version.has_assets:
        body = b"".join(
            pack(I32, (a.id,), "asset id")
            + U32.pack(len(a.rigid_bodies))
            + _rigid_body_bytes(a.rigid_bodies)
            + U32.pack(len(a.markers))
            + _marker_bytes(a.markers)
            for a in frame.assets
        )
        _section(parts, len(frame.assets), body, sized)
    _section(parts, len(frame.labeled_markers), _marker_bytes(frame.labeled_markers), sized)
    for items in (frame.force_plates, frame.devices):
        _section(parts, len(items), b"".join(_analog_bytes(item) for item in items), sized)
    suffix = [
        frame.timecode,
        frame.timecode_subframe,
        frame.timestamp_s,
        frame.mid_exposure_ticks,
        frame.data_received_ticks,
        frame.transmit_ticks,
    ]
    if version.has_precision_timestamp:
        parts.append(
            pack(
                _SUFFIX_PRECISION,
                [*suffix, frame.precision_timestamp_s, frame.precision_timestamp_fraction],
                "frame suffix",
            )
        )
    else:
        parts.append(pack(_SUFFIX, suffix, "frame suffix"))
    parts.append(pack(_PARAMS, (frame.params,), "frame params"))
    parts.append(b"\0\0\0\0")
    return b"".join(parts)
