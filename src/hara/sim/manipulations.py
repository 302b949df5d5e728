"""Manipulations of the simulated actor: pouring, drinking, turning a lid, scrubbing.

Each function plans one activity segment on the performer's :class:`hara.sim.actions.Plan`,
starting where the previous one ended with the object already in hand (the reach before it
is :meth:`hara.sim.actions.Performer.reach`). The object's path is planned, and the hand
follows it through the grasp offset.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hara.geometry import compose_quaternions, rotate_vectors, yaw_quaternions
from hara.sim.actions import Performer
from hara.sim.motion import UP, frames_from_axes, lift_for
from hara.sim.tracks import BODY_ANCHOR, WORLD_ANCHOR, HandAttached, HandMove, Strokes, Tilt, Transport
from hara.sim.world import approach_direction, offset_in, side_grasp, standing_spot

FloatArray = NDArray[np.float64]


def pour(performer: Performer, cup: int, container: int) -> None:
    """Pouring: carry the cup over the container, tilt it to about 145 degrees and back."""
    plan, timing = performer.plan, performer.scenario.timing
    cont, cont_size = plan.poses[container], performer.sizes[container]
    side = performer.holders(cup)[0]
    base_after = standing_spot(
        performer.table_poses[performer.root_table(container)],
        performer.sizes[performer.root_table(container)],
        cont[:3],
        performer.body.standoff_m,
    )
    toward = approach_direction(performer.shoulder(base_after, side), cont[:3])
    orientation = plan.poses[cup][3:]
    cup_size = performer.sizes[cup]
    pivot_local = rotate_vectors(orientation * np.array([-1, -1, -1, 1.0]), toward) * cup_size[0] / 2
    pivot_local[2] += cup_size[2] / 2
    pivot = cont[:3] + UP * (cont_size[2] / 2 + 0.07) - toward * 0.25 * min(cont_size[0], cont_size[1]) / 2
    ready = np.concatenate([pivot - rotate_vectors(orientation, pivot_local), orientation])
    start, at_s, _, walked = performer.carry_start(cup, performer.root_table(container), cont[:3], ready, 0.1)
    plan.objects[cup].add(Transport(start, at_s, plan.poses[cup].copy(), ready, lift_for(plan.poses[cup], ready)))
    angle = np.radians(performer.uniform(timing.pour_tilt_deg))
    keys = np.cumsum(
        [
            at_s,
            performer.uniform((0.35, 0.5)) / performer.actor.speed,
            performer.uniform(timing.pour_hold_s),
            performer.uniform((0.3, 0.45)) / performer.actor.speed,
        ]
    )
    angles = np.array([0.0, angle, angle - np.radians(8.0), 0.0])
    plan.objects[cup].add(Tilt(at_s, float(keys[-1]), ready, pivot, np.cross(UP, toward), keys, angles))
    look = np.array([0.0, 0.0, cont_size[2] / 2])
    if walked:
        performer.look_ahead_while_walking(start)
        plan.fixations.look(max(start + 0.15, at_s - 0.7), container, look)
    else:
        plan.fixations.look(start + 0.02, container, look)
    plan.poses[cup] = ready
    performer.segment(start, float(keys[-1]), "pouring")


def drink(performer: Performer, cup: int) -> None:
    """Drinking: bring the cup to the mouth and tilt it about 90 degrees toward the face."""
    plan, timing = performer.plan, performer.scenario.timing
    base = plan.base.latest
    side = performer.holders(cup)[0]
    forward = np.array([np.cos(base[2]), np.sin(base[2]), 0.0])
    left = np.cross(UP, forward)
    head = np.array([base[0], base[1], performer.body.head_z])
    mouth = head + forward * performer.body.mouth_in_head[0] + UP * performer.body.mouth_in_head[2]
    # Turn the cup so that the hand holds it from the side, away from the face.
    hand_offset = plan.hands[side].pose_at(plan.time_s, performer)[:3] - plan.poses[cup][:3]
    wanted = -left if side == "R" else left
    turn = np.arctan2(wanted[1], wanted[0]) - np.arctan2(hand_offset[1], hand_offset[0])
    orientation = compose_quaternions(yaw_quaternions(turn), plan.poses[cup][3:])
    cup_size = performer.sizes[cup]
    pivot_local = rotate_vectors(orientation * np.array([-1, -1, -1, 1.0]), -forward) * cup_size[0] / 2
    pivot_local[2] += cup_size[2] / 2
    pivot = mouth + forward * 0.015
    ready = np.concatenate([pivot - rotate_vectors(orientation, pivot_local), orientation])
    start = plan.time_s
    performer.retract_free_hands(start)
    at_s = start + performer.movement_s(float(np.linalg.norm(ready[:3] - plan.poses[cup][:3])), 0.05)
    plan.objects[cup].add(Transport(start, at_s, plan.poses[cup].copy(), ready, 0.02))
    angle = np.radians(performer.uniform(timing.drink_tilt_deg))
    keys = np.cumsum(
        [
            at_s,
            performer.uniform((0.35, 0.5)) / performer.actor.speed,
            performer.uniform(timing.drink_hold_s),
            performer.uniform((0.35, 0.5)) / performer.actor.speed,
        ]
    )
    angles = np.array([0.0, angle, angle + np.radians(5.0), 0.0])
    plan.objects[cup].add(Tilt(at_s, float(keys[-1]), ready, pivot, np.cross(UP, -forward), keys, angles))
    plan.fixations.look(start + 0.02, cup, np.array([0.0, 0.0, cup_size[2] / 2]))
    plan.fixations.look(at_s, BODY_ANCHOR, np.array([2.0, 0.0, performer.body.head_z - 0.2]))
    plan.poses[cup] = ready
    performer.segment(start, float(keys[-1]), "drinking")


def turn_lid(performer: Performer, lid: int, *, opening: bool) -> None:
    """Opening or closing: turn the lid about its hinge, then let go."""
    plan, timing = performer.plan, performer.scenario.timing
    track = plan.lids[lid]
    start = plan.time_s
    angle = np.radians(performer.uniform(timing.lid_open_deg)) if opening else 0.0
    span = performer.uniform(timing.open_s if opening else timing.close_s) / performer.actor.speed
    end = start + span * float(np.exp(timing.variability * performer.rng.standard_normal()))
    track.turn(start, end, float(angle))
    plan.fixations.look(start + 0.6 * (end - start), track.base_index, np.array([0.0, 0.0, 0.0]))
    release_s = end + performer.uniform(timing.release_s)
    label = "opening" if opening else "closing"
    performer.let_go(lid, release_s, label)
    performer.segment(start, release_s, label)


def scrub(performer: Performer, scrubber: int, target: int, spot: FloatArray | None) -> None:
    """Scrubbing: bring the scrubber's tip to the surface and move it back and forth."""
    plan, timing, rng = performer.plan, performer.scenario.timing, performer.rng
    side = performer.holders(scrubber)[0]
    size = performer.sizes[scrubber]
    target_pose, target_size = plan.poses[target], performer.sizes[target]
    if target in performer.roles.tables:
        assert spot is not None
        centre = spot[:3] - UP * (spot[2] - target_pose[2] - target_size[2] / 2) + UP * size[0] / 2
        elevation, amplitude, sway = np.radians(performer.uniform((35.0, 55.0))), performer.uniform((0.05, 0.12)), 0.03
    elif performer.scene.objects[target].has("pourable"):
        centre = target_pose[:3].copy()
        elevation, amplitude, sway = np.radians(performer.uniform((70.0, 80.0))), 0.02, 0.004
    else:
        centre = target_pose[:3] - UP * (target_size[2] / 2 - 0.02)
        elevation, sway = np.radians(performer.uniform((45.0, 60.0))), 0.01
        amplitude = 0.25 * float(min(target_size[0], target_size[1]))
    table = performer.root_table(target)
    base_after = standing_spot(performer.table_poses[table], performer.sizes[table], centre, performer.body.standoff_m)
    toward = approach_direction(performer.shoulder(base_after, side), centre)
    stick = toward * np.cos(elevation) - UP * np.sin(elevation)
    tip_sign = plan.tip_sign.get(scrubber, 1.0)
    orientation = frames_from_axes(np.cross(UP, toward), tip_sign * stick)
    tip_local = np.array([0.0, 0.0, tip_sign * size[2] / 2])
    ready = np.concatenate([centre - rotate_vectors(orientation, tip_local), orientation])
    start, at_s, base, walked = performer.carry_start(scrubber, table, centre, ready, 0.05)
    begin = plan.poses[scrubber].copy()
    plan.objects[scrubber].add(Transport(start, at_s, begin, ready, lift_for(begin, ready)))
    if target in performer.roles.tables:
        heading = rng.uniform(0.0, np.pi)
        stroke_axis = np.array([np.cos(heading), np.sin(heading), 0.0])
    elif performer.scene.objects[target].has("pourable"):
        stroke_axis = stick
    else:
        stroke_axis = np.cross(UP, toward)
    sway_axis = np.cross(UP, stroke_axis) if abs(stroke_axis[2]) < 0.9 else np.cross(UP, toward)
    sway_axis = sway_axis / np.linalg.norm(sway_axis)
    end = at_s + float(rng.gamma(timing.scrub_shape, timing.scrub_mean_s / timing.scrub_shape))
    plan.objects[scrubber].add(
        Strokes(
            at_s,
            end,
            centre,
            stroke_axis,
            sway_axis,
            amplitude,
            sway,
            performer.uniform(timing.scrub_frequency_hz),
            orientation,
            tip_local,
        )
    )
    surface_anchor, surface_point = (
        (WORLD_ANCHOR, centre) if target in performer.roles.tables else (target, np.zeros(3))
    )
    if walked:
        performer.look_ahead_while_walking(start)
        plan.fixations.look(max(start + 0.15, at_s - 0.6), surface_anchor, surface_point)
    else:
        plan.fixations.look(start + 0.02, surface_anchor, surface_point)
    plan.fixations.look(at_s + 0.05, scrubber, tip_local)
    other = "L" if side == "R" else "R"
    holds_target = (
        target in performer.roles.movables
        and plan.holding[other] < 0
        and rng.random() < performer.actor.both_hands_scrub
    )
    if holds_target:
        _hold_the_scrubbed_object(performer, other, target, start + 0.1, base)
    plan.poses[scrubber] = plan.objects[scrubber].pieces[-1].end_pose
    if holds_target:
        performer.let_go(target, end, "scrubbing")
    performer.segment(start, end, "scrubbing")


def _hold_the_scrubbed_object(performer: Performer, side: str, obj: int, onset: float, base: FloatArray) -> None:
    """The other hand takes hold of the object being scrubbed (the cup), which stays put."""
    hand = performer.plan.hands[side]
    pose = performer.plan.poses[obj]
    support = performer.plan.support[obj]
    floor_z = performer.plan.poses[support][2] + performer.sizes[support][2] / 2 if support >= 0 else pose[2]
    grasp = side_grasp(pose, performer.sizes[obj], performer.shoulder(base, side), floor_z)
    begin = hand.pose_at(onset, performer)
    grasp_s = onset + performer.movement_s(float(np.linalg.norm(grasp[:3] - begin[:3])), 0.06)
    hand.add(HandMove(onset, grasp_s, begin, grasp, 0.03))
    hand.add(HandAttached(grasp_s, obj, offset_in(pose, grasp)))
    performer.plan.holding[side], performer.plan.at_rest[side] = obj, False
    performer.event(grasp_s, "grasp", obj, (side,), "scrubbing")
