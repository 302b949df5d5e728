"""The recording script of the simulated lab: random instructions with pauses between them.

As in the thesis's recordings (3.3), a script gives random instructions among those that are
possible in the current state of the scene (nothing opens an open box; nothing pours into a
closed one), with pauses between them, and the actor carries them out (see
:mod:`hara.sim.actions`): reaching happens before every manipulation, and an object that was
poured from, drunk from or used for scrubbing is put down afterwards (a placing).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hara.sim.actions import SIDES, Performer, Plan
from hara.sim.manipulations import drink, pour, scrub, turn_lid
from hara.sim.scenario import ActorSpec, Scenario

FloatArray = NDArray[np.float64]

#: Instructions per bag of the script (see :meth:`SessionScript._choose`).
BAG_SIZE = 40


@dataclass(frozen=True)
class Instruction:
    """One instruction of the script.

    Attributes
    ----------
    kind : str
        The activity label: placing, pouring, drinking, opening, closing or scrubbing.
    target : int
        The object the actor grasps (the object to place, the cup, the lid, the scrubber).
    destination : int
        The plane to place on, the container to pour into or the object to scrub; -1 if none.
    pose : ndarray, shape (7,), optional
        The placement pose, or for scrubbing a table the spot to scrub (position only).
    """

    kind: str
    target: int
    destination: int = -1
    pose: FloatArray | None = None

    @property
    def objects(self) -> set[int]:
        return {self.target, self.destination} - {-1}


class SessionScript:
    """Plans one session: the instructions, the actor's motion, the gaze and the labels.

    Parameters
    ----------
    scenario : Scenario
    actor : ActorSpec
    rng : numpy.random.Generator
    duration_s : float
    """

    def __init__(self, scenario: Scenario, actor: ActorSpec, rng: np.random.Generator, duration_s: float) -> None:
        self.scenario = scenario
        self.actor = actor
        self.rng = rng
        self.duration_s = duration_s
        self.performer = Performer(scenario, actor, rng)
        self.roles = self.performer.roles
        self._instruction: Instruction | None = None
        self._begun, self._started, self._retries = False, False, 6

    @property
    def plan(self) -> Plan:
        return self.performer.plan

    # ----------------------------------------------------------------------------------
    # The session

    def run(self) -> Plan:
        """Plan the whole session and return the plan."""
        self.begin()
        while self.duration_s - self.plan.time_s >= 3.0 and self.step():
            pass
        self.performer.pause(self.duration_s - self.plan.time_s, avoid=set())
        return self.plan

    def extend_to(self, time_s: float) -> None:
        """Plan on until the plan reaches ``time_s`` (an endless session: ``duration_s`` is inf).

        Everything planned before ``plan.time_s`` is final: later instructions only add
        motion from their own start on.
        """
        if not self._begun:
            self.begin()
        while self.plan.time_s < time_s:
            self.step()

    def begin(self) -> None:
        """The pause before the first instruction."""
        timing = self.scenario.timing
        self._begun = True
        self._instruction = instruction = self._choose()
        self.performer.pause(
            self.performer.uniform(timing.edge_pause_s), avoid=instruction.objects if instruction else set()
        )

    def step(self) -> bool:
        """Carry out the next instruction (or a pause); False when the session has no room for one."""
        timing, mix = self.scenario.timing, self.scenario.activities
        instruction = self._instruction
        remaining = self.duration_s - self.plan.time_s
        snapshot = copy.deepcopy(self.plan) if remaining < 40.0 else None
        if instruction is None:
            self.performer.pause(self.performer.pause_length(), avoid=set())
        else:
            if self._started and self.rng.random() < mix.pause_probability:
                self.performer.pause(self.performer.pause_length(), avoid=instruction.objects)
            self._execute(instruction)
        if snapshot is not None and self.duration_s - self.plan.time_s < timing.edge_pause_s[0]:
            # The instruction would run past the end: undo it and try a different one.
            self.performer.plan, self._retries = snapshot, self._retries - 1
            if self._retries == 0:
                return False
            self._instruction = self._choose(exclude={"scrubbing"} if self._retries < 4 else set())
            return True
        self._started = True
        self._instruction = self._choose()
        return True

    def _execute(self, instruction: Instruction) -> None:
        kind, target = instruction.kind, instruction.target
        if kind == "placing":
            assert instruction.pose is not None
            self.performer.reach(target, self._sides_for(target))
            self.performer.place(target, instruction.destination, instruction.pose)
        elif kind in ("pouring", "drinking"):
            origin = (self.plan.support[target], self.plan.poses[target].copy())
            self.performer.reach(target, self._sides_for(target, one_hand=True))
            if kind == "pouring":
                pour(self.performer, target, instruction.destination)
            else:
                drink(self.performer, target)
            self.performer.put_down(target, origin)
        elif kind in ("opening", "closing"):
            self.performer.reach(target, self._sides_for(target, one_hand=True))
            turn_lid(self.performer, target, opening=kind == "opening")
        else:
            origin = (self.plan.support[target], self.plan.poses[target].copy())
            self.performer.reach(target, self._sides_for(target, one_hand=True))
            scrub(self.performer, target, instruction.destination, instruction.pose)
            self.performer.put_down(target, origin)

    # ----------------------------------------------------------------------------------
    # Choosing instructions

    def _choose(self, exclude: set[str] | None = None) -> Instruction | None:
        """The next instruction: a random one from the bag that is possible now.

        Drawing from a shuffled bag without replacement (refilled when nothing in it is
        possible) balances the instructions like the thesis's script, whose operator screened
        out impossible ones.
        """
        plan, skip = self.plan, exclude or set()
        for _refill in range(2):
            entries = [i for i, kind in enumerate(plan.bag) if kind not in skip]
            impossible: set[str] = set()
            for j in self.rng.permutation(len(entries)):
                kind = plan.bag[entries[int(j)]]
                if kind in impossible:
                    continue
                instruction = self._instruction_for(kind)
                if instruction is not None:
                    del plan.bag[entries[int(j)]]
                    return instruction
                impossible.add(kind)
            plan.bag.extend(self._new_bag())
        return None

    def _new_bag(self) -> list[str]:
        """Instruction kinds in the proportions of the activity mix (largest-remainder rounding)."""
        weights = {k: w for k, w in self.scenario.activities.weights().items() if w > 0}
        total = sum(weights.values())
        exact = {k: BAG_SIZE * w / total for k, w in weights.items()}
        counts = {k: int(np.floor(v)) for k, v in exact.items()}
        by_remainder = sorted(weights, key=lambda k: counts[k] - exact[k])
        for kind in by_remainder[: BAG_SIZE - sum(counts.values())]:
            counts[kind] += 1
        return [kind for kind, count in counts.items() for _ in range(count)]

    def _instruction_for(self, kind: str) -> Instruction | None:
        plan, roles, rng = self.plan, self.roles, self.rng
        if kind == "placing":
            # Moving an object to another spot of the table it is on is an instruction too.
            pairs = [
                (x, p)
                for x in roles.movables
                for p in roles.planes
                if x != p
                and (p != plan.support[x] or p in roles.tables)
                and not self.performer.supports_anything(x)
                and not self.performer.rests_on(p, x)
            ]
            for k in rng.permutation(len(pairs)):
                obj, plane = pairs[int(k)]
                pose = self.performer.free_pose_on(obj, plane)
                if pose is not None:
                    return Instruction("placing", obj, plane, pose)
            return None
        if kind == "pouring":
            pairs = [
                (c, t) for c in roles.pour_sources for t in roles.pour_targets if c != t and self.performer.is_open(t)
            ]
            if not pairs:
                return None
            cup, container = pairs[int(rng.integers(len(pairs)))]
            return Instruction("pouring", cup, container)
        if kind == "drinking":
            if not roles.drink_sources:
                return None
            return Instruction("drinking", int(rng.choice(roles.drink_sources)))
        if kind in ("opening", "closing"):
            lids = [lid for lid, track in plan.lids.items() if (track.angle < 0.1) == (kind == "opening")]
            if not lids:
                return None
            return Instruction(kind, int(rng.choice(lids)))
        # scrubbing
        options = [(s, t) for s in roles.scrubbers for t in roles.scrub_targets if s != t]
        for k in rng.permutation(len(options)):
            scrubber, target = options[int(k)]
            if target in roles.tables:
                spot = self.performer.free_pose_on(scrubber, target, radius=0.14)
                if spot is None:
                    continue
                return Instruction("scrubbing", scrubber, target, spot)
            return Instruction("scrubbing", scrubber, target)
        return None

    def _sides_for(self, obj: int, *, one_hand: bool = False) -> tuple[str, ...]:
        if not one_hand and obj in self.roles.movable_planes and self.rng.random() < self.actor.both_hands_carry:
            return SIDES
        return ("R",) if self.rng.random() < self.actor.right_hand else ("L",)
