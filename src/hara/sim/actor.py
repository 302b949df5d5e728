"""The simulated actor's body: segment lengths from body height, and the upper-body skeleton.

The skeleton is OptiTrack Motive's upper-body template (Hip, Ab, Chest, Neck, Head and per
side Shoulder, UArm, FArm, Hand). Given the actor's base on the floor, both hand poses and
where the actor looks, :func:`skeleton_poses` places every joint, vectorized over frames:
the torso leans forward from the hip just enough for the hands to be within reach and twists
toward them, the head turns toward the gaze target (lagging it), and each arm is a two-link
chain from shoulder to hand solved in closed form.

Joint frames: the torso joints and the head have local +x forward, +y to the actor's left,
+z up; an arm segment (UArm, FArm) has local +x along the bone toward the hand and +z toward
the outside of the elbow's bend; a hand's frame is its planned pose (+x toward the fingers).
Positions are where Motive puts the bones' origins: UArm at the shoulder joint, FArm at the
elbow, Hand at the palm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from hara.geometry import axis_angle_quaternions, compose_quaternions, rotate_vectors, yaw_quaternions
from hara.sim.motion import frames_from_axes, wrap_angle
from hara.sim.streams import accumulated

FloatArray = NDArray[np.float64]

_Y_AXIS = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class Body:
    """Segment lengths of an actor, metres, from anthropometric ratios of body height.

    Attributes
    ----------
    height_m : float
    hip_z : float
        Height of the hip joint when standing.
    ab_length, chest_length, neck_length, head_length : float
        Vertical torso chain from hip to head.
    shoulder_rise : float
        Height of the shoulder joints above the hip.
    shoulder_half_width : float
        Lateral offset of each shoulder joint.
    upper_arm, forearm : float
        Shoulder to elbow, and elbow to palm.
    """

    height_m: float
    hip_z: float
    ab_length: float
    chest_length: float
    neck_length: float
    head_length: float
    shoulder_rise: float
    shoulder_half_width: float
    upper_arm: float
    forearm: float

    @classmethod
    def from_height(cls, height_m: float) -> Body:
        h = height_m
        return cls(
            height_m=h,
            hip_z=0.53 * h,
            ab_length=0.06 * h,
            chest_length=0.10 * h,
            neck_length=0.11 * h,
            head_length=0.07 * h,
            shoulder_rise=0.28 * h,
            shoulder_half_width=0.11 * h,
            upper_arm=0.186 * h,
            forearm=0.17 * h,
        )

    @property
    def scale(self) -> float:
        return self.height_m / 1.75

    @property
    def reach_m(self) -> float:
        """Comfortable distance from shoulder to palm (a slightly bent arm)."""
        return 0.93 * (self.upper_arm + self.forearm)

    @property
    def eyes_in_head(self) -> FloatArray:
        """Midpoint between the eyes in the head frame."""
        return np.array([0.09, 0.0, 0.11]) * self.scale

    @property
    def mouth_in_head(self) -> FloatArray:
        return np.array([0.10, 0.0, 0.02]) * self.scale

    @property
    def head_z(self) -> float:
        """Height of the head joint when standing upright."""
        return self.hip_z + self.ab_length + self.chest_length + self.neck_length + self.head_length

    @property
    def standoff_m(self) -> float:
        """Distance between the actor's base and a table's edge when working at it."""
        return 0.25

    def shoulder_in_base(self, side: str) -> FloatArray:
        lateral = self.shoulder_half_width if side == "L" else -self.shoulder_half_width
        return np.array([0.0, lateral, self.hip_z + self.shoulder_rise])

    def rest_hand_in_base(self, side: str) -> FloatArray:
        """Pose of a hand hanging beside the hip, in the base frame, shape (7,)."""
        lateral = 0.125 * self.height_m if side == "L" else -0.125 * self.height_m
        orientation = frames_from_axes(np.array([0.05, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]))
        return np.concatenate([[0.04 * self.scale, lateral, 0.50 * self.height_m], orientation])


def _lean_for(body: Body, hand_in_base: FloatArray, side: str) -> FloatArray:
    """Smallest forward lean (radians) that brings the shoulder within reach of the hand.

    The torso pivots at the hip as one segment, so the shoulder at lean b lies at
    ``rise (sin b, cos b)`` in the sagittal plane; the reach condition
    ``|shoulder - hand| <= reach`` becomes ``f sin b + u cos b >= c``, solved in closed form.
    """
    lateral = body.shoulder_half_width if side == "L" else -body.shoulder_half_width
    forward = hand_in_base[:, 0]
    up = hand_in_base[:, 2] - body.hip_z
    side_gap = hand_in_base[:, 1] - lateral
    rise = body.shoulder_rise
    needed = (rise**2 + forward**2 + up**2 + side_gap**2 - body.reach_m**2) / (2.0 * rise)
    radius = np.hypot(forward, up)
    direction = np.arctan2(forward, up)
    lean = direction - np.arccos(np.clip(needed / np.maximum(radius, 1e-9), -1.0, 1.0))
    lean = np.where(up >= needed, 0.0, lean)
    return np.clip(lean, 0.0, 1.0)


@dataclass(frozen=True)
class LowPassState:
    """Where a :func:`_low_pass` filter stands after a run of frames.

    Attributes
    ----------
    start : ndarray, shape (...)
        The session's first value (the filter starts there).
    state : ndarray, shape (1, ...)
        The filter's internal state after the run's last frame.
    """

    start: FloatArray
    state: FloatArray


def _low_pass(
    values: FloatArray, time_constant_s: float, frame_rate_hz: float, previous: LowPassState | None = None
) -> tuple[FloatArray, LowPassState]:
    """First-order causal low-pass along axis 0, starting at the first value.

    With ``previous`` it continues the run of frames that ended there: the frames come out
    as if the filter had run over both runs at once.
    """
    alpha = 1.0 - np.exp(-1.0 / (time_constant_s * frame_rate_hz))
    if previous is None:
        previous = LowPassState(values[0].copy(), np.zeros((1,) + values.shape[1:]))
    filtered, state = scipy.signal.lfilter(
        [alpha], [1.0, alpha - 1.0], values - previous.start, axis=0, zi=previous.state
    )
    out: FloatArray = filtered + previous.start
    return out, LowPassState(previous.start, state)


@dataclass(frozen=True)
class UnwrapState:
    """Where :func:`_unwrapped` stands after a run of frames: the last raw angle and correction."""

    last_angle: float
    correction: float | None


def _unwrapped(angles: FloatArray, previous: UnwrapState | None = None) -> tuple[FloatArray, UnwrapState]:
    """``np.unwrap`` of angles (T,), continuing the run of frames that ended at ``previous``.

    The arithmetic is NumPy's, step by step, so the whole session comes out the same in any
    number of runs.
    """
    period = 2.0 * np.pi
    interval_high = period / 2
    interval_low = -interval_high
    dd = np.diff(angles) if previous is None else np.diff(np.concatenate([[previous.last_angle], angles]))
    ddmod = np.mod(dd - interval_low, period) + interval_low
    np.copyto(ddmod, interval_high, where=(ddmod == interval_low) & (dd > 0))
    ph_correct = ddmod - dd
    np.copyto(ph_correct, 0, where=abs(dd) < period / 2)
    carry = None if previous is None else previous.correction
    corrections = accumulated(ph_correct, carry)
    out = np.array(angles, copy=True)
    if previous is None:
        out[1:] = angles[1:] + corrections
    else:
        out[:] = angles + corrections
    last = float(corrections[-1]) if corrections.size else carry
    return out, UnwrapState(float(angles[-1]), last)


@dataclass(frozen=True)
class SkeletonFilters:
    """The state of the skeleton's filters after a run of frames (to continue with the next).

    Attributes
    ----------
    lean : LowPassState
        The torso's forward lean.
    head : LowPassState
        The head's yaw and pitch.
    head_yaw : UnwrapState
        The head's yaw before filtering.
    """

    lean: LowPassState
    head: LowPassState
    head_yaw: UnwrapState


def _two_link(shoulder: FloatArray, hand: FloatArray, pole: FloatArray, upper: float, lower: float) -> FloatArray:
    """Elbow positions of two-link arms reaching from ``shoulder`` to ``hand``, shape (T, 3)."""
    span = hand - shoulder
    distance = np.linalg.norm(span, axis=1, keepdims=True)
    axis = span / np.maximum(distance, 1e-9)
    d = np.clip(distance, abs(upper - lower) + 1e-3, 0.999 * (upper + lower))
    along = (upper**2 - lower**2 + d**2) / (2.0 * d)
    across = np.sqrt(np.maximum(upper**2 - along**2, 0.0))
    bend = pole - np.sum(pole * axis, axis=1, keepdims=True) * axis
    bend = bend / np.maximum(np.linalg.norm(bend, axis=1, keepdims=True), 1e-9)
    out: FloatArray = shoulder + axis * along + bend * across
    return out


@dataclass(frozen=True)
class SkeletonFrames:
    """Joint poses and the eye position of every frame.

    Attributes
    ----------
    joint_poses : dict of str to ndarray, shape (T, 7)
        By Motive joint name.
    eyes : ndarray, shape (T, 3)
        Midpoint between the eyes, world frame.
    filters : SkeletonFilters
        The filters after the last frame, to continue with the next frames.
    """

    joint_poses: dict[str, FloatArray]
    eyes: FloatArray
    filters: SkeletonFilters


def skeleton_poses(
    body: Body,
    base: FloatArray,
    hands: dict[str, FloatArray],
    look_targets: FloatArray,
    *,
    walk_speed: FloatArray,
    times_s: FloatArray,
    frame_rate_hz: float,
    filters: SkeletonFilters | None = None,
) -> SkeletonFrames:
    """Place the upper-body joints for every frame.

    Parameters
    ----------
    body : Body
    base : ndarray, shape (T, 3)
        The actor's floor position (x, y) and heading (yaw, radians).
    hands : dict of {"L", "R"} to ndarray, shape (T, 7)
        Planned palm poses.
    look_targets : ndarray, shape (T, 3)
        Point the actor fixates; the head turns toward it with a lag.
    walk_speed : ndarray, shape (T,)
        Floor speed of the base, m/s (adds the vertical bob of walking).
    times_s : ndarray, shape (T,)
    frame_rate_hz : float
    filters : SkeletonFilters, optional
        Where the filters stood after the previous frames (from the previous call's result),
        when the frames continue a session; None for the session's first frames.

    Returns
    -------
    SkeletonFrames
    """
    count = base.shape[0]
    yaw = base[:, 2]
    cos, sin = np.cos(yaw), np.sin(yaw)
    hip = np.stack([base[:, 0], base[:, 1], np.full(count, body.hip_z)], axis=-1)
    hip[:, 2] += 0.012 * body.scale * np.clip(walk_speed / 0.6, 0.0, 1.0) * np.sin(2.0 * np.pi * 3.6 * times_s)

    leans, twists = [], []
    for side in ("L", "R"):
        offset = hands[side][:, :3] - hip
        in_base = np.stack(
            [
                cos * offset[:, 0] + sin * offset[:, 1],
                -sin * offset[:, 0] + cos * offset[:, 1],
                offset[:, 2] + body.hip_z,
            ],
            axis=-1,
        )
        leans.append(_lean_for(body, in_base, side))
        lateral = in_base[:, 1] - (body.shoulder_half_width if side == "L" else -body.shoulder_half_width)
        weight = np.clip((in_base[:, 0] - 0.15) / 0.25, 0.0, 1.0)
        twists.append(weight * np.arctan2(lateral, np.maximum(in_base[:, 0], 0.05)))
    lean, lean_state = _low_pass(
        np.maximum(leans[0], leans[1]), 0.05, frame_rate_hz, None if filters is None else filters.lean
    )
    twist = np.clip(0.3 * (twists[0] + twists[1]), -0.5, 0.5)

    torso_yaw = yaw + twist
    torso_q = compose_quaternions(yaw_quaternions(torso_yaw), axis_angle_quaternions(_Y_AXIS, lean))
    hip_q = compose_quaternions(yaw_quaternions(yaw), axis_angle_quaternions(_Y_AXIS, 0.25 * lean))
    ab_q = compose_quaternions(yaw_quaternions(yaw + 0.5 * twist), axis_angle_quaternions(_Y_AXIS, 0.6 * lean))

    def up_the_torso(height: float, lateral: float = 0.0) -> FloatArray:
        local = np.broadcast_to(np.array([0.0, lateral, height]), (count, 3))
        out: FloatArray = hip + rotate_vectors(torso_q, local)
        return out

    joints: dict[str, FloatArray] = {}
    ab_z = body.ab_length
    chest_z = ab_z + body.chest_length
    neck_z = chest_z + body.neck_length
    head_z = neck_z + body.head_length
    joints["Hip"] = np.concatenate([hip, hip_q], axis=-1)
    joints["Ab"] = np.concatenate([up_the_torso(ab_z), ab_q], axis=-1)
    joints["Chest"] = np.concatenate([up_the_torso(chest_z), torso_q], axis=-1)
    joints["Neck"] = np.concatenate([up_the_torso(neck_z), torso_q], axis=-1)
    head_position = up_the_torso(head_z)

    # The head turns about 3/4 of the way toward the gaze target and lags it (the eyes lead).
    to_target = look_targets - head_position
    target_yaw = np.arctan2(to_target[:, 1], to_target[:, 0])
    target_pitch = np.arctan2(-to_target[:, 2], np.hypot(to_target[:, 0], to_target[:, 1]))
    relative_yaw = np.clip(0.75 * wrap_angle(target_yaw - torso_yaw), -1.2, 1.2)
    yaw_unwrapped, yaw_state = _unwrapped(torso_yaw + relative_yaw, None if filters is None else filters.head_yaw)
    angles = np.stack([yaw_unwrapped, np.clip(0.75 * target_pitch, -0.5, 0.9)], axis=-1)
    angles, head_state = _low_pass(angles, 0.12, frame_rate_hz, None if filters is None else filters.head)
    head_q = compose_quaternions(yaw_quaternions(angles[:, 0]), axis_angle_quaternions(_Y_AXIS, angles[:, 1]))
    joints["Head"] = np.concatenate([head_position, head_q], axis=-1)
    eyes = head_position + rotate_vectors(head_q, np.broadcast_to(body.eyes_in_head, (count, 3)))

    forward = np.stack([np.cos(torso_yaw), np.sin(torso_yaw), np.zeros(count)], axis=-1)
    left = np.stack([-np.sin(torso_yaw), np.cos(torso_yaw), np.zeros(count)], axis=-1)
    down = np.array([0.0, 0.0, -1.0])
    for side, prefix, sign in (("L", "L", 1.0), ("R", "R", -1.0)):
        clavicle = up_the_torso(body.shoulder_rise - 0.02 * body.height_m, sign * 0.02 * body.height_m)
        shoulder = up_the_torso(body.shoulder_rise, sign * body.shoulder_half_width)
        hand = hands[side]
        pole = down + 0.6 * sign * left - 0.3 * forward
        elbow = _two_link(shoulder, hand[:, :3], pole, body.upper_arm, body.forearm)
        joints[f"{prefix}Shoulder"] = np.concatenate([clavicle, torso_q], axis=-1)
        joints[f"{prefix}UArm"] = np.concatenate([shoulder, frames_from_axes(elbow - shoulder, -pole)], axis=-1)
        joints[f"{prefix}FArm"] = np.concatenate([elbow, frames_from_axes(hand[:, :3] - elbow, -pole)], axis=-1)
        joints[f"{prefix}Hand"] = hand
    return SkeletonFrames(joint_poses=joints, eyes=eyes, filters=SkeletonFilters(lean_state, head_state, yaw_state))


def head_glitch_rotation(rng: np.random.Generator, count: int) -> FloatArray:
    """Random large rotations (30 to 180 degrees about random axes), shape (count, 4)."""
    axes = rng.standard_normal((count, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axis_angle_quaternions(axes, np.radians(rng.uniform(30.0, 180.0, count)))


def rotate_in_place(poses: FloatArray, rotations: FloatArray) -> FloatArray:
    """Poses (..., 7) with their orientation turned by ``rotations`` (..., 4) in the local frame."""
    out = poses.copy()
    out[..., 3:] = compose_quaternions(poses[..., 3:], rotations)
    return out
