"""The rollout's compiled kernel: the frames of every rolled-out future, in one pass.

:func:`hara.anticipation.rollout.rollout_recording` (with :func:`~hara.anticipation.rollout.hand_poses`
and :mod:`hara.geometry`) is the reference. The quaternion arithmetic here is written out in the
same order as ``geometry.rotate_vectors``, ``compose_quaternions`` and ``invert_poses``, so the
poses equal the reference's bit for bit (tests check it).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from hara.jit import kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@kernel
def _unit(x: float, y: float, z: float, w: float) -> tuple[float, float, float, float]:
    length = math.sqrt(((x * x + y * y) + z * z) + w * w)
    return x / length, y / length, z / length, w / length


@kernel
def _rotate(x: float, y: float, z: float, w: float, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """``geometry.rotate_vectors``: the quaternion normalized, then ``v + w t + u x t`` with ``t = 2 u x v``."""
    x, y, z, w = _unit(x, y, z, w)
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


@kernel
def _grip(obj: FloatArray, hand: FloatArray) -> tuple[float, float, float]:
    """The hand's position in the object's frame: ``compose_poses(invert_poses(obj), hand)[:3]``."""
    ix, iy, iz, iw = obj[3] * -1.0, obj[4] * -1.0, obj[5] * -1.0, obj[6] * 1.0
    px, py, pz = _rotate(ix, iy, iz, iw, obj[0], obj[1], obj[2])
    rx, ry, rz = _rotate(ix, iy, iz, iw, hand[0], hand[1], hand[2])
    return -px + rx, -py + ry, -pz + rz


@kernel
def future_frames(state_objects: FloatArray, state_joints: FloatArray, poses: FloatArray, moves: IntArray,
                  object_index: IntArray, hand: IntArray, feature_joints: IntArray, moves_object: int,
                  moves_hand: int, objects_out: FloatArray, joints_out: FloatArray) -> None:
    """Fill the rolled-out future frames of K trajectories at F times.

    Parameters
    ----------
    state_objects : (N, 7), state_joints : (J, 7)
        Now's poses (position m, quaternion x y z w).
    poses : (K, F, 7)
        Each trajectory's moving item's poses at the F future times.
    moves, object_index, hand : (K,)
        What moves (codes of :data:`~hara.anticipation.trajectories.MOVES`), the object and the hand joint.
    feature_joints : (3,)
        The skeleton's head, left and right hand joints (-1 where it has none).
    objects_out : (K, F, N, 7)
        Now's objects with the moved object's poses.
    joints_out : (K, F, 3, 3)
        The feature joints' positions: now's, the moving hand's where it moves (for an object, it
        keeps its pose relative to the object); NaN for a joint the skeleton lacks.
    """
    count, steps = poses.shape[0], poses.shape[1]
    for k in range(count):
        moved_object = moves[k] == moves_object
        moved_hand = moved_object or moves[k] == moves_hand
        gx = gy = gz = 0.0
        if moved_object:
            gx, gy, gz = _grip(state_objects[object_index[k]], state_joints[hand[k]])
        for f in range(steps):
            objects_out[k, f] = state_objects
            if moved_object:
                objects_out[k, f, object_index[k]] = poses[k, f]
            for slot in range(3):
                joint = feature_joints[slot]
                if joint < 0:
                    joints_out[k, f, slot] = np.nan
                elif moved_hand and joint == hand[k]:
                    pose = poses[k, f]
                    if moved_object:
                        rx, ry, rz = _rotate(pose[3], pose[4], pose[5], pose[6], gx, gy, gz)
                        joints_out[k, f, slot, 0] = pose[0] + rx
                        joints_out[k, f, slot, 1] = pose[1] + ry
                        joints_out[k, f, slot, 2] = pose[2] + rz
                    else:
                        joints_out[k, f, slot] = pose[:3]
                else:
                    joints_out[k, f, slot] = state_joints[joint, :3]
