"""Rolling sampled trajectories out on copies of the scene, all in one recording.

Thesis 5.2: the current frame is copied and, up to the horizon, the trajectory's item is
moved (the hand for reaching; otherwise the object, with the nearest hand following it
rigidly); everything else, the gaze included, stays as it is now. The recognizer then reads
its inputs at ``now + horizon``.

To score K trajectories with one feature computation and one model call, the K rolled-out
futures are laid end to end in a single :class:`~hara.recording.Recording`: trajectory ``k``
occupies the block of times ``(k + 1) * BLOCK_S + offset``, holding exactly the frames its
inputs read (the offsets of :func:`input_offsets`). Offsets at or before now are the real
recorded frames (a short horizon reads some of the past); later ones are rolled out.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import geometry
from hara.anticipation.rollout_kernels import future_frames
from hara.anticipation.state import SceneState
from hara.anticipation.trajectories import MOVES, Trajectories
from hara.features.compiled import SvmKernelInputs
from hara.features.frames import LAGS_S, frame_indices_at, scene_constants
from hara.features.sequences import SEQUENCE_STEP_S, SEQUENCE_STEPS
from hara.recording import AlignedGaze, GazeStream, Recording, align_gaze

FloatArray = NDArray[np.float64]

#: Seconds between the starts of two trajectories' blocks in the rolled-out recording.
BLOCK_S = 10.0
#: Decimals that offsets are rounded to, so that equal offsets from different sums merge.
_OFFSET_DECIMALS = 9


def input_offsets(horizon_s: float) -> FloatArray:
    """Times relative to now (seconds) that the inputs at ``now + horizon_s`` read, sorted, with 0.

    The SVM vectors read ``horizon - lag`` for the lags 0, 250, 500 and 1000 ms; the LSTM
    sequences 11 steps 100 ms apart ending at the horizon.
    """
    svm = horizon_s - np.concatenate([[0.0], LAGS_S])
    sequence = horizon_s - SEQUENCE_STEP_S * np.arange(SEQUENCE_STEPS)
    out: FloatArray = np.unique(np.round(np.concatenate([[0.0], svm, sequence]), _OFFSET_DECIMALS))
    return out


def future_times(horizon_s: float, *, step_s: float = SEQUENCE_STEP_S) -> FloatArray:
    """Times after now that trajectories are given at: every ``step_s`` up to the horizon and every input offset."""
    grid = step_s * np.arange(1, int(np.floor(horizon_s / step_s + 1e-9)) + 1)
    offsets = input_offsets(horizon_s)
    out: FloatArray = np.unique(np.round(np.concatenate([grid, offsets[offsets > 0], [horizon_s]]), _OFFSET_DECIMALS))
    return out


def hand_poses(state: SceneState, trajectories: Trajectories) -> FloatArray:
    """The moving hand's poses (K, F, 7) of each trajectory; NaN for null.

    For reaching the trajectory is the hand's; for the other activities the hand keeps its
    current pose relative to the moving object.
    """
    out = np.full(trajectories.poses.shape, np.nan)
    moves = trajectories.moves
    by_hand = moves == MOVES.index("hand")
    out[by_hand] = trajectories.poses[by_hand]
    by_object = np.flatnonzero(moves == MOVES.index("object"))
    if by_object.size:
        objects = state.objects[trajectories.object_index[by_object]]
        hands = state.joints[trajectories.hand[by_object]]
        grip = geometry.compose_poses(geometry.invert_poses(objects), hands)  # the hand in the object's frame
        out[by_object] = geometry.compose_poses(trajectories.poses[by_object], grip[:, None, :])
    return out


def rollout_recording(recording: Recording, state: SceneState, trajectories: Trajectories,
                      horizon_s: float) -> tuple[Recording, FloatArray]:
    """The rolled-out futures of all trajectories as one recording, and the K sample times to read.

    Parameters
    ----------
    recording : Recording
        The session or live window the state was taken from (its past frames are read
        where the horizon is shorter than the inputs' reach back).
    state : SceneState
    trajectories : Trajectories
        Given at times that include every positive :func:`input_offsets` of the horizon.
    horizon_s : float

    Returns
    -------
    rolled : Recording
    sample_times_s : ndarray, shape (K,)
        ``(k + 1) * BLOCK_S + horizon_s``.
    """
    offsets = input_offsets(horizon_s)
    past, future = offsets[offsets <= 0], offsets[offsets > 0]
    columns = _time_columns(trajectories.times_s, future)
    count, n_past = len(trajectories), past.size
    frames = _past_frames(recording, state, past)
    objects = np.empty((count, offsets.size) + state.objects.shape)
    joints = np.empty((count, offsets.size) + state.joints.shape)
    objects[:, :n_past] = recording.object_poses[frames][None]
    joints[:, :n_past] = recording.joint_poses[frames][None]
    objects[:, n_past:] = state.objects
    joints[:, n_past:] = state.joints
    moved = trajectories.poses[:, columns]
    hands = hand_poses(state, trajectories)[:, columns]
    rows = np.arange(count)
    by_object = trajectories.moves == MOVES.index("object")
    by_hand = by_object | (trajectories.moves == MOVES.index("hand"))
    objects[rows[by_object], n_past:, trajectories.object_index[by_object]] = moved[by_object]
    joints[rows[by_hand], n_past:, trajectories.hand[by_hand]] = hands[by_hand]
    block = (np.arange(count, dtype=np.float64)[:, None] + 1.0) * BLOCK_S
    times = (block + offsets[None, :]).reshape(-1)
    gaze = _held_gaze(recording, state.time_s + past, count, future.size, times)
    rolled = Recording(scene=recording.scene, times_s=times,
                       object_poses=objects.reshape((-1,) + state.objects.shape),
                       joint_poses=joints.reshape((-1,) + state.joints.shape),
                       gaze=gaze, source="anticipation")
    return rolled, block[:, 0] + horizon_s


def _time_columns(times_s: FloatArray, wanted: FloatArray) -> NDArray[np.int64]:
    """Indices of ``wanted`` times in the trajectories' ``times_s``."""
    index = np.searchsorted(times_s, wanted - 1e-7)
    index = np.clip(index, 0, max(times_s.size - 1, 0))
    if times_s.size == 0 or not np.allclose(times_s[index], wanted, atol=1e-6):
        raise ValueError(f"The trajectories are given at {times_s.tolist()} s; the inputs need {wanted.tolist()} s.")
    return index


def _held_gaze(recording: Recording, past_times_s: npt.ArrayLike, count: int, n_future: int,
               times_s: FloatArray) -> GazeStream:
    """One gaze sample on every rolled-out frame: recorded in the past, held at now's in the future."""
    aligned = _aligned_gaze_near(recording, np.asarray(past_times_s, dtype=np.float64))
    origins = np.concatenate([aligned.origins, np.repeat(aligned.origins[-1:], n_future, axis=0)])
    far = np.concatenate([aligned.far_points, np.repeat(aligned.far_points[-1:], n_future, axis=0)])
    valid = np.concatenate([aligned.valid, np.repeat(aligned.valid[-1:], n_future)])
    return GazeStream(times_s, np.tile(origins, (count, 1)), np.tile(far, (count, 1)),
                      np.tile(valid.astype(np.float64), count))


def rollout_svm_inputs(recording: Recording, state: SceneState, trajectories: Trajectories, horizon_s: float, *,
                       gaze: bool = True) -> SvmKernelInputs:
    """The compiled SVM kernel's arrays for the rolled-out futures, without a rolled-out recording.

    The same frames, gaze and frame lookups that :func:`rollout_recording` followed by
    ``svm_features`` at its sample times read, but only the frames the SVM vector reads
    (``horizon - lag`` for the lags 0, 250, 500 and 1000 ms), and a frame at or before now
    once for all trajectories (the rolled-out recording repeats it in every block). Sample
    ``k`` of the frame table is trajectory ``k`` at ``now + horizon_s``.

    Parameters
    ----------
    recording : Recording
    state : SceneState
    trajectories : Trajectories
        Given at times that include every positive ``horizon - lag``.
    horizon_s : float
    gaze : bool
        False leaves the gaze rays NaN (the vector without gaze).
    """
    read = np.round(horizon_s - np.concatenate([[0.0], LAGS_S]), _OFFSET_DECIMALS)  # (1 + L,) offsets read
    # Now is always a row: the future frames hold its gaze.
    past_offsets, future_offsets = np.unique(np.concatenate([[0.0], read[read <= 0]])), np.unique(read[read > 0])
    count, n_past, n_future = len(trajectories), past_offsets.size, future_offsets.size
    frames = _past_frames(recording, state, past_offsets)
    skeleton = recording.scene.skeleton
    feature_joints = [skeleton.index(name) for name in (skeleton.head, skeleton.left_hand, skeleton.right_hand)]
    objects = np.empty((n_past + count * n_future,) + state.objects.shape)
    joints = np.full((n_past + count * n_future, 3, 3), np.nan)
    objects[:n_past] = recording.object_poses[frames]
    for slot, joint in enumerate(feature_joints):
        if joint is not None:
            joints[:n_past, slot] = recording.joint_poses[frames, joint, :3]
    if count:
        columns = _time_columns(trajectories.times_s, future_offsets)
        future_frames(np.ascontiguousarray(state.objects, dtype=np.float64),
                      np.ascontiguousarray(state.joints, dtype=np.float64),
                      np.ascontiguousarray(trajectories.poses[:, columns], dtype=np.float64),
                      trajectories.moves.astype(np.int64), trajectories.object_index.astype(np.int64),
                      trajectories.hand.astype(np.int64),
                      np.array([-1 if j is None else j for j in feature_joints], dtype=np.int64),
                      MOVES.index("object"), MOVES.index("hand"),
                      objects[n_past:].reshape((count, n_future) + state.objects.shape),
                      joints[n_past:].reshape(count, n_future, 3, 3))
    origins = far_points = np.full((objects.shape[0], 3), np.nan)
    if gaze:
        held = _aligned_gaze_near(recording, state.time_s + past_offsets)  # now's gaze is held in the future
        origins = np.concatenate([held.origins, np.repeat(held.origins[-1:], count * n_future, axis=0)])
        far_points = np.concatenate([held.far_points, np.repeat(held.far_points[-1:], count * n_future, axis=0)])
    table = np.empty((count, read.size), dtype=np.int64)
    for column, offset in enumerate(read):
        if offset <= 0:
            table[:, column] = np.searchsorted(past_offsets, offset)
        else:
            table[:, column] = n_past + np.arange(count) * n_future + np.searchsorted(future_offsets, offset)
    constants = scene_constants(recording.scene)
    return SvmKernelInputs(object_poses=objects, joint_positions=joints, gaze_origins=origins,
                           gaze_far_points=far_points, half_sizes=np.ascontiguousarray(constants.half_sizes.T),
                           properties=np.ascontiguousarray(constants.properties, dtype=np.float64),
                           frame_table=table)


def _past_frames(recording: Recording, state: SceneState, offsets_s: FloatArray) -> NDArray[np.int64]:
    """The recorded frames at or before ``now + offsets`` (offsets <= 0); now's frame where there is none."""
    frames = frame_indices_at(recording.times_s, state.time_s + offsets_s)
    out: NDArray[np.int64] = np.where(frames < 0, frame_indices_at(recording.times_s, [state.time_s])[0], frames)
    return out


def _aligned_gaze_near(recording: Recording, times_s: FloatArray) -> AlignedGaze:
    """The gaze aligned at ``times_s`` (NaN where invalid), from the samples around them only: slicing
    first keeps a step independent of the session's length."""
    gaze = recording.gaze
    first, last = np.searchsorted(gaze.times_s, [times_s.min() - 1.0, times_s.max() + 1.0])
    nearby = GazeStream(gaze.times_s[first:last], gaze.origins[first:last], gaze.far_points[first:last],
                        gaze.confidence[first:last])
    return align_gaze(nearby, times_s)
