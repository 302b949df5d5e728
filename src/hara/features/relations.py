"""Feature vectors for any scene: every hand-object and object-object relation and its changes.

Beyond the thesis. The 684 vector keeps slots for the objects nearest the gaze and the hands
(thesis 4.1); in a small scene without gaze most of its columns never carry data (3 objects:
312 of 684). These vectors instead have a column for everything the scene has, so their
length depends on the scene, and the schema (stored in a model file) names every column:

``relations``
    At the sample time ``t``: the position of each hand (the skeleton's hands and head, or
    the rigid bodies standing in for them) and each object (``cup.x``...), each object's tilt
    (``cup.tilt``, radians from upright), the distance from each hand to each object's box
    (``RHand~cup.dist``) and between each two objects' centres (``cup~bowl.dist``); then
    the change of each over the last 0.25, 0.5 and 1 s per second (``cup.x/d0.25``...).
``positions``
    The plain baseline: hand and object positions and their change over 0.25 s per second.

Missing values (an untracked body, a frame before the recording) are 0 with False in the
validity mask, as for the 684 vector; both kinds are :class:`~hara.features.svm.SvmFeatures`
(the one type of feature matrix with a schema), so the vector models read them unchanged.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import geometry
from hara.features.frames import check_sample_times, frame_indices_at
from hara.features.schema import FeatureSchema
from hara.features.svm import SvmFeatures
from hara.recording import Recording
from hara.scene import Scene

FloatArray = NDArray[np.float64]

#: The spans the changes are taken over, seconds.
RELATION_LAGS_S: tuple[float, ...] = (0.25, 0.5, 1.0)
#: The baseline's one span.
POSITION_LAGS_S: tuple[float, ...] = (0.25,)
RELATIONS = "relations"
POSITIONS = "positions"


def hand_joints(scene: Scene) -> tuple[int, ...]:
    """Joint indices of the skeleton's left hand, right hand and head that the scene has, in that order."""
    skeleton = scene.skeleton
    found = (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand), skeleton.index(skeleton.head))
    return tuple(dict.fromkeys(i for i in found if i is not None))


def relation_schema(scene: Scene, kind: str = RELATIONS) -> FeatureSchema:
    """The column names of ``kind`` (``relations`` or ``positions``) for ``scene``."""
    return _schema(_names(scene), kind)


@lru_cache(maxsize=32)
def _schema(names: tuple[tuple[str, ...], tuple[str, ...]], kind: str) -> FeatureSchema:
    hands, objects = names
    positions = [f"{item}.{axis}" for item in hands + objects for axis in "xyz"]
    if kind == POSITIONS:
        base, lags = positions, POSITION_LAGS_S
    else:
        tilts = [f"{o}.tilt" for o in objects]
        hand_object = [f"{h}~{o}.dist" for h in hands for o in objects]
        pairs = [f"{objects[i]}~{objects[j]}.dist" for i in range(len(objects)) for j in range(i + 1, len(objects))]
        base, lags = positions + tilts + hand_object + pairs, RELATION_LAGS_S
    columns = list(base) + [f"{name}/d{lag:g}" for lag in lags for name in base]
    return FeatureSchema(name=kind, columns=tuple(columns))


def _names(scene: Scene) -> tuple[tuple[str, ...], tuple[str, ...]]:
    return tuple(scene.skeleton.joints[i] for i in hand_joints(scene)), tuple(scene.object_names)


def relation_features(recording: Recording, sample_times_s: npt.ArrayLike, *, kind: str = RELATIONS) -> SvmFeatures:
    """The ``relations`` (or ``positions``) vector at each sample time, vectorized over samples.

    Raises
    ------
    HaraInputError
        When the sample times are not a 1-D array of finite numbers.
    """
    times = check_sample_times(sample_times_s)
    lags = POSITION_LAGS_S if kind == POSITIONS else RELATION_LAGS_S
    frames = frame_indices_at(recording.times_s, (times[:, None] - np.array((0.0,) + lags)[None]).reshape(-1))
    frames = frames.reshape(times.size, 1 + len(lags))
    scene = recording.scene
    hands = np.array(hand_joints(scene), dtype=np.int64)
    missing = frames < 0
    at = np.maximum(frames, 0)
    objects = np.where(missing[..., None, None], np.nan, recording.object_poses[at])  # (S, 1 + L, N, 7)
    joints = np.where(missing[..., None, None], np.nan, recording.joint_poses[at][:, :, hands])  # (S, 1 + L, H, 7)
    positions = np.concatenate([joints[..., :3], objects[..., :3]], axis=2).reshape(times.size, 1 + len(lags), -1)
    parts = [positions]
    if kind != POSITIONS:
        count = objects.shape[2]
        parts.append(geometry.tilt_angles(objects[..., 3:]))
        hand_object = geometry.point_box_distances(joints[..., :, None, :3], objects[..., None, :, :],
                                                   scene.sizes[None, None, None])
        parts.append(hand_object.reshape(times.size, 1 + len(lags), -1))
        first, second = np.triu_indices(count, k=1)
        delta = objects[..., first, :3] - objects[..., second, :3]
        parts.append(np.sqrt(np.add.reduce(delta * delta, axis=-1)))
    base = np.concatenate(parts, axis=-1)  # (S, 1 + L, B)
    changes = (base[:, :1] - base[:, 1:]) / np.array(lags)[None, :, None]
    raw = np.concatenate([base[:, 0], changes.reshape(times.size, -1)], axis=1)
    valid = np.isfinite(raw)
    return SvmFeatures(times_s=times, values=np.where(valid, raw, 0.0), valid=valid, schema=relation_schema(scene, kind))
