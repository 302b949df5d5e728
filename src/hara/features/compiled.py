"""The SVM vector by one compiled kernel: the values :func:`hara.features.svm.svm_features` gives,
5-7 times faster for a few samples (an anticipation step's rolled-out futures: 0.1-0.2 ms for 8).

:func:`svm_features` is the readable definition and the reference; it spends its time in the
overhead of NumPy calls on tiny arrays. Here one numba kernel loops over samples, slots and
objects with scalar arithmetic in the reference's order of operations, so the two agree bit
for bit except where NumPy's SIMD ``arctan2`` differs in the last bit (angles).

Three levels:

* :func:`svm_feature_arrays` - the kernel over plain arrays (object poses, feature joints, gaze
  rays at a set of frames, the scene's constants, and which frame each sample reads), for
  callers that have no :class:`~hara.recording.Recording` (the anticipation rollout).
* :func:`svm_kernel_inputs` - those arrays for a recording and sample times.
* :func:`svm_features_compiled` - ``svm_features(recording, times, gaze=gaze)`` through the
  kernel, or through the reference where numba cannot compile or ``HARA_COMPILED=0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.features._kernels import _DIRECTION_EPS, _HIT_TOLERANCE_M
from hara.features.compiled_kernels import svm_kernel
from hara.features.frames import (
    LAGS_S,
    _feature_joints,
    change_scales,
    check_sample_times,
    gaze_at_frames,
    lagged_frame_indices,
    scene_constants,
)
from hara.features.schema import PRIMARIES_PER_GROUP, REFERENCES_PER_PRIMARY, svm_schema
from hara.features.svm import SvmFeatures, svm_features
from hara.jit import compiled_or_reference
from hara.recording import Recording

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Scales of the temporal changes per lag, shape (L,): distances, and angles (thesis 4.1).
_DISTANCE_SCALES: FloatArray = change_scales(is_angle=False)
_ANGLE_SCALES: FloatArray = change_scales(is_angle=True)
#: Columns of the 684 vector.
_COLUMNS = len(svm_schema(gaze=True))
_SLOTS = 3 * PRIMARIES_PER_GROUP
#: The ray-box kernel's direction epsilon and hit tolerance (m), arguments rather than globals
#: so that numba's cache never holds stale values of them.
_RAY_CONSTANTS: FloatArray = np.array([_DIRECTION_EPS, _HIT_TOLERANCE_M])


@dataclass(frozen=True)
class SvmKernelInputs:
    """What :func:`svm_feature_arrays` reads, for ``F`` frames, ``N`` objects and ``S`` samples.

    Attributes
    ----------
    object_poses : ndarray, shape (F, N, 7)
        Object centre (m) and orientation quaternion ``(x, y, z, w)`` at each frame; NaN where
        untracked.
    joint_positions : ndarray, shape (F, 3, 3)
        Head, left hand and right hand (second axis) positions (m, last axis x, y, z), the
        joints the scene's skeleton names (rigid-body stand-ins included); NaN where untracked
        or not in the skeleton.
    gaze_origins, gaze_far_points : ndarray, shape (F, 3)
        The gaze ray's origin and a point along it (m), NaN where gaze is invalid.
    half_sizes : ndarray, shape (N, 3)
        Half extents of the object boxes (m).
    properties : ndarray, shape (N, 8)
        The objects' 0/1 properties (:attr:`Scene.property_matrix`).
    frame_table : ndarray of int64, shape (S, 1 + L)
        Which frame (row of the arrays above) sample ``s`` reads at ``t`` (column 0) and at
        ``t - LAGS_S[l]`` (column ``1 + l``); -1 where there is none (before the recording).
    """

    object_poses: FloatArray
    joint_positions: FloatArray
    gaze_origins: FloatArray
    gaze_far_points: FloatArray
    half_sizes: FloatArray
    properties: FloatArray
    frame_table: IntArray


def svm_kernel_inputs(recording: Recording, sample_times_s: npt.ArrayLike, *, gaze: bool = True) -> SvmKernelInputs:
    """The kernel's arrays for ``svm_features(recording, sample_times_s, gaze=gaze)``.

    Parameters
    ----------
    recording : Recording
    sample_times_s : array_like, shape (S,)
        Seconds from the session start, any order; each reads the frame at or before it.
    gaze : bool
        False leaves the gaze rays NaN (the vector without gaze reads no gaze).

    Returns
    -------
    SvmKernelInputs
        With one frame row per frame that some sample reads.

    Raises
    ------
    HaraInputError
        When the sample times are not a 1-D array of finite numbers.
    """
    times = check_sample_times(sample_times_s)
    frames = lagged_frame_indices(recording.times_s, times)
    needed, inverse = np.unique(frames, return_inverse=True)
    table = inverse.reshape(frames.shape).astype(np.int64)
    if needed.size and needed[0] < 0:  # the "before the recording" frame is no row, just -1
        needed = needed[1:]
        table -= 1
    constants = scene_constants(recording.scene)
    if gaze and needed.size:
        origins, far_points = gaze_at_frames(recording, needed)
    else:
        origins = far_points = np.full((needed.size, 3), np.nan)
    joints = _feature_joints(recording, needed, np.ones(needed.size, dtype=bool)).transpose(2, 1, 0)
    return SvmKernelInputs(
        object_poses=np.ascontiguousarray(recording.object_poses[needed], dtype=np.float64),
        joint_positions=np.ascontiguousarray(joints),
        gaze_origins=np.ascontiguousarray(origins, dtype=np.float64),
        gaze_far_points=np.ascontiguousarray(far_points, dtype=np.float64),
        half_sizes=np.ascontiguousarray(constants.half_sizes.T),
        properties=np.ascontiguousarray(constants.properties, dtype=np.float64),
        frame_table=table,
    )


def svm_feature_arrays(
    object_poses: npt.ArrayLike,
    joint_positions: npt.ArrayLike,
    gaze_origins: npt.ArrayLike | None,
    gaze_far_points: npt.ArrayLike | None,
    *,
    half_sizes: npt.ArrayLike,
    properties: npt.ArrayLike,
    frame_table: npt.ArrayLike,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:
    """The 684 vector of each sample from plain arrays (the compiled kernel; no fallback).

    Parameters
    ----------
    object_poses : array_like, shape (F, N, 7)
        Per frame and object: centre x, y, z (m) and quaternion x, y, z, w; NaN = untracked.
    joint_positions : array_like, shape (F, 3, 3)
        Per frame: head, left hand, right hand (in that order) positions x, y, z (m), as
        :func:`hara.features.frames.frame_geometry` reads them; NaN = untracked or absent.
    gaze_origins, gaze_far_points : array_like, shape (F, 3), or None
        The gaze ray per frame, origin and far point (m) as
        :func:`hara.features.frames.gaze_at_frames` gives them; NaN where gaze is invalid.
        None for both: no gaze (the gaze slots stay empty).
    half_sizes : array_like, shape (N, 3)
        Half box extents (m), ``scene_constants(scene).half_sizes.T``.
    properties : array_like, shape (N, 8)
        0/1 object properties, ``scene_constants(scene).properties``.
    frame_table : array_like of int, shape (S, 1 + len(LAGS_S))
        Per sample the frame row read at ``t`` and at ``t - LAGS_S[l]``; -1 = no frame
        (before the first one), which makes those values missing.

    Returns
    -------
    values : ndarray of float64, shape (S, 684)
        The vector, 0 where missing (:attr:`SvmFeatures.values`).
    valid : ndarray of bool, shape (S, 684)
        False where missing.
    primaries : ndarray of int64, shape (S, 9)
        Object index per primary slot (gaze1..3, lhand1..3, rhand1..3), -1 where empty.
    references : ndarray of int64, shape (S, 9, 3)
        Object index of each primary's references, -1 where empty.

    Raises
    ------
    HaraInputError
        When the shapes do not fit together.
    """
    poses = np.ascontiguousarray(object_poses, dtype=np.float64)
    joints = np.ascontiguousarray(joint_positions, dtype=np.float64)
    half = np.ascontiguousarray(half_sizes, dtype=np.float64)
    props = np.ascontiguousarray(properties, dtype=np.float64)
    table = np.ascontiguousarray(frame_table, dtype=np.int64)
    if gaze_origins is None or gaze_far_points is None:
        origins = far_points = np.full((poses.shape[0] if poses.ndim else 0, 3), np.nan)
    else:
        origins = np.ascontiguousarray(gaze_origins, dtype=np.float64)
        far_points = np.ascontiguousarray(gaze_far_points, dtype=np.float64)
    _check_shapes(poses, joints, origins, far_points, half, props, table)
    samples = table.shape[0]
    values = np.zeros((samples, _COLUMNS))
    valid = np.zeros((samples, _COLUMNS), dtype=np.bool_)
    primaries = np.empty((samples, _SLOTS), dtype=np.int64)
    references = np.empty((samples, _SLOTS, REFERENCES_PER_PRIMARY), dtype=np.int64)
    svm_kernel(poses, joints, origins, far_points, half, props, table, _DISTANCE_SCALES, _ANGLE_SCALES,
               _RAY_CONSTANTS, values, valid, primaries, references)
    return values, valid, primaries, references


def _check_shapes(poses: FloatArray, joints: FloatArray, origins: FloatArray, far_points: FloatArray,
                  half: FloatArray, props: FloatArray, table: IntArray) -> None:
    frames = poses.shape[0] if poses.ndim == 3 else -1
    count = poses.shape[1] if poses.ndim == 3 else -1
    if (poses.ndim != 3 or poses.shape[2] != 7 or joints.shape != (frames, 3, 3) or origins.shape != (frames, 3)
            or far_points.shape != (frames, 3) or half.shape != (count, 3) or props.shape != (count, 8)
            or table.ndim != 2 or table.shape[1] != 1 + len(LAGS_S)):
        raise HaraInputError(
            "The SVM kernel needs object poses (F, N, 7), joint positions (F, 3, 3), gaze origins and far points "
            f"(F, 3), half sizes (N, 3), properties (N, 8) and a frame table (S, {1 + len(LAGS_S)}). Got "
            f"{poses.shape}, {joints.shape}, {origins.shape}, {far_points.shape}, {half.shape}, {props.shape} and "
            f"{table.shape} instead."
        )
    if table.size and (table.min() < -1 or table.max() >= frames):
        raise HaraInputError(
            f"The SVM kernel's frame table must hold frame rows from -1 to {frames - 1}. "
            f"Got values from {table.min()} to {table.max()} instead."
        )


def svm_features_compiled(recording: Recording, sample_times_s: npt.ArrayLike, *, gaze: bool = True) -> SvmFeatures:
    """``svm_features(recording, sample_times_s, gaze=gaze)`` through the compiled kernel.

    Falls back to :func:`~hara.features.svm.svm_features` (warned once) when numba cannot
    compile the kernel, and runs it when ``HARA_COMPILED=0``.

    Parameters
    ----------
    recording : Recording
    sample_times_s : array_like, shape (S,)
        Seconds from the session start, any order.
    gaze : bool
        True gives the 684 vector, False the 432 vector without gaze.

    Returns
    -------
    SvmFeatures
        With primaries and references.

    Raises
    ------
    HaraInputError
        When the sample times are not a 1-D array of finite numbers.
    """
    times = check_sample_times(sample_times_s)

    def compiled() -> SvmFeatures:
        inputs = svm_kernel_inputs(recording, times, gaze=gaze)
        values, valid, primaries, references = svm_feature_arrays(
            inputs.object_poses, inputs.joint_positions, inputs.gaze_origins, inputs.gaze_far_points,
            half_sizes=inputs.half_sizes, properties=inputs.properties, frame_table=inputs.frame_table,
        )
        features = SvmFeatures(times_s=times, values=values, valid=valid, schema=svm_schema(gaze=True),
                               primaries=primaries, references=references)
        return features if gaze else features.without_gaze()

    return compiled_or_reference("svm_features", compiled, lambda: svm_features(recording, times, gaze=gaze))


def svm_features_of(inputs: SvmKernelInputs, *, block_s: float = 0.0, horizon_s: float = 0.0) -> SvmFeatures:
    """The 684 vector of :class:`SvmKernelInputs` (the compiled kernel; no fallback), as SvmFeatures.

    Sample ``s`` is dated ``(s + 1) * block_s + horizon_s`` (the sample times of the
    anticipation's rolled-out futures; 0 by default).
    """
    values, valid, primaries, references = svm_feature_arrays(
        inputs.object_poses, inputs.joint_positions, inputs.gaze_origins, inputs.gaze_far_points,
        half_sizes=inputs.half_sizes, properties=inputs.properties, frame_table=inputs.frame_table,
    )
    times = (np.arange(values.shape[0], dtype=np.float64) + 1.0) * block_s + horizon_s
    return SvmFeatures(times_s=times, values=values, valid=valid, schema=svm_schema(gaze=True),
                       primaries=primaries, references=references)
