"""The NatNet protocol: real Motive packets against the official SampleClient's output, round trips
for every version and message, fuzzing, every refusal, and a cross-check against the ``natnet`` package."""

from __future__ import annotations

import dataclasses
import re
import struct
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hara.capture import natnet as nn
from hara.capture.natnet import NatNetDecodeError, NatNetEncodeError, NatNetVersion, decode, encode
from hara.errors import HaraInputError

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT / "../shared/data/real/natnet_packets_python_natnet"
VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)]
V30 = (3, 0)


def real(name: str) -> Path:
    path = REAL / name
    if not path.exists():
        pytest.skip(f"{path} is not there (../shared/data/real is absent or incomplete)")
    return path


# --------------------------------------------------------------------------------------
# Readers for the capture and the SampleClient text (slow, obvious, test-only)


def pcap_udp_payloads(path: Path) -> list[tuple[int, int, bytes]]:
    """(source port, destination port, UDP payload) of every IPv4/UDP packet of a pcapng file."""
    data = path.read_bytes()
    out, pos = [], 0
    while pos < len(data):
        block_type, block_length = struct.unpack_from("<II", data, pos)
        if block_type == 6:  # enhanced packet block
            captured = struct.unpack_from("<I", data, pos + 20)[0]
            frame = data[pos + 28 : pos + 28 + captured]
            assert frame[12:14] == b"\x08\x00" and frame[23] == 17  # Ethernet, IPv4, UDP
            assert struct.unpack(">H", frame[20:22])[0] & 0x3FFF == 0  # no fragments
            udp = 14 + (frame[14] & 15) * 4
            source, destination, length = struct.unpack(">HHH", frame[udp : udp + 6])
            out.append((source, destination, frame[udp + 8 : udp + length]))  # the UDP length drops Ethernet padding
        pos += block_length
    return out


_FLOAT = r"(-?\d+\.\d+)"


def sample_client_frames(path: Path) -> dict[int, dict]:
    """What SampleClient printed per frame, keyed by FrameID (values rounded to 2 decimals by its %.2f)."""
    frames: dict[int, dict] = {}
    current: dict = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if m := re.match(r"FrameID : (\d+)$", line):
            current = {"other": [], "bodies": [], "labeled": [], "counts": {}}
            frames[int(m[1])] = current
        elif not current:
            continue
        elif m := re.match(rf"(Timestamp|Software latency|System latency) : {_FLOAT}", line):
            current[m[1]] = float(m[2])
        elif m := re.match(r"Timecode : (\d+):(\d+):(\d+):(\d+)\.(\d+)$", line):
            current["timecode"] = tuple(int(v) for v in m.groups())
        elif m := re.match(rf"Other Marker \d+ : {_FLOAT}\t{_FLOAT}\t{_FLOAT}$", line):
            current["other"].append([float(v) for v in m.groups()])
        elif m := re.match(rf"Rigid Body \[ID=(\d+)  Error={_FLOAT}  Valid=(\d)\]$", line):
            current["bodies"].append({"id": int(m[1]), "error": float(m[2]), "valid": m[3] == "1"})
        elif m := re.match(r"\t" + r"\t".join([_FLOAT] * 7) + "$", line):
            current["bodies"][-1]["pose"] = [float(v) for v in m.groups()]
        elif m := re.match(
            r"Labeled Marker \[ModelID=(\d+), MarkerID=(\d+), Occluded=(\d), PCSolved=(\d), ModelSolved=(\d)\] "
            rf"\[size={_FLOAT}\] \[pos={_FLOAT},{_FLOAT},{_FLOAT}\]$",
            line,
        ):
            current["labeled"].append([float(v) for v in m.groups()])
        elif m := re.match(
            r"(Other Markers|Rigid Bodies|Skeletons|Labeled Markers|Force Plate|Device) \[Count=(\d+)\]$", line
        ):
            current["counts"][m[1]] = int(m[2])
    return frames


def near(decoded, printed) -> None:
    """``printed`` is SampleClient's %.2f of ``decoded``."""
    np.testing.assert_allclose(np.asarray(decoded, dtype=np.float64), np.asarray(printed), rtol=0, atol=0.00501)


# --------------------------------------------------------------------------------------
# Every real packet


BINS = {
    "connect_packet_v3.bin": nn.Connect,
    "discovery_packet_v3.bin": nn.Discovery,
    "echorequest_packet_v3.bin": nn.EchoRequest,
    "echoresponse_packet_v3.bin": nn.EchoResponse,
    "mocapframe_packet_occluded_v3.bin": nn.FrameOfData,
    "mocapframe_packet_v3.bin": nn.FrameOfData,
    "modeldef_packet_v3.bin": nn.ModelDefinitions,
    "requestmodeldef_packet_v3.bin": nn.RequestModelDefinitions,
    "serverinfo_packet_v3.bin": nn.ServerInfo,
}


@pytest.mark.parametrize("name", sorted(BINS))
def test_every_real_packet_decodes_and_reencodes(name):
    packet = real(name).read_bytes()
    message = decode(packet, V30)
    assert type(message) is BINS[name]
    assert decode(encode(message, V30), V30) == message
    if name != "serverinfo_packet_v3.bin":  # Motive leaves scratch bytes after the NUL of its 256-byte name
        assert encode(message, V30) == packet


def test_real_command_packets_hold_what_the_sample_client_printed():
    info = decode(real("serverinfo_packet_v3.bin").read_bytes(), V30)
    # SampleClient_output.txt lines 19-20: "Application: Motive (ver. 2.1.0.0)", "NatNet Version: 3.0.0.0"
    assert info == nn.ServerInfo(
        "Motive",
        app_version=(2, 1, 0, 0),
        natnet_version=(3, 0, 0, 0),
        clock_frequency_hz=3312787,
        data_port=1511,
        is_multicast=True,
        multicast_group=(239, 255, 42, 99),
    )
    assert info.multicast_address == "239.255.42.99"
    connect = decode(real("connect_packet_v3.bin").read_bytes(), V30)
    # line 1: "NatNet Sample Client (NatNet ver. 3.0.0.0)"
    assert connect == nn.Connect("NatNetLib", app_version=(3, 0, 0, 0), natnet_version=(3, 0, 0, 0))
    echo = decode(real("echoresponse_packet_v3.bin").read_bytes(), V30)
    assert echo.request_ticks == decode(real("echorequest_packet_v3.bin").read_bytes(), V30).request_ticks == 278554190
    assert echo.server_received_ticks == 1416498545924


def test_real_model_definitions_match_the_sample_client():
    definitions = decode(real("modeldef_packet_v3.bin").read_bytes(), V30)
    text = real("raw/SampleClient_output.txt").read_text(encoding="utf-8")
    block = text[text.index("Received 3 Data Descriptions") :]
    assert len(definitions.descriptions) == 3
    (body,) = definitions.rigid_bodies
    assert (body.name, body.id, body.parent_id) == ("RaceQuad", 2, -1)  # lines 163-164
    near(body.offset, [0, 0, 0])
    printed = re.findall(rf"Position: {_FLOAT}, {_FLOAT}, {_FLOAT}", block)
    assert len(printed) == len(body.marker_positions) == 5
    near(body.marker_positions, [[float(v) for v in p] for p in printed])
    assert [(s.name, s.marker_names) for s in definitions.marker_sets] == [
        ("RaceQuad", ("Marker1", "Marker2", "Marker3", "Marker4", "Marker5")),
        ("all", tuple(f"RaceQuad_{i}" for i in range(1, 6))),
    ]
    for name in ("Marker1", "RaceQuad_5", "MarkerSet Name : all"):
        assert name in block


def test_real_occluded_frame():
    frame = decode(real("mocapframe_packet_occluded_v3.bin").read_bytes(), V30)
    assert frame.frame_number == 269007
    assert [(s.name, s.positions.shape) for s in frame.marker_sets] == [("FakeTree", (5, 3)), ("all", (5, 3))]
    np.testing.assert_array_equal(frame.marker_sets[0].positions, frame.marker_sets[1].positions)
    assert frame.rigid_bodies.ids.tolist() == [7] and frame.rigid_bodies.tracking_valid.tolist() == [True]
    assert frame.labeled_markers.occluded.tolist() == [True, False, False, False]
    assert frame.labeled_markers.model_ids.tolist() == [7, 7, 7, 7]
    np.testing.assert_allclose(np.linalg.norm(frame.rigid_bodies.orientations, axis=1), 1, atol=1e-6)


def test_the_capture_matches_the_sample_client_frame_by_frame():
    datagrams = pcap_udp_payloads(real("raw/traffic.pcapng"))
    printed = sample_client_frames(real("raw/SampleClient_output.txt"))
    messages = [decode(payload, V30) for _, _, payload in datagrams]  # every datagram decodes
    (info,) = {m for m in messages if isinstance(m, nn.ServerInfo)}  # two identical answers (discovery, connect)
    frames = {m.frame_number: m for m in messages if isinstance(m, nn.FrameOfData)}
    assert len(frames) == 518 and len(printed) == 251 and set(printed) <= set(frames)
    for frame_id, seen in printed.items():
        frame = frames[frame_id]
        near(frame.timestamp_s, seen["Timestamp"])
        assert frame.timecode_parts == seen["timecode"]
        near(info.ticks_to_s(frame.transmit_ticks - frame.data_received_ticks) * 1000, seen["Software latency"])
        near(info.ticks_to_s(frame.transmit_ticks - frame.mid_exposure_ticks) * 1000, seen["System latency"])
        assert seen["counts"] == {
            "Other Markers": len(frame.other_markers),
            "Rigid Bodies": len(frame.rigid_bodies),
            "Skeletons": len(frame.skeletons),
            "Labeled Markers": len(frame.labeled_markers),
            "Force Plate": len(frame.force_plates),
            "Device": len(frame.devices),
        }
        near(frame.other_markers, seen["other"])
        bodies = frame.rigid_bodies
        assert [b["id"] for b in seen["bodies"]] == bodies.ids.tolist()
        assert [b["valid"] for b in seen["bodies"]] == bodies.tracking_valid.tolist()
        near(bodies.mean_errors, [b["error"] for b in seen["bodies"]])
        near(np.hstack([bodies.positions, bodies.orientations]), [b["pose"] for b in seen["bodies"]])
        markers = frame.labeled_markers
        columns = np.column_stack(
            [markers.model_ids, markers.marker_ids, markers.occluded, markers.point_cloud_solved, markers.model_solved]
        )
        labeled = np.array(seen["labeled"]).reshape(-1, 9)
        np.testing.assert_array_equal(columns, labeled[:, :5])
        near(np.column_stack([markers.sizes, markers.positions]), labeled[:, 5:])


def test_the_capture_command_channel():
    messages = [decode(payload, V30) for _, _, payload in pcap_udp_payloads(real("raw/traffic.pcapng"))]
    requests = [m.command for m in messages if isinstance(m, nn.Request)]
    assert requests[1:] == ["FrameRate", "AnalogSamplesPerMocapFrame", "TestRequest"]
    assert requests[0].startswith("service20,-1,")  # NatNetLib's binary request survives as surrogate escapes
    responses = [m for m in messages if isinstance(m, nn.Response)]
    assert responses[1].as_float32() == 120.0  # line 24: "Mocap Framerate : 120.00"
    assert responses[2].as_int32() == 0  # line 99: "Analog Samples Per Mocap Frame : 0"
    assert sum(isinstance(m, nn.UnrecognizedRequest) for m in messages) == 1  # the answer to "TestRequest"
    requests_ticks = [m.request_ticks for m in messages if isinstance(m, nn.EchoRequest)]
    echoes = [m.request_ticks for m in messages if isinstance(m, nn.EchoResponse)]
    assert echoes == requests_ticks and len(echoes) == 9
    assert [type(m).__name__ for m in messages[:4]] == ["Discovery", "ServerInfo", "Connect", "ServerInfo"]


def test_the_capture_reencodes_byte_for_byte():
    for _, _, packet in pcap_udp_payloads(real("raw/traffic.pcapng")):
        message = decode(packet, V30)
        # Motive leaves scratch bytes in the server-info name and the unrecognized-request payload.
        if not isinstance(message, nn.ServerInfo | nn.UnrecognizedRequest):
            assert encode(message, V30) == packet


# --------------------------------------------------------------------------------------
# Strategies: every message type, every field


def _text(max_size: int = 8) -> st.SearchStrategy[str]:
    return st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\0"), max_size=max_size)


def _u(bits: int) -> st.SearchStrategy[int]:
    return st.integers(0, 2**bits - 1)


_I32 = st.integers(-(2**31), 2**31 - 1)
_F32 = st.floats(width=32)
_VERSION4 = st.tuples(_u(8), _u(8), _u(8), _u(8))


def _f32(*shape: int) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float32, shape, elements=_F32)


@st.composite
def rigid_body_arrays(draw) -> nn.RigidBodyArrays:
    n = draw(st.integers(0, 4))
    return nn.RigidBodyArrays(
        draw(hnp.arrays(np.int32, n)),
        draw(_f32(n, 3)),
        draw(_f32(n, 4)),
        draw(_f32(n)),
        draw(hnp.arrays(np.bool_, n)),
    )


@st.composite
def marker_arrays(draw) -> nn.MarkerArrays:
    n = draw(st.integers(0, 4))
    return nn.MarkerArrays(
        draw(hnp.arrays(np.int32, n)), draw(_f32(n, 3)), draw(_f32(n)), draw(hnp.arrays(np.uint16, n)), draw(_f32(n))
    )


_ANALOG = st.builds(nn.AnalogData, _I32, st.lists(_f32(3) | _f32(0) | _f32(1), max_size=2).map(tuple))


@st.composite
def frames(draw) -> nn.FrameOfData:
    return nn.FrameOfData(
        frame_number=draw(_I32),
        marker_sets=tuple(
            draw(
                st.lists(
                    st.builds(nn.MarkerSetData, _text(), st.integers(0, 3).flatmap(lambda n: _f32(n, 3))), max_size=2
                )
            )
        ),
        other_markers=draw(st.integers(0, 3).flatmap(lambda n: _f32(n, 3))),
        rigid_bodies=draw(rigid_body_arrays()),
        skeletons=tuple(draw(st.lists(st.builds(nn.SkeletonData, _I32, rigid_body_arrays()), max_size=2))),
        assets=tuple(draw(st.lists(st.builds(nn.AssetData, _I32, rigid_body_arrays(), marker_arrays()), max_size=2))),
        labeled_markers=draw(marker_arrays()),
        force_plates=tuple(draw(st.lists(_ANALOG, max_size=2))),
        devices=tuple(draw(st.lists(_ANALOG, max_size=2))),
        timecode=draw(_u(32)),
        timecode_subframe=draw(_u(32)),
        timestamp_s=draw(st.floats()),
        mid_exposure_ticks=draw(_u(64)),
        data_received_ticks=draw(_u(64)),
        transmit_ticks=draw(_u(64)),
        precision_timestamp_s=draw(_u(32)),
        precision_timestamp_fraction=draw(_u(32)),
        params=draw(_u(16)),
    )


@st.composite
def rigid_body_descriptions(draw) -> nn.RigidBodyDescription:
    m = draw(st.integers(0, 3))
    return nn.RigidBodyDescription(
        draw(_text()),
        draw(_I32),
        parent_id=draw(_I32),
        offset=draw(_f32(3)),
        orientation_offset=draw(_f32(4)),
        marker_positions=draw(_f32(m, 3)),
        marker_active_labels=draw(hnp.arrays(np.int32, m)),
        marker_names=tuple(draw(st.lists(_text(), min_size=m, max_size=m))),
    )


_NAMES = st.lists(_text(), max_size=3).map(tuple)
_DESCRIPTIONS = st.one_of(
    st.builds(nn.MarkerSetDescription, _text(), _NAMES),
    rigid_body_descriptions(),
    st.builds(nn.SkeletonDescription, _text(), _I32, st.lists(rigid_body_descriptions(), max_size=3).map(tuple)),
    st.builds(
        nn.ForcePlateDescription,
        _I32,
        _text(),
        width=_F32,
        length=_F32,
        origin=_f32(3),
        calibration_matrix=_f32(12, 12),
        corners=_f32(4, 3),
        plate_type=_I32,
        channel_data_type=_I32,
        channel_names=_NAMES,
    ),
    st.builds(
        nn.DeviceDescription,
        _I32,
        _text(),
        serial_number=_text(),
        device_type=_I32,
        channel_data_type=_I32,
        channel_names=_NAMES,
    ),
    st.builds(nn.CameraDescription, _text(), _f32(3), _f32(4)),
    st.builds(
        nn.AssetDescription,
        _text(),
        _I32,
        asset_type=_I32,
        rigid_bodies=st.lists(rigid_body_descriptions(), max_size=2).map(tuple),
        markers=st.lists(
            st.builds(
                nn.MarkerDescription,
                _text(),
                _I32,
                position=_f32(3),
                size=_F32,
                params=st.integers(-(2**15), 2**15 - 1),
            ),
            max_size=2,
        ).map(tuple),
    ),
)


@st.composite
def connects(draw, kind: type) -> nn.Connect:
    bitstream = draw(st.none() | _VERSION4)
    return kind(
        draw(_text(40)),
        app_version=draw(_VERSION4),
        natnet_version=draw(_VERSION4),
        bitstream_version=bitstream,
        subscribed_data_only=bitstream is not None and draw(st.booleans()),
    )


MESSAGES: dict[str, st.SearchStrategy] = {
    "Connect": connects(nn.Connect),
    "Discovery": connects(nn.Discovery),
    "ServerInfo": st.builds(
        nn.ServerInfo,
        _text(40),
        app_version=_VERSION4,
        natnet_version=_VERSION4,
        clock_frequency_hz=_u(64),
        data_port=_u(16),
        is_multicast=st.booleans(),
        multicast_group=_VERSION4,
    ),
    "Request": st.builds(nn.Request, _text(30)),
    "Response": st.builds(nn.Response, st.binary(max_size=40)),
    "MessageString": st.builds(nn.MessageString, _text(30)),
    "EchoRequest": st.builds(nn.EchoRequest, _u(64)),
    "EchoResponse": st.builds(nn.EchoResponse, _u(64), _u(64)),
    "ModelDefinitions": st.builds(nn.ModelDefinitions, st.lists(_DESCRIPTIONS, max_size=4).map(tuple)),
    "FrameOfData": frames(),
    **{
        kind.__name__: st.just(kind())
        for kind in (
            nn.RequestModelDefinitions,
            nn.RequestFrameOfData,
            nn.Disconnect,
            nn.KeepAlive,
            nn.DisconnectByTimeout,
            nn.UnrecognizedRequest,
        )
    },
}


def as_sent(message, version) -> object:
    """Slow reference: ``message`` without what ``version`` cannot carry (what decode must give back)."""
    v = NatNetVersion(*version)

    def body(d: nn.RigidBodyDescription) -> nn.RigidBodyDescription:
        return dataclasses.replace(
            d,
            marker_names=d.marker_names if v >= (4, 0) else (),
            orientation_offset=d.orientation_offset if v >= (4, 2) else [0, 0, 0, 1],
        )

    def description(d):
        if isinstance(d, nn.RigidBodyDescription):
            return body(d)
        if isinstance(d, nn.SkeletonDescription):
            return dataclasses.replace(d, bones=tuple(map(body, d.bones)))
        if isinstance(d, nn.AssetDescription):
            return dataclasses.replace(d, rigid_bodies=tuple(map(body, d.rigid_bodies)))
        return d

    if isinstance(message, nn.ModelDefinitions):
        return nn.ModelDefinitions(tuple(map(description, message.descriptions)))
    if isinstance(message, nn.FrameOfData) and v < (4, 1):
        return dataclasses.replace(message, assets=(), precision_timestamp_s=0, precision_timestamp_fraction=0)
    return message


# --------------------------------------------------------------------------------------
# Round trips


def test_every_message_type_has_a_strategy():
    assert set(MESSAGES) == {kind.__name__ for kind in typing.get_args(nn.Message)}


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", sorted(MESSAGES))
@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(data=st.data())
def test_encode_then_decode_gives_the_message_back(version, kind, data):
    message = data.draw(MESSAGES[kind])
    packet = encode(message, version)
    decoded = decode(packet, version)
    assert type(decoded) is type(message)
    assert decoded == as_sent(message, version)
    assert encode(decoded, version) == packet  # and the bytes are canonical
    assert decode(bytearray(packet) + b"\0", version) == decoded  # a NUL of padding after the payload is fine


def test_equality_sees_every_field():
    frame = _example_frame()
    assert frame == _example_frame() and frame != dataclasses.replace(frame, frame_number=43)
    moved = frame.rigid_bodies.positions.copy()
    moved[0, 0] += 1e-3
    assert frame != dataclasses.replace(frame, rigid_bodies=dataclasses.replace(frame.rigid_bodies, positions=moved))
    assert frame != dataclasses.replace(frame, devices=())
    nan = nn.MarkerSetData("m", [[np.nan, 0, 0]])
    assert nan == nn.MarkerSetData("m", [[np.nan, 0, 0]]) != nn.MarkerSetData("m", [[0, 0, 0]])


@pytest.mark.parametrize("version", VERSIONS)
def test_a_full_frame_round_trips_field_by_field(version):
    frame = _example_frame()
    back = decode(encode(frame, version), version)
    assert back.rigid_bodies == frame.rigid_bodies and back.skeletons == frame.skeletons
    assert back.rigid_bodies.positions.dtype == np.float32 and back.rigid_bodies.ids.dtype == np.int32
    assert back.rigid_bodies.positions.flags.c_contiguous and back.rigid_bodies.positions.flags.writeable
    assert (back.is_recording, back.tracked_models_changed, back.is_edit_mode, back.bitstream_version_changed) == (
        True,
        False,
        True,
        True,
    )
    assert back.timecode_parts == (1, 2, 3, 4, 5)
    assert len(back.assets) == (1 if version >= (4, 1) else 0)
    assert back.precision_timestamp_s == (77 if version >= (4, 1) else 0)


def _example_frame(n_bodies: int = 3, n_bones: int = 4) -> nn.FrameOfData:
    rng = np.random.default_rng(5)

    def bodies(n: int, first_id: int) -> nn.RigidBodyArrays:
        quaternions = rng.normal(size=(n, 4))
        return nn.RigidBodyArrays(
            np.arange(first_id, first_id + n),
            rng.uniform(-2, 2, (n, 3)),
            quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True),
            rng.uniform(0, 1e-3, n),
            rng.uniform(size=n) > 0.2,
        )

    markers = nn.MarkerArrays([(2 << 16) | 1, 7], [[0, 1, 2], [3, 4, 5]], [0.02, 0.01], [0b1010, 0b1], [1e-4, 2e-4])
    return nn.FrameOfData(
        frame_number=42,
        marker_sets=(
            nn.MarkerSetData("cup", rng.uniform(size=(4, 3))),
            nn.MarkerSetData("all", rng.uniform(size=(4, 3))),
        ),
        other_markers=rng.uniform(size=(2, 3)),
        rigid_bodies=bodies(n_bodies, 1),
        skeletons=(nn.SkeletonData(9, bodies(n_bones, (9 << 16) | 1)),),
        assets=(nn.AssetData(3, bodies(1, 30), markers),),
        labeled_markers=markers,
        force_plates=(nn.AnalogData(1, (np.arange(3), np.arange(3) * 2)),),
        devices=(nn.AnalogData(2, (np.ones(10),)),),
        timecode=(1 << 24) | (2 << 16) | (3 << 8) | 4,
        timecode_subframe=5,
        timestamp_s=12.5,
        mid_exposure_ticks=100,
        data_received_ticks=110,
        transmit_ticks=120,
        precision_timestamp_s=77,
        precision_timestamp_fraction=88,
        params=0b1101,
    )


def test_version_differences_on_the_wire():
    frame = _example_frame()
    sizes = {v: len(encode(frame, v)) for v in VERSIONS}
    assert sizes[(3, 0)] == sizes[(3, 1)] == sizes[(4, 0)]
    sections = 8  # marker sets, other markers, rigid bodies, skeletons, assets, labeled markers, plates, devices
    asset_bytes = 4 + 4 + 4 + 38 + 4 + 2 * 26  # count, id, body count, one body, marker count, two markers
    assert sizes[(4, 1)] - sizes[(4, 0)] == 4 * sections + 8 + asset_bytes  # byte counts, precision, assets
    assert sizes[(4, 2)] == sizes[(4, 1)]
    body = nn.RigidBodyDescription(
        "hand",
        1,
        orientation_offset=[0, 0, 0.6, 0.8],
        marker_positions=[[0, 0, 0.01]],
        marker_active_labels=[0],
        marker_names=("m1",),
    )
    defs = nn.ModelDefinitions((body,))
    lengths = {v: len(encode(defs, v)) for v in VERSIONS}
    assert lengths[(4, 0)] - lengths[(3, 1)] == 3  # the marker name "m1\0"
    assert lengths[(4, 1)] - lengths[(4, 0)] == 4  # the description's byte count
    assert lengths[(4, 2)] - lengths[(4, 1)] == 16  # the orientation offset
    np.testing.assert_allclose(
        decode(encode(defs, (4, 2)), (4, 2)).rigid_bodies[0].orientation_offset, [0, 0, 0.6, 0.8]
    )


def test_a_4_1_description_of_unknown_type_is_stepped_over():
    defs = nn.ModelDefinitions((nn.MarkerSetDescription("a", ("x",)), nn.CameraDescription("cam")))
    packet = bytearray(encode(defs, (4, 1)))
    camera_type = packet.index(struct.pack("<iI", 5, len(b"cam\0") + 28))
    packet[camera_type : camera_type + 4] = struct.pack("<i", 42)
    assert decode(bytes(packet), (4, 1)) == nn.ModelDefinitions((nn.MarkerSetDescription("a", ("x",)),))
    packet_40 = bytearray(encode(defs, (4, 0)))
    camera_type = packet_40.index(struct.pack("<i", 5) + b"cam")
    packet_40[camera_type : camera_type + 4] = struct.pack("<i", 42)
    with pytest.raises(NatNetDecodeError, match="unknown type 42"):
        decode(bytes(packet_40), (4, 0))


def test_connect_forms():
    connect = nn.Connect("Ping", bitstream_version=(4, 1, 0, 0), subscribed_data_only=True)
    packet = encode(connect, (4, 1))
    assert len(packet) == 4 + 269 and decode(packet, (3, 0)) == connect
    # The official Python sample sends 270 bytes plus a NUL, all padding after the options.
    padded = struct.pack("<HH", 0, 271) + packet[4:] + b"\0\0"
    assert decode(padded, (4, 1)) == connect
    with pytest.raises(NatNetDecodeError, match="after its connection options"):
        decode(struct.pack("<HH", 0, 271) + packet[4:] + b"\0x", (4, 1))
    with pytest.raises(NatNetDecodeError, match="takes 264"):
        decode(struct.pack("<HH", 0, 266) + packet[4:270], (4, 1))


def test_bitstream_negotiation():
    assert nn.bitstream_request() == nn.Request("Bitstream")
    assert nn.bitstream_request((4, 1)) == nn.Request("Bitstream,4.1")
    assert nn.parse_bitstream_response(nn.Response.from_text("Bitstream,4.1.0.0")) == (4, 1, 0, 0)
    assert nn.parse_bitstream_response(nn.Response.from_text("Bitstream,x")) is None
    assert nn.parse_bitstream_response(nn.Response.from_int32(0)) is None


def test_responses():
    assert nn.Response.from_text("abc").payload == b"abc\0\0"  # never 4 bytes, which would read as a number
    assert decode(encode(nn.Response.from_text("abc"), V30), V30).text == "abc"
    assert nn.Response.from_float32(120.0).as_float32() == 120.0
    with pytest.raises(NatNetDecodeError, match="int32 in 4 bytes. Got 5"):
        nn.Response.from_text("abc").as_int32()


# --------------------------------------------------------------------------------------
# Refusals


def _frame_packet(version=(4, 1)) -> bytes:
    return encode(_example_frame(), version)


@pytest.mark.parametrize(
    ("packet", "match"),
    [
        (b"\x07\x00", "4-byte header. Got 2"),
        (struct.pack("<HH", 57, 0), "unknown message id 57"),
        (struct.pack("<HH", 12, 8) + b"\0" * 4, "announces 8 payload bytes, 4 arrived"),
        (struct.pack("<HH", 12, 8) + b"\0" * 8 + b"junk", "4 unexpected bytes after its payload"),
        (struct.pack("<HH", 12, 7) + b"\0" * 7, "echo-request packet has 7 payload bytes"),
        (struct.pack("<HH", 13, 8) + b"\0" * 8, "takes 16"),
        (struct.pack("<HH", 10, 1) + b"\0", "carries none"),
        (struct.pack("<HH", 1, 264) + b"\0" * 264, "takes 279"),
        (struct.pack("<HH", 2, 3) + b"abc", "no terminating NUL"),
        (struct.pack("<HH", 8, 5) + b"ab\0cd", "unexpected bytes after its text"),
        (struct.pack("<HH", 7, 8) + struct.pack("<iI", 1, 1000), "counts 1000 marker sets"),
        (struct.pack("<HH", 5, 4) + struct.pack("<I", 3), "counts 3 descriptions"),
        (struct.pack("<HH", 5, 8) + struct.pack("<Ii", 1, 9), "unknown type 9"),
        (struct.pack("<HH", 5, 5) + struct.pack("<I", 0) + b"x", "1 unexpected bytes after its last description"),
    ],
)
def test_malformed_packets_are_refused(packet, match):
    with pytest.raises(NatNetDecodeError, match=match):
        decode(packet, (3, 0))


def test_frame_refusals():
    packet = bytearray(_frame_packet((4, 1)))
    size_of_marker_sets = 4 + 4 + 4  # header, frame number, marker-set count
    packet[size_of_marker_sets : size_of_marker_sets + 4] = struct.pack("<I", 5)
    with pytest.raises(NatNetDecodeError, match="counts 2 marker sets in a section of 5 bytes at offset 16"):
        decode(bytes(packet), (4, 1))
    packet[size_of_marker_sets : size_of_marker_sets + 4] = struct.pack("<I", 12)
    with pytest.raises(
        NatNetDecodeError, match="marker sets byte count ends them at offset 28, their contents end at 128"
    ):
        decode(bytes(packet), (4, 1))
    packet[size_of_marker_sets : size_of_marker_sets + 4] = struct.pack("<I", 60000)
    with pytest.raises(NatNetDecodeError, match="the marker sets byte count says 60000 bytes"):
        decode(bytes(packet), (4, 1))
    good = _frame_packet((3, 0))
    with pytest.raises(NatNetDecodeError, match="end-of-data tag 0x1, not 0"):
        decode(good[:-4] + b"\x01\0\0\0", (3, 0))
    longer = struct.pack("<HH", 7, len(good) - 2) + good[4:] + b"xx"
    with pytest.raises(NatNetDecodeError, match="6 unexpected bytes after the frame params"):
        decode(longer, (3, 0))
    assert decode(struct.pack("<HH", 7, len(good) - 8) + good[4:-4], (3, 0)).frame_number == 42  # no end tag
    with pytest.raises(NatNetDecodeError, match="frame-of-data packet is truncated: the frame suffix needs 40"):
        decode(struct.pack("<HH", 7, len(good) - 30) + good[4:-26], (3, 0))
    # A 4.1 packet read as 4.0 and the reverse fail cleanly.
    with pytest.raises(NatNetDecodeError):
        decode(_frame_packet((4, 1)), (4, 0))
    with pytest.raises(NatNetDecodeError):
        decode(_frame_packet((4, 0)), (4, 1))


@pytest.mark.parametrize(
    ("version", "match"),
    [
        ((2, 9), "NatNet 3.0 to 4.x. Got version 2.9.0.0"),
        ((5, 0), "Got version 5.0"),
        ((4,), "like \\(4, 1\\)"),
        ("4.1", "Got '4.1'"),
        ((4, 256), "0-255"),
    ],
)
def test_unsupported_versions_are_refused(version, match):
    with pytest.raises(HaraInputError, match=match):
        decode(struct.pack("<HH", 10, 0), version)
    with pytest.raises(HaraInputError, match=match):
        encode(nn.KeepAlive(), version)


def test_version_parsing():
    assert NatNetVersion.parse("4.1") == (4, 1, 0, 0) and str(NatNetVersion(4, 1)) == "4.1.0.0"
    with pytest.raises(HaraInputError, match="2 to 4 integers 0-255 joined by dots. Got '4'"):
        NatNetVersion.parse("4")


@pytest.mark.parametrize(
    ("message", "match"),
    [
        (nn.MessageString("a\0b"), "must not contain a NUL"),
        (nn.Connect("x" * 256), "at most 255 UTF-8 bytes"),
        (nn.Connect("x", app_version=(1, 2, 3)), "4 integers 0-255"),
        (nn.EchoRequest(-1), "does not fit"),
        (nn.FrameOfData(2**31), "does not fit"),
        (nn.ServerInfo("m", app_version=(1, 0, 0, 0), natnet_version=(3, 0, 0, 0), data_port=70000), "does not fit"),
        (nn.Request("\udc80\ud800"), "text that UTF-8 can encode"),
        (nn.Response(b"x" * 70000), "at most 65535 payload bytes"),
        ("hello", "takes a NatNet message dataclass. Got a str"),
    ],
)
def test_unencodable_messages_are_refused(message, match):
    with pytest.raises(NatNetEncodeError, match=match):
        encode(message, (4, 1))


def test_ticks_need_a_clock_frequency():
    info = nn.ServerInfo("Motive", app_version=(3, 1, 0, 0), natnet_version=(4, 1, 0, 0), clock_frequency_hz=10_000_000)
    assert info.ticks_to_s(25_000_000) == 2.5
    with pytest.raises(ValueError, match=r"sent no clock frequency \(0\); ticks have no unit"):
        dataclasses.replace(info, clock_frequency_hz=0).ticks_to_s(1)


def test_constructors_check_shapes():
    with pytest.raises(HaraInputError, match="'ids' of a RigidBodyArrays must be numbers of type int32"):
        nn.RigidBodyArrays(["a"], [[0, 0, 0]], [[0, 0, 0, 1]], [0], [True])
    with pytest.raises(HaraInputError, match="'offset' of a RigidBodyDescription must be 3 numbers. Got shape"):
        nn.RigidBodyDescription("b", 1, offset=[0, 0])
    with pytest.raises(HaraInputError, match="'position' of a CameraDescription must be 3 numbers. Got"):
        nn.CameraDescription("c", position="xyz")
    with pytest.raises(HaraInputError, match=r"'positions' of a RigidBodyArrays must have shape \(N, 3\)"):
        nn.RigidBodyArrays([1], [[0, 0]], [[0, 0, 0, 1]], [0], [True])
    with pytest.raises(HaraInputError, match="must have one length"):
        nn.MarkerArrays([1, 2], [[0, 0, 0]], [0], [0], [0])
    with pytest.raises(HaraInputError, match="one position, active label and name each"):
        nn.RigidBodyDescription("b", 1, marker_positions=[[0, 0, 0]], marker_active_labels=[0], marker_names=("a", "b"))
    with pytest.raises(HaraInputError, match=r"'corners' of a ForcePlateDescription must have shape \(4, 3\)"):
        nn.ForcePlateDescription(1, "s", corners=np.zeros((3, 3)))
    with pytest.raises(HaraInputError, match="descriptions only. Got a str"):
        nn.ModelDefinitions(("x",))  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------
# Fuzzing: a message or NatNetDecodeError, nothing else


def _decode_or_refuse(packet: bytes, version) -> None:
    try:
        message = decode(packet, version)
    except NatNetDecodeError as error:
        assert "safety net" not in str(error)  # every case is caught by a bounds check, not the net
        return
    assert type(message).__module__.startswith("hara.capture.natnet")


@settings(max_examples=400, deadline=None)
@given(packet=st.binary(max_size=400), version=st.sampled_from(VERSIONS))
def test_arbitrary_bytes(packet, version):
    _decode_or_refuse(packet, version)


@settings(max_examples=400, deadline=None)
@given(
    message_id=st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 100]),
    payload=st.binary(max_size=400),
    version=st.sampled_from(VERSIONS),
)
def test_arbitrary_payloads_behind_a_valid_header(message_id, payload, version):
    _decode_or_refuse(struct.pack("<HH", message_id, len(payload)) + payload, version)


def _seed_packets() -> list[bytes]:
    seeds = [encode(_example_frame(), v) for v in VERSIONS]
    body = nn.RigidBodyDescription("b", 1, marker_positions=[[0, 0, 0]], marker_active_labels=[3], marker_names=("m",))
    plate = nn.ForcePlateDescription(1, "fp", width=1, length=1, channel_names=("fx",))
    asset = nn.AssetDescription("a", 2, rigid_bodies=(body,), markers=(nn.MarkerDescription("m", 1),))
    defs = nn.ModelDefinitions(
        (body, nn.SkeletonDescription("s", 1, (body,)), plate, asset, nn.DeviceDescription(1, "d"))
    )
    seeds += [encode(defs, v) for v in VERSIONS]
    if REAL.exists():
        seeds += [path.read_bytes() for path in sorted(REAL.glob("*.bin"))]
    return seeds


SEEDS = _seed_packets()


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.sampled_from(SEEDS),
    edits=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=6),
    cut=st.none() | st.integers(0, 10_000),
    version=st.sampled_from(VERSIONS),
)
def test_mutated_packets(seed, edits, cut, version):
    packet = bytearray(seed)
    for position, value in edits:
        packet[position % len(packet)] = value
    if cut is not None:
        packet = packet[: cut % (len(packet) + 1)]
    _decode_or_refuse(bytes(packet), version)


# --------------------------------------------------------------------------------------
# Cross-check against the `natnet` package (PyPI 0.3.0) where it parses correctly


def _natnet_frame(packet: bytes, version):
    natnet = pytest.importorskip("natnet")
    from natnet.packet_buffer import PacketBuffer

    return natnet.DataFrame.read_from_buffer(PacketBuffer(packet[4:]), natnet.Version(*version, 0, 0))


def _compare_with_natnet_frame(ours: nn.FrameOfData, theirs, version) -> None:
    assert theirs.prefix.frame_number == ours.frame_number
    assert [
        (s.model_name, np.array(s.marker_pos_list, np.float32).reshape(-1, 3).tolist()) for s in theirs.marker_sets
    ] == [(s.name, s.positions.tolist()) for s in ours.marker_sets]
    np.testing.assert_array_equal(np.array(theirs.unlabeled_marker_pos, np.float32).reshape(-1, 3), ours.other_markers)

    def same_bodies(their_bodies, bodies: nn.RigidBodyArrays) -> None:
        assert [b.id_num for b in their_bodies] == bodies.ids.tolist()
        np.testing.assert_array_equal(
            np.array([b.pos for b in their_bodies], np.float32).reshape(-1, 3), bodies.positions
        )
        np.testing.assert_array_equal(
            np.array([b.rot for b in their_bodies], np.float32).reshape(-1, 4), bodies.orientations
        )
        np.testing.assert_array_equal(np.array([b.marker_error for b in their_bodies], np.float32), bodies.mean_errors)
        assert [b.tracking_valid for b in their_bodies] == bodies.tracking_valid.tolist()

    same_bodies(theirs.rigid_bodies, ours.rigid_bodies)
    assert [s.id_num for s in theirs.skeletons] == [s.id for s in ours.skeletons]
    for their_skeleton, skeleton in zip(theirs.skeletons, ours.skeletons, strict=True):
        same_bodies(their_skeleton.rigid_bodies, skeleton.bones)
    if version >= (4, 1):
        assert [a.asset_id for a in theirs.assets] == [a.id for a in ours.assets]
    markers = ours.labeled_markers
    assert [m.id_num for m in theirs.labeled_markers] == markers.ids.tolist()
    assert [m.param for m in theirs.labeled_markers] == markers.params.tolist()
    np.testing.assert_array_equal(np.array([m.size for m in theirs.labeled_markers], np.float32), markers.sizes)
    np.testing.assert_array_equal(np.array([m.residual for m in theirs.labeled_markers], np.float32), markers.residuals)
    for their_items, items in ((theirs.force_plates, ours.force_plates), (theirs.devices, ours.devices)):
        assert [(p.id_num, [list(c) for c in p.channel_arrays]) for p in their_items] == [
            (p.id, [c.tolist() for c in p.channels]) for p in items
        ]
    suffix = theirs.suffix
    assert (suffix.timecode, suffix.timecode_sub, suffix.timestamp) == (
        ours.timecode,
        ours.timecode_subframe,
        ours.timestamp_s,
    )
    assert (suffix.stamp_camera_mid_exposure, suffix.stamp_data_received, suffix.stamp_transmit) == (
        ours.mid_exposure_ticks,
        ours.data_received_ticks,
        ours.transmit_ticks,
    )
    if version < (4, 1):  # from 4.1 on natnet 0.3.0 takes the precision timestamp for the params
        assert (suffix.param, suffix.is_recording, suffix.tracked_models_changed) == (
            ours.params,
            ours.is_recording,
            ours.tracked_models_changed,
        )


def test_natnet_package_agrees_on_the_real_frames():
    for _, _, packet in pcap_udp_payloads(real("raw/traffic.pcapng")):
        if packet[:2] == b"\x07\x00":
            _compare_with_natnet_frame(decode(packet, V30), _natnet_frame(packet, V30), V30)


def test_natnet_package_agrees_on_the_real_server_info_and_model_definitions():
    natnet = pytest.importorskip("natnet")
    from natnet.packet_buffer import PacketBuffer

    packet = real("serverinfo_packet_v3.bin").read_bytes()
    theirs = natnet.ServerInfo.read_from_buffer(PacketBuffer(packet[4:]), natnet.Version(3, 0, 0, 0))
    ours = decode(packet, V30)
    assert theirs.application_name == ours.app_name
    assert (theirs.server_version.components, theirs.nat_net_protocol_version.components) == (
        ours.app_version,
        ours.natnet_version,
    )
    packet = real("modeldef_packet_v3.bin").read_bytes()
    theirs = natnet.DataDescriptions.read_from_buffer(PacketBuffer(packet[4:]), natnet.Version(3, 0, 0, 0))
    ours = decode(packet, V30)
    assert [(s.name, s.marker_names) for s in theirs.marker_sets] == [
        (s.name, s.marker_names) for s in ours.marker_sets
    ]
    (their_body,), (body,) = theirs.rigid_bodies, ours.rigid_bodies
    assert (their_body.name, their_body.id_num) == (body.name, body.id)
    assert their_body.parent_id == body.parent_id & 0xFFFFFFFF  # natnet 0.3.0 reads the id unsigned
    np.testing.assert_array_equal(np.float32([m.pos for m in their_body.markers]), body.marker_positions)


@pytest.mark.parametrize("version", VERSIONS)
def test_natnet_package_agrees_on_encoded_frames(version):
    frame = dataclasses.replace(_example_frame(), rigid_bodies=_example_frame(22).rigid_bodies)
    packet = encode(frame, version)
    _compare_with_natnet_frame(decode(packet, version), _natnet_frame(packet, version), version)


@pytest.mark.parametrize("version", VERSIONS)
def test_natnet_package_agrees_on_model_definitions(version):
    natnet = pytest.importorskip("natnet")
    from natnet.packet_buffer import PacketBuffer

    body = nn.RigidBodyDescription(
        "hand",
        3,
        parent_id=1,
        offset=[0.1, 0.2, 0.3],
        orientation_offset=[0, 0, 0.6, 0.8],
        marker_positions=[[0, 0, 0.01], [0.02, 0, 0]],
        marker_active_labels=[5, 6],
        marker_names=("m1", "m2"),
    )
    defs = nn.ModelDefinitions(
        (
            nn.MarkerSetDescription("cup", ("a", "b")),
            body,
            nn.SkeletonDescription("actor", 4, (body, body)),
            nn.DeviceDescription(
                2, "daq", serial_number="sn", device_type=1, channel_data_type=2, channel_names=("ai0",)
            ),
            nn.CameraDescription("cam", [1, 2, 3], [0, 0, 0, 1]),
            nn.AssetDescription(
                "asset",
                7,
                rigid_bodies=(body,),
                markers=(nn.MarkerDescription("m", 8, position=[1, 2, 3], size=0.01, params=1),),
            ),
        )
    )
    ours = decode(encode(defs, version), version)
    theirs = natnet.DataDescriptions.read_from_buffer(
        PacketBuffer(encode(defs, version)[4:]), natnet.Version(*version, 0, 0)
    )
    assert [(s.name, s.marker_names) for s in theirs.marker_sets] == [
        (s.name, s.marker_names) for s in ours.marker_sets
    ]

    def same_body(their_body, our_body: nn.RigidBodyDescription) -> None:
        assert (their_body.name, their_body.id_num, their_body.parent_id) == (
            our_body.name,
            our_body.id,
            our_body.parent_id,
        )
        np.testing.assert_array_equal(np.float32(their_body.pos), our_body.offset)
        if version >= (4, 2):
            np.testing.assert_array_equal(np.float32(their_body.quat), our_body.orientation_offset)
        assert [m.active_label for m in their_body.markers] == our_body.marker_active_labels.tolist()
        np.testing.assert_array_equal(np.float32([m.pos for m in their_body.markers]), our_body.marker_positions)
        if version >= (4, 0):
            assert tuple(m.name for m in their_body.markers) == our_body.marker_names

    same_body(theirs.rigid_bodies[0], ours.rigid_bodies[0])
    for their_bone, bone in zip(theirs.skeletons[0].rigid_body_descriptions, ours.skeletons[0].bones, strict=True):
        same_body(their_bone, bone)
    assert theirs.devices[0] == (2, "daq", "sn", 1, 2, ("ai0",))
    assert theirs.cameras[0].name == "cam" and np.float32(theirs.cameras[0].position).tolist() == [1, 2, 3]
    asset = theirs.assets[0]
    assert (asset.name, asset.asset_type, asset.asset_id, asset.marker_descriptions[0].marker_id) == ("asset", 1, 7, 8)
    same_body(asset.rigid_body_descriptions[0], ours.assets[0].rigid_bodies[0])
