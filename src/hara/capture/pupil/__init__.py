"""Pupil Capture over the network: its messages, a client, and a stand-in that plays a session.

- :mod:`~hara.capture.pupil.protocol`: gaze datums <-> multipart ZeroMQ frames (topic, msgpack),
  pure functions;
- :mod:`~hara.capture.pupil.world`: camera-frame gaze <-> world gaze rays, as the Pupil importer
  maps them (``p_world = world_from_headset(t) * eye_in_headset * p_camera``);
- :class:`PupilClient`: Pupil Remote (ports, clock offset) and the gaze subscription, on a thread;
- :class:`PupilServer` and :class:`GazeFeed`: a stand-in Pupil Capture publishing a recording's
  gaze in Pupil's own format and clock.
"""

from hara.capture.pupil.client import PupilClient, PupilClientStats, PupilEvent
from hara.capture.pupil.feed import GazeFeed, GazeSource
from hara.capture.pupil.protocol import (
    BINOCULAR_TOPIC,
    DEFAULT_REMOTE_PORT,
    EYE0_TOPIC,
    EYE1_TOPIC,
    BaseDatum,
    GazeDatum,
    PupilDecodeError,
    decode_message,
    encode_gaze,
)
from hara.capture.pupil.server import PupilServer
from hara.capture.pupil.world import (
    camera_gaze_from_world,
    datums_from_pupil_gaze,
    headset_poses_at,
    headset_track,
    pupil_gaze_from_datums,
    world_gaze_rays,
    world_gaze_stream,
)

__all__ = [
    "BINOCULAR_TOPIC",
    "DEFAULT_REMOTE_PORT",
    "EYE0_TOPIC",
    "EYE1_TOPIC",
    "BaseDatum",
    "GazeDatum",
    "GazeFeed",
    "GazeSource",
    "PupilClient",
    "PupilClientStats",
    "PupilDecodeError",
    "PupilEvent",
    "PupilServer",
    "camera_gaze_from_world",
    "datums_from_pupil_gaze",
    "decode_message",
    "encode_gaze",
    "headset_poses_at",
    "headset_track",
    "pupil_gaze_from_datums",
    "world_gaze_rays",
    "world_gaze_stream",
]
