"""Lab Streaming Layer (LSL, through pylsl): hara's streams as LSL outlets, a lab's LSL streams as recorder sources.

Labs run LSL apps: the OptiTrack app publishes Motive's rigid bodies (type ``MoCap``), Pupil
Capture's LSL relay publishes gaze (stream ``pupil_capture``, type ``Gaze``). :class:`LslMocapSource`
and :class:`LslGazeSource` are the recorder's sources for such streams (``hara record --lsl``);
:class:`MocapOutlet` and :class:`GazeOutlet` publish the stand-ins' (``hara serve ... --lsl``).

Motion capture (:func:`mocap_channel_labels`): float32, nominal 120 Hz; per scene object in the
scene's order, then per joint (then the headset, ``headset``, when the scene has one), 7 channels
``<name>_x, _y, _z`` (metres) and ``<name>_qx, _qy, _qz, _qw`` (quaternion, scalar last), with
XDF MoCap metadata per channel (``label``, ``object``, ``type`` PositionX/Y/Z, OrientationB/C/D/A
where A is the scalar, ``unit``); NaN = untracked. Reading, a channel belongs to an object by its
``object`` and ``type`` metadata, else by its label ``<object>_<component>`` (any case); positions
in mm or cm (by ``unit``) become metres. Scene objects and joints take the stream's objects of their
names (a joint also ``<skeleton>_<joint>``); what the stream lacks, or carries in part, is NaN and
listed in :attr:`MocapChannelMap.missing`; a pose with a NaN or a zero quaternion is untracked.

Gaze (:data:`GAZE_CHANNELS`): hara's world-frame gaze, float64, irregular rate. Pupil's relay sends
camera-frame gaze (:data:`PUPIL_RELAY_CHANNELS`: mm in the headset's scene camera, on Pupil's clock,
which the relay sets to LSL's); :class:`LslGazeSource` knows it by its labels and places it in the
world through the headset's track and the scene's ``eye_in_headset``, as ``sources.PupilGaze`` does.

Clocks: an LSL timestamp is the sender's ``local_clock()`` at capture; a source adds the inlet's
``time_correction()`` (liblsl's estimate of the sender's clock against this machine's) and the offset
of the recorder's ``clock`` from ``pylsl.local_clock()`` (measured at every poll). Host times are so
capture times on the recorder's clock; the raw timestamps are the device times.

Network: liblsl finds streams by multicast and broadcast within the scope its configuration file
(``LSLAPICFG``, else ``lsl_api.cfg``) sets, read once per process at first use; hara sets none.

Modules: :mod:`~hara.importers.lsl_channels` (the channel layouts, pure; among the importers, as the
XDF importer reads them too) and :mod:`~hara.capture.lsl.streams` (outlets and sources, through
pylsl); their public names are here.
"""

from hara.capture.lsl.streams import (
    SILENT_AFTER_S,
    GazeOutlet,
    LslGazeSource,
    LslMocapSource,
    MocapOutlet,
    lsl_clock,
)
from hara.importers.lsl_channels import (
    GAZE_CHANNELS,
    GAZE_TYPE,
    HEADSET_NAME,
    MOCAP_RATE_HZ,
    MOCAP_TYPE,
    POSE_COMPONENTS,
    POSE_TYPES,
    PUPIL_RELAY_CHANNELS,
    MocapChannelMap,
    mocap_channel_labels,
    mocap_channel_map,
    mocap_poses,
    pupil_gaze_from_relay,
    pupil_relay_samples,
)

__all__ = [
    "GAZE_CHANNELS", "GAZE_TYPE", "HEADSET_NAME", "MOCAP_RATE_HZ", "MOCAP_TYPE", "POSE_COMPONENTS", "POSE_TYPES",
    "PUPIL_RELAY_CHANNELS", "SILENT_AFTER_S", "GazeOutlet", "LslGazeSource", "LslMocapSource", "MocapChannelMap",
    "MocapOutlet", "lsl_clock", "mocap_channel_labels", "mocap_channel_map", "mocap_poses", "pupil_gaze_from_relay",
    "pupil_relay_samples",
]
