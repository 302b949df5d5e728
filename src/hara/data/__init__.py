"""Training data: labeled samples of sessions, their splits, the input kinds, and the metrics training uses.

The layer between features and models (docs/architecture.md): models fit on a
:class:`Dataset` and read ``dataset.inputs(model.input_kind)``; anticipation and evaluation
draw their samples from one. The package folder also holds hara's bundled YAML files (the
thesis scene and the simulator's scenarios).

=====================================  ============================================================
:class:`Dataset`, :func:`build_split`  samples (session, time, label) and their model inputs; splits
:mod:`hara.data.inputs`                the input kinds (``svm684``, ``svm432``, ``sequence``) as objects
:mod:`hara.data.metrics`               frame-wise metrics: per-class F1, macro F1, confusion
=====================================  ============================================================
"""

from hara.data.datasets import (
    DEFAULT_RATE_HZ,
    DEFAULT_TRAIN_FRACTION,
    SPLITS,
    Dataset,
    DatasetSplit,
    ProgressCallback,
    SessionInfo,
    build_split,
    find_sessions,
    load_sessions,
    split_by_actor,
    split_by_session,
    split_by_time,
    split_dataset,
    trimmed_range,
)
from hara.data.inputs import SEQUENCE, SVM432, SVM684, InputKind, InputSpec, ModelInputs, input_kind, input_window
from hara.data.metrics import FrameMetrics, frame_metrics

__all__ = [
    "DEFAULT_RATE_HZ", "DEFAULT_TRAIN_FRACTION", "SEQUENCE", "SPLITS", "SVM432", "SVM684", "Dataset", "DatasetSplit",
    "FrameMetrics", "InputKind", "InputSpec", "ModelInputs", "ProgressCallback", "SessionInfo", "build_split",
    "find_sessions", "frame_metrics", "input_kind", "input_window", "load_sessions", "split_by_actor",
    "split_by_session", "split_by_time", "split_dataset", "trimmed_range",
]
