"""Features of a recording: per frame, per object and pair, the SVM vector, LSTM inputs, heatmaps.

One implementation serves a whole recording and a live window (a :class:`~hara.recording.Recording`
of the last second or so): every function takes a recording and *sample times*.

=========================================  ===============================================
:func:`object_features`                    per frame and object: tilt, gaze and joint distances, gaze in plane
:func:`pair_features`                      per frame and pair: position on the reference plane, corner
                                           distance, relative orientation, normal angle
:func:`feature_changes`                    temporal changes (250/500/1000 ms, scaled to 2.5 s) of any of them
:func:`svm_features`                       the 684 vector (432 with ``gaze=False``), mask and schema
:func:`svm_schema`                         column names (``gaze1.props.movable``, ``lhand3.ref2.dist.d500``)
:func:`sequence_inputs`                    raw per-step inputs of the LSTMs and the structural item groups
:func:`object_heatmap`, :func:`plane_heatmap`  heatmaps over box faces
:func:`session_features`                   a session file's 684 vectors at 10 Hz, cached (`hara features`)
:func:`read_feature_file`                  the file `hara features` writes
=========================================  ===============================================
"""

from hara.features.frames import (
    ANGLE_CHANGE_SCALE,
    CHANGE_DURATION_S,
    LAGS_S,
    feature_changes,
    frame_indices_at,
    lagged_frame_indices,
    temporal_changes,
    uniform_sample_times,
)
from hara.features.heatmaps import (
    FACES,
    HEATMAP_CELL_M,
    Heatmap,
    object_heatmap,
    plane_coordinates,
    plane_heatmap,
)
from hara.features.objects import ObjectFeatures, PairFeatures, object_features, pair_features
from hara.features.schema import FEATURE_VERSION, FeatureSchema, slot_names, svm_schema
from hara.features.sequences import (
    SEQUENCE_STEP_S,
    SEQUENCE_STEPS,
    ItemGroup,
    SequenceInputs,
    SimpleInputs,
    StructuralInputs,
    sequence_inputs,
)
from hara.features.store import SessionFeatures, read_feature_file, session_features, write_feature_file
from hara.features.svm import SvmFeatures, svm_features

__all__ = [
    "ANGLE_CHANGE_SCALE", "CHANGE_DURATION_S", "FACES", "FEATURE_VERSION", "HEATMAP_CELL_M", "LAGS_S",
    "SEQUENCE_STEPS", "SEQUENCE_STEP_S", "FeatureSchema", "Heatmap", "ItemGroup",
    "ObjectFeatures", "PairFeatures", "SequenceInputs", "SessionFeatures", "SimpleInputs", "StructuralInputs",
    "SvmFeatures",
    "feature_changes", "frame_indices_at", "lagged_frame_indices", "object_features",
    "object_heatmap", "pair_features", "plane_coordinates", "plane_heatmap", "read_feature_file",
    "sequence_inputs", "session_features", "slot_names", "svm_features", "svm_schema", "temporal_changes",
    "uniform_sample_times", "write_feature_file",
]
