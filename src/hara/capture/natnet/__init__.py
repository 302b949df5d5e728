"""The OptiTrack NatNet protocol as pure functions: ``decode(packet, version)`` and ``encode(message, version)``.

No sockets here. A packet is one UDP datagram: a uint16 message id, a uint16 payload byte count,
the payload (little-endian, packed). Learned from the NatNet SDK's NatNetTypes.h, PacketClient.cpp
and NatNetClient.py (3.0 to 4.2) and checked against packets captured from Motive 2.1.

Message ids (``NAT_*``): 0 connect, 1 server info, 2 request, 3 response, 4 request model
definitions, 5 model definitions, 6 request frame of data, 7 frame of data, 8 message string,
9 disconnect, 10 keep-alive, 11 disconnect by timeout, 12 echo request, 13 echo response,
14 discovery, 100 unrecognized request.

What each version changed, and how this package handles it
-----------------------------------------------------------
3.0 (the packets in the tests come from Motive 2.1, which streams 3.0)
    The base this package speaks. Rigid bodies in a frame are fixed 38-byte records (id, position,
    quaternion, mean error, params); their marker lists moved from the frame into the model
    definitions. Labeled markers gained a residual (26-byte records). The frame suffix carries three
    uint64 host-clock stamps (mid-exposure, data received, transmit) after the float64 timestamp,
    and ends with an int32 end-of-data tag. The server info carries the clock frequency, the data
    port and the multicast group (279 payload bytes).
3.1
    No change to the bytes this package reads or writes; 3.1 decodes exactly as 3.0.
4.0 (Motive 3.0)
    A rigid-body description names its markers (after positions and active labels). A connect
    message may carry connection options (subscribed-data-only flag, requested bitstream version);
    such a server can switch its bitstream on a ``"Bitstream,<major>.<minor>"`` request
    (:func:`bitstream_request`, :func:`parse_bitstream_response`), and sets frame params bit 3
    when the switch took effect.
4.1 (Motive 3.1)
    Every frame section (marker sets, other markers, rigid bodies, skeletons, assets, labeled
    markers, force plates, devices) carries a uint32 byte count after its item count, and every
    model description one after its type code; the decoder checks each against what it read and
    steps over description types it does not know. Frames gain an asset section after the
    skeletons, and the suffix gains a uint32 precision (PTP) timestamp, seconds and fraction,
    before the params. Descriptions gain cameras (type 5) and assets (type 6).
    (The SDK's own Python sample reads the precision timestamp from 4.0 on and, in its 2025 version,
    never; PacketClient.cpp and the NatNetTypes comments say 4.1, which this package follows.)
4.2 and later 4.x
    A rigid-body description (and so every skeleton bone) carries its orientation offset to the
    parent, a quaternion after the position offset.

Frame params bits: 0 recording, 1 tracked-model list changed, 2 edit (not live) mode, 3 bitstream
version changed. Rigid-body params bit 0: tracking valid. Labeled-marker params bits: 0 occluded,
1 point-cloud solved, 2 model solved, 3 has model, 4 unlabeled, 5 active.

``encode`` leaves out what the target version cannot carry, so ``decode(encode(m, v), v)`` equals
``m`` with those parts at their defaults.
"""

from hara.capture.natnet._wire import NatNetDecodeError, NatNetEncodeError
from hara.capture.natnet.descriptions import (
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
from hara.capture.natnet.frames import (
    AnalogData,
    AssetData,
    FrameOfData,
    MarkerArrays,
    MarkerSetData,
    RigidBodyArrays,
    SkeletonData,
)
from hara.capture.natnet.messages import (
    Connect,
    Disconnect,
    DisconnectByTimeout,
    Discovery,
    EchoRequest,
    EchoResponse,
    KeepAlive,
    Message,
    MessageString,
    Request,
    RequestFrameOfData,
    RequestModelDefinitions,
    Response,
    ServerInfo,
    UnrecognizedRequest,
)
from hara.capture.natnet.protocol import bitstream_request, decode, encode, parse_bitstream_response
from hara.capture.natnet.version import MessageId, NatNetVersion, as_natnet_version

__all__ = [
    "AnalogData",
    "AssetData",
    "AssetDescription",
    "CameraDescription",
    "Connect",
    "Description",
    "DeviceDescription",
    "Disconnect",
    "DisconnectByTimeout",
    "Discovery",
    "EchoRequest",
    "EchoResponse",
    "ForcePlateDescription",
    "FrameOfData",
    "KeepAlive",
    "MarkerArrays",
    "MarkerDescription",
    "MarkerSetData",
    "MarkerSetDescription",
    "Message",
    "MessageId",
    "MessageString",
    "ModelDefinitions",
    "NatNetDecodeError",
    "NatNetEncodeError",
    "NatNetVersion",
    "RequestFrameOfData",
    "RequestModelDefinitions",
    "Request",
    "Response",
    "RigidBodyArrays",
    "RigidBodyDescription",
    "ServerInfo",
    "SkeletonData",
    "SkeletonDescription",
    "UnrecognizedRequest",
    "as_natnet_version",
    "bitstream_request",
    "decode",
    "encode",
    "parse_bitstream_response",
]
