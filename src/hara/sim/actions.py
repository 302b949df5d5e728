"""The actor carrying out instructions: reaching, placing, pouring, drinking, lids, scrubbing.

A :class:`Performer` plans the motion of each activity as pieces on the timelines of a
:class:`Plan` (see :mod:`hara.sim.tracks`), together with the gaze fixations, the labeled
segments and the grasp and release events. Segment boundaries follow thesis 3.3.1: a reach
starts when the gaze moves to the object or the body starts toward it and ends at the grasp;
the transport of an object belongs to the activity that follows the reach; placing ends when
the hand lets go.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import transform_points
from hara.sim.actor import Body
from hara.sim.motion import (
    UP,
    fitts_duration_s,
    lift_for,
    wrap_angle,
)
from hara.sim.scenario import ActorSpec, Scenario
from hara.sim.tracks import (
    BODY_ANCHOR,
    WORLD_ANCHOR,
    BasePath,
    Fixations,
    HandAttached,
    HandHold,
    HandMove,
    HandRest,
    HandTrack,
    LidTrack,
    ObjectTrack,
    Transport,
    base_poses,
)
from hara.sim.world import (
    SceneRoles,
    bimanual_grasps,
    facing_yaw,
    footprint_radius,
    layout_tables,
    lid_grasp,
    offset_in,
    sample_placement,
    scrubber_grasp,
    side_grasp,
    standing_spot,
)

FloatArray = NDArray[np.float64]

#: Time the eyes take to jump to a new target (the saccade), seconds.
SACCADE_S = 0.04
SIDES = ("L", "R")


@dataclass(frozen=True)
class SimEvent:
    """A grasp or a release in the simulated session (ground truth for tests).

    Attributes
    ----------
    time_s : float
    kind : {"grasp", "release"}
    object_index : int
    object : str
    hands : tuple of str
        "L", "R" or both.
    activity : str
        The label of the segment that the event ends (a grasp ends a reaching).
    """

    time_s: float
    kind: str
    object_index: int
    object: str
    hands: tuple[str, ...]
    activity: str


@dataclass
class Plan:
    """Everything the script has planned so far (copied whole for a rollback)."""

    base: BasePath
    objects: list[ObjectTrack]
    lids: dict[int, LidTrack]
    hands: dict[str, HandTrack]
    holding: dict[str, int]
    at_rest: dict[str, bool]
    poses: FloatArray
    support: list[int]
    table_at: int
    tip_sign: dict[int, float]
    bag: list[str] = field(default_factory=list)
    fixations: Fixations = field(default_factory=Fixations)
    segments: list[tuple[float, float, str]] = field(default_factory=list)
    events: list[SimEvent] = field(default_factory=list)
    time_s: float = 0.0

    def forget_before(self, time_s: float) -> None:
        """Drop the motion and fixations that no frame from ``time_s`` on needs.

        Rendering from ``time_s`` on gives the same frames as before; a session made in
        chunks calls it as it goes, so the plan of an endless session stays small.
        """
        self.base.forget_before(time_s)
        for track in self.objects:
            track.forget_before(time_s)
        for lid in self.lids.values():
            lid.forget_before(time_s)
        for hand in self.hands.values():
            hand.forget_before(time_s)
        self.fixations.forget_before(time_s)


class Performer:
    """Plans the actor's motion for each activity on a :class:`Plan`.

    Parameters
    ----------
    scenario : Scenario
    actor : ActorSpec
    rng : numpy.random.Generator
    """

    def __init__(self, scenario: Scenario, actor: ActorSpec, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.actor = actor
        self.body = Body.from_height(actor.height_m)
        self.rng = rng
        self.scene = scenario.scene
        self.roles = SceneRoles.from_scene(self.scene)
        self.sizes = self.scene.sizes
        self.table_poses = layout_tables(self.scene, scenario.layout)
        self.plan = self._initial_plan()

    # ----------------------------------------------------------------------------------
    # What hand tracks ask about the scene (the PoseSource protocol)

    def base_poses_at(self, times_s: FloatArray) -> FloatArray:
        return base_poses(self.plan.base.at(times_s))

    def rest_hand_in_base(self, side: str) -> FloatArray:
        return self.body.rest_hand_in_base(side)

    def object_pose_at(self, index: int, time_s: float) -> FloatArray:
        lid = self.plan.lids.get(index)
        if lid is None:
            return self.plan.objects[index].pose_at(time_s)
        base = self.plan.objects[lid.base_index].pose_at(time_s)
        return lid.poses(np.array([time_s]), base[None])[0]

    def supports_anything(self, index: int) -> bool:
        return index in self.plan.support

    def rests_on(self, index: int, carrier: int) -> bool:
        """Whether ``index`` rests (directly or through others) on ``carrier``."""
        current = self.plan.support[index]
        while current >= 0:
            if current == carrier:
                return True
            current = self.plan.support[current]
        return False

    def is_open(self, container: int) -> bool:
        for track in self.plan.lids.values():
            if track.base_index == container:
                return track.angle > 0.5
        return True

    def _others_on(self, plane: int, exclude: int) -> list[tuple[FloatArray, float]]:
        return [
            (self.plan.poses[k][:3], footprint_radius(self.sizes[k], self.roles.is_lying(k)))
            for k, s in enumerate(self.plan.support)
            if s == plane and k != exclude
        ]

    def free_pose_on(
        self, obj: int, plane: int, *, radius: float | None = None, near: FloatArray | None = None
    ) -> FloatArray | None:
        size = self.sizes[obj] if radius is None else np.array([2 * radius, 0.0, 0.01])
        table = self.root_table(plane)
        return sample_placement(
            self.rng,
            size=size,
            lying=self.roles.is_lying(obj) and radius is None,
            plane_pose=self.plan.poses[plane],
            plane_size=self.sizes[plane],
            is_table=plane in self.roles.tables,
            others=self._others_on(plane, obj),
            actor_yaw=facing_yaw(self.table_poses[table]),
            near=near,
        )

    def root_table(self, index: int) -> int:
        lid = self.plan.lids.get(index)
        current = lid.base_index if lid is not None else index
        while current not in self.table_poses:
            current = self.plan.support[current]
        return current

    # ----------------------------------------------------------------------------------
    # Small helpers

    def uniform(self, bounds: tuple[float, float]) -> float:
        return float(self.rng.uniform(bounds[0], bounds[1]))

    def pause_length(self) -> float:
        timing = self.scenario.timing
        return max(
            timing.pause_min_s, float(self.rng.gamma(timing.pause_shape, timing.pause_mean_s / timing.pause_shape))
        )

    def movement_s(self, distance_m: float, width_m: float) -> float:
        timing = self.scenario.timing
        return fitts_duration_s(
            distance_m,
            width_m,
            intercept_s=timing.fitts_intercept_s,
            slope_s=timing.fitts_slope_s,
            speed=self.actor.speed,
            variability=timing.variability,
            rng=self.rng,
        )

    def shoulder(self, base: FloatArray, side: str) -> FloatArray:
        pose = base_poses(base[None])[0]
        return transform_points(pose, self.body.shoulder_in_base(side))

    def segment(self, start_s: float, end_s: float, label: str) -> None:
        self.plan.segments.append((start_s, end_s, label))
        self.plan.time_s = end_s

    def event(self, time_s: float, kind: str, obj: int, hands: tuple[str, ...], activity: str) -> None:
        self.plan.events.append(SimEvent(time_s, kind, obj, self.scene.objects[obj].name, hands, activity))

    def holders(self, obj: int) -> tuple[str, ...]:
        return tuple(s for s in SIDES if self.plan.holding[s] == obj)

    def go_to(self, start_s: float, table: int, point: FloatArray) -> tuple[float, FloatArray, bool]:
        """Walk to the standing spot for ``point`` if the actor is not there: (arrival, base, walked)."""
        plan = self.plan
        spot = standing_spot(self.table_poses[table], self.sizes[table], point, self.body.standoff_m)
        current = plan.base.latest
        if table == plan.table_at and np.hypot(*(spot[:2] - current[:2])) <= 0.3:
            return start_s, current, False
        timing = self.scenario.timing
        distance = float(np.hypot(*(spot[:2] - current[:2])))
        turn = abs(float(wrap_angle(spot[2] - current[2])))
        duration = (
            0.35 + distance / timing.walk_speed_m_s + turn / np.radians(timing.turn_speed_deg_s)
        ) / self.actor.speed
        duration *= float(np.exp(0.1 * self.rng.standard_normal()))
        plan.base.walk(start_s, start_s + duration, *spot)
        plan.table_at = table
        return start_s + duration, plan.base.latest, True

    def look_ahead_while_walking(self, time_s: float) -> None:
        # Walking, people look at the floor a couple of steps ahead.
        self.plan.fixations.look(time_s, BODY_ANCHOR, np.array([1.4, 0.0, 0.0]))

    def retract(self, side: str, start_s: float, latest_end_s: float | None = None) -> None:
        hand = self.plan.hands[side]
        world = hand.pose_at(start_s, self)
        base = self.base_poses_at(np.array([start_s]))[0]
        start = offset_in(base, world)
        rest = self.body.rest_hand_in_base(side)
        duration = self.movement_s(float(np.linalg.norm(rest[:3] - start[:3])), 0.1)
        if latest_end_s is not None:
            duration = max(0.3, min(duration, latest_end_s - start_s))
        hand.add(HandMove(start_s, start_s + duration, start, rest, 0.0, in_body=True))
        hand.add(HandRest(start_s + duration))
        self.plan.at_rest[side] = True

    def retract_free_hands(
        self, start_s: float, *, keep: tuple[str, ...] = (), latest_end_s: float | None = None
    ) -> None:
        for side in SIDES:
            if side not in keep and self.plan.holding[side] < 0 and not self.plan.at_rest[side]:
                self.retract(side, start_s, latest_end_s)

    def let_go(self, obj: int, time_s: float, activity: str) -> None:
        sides = self.holders(obj)
        for side in sides:
            hand = self.plan.hands[side]
            hand.add(HandHold(time_s, hand.pose_at(time_s, self)))
            self.plan.holding[side] = -1
            self.plan.at_rest[side] = False
        self.event(time_s, "release", obj, sides, activity)

    # ----------------------------------------------------------------------------------
    # Setting up

    def _initial_plan(self) -> Plan:
        count = len(self.scene.objects)
        poses = np.tile(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), (count, 1))
        for index, pose in self.table_poses.items():
            poses[index] = pose
        support = [-1] * count
        tables = list(self.table_poses)
        start_table = tables[int(self.rng.integers(len(tables)))]
        centre = self.table_poses[start_table][:3]
        spot = standing_spot(self.table_poses[start_table], self.sizes[start_table], centre, self.body.standoff_m)
        hands = {side: HandTrack(side) for side in SIDES}
        self.plan = Plan(
            base=BasePath.standing(*spot),
            objects=[],
            lids={},
            hands=hands,
            holding={s: -1 for s in SIDES},
            at_rest={s: True for s in SIDES},
            poses=poses,
            support=support,
            table_at=start_table,
            tip_sign={},
        )
        # Big objects first, so that everything finds a free spot; start over if one does not.
        order = sorted(self.roles.movables, key=lambda i: -footprint_radius(self.sizes[i], self.roles.is_lying(i)))
        for _attempt in range(50):
            for index in order:
                support[index] = -1
            for index in order:
                for table in self.rng.permutation(tables):
                    found = self.free_pose_on(index, int(table))
                    if found is not None:
                        poses[index], support[index] = found, int(table)
                        break
                else:
                    break
            else:
                break
        else:
            raise HaraInputError(
                f"The scene {self.scene.name!r} has no room on its tables for all movable objects within reach."
            )
        self.plan.objects = [ObjectTrack(initial=poses[i].copy()) for i in range(count)]
        for lid, base in self.roles.lids.items():
            obj, base_size = self.scene.objects[lid], self.sizes[base]
            assert obj.lid is not None
            closed = np.array([0.0, 0.0, base_size[2] / 2 + obj.size[2] / 2, 0.0, 0.0, 0.0, 1.0])
            angle = 0.0 if self.rng.random() < 0.5 else np.radians(self.uniform(self.scenario.timing.lid_open_deg))
            self.plan.lids[lid] = LidTrack(
                base_index=base,
                closed_in_base=closed,
                hinge_axis=np.array(obj.lid.hinge_axis),
                hinge_point=np.array(obj.lid.hinge_point),
                key_times_s=[0.0],
                key_angles=[angle],
            )
            poses[lid] = self.object_pose_at(lid, 0.0)
        return self.plan

    # ----------------------------------------------------------------------------------
    # Activities

    def pause(self, duration_s: float, *, avoid: set[int]) -> None:
        """A null segment: the free hands go to rest and the gaze wanders."""
        start = self.plan.time_s
        if duration_s <= 1e-6:
            return
        self.retract_free_hands(start, latest_end_s=start + max(duration_s - 0.05, 0.3))
        self.wander(start, start + duration_s, avoid)
        self.segment(start, start + duration_s, "null")

    def wander(self, start_s: float, end_s: float, avoid: set[int]) -> None:
        """Fixations while idle: glances at objects not about to be used, the table, the room."""
        rng, plan = self.rng, self.plan
        candidates = [i for i in list(self.roles.movables) + list(self.roles.lids) if i not in avoid]
        avoid_points = [plan.poses[i][:3] for i in avoid]
        mean = self.scenario.gaze.fixation_mean_s
        time = start_s + 0.02
        while time < end_s - 0.1:
            choice = rng.random()
            if choice < 0.35 and candidates:
                plan.fixations.look(time, int(rng.choice(candidates)), rng.normal(0.0, 0.02, 3))
            elif choice < 0.7:
                table = plan.table_at
                size = self.sizes[table]
                local = np.array([rng.uniform(-0.4, 0.4) * size[0], rng.uniform(-0.45, 0.2) * size[1], size[2] / 2])
                point = transform_points(self.table_poses[table], local)
                if all(np.linalg.norm(point - p) > 0.2 for p in avoid_points):
                    plan.fixations.look(time, WORLD_ANCHOR, point)
            else:
                ahead = np.array([rng.uniform(1.5, 3.0), rng.uniform(-1.5, 1.5), rng.uniform(0.9, 1.9)])
                plan.fixations.look(time, BODY_ANCHOR, ahead)
            time += float(np.clip(rng.gamma(3.0, mean / 3.0), 0.12, 2.0))

    def grasps(self, obj: int, sides: tuple[str, ...], pose: FloatArray, base: FloatArray) -> dict[str, FloatArray]:
        support = self.plan.support[obj]
        floor_z = self.plan.poses[support][2] + self.sizes[support][2] / 2 if support >= 0 else pose[2]
        if len(sides) == 2:
            return bimanual_grasps(pose, self.sizes[obj], base)
        side = sides[0]
        shoulder = self.shoulder(base, side)
        if obj in self.plan.lids:
            return {side: lid_grasp(pose, self.plan.lids[obj].hinge_point, shoulder)}
        if self.roles.is_lying(obj):
            grasp, tip_sign = scrubber_grasp(pose, self.sizes[obj], shoulder)
            self.plan.tip_sign[obj] = tip_sign
            return {side: grasp}
        return {side: side_grasp(pose, self.sizes[obj], shoulder, floor_z)}

    def reach(self, obj: int, sides: tuple[str, ...]) -> None:
        """Reaching: the gaze lands on the object, the hand(s) move to it and grasp it."""
        plan, gaze = self.plan, self.scenario.gaze
        start = plan.time_s
        target = self.object_pose_at(obj, start)
        walk_start = start + self.uniform((0.05, 0.15))
        arrival, base, walked = self.go_to(walk_start, self.root_table(obj), target[:3])
        self.retract_free_hands(start, keep=sides)
        grasps = self.grasps(obj, sides, target, base)
        distance = max(float(np.linalg.norm(grasps[s][:3] - plan.hands[s].pose_at(start, self)[:3])) for s in sides)
        width = 0.05 if obj in plan.lids else float(min(self.sizes[obj][:2].min(), 0.15))
        movement = self.movement_s(distance, max(width, 0.03))
        lead = self.uniform(gaze.lead_s)
        if walked:
            # The hand starts with the body, in one smooth movement to the object.
            onset = walk_start
            grasp_s = max(arrival + self.uniform((0.15, 0.4)), onset + movement)
            self.look_ahead_while_walking(start)
            landing = max(start + 0.15, grasp_s - lead)
        else:
            if gaze.lead_s[1] > 0:
                grasp_s = start + SACCADE_S + max(lead, movement + self.uniform(self.scenario.timing.reaction_s))
            else:
                grasp_s = start + movement
            onset = grasp_s - movement
            landing = grasp_s - lead
        look_point = -plan.lids[obj].hinge_point if obj in plan.lids else np.zeros(3)
        plan.fixations.look(max(landing - SACCADE_S, start), obj, look_point)
        for side in sides:
            hand = plan.hands[side]
            hand_start = hand.pose_at(onset, self)
            horizontal = float(np.hypot(*(grasps[side][:2] - hand_start[:2])))
            # A lift small against the distance keeps the speed profile to one peak.
            span = float(np.linalg.norm(grasps[side][:3] - hand_start[:3]))
            lift = min(0.02 + 0.06 * min(horizontal, 1.0), 0.15 * span)
            hand.add(HandMove(onset, grasp_s, hand_start, grasps[side], lift))
            hand.add(HandAttached(grasp_s, obj, offset_in(target, grasps[side])))
            plan.holding[side], plan.at_rest[side] = obj, False
        self.event(grasp_s, "grasp", obj, sides, "reaching")
        self.segment(start, grasp_s, "reaching")

    def carry_start(
        self, obj: int, table: int, point: FloatArray, end: FloatArray, width_m: float
    ) -> tuple[float, float, FloatArray, bool]:
        """Walk if needed and time a transport of ``obj`` to ``end``: (start, end time, base, walked)."""
        start = self.plan.time_s
        self.retract_free_hands(start)
        arrival, base, walked = self.go_to(start + self.uniform((0.05, 0.15)), table, point)
        movement = self.movement_s(float(np.linalg.norm(end[:3] - self.plan.poses[obj][:3])), width_m)
        end_s = start + (max(movement, arrival - start + 0.2) if walked else movement)
        return start, end_s, base, walked

    def place(self, obj: int, plane: int, pose: FloatArray, activity: str = "placing") -> None:
        """Placing: carry the object to its pose on the plane, set it down and let go."""
        plan = self.plan
        table = self.root_table(plane)
        start, arrive_s, _, walked = self.carry_start(obj, table, pose[:3], pose, 0.03)
        begin = plan.poses[obj].copy()
        plan.objects[obj].add(Transport(start, arrive_s, begin, pose, lift_for(begin, pose)))
        spot_on_plane = pose[:3] - UP * (pose[2] - plan.poses[plane][2] - self.sizes[plane][2] / 2)
        if walked:
            self.look_ahead_while_walking(start)
            plan.fixations.look(max(start + 0.15, arrive_s - self.uniform((0.5, 0.9))), WORLD_ANCHOR, spot_on_plane)
        else:
            plan.fixations.look(start + 0.02, WORLD_ANCHOR, spot_on_plane)
        release_s = arrive_s + self.uniform(self.scenario.timing.release_s)
        plan.poses[obj], plan.support[obj] = pose, plane
        self.let_go(obj, release_s, activity)
        self.segment(start, release_s, activity)

    def put_down(self, obj: int, origin: tuple[int, FloatArray]) -> None:
        """Placing after using an object: back where it was if the actor is still there."""
        plane, where = origin
        pose = None
        if plane >= 0 and self.root_table(plane) == self.plan.table_at:
            pose = self.free_pose_on(obj, plane, near=where[:3])
        if pose is None:
            plane = self.plan.table_at
            pose = self.free_pose_on(obj, plane)
        if pose is None:
            for plane in self.roles.tables:
                pose = self.free_pose_on(obj, plane)
                if pose is not None:
                    break
        if pose is None:
            plane, pose = origin[0], origin[1]
        self.place(obj, plane, pose)
