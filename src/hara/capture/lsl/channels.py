"""Lab Streaming Layer channel layouts: :mod:`hara.importers.lsl_channels`, re-exported for the LSL streams.

The layouts moved below capture so that the XDF importer (:mod:`hara.importers.xdf`) reads the
same ones without importing capture.
"""

from hara.importers.lsl_channels import (
    _PUPIL_3D,
    GAZE_CHANNELS,
    GAZE_TYPE,
    HEADSET_NAME,
    MOCAP_RATE_HZ,
    MOCAP_TYPE,
    POSE_COMPONENTS,
    POSE_TYPES,
    PUPIL_RELAY_CHANNELS,
    MocapChannelMap,
    _label_columns,
    _padded,
    _pose_names,
    mocap_channel_labels,
    mocap_channel_map,
    mocap_poses,
    pupil_gaze_from_relay,
    pupil_relay_samples,
)

__all__ = [
    "GAZE_CHANNELS", "GAZE_TYPE", "HEADSET_NAME", "MOCAP_RATE_HZ", "MOCAP_TYPE", "POSE_COMPONENTS", "POSE_TYPES",
    "PUPIL_RELAY_CHANNELS", "_PUPIL_3D", "MocapChannelMap", "_label_columns", "_padded", "_pose_names",
    "mocap_channel_labels", "mocap_channel_map", "mocap_poses", "pupil_gaze_from_relay", "pupil_relay_samples",
]
