"""Small data for the LSTM tests (imported by the test_lstm_* modules)."""

from __future__ import annotations

import dataclasses

import numpy as np

from hara.data.inputs import SEQUENCE, InputKind, input_kind
from hara.features.sequences import SequenceInputs, sequence_inputs
from hara.labels import LabelVocabulary
from hara.recording import Recording


def gappy_recording(recording: Recording, *, seed: int = 0) -> Recording:
    """``recording`` with some object and joint poses untracked (NaN), so masks matter."""
    rng = np.random.default_rng(seed)
    objects = recording.object_poses.copy()
    joints = recording.joint_poses.copy()
    objects[rng.random(objects.shape[:2]) < 0.2] = np.nan
    objects[:, 2] = np.nan  # one object never tracked
    joints[rng.random(joints.shape[:2]) < 0.1] = np.nan
    return dataclasses.replace(recording, object_poses=objects, joint_poses=joints)


class ArrayData:
    """The :class:`hara.models.base.TrainingData` protocol over given sequence inputs."""

    def __init__(self, inputs: SequenceInputs, label_ids: np.ndarray, vocabulary: LabelVocabulary) -> None:
        self._inputs = inputs
        self.label_ids = np.asarray(label_ids, dtype=np.int64)
        self.vocabulary = vocabulary

    def inputs(self, kind: InputKind | str) -> SequenceInputs:
        assert input_kind(kind) is SEQUENCE
        return self._inputs

    def __len__(self) -> int:
        return int(self.label_ids.size)


def separable_data(recording: Recording, *, samples: int = 600, seed: int = 0,
                   vocabulary: LabelVocabulary | None = None) -> ArrayData:
    """Sequences at random times with random labels 0..2, where label ``c`` lifts every
    tracked object and joint by ``0.3 c`` metres, so a working network learns them fast."""
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(recording.times_s[0], recording.times_s[-1], samples))
    inputs = sequence_inputs(recording, times)
    labels = rng.integers(0, 3, samples)
    shift = (0.3 * labels)[:, None, None]
    objects, joints = inputs.objects.copy(), inputs.joints.copy()
    objects[..., 2] += np.where(inputs.objects_valid, shift, 0.0)
    joints[..., 2] += np.where(inputs.joints_valid, shift, 0.0)
    shifted = dataclasses.replace(inputs, objects=objects, joints=joints)
    return ArrayData(shifted, labels, vocabulary or LabelVocabulary())
