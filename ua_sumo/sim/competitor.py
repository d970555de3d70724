"""The lane-change competitor C answers through SUMO (section 3.3.2, issue 4 item 6).

While the ego's driver changes lanes towards a lane with a SUMO car following in it, that car
is the competitor C of the Stackelberg game (Fig. 3.7): it answers the ego by the follower's
best response of eq. 3.28 (``ua_sumo.drivers.lane_change.CompetitorPolicy``), with its own
aggressiveness q and with the car ahead in each lane (A in the target lane, B in the ego's
lane) as constraints. Its acceleration reaches SUMO as a speed command, ``v + a dt`` each step;
when the encounter ends SUMO's car-following model gets the car back.

Encounter bookkeeping, one step (the runner calls ``step`` right after the driver decided):

* active: the driver's ``last_decision`` says ``changing`` and its ``target_lane`` is not yet
  the lane of the ego's centre, and the snapshot has a follower in that lane
  (``adjacent_follower``). That follower is C.
* ends, C released: ``done`` when the ego's centre has crossed into the target lane (the
  driver commits and stops negotiating, C follows it by SUMO's car following), ``aborted``
  when the driver no longer changes (it yields or gives up: Appendix C, Fig. C-3/C-4),
  ``lost`` when another car (or none) is now the follower in the target lane.

Aggressiveness (Fig. 3.14): q ~ N(0, 1) in population standard deviations, drawn once per SUMO
vehicle id and kept for the episode. Each id gets its own generator, seeded from one number
drawn from the generator passed in and the id's bytes, so a car's q does not depend on the
order in which the cars meet the ego.

SUMO keeps its own limits on a commanded speed: the vType's ``accel`` and ``decel`` bound the
change per step (2.6 and 4.5 m/s^2 for the background car class, measured in the tests), and
SUMO still keeps C safe behind the ego once the ego's body reaches into C's lane. The game's
grid (-6..4 m/s^2, Table 3.1) is therefore wider than what a SUMO car can do.

Only the boundary's public methods are used (``command_speed``, ``release``, ``egos``,
``params.step_s``); positions come from the snapshot's gaps, so no extra SUMO query is needed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.random import Generator

from ua_sumo.drivers.aggressiveness import sample_q
from ua_sumo.drivers.game import Car, GameParams
from ua_sumo.drivers.lane_change import CompetitorPolicy, lane_centre_m
from ua_sumo.drivers.steering import SteeringParams
from ua_sumo.signals import Neighbour, WorldSnapshot

EndReason = Literal["done", "aborted", "lost"]


@dataclass(frozen=True, slots=True)
class CompetitorParams:
    """How the SUMO competitor plays the lane-change game (section 3.3.2)."""

    game: GameParams = field(default_factory=GameParams)
    """The game (grid, payoffs, the map q -> beta); the same as the ego's by default."""
    lane_change_duration_s: float = SteeringParams().lane_change_duration_s
    """T_s of eq. 3.11 that C assumes for the ego's change [s]."""
    min_horizon_s: float = 0.5
    """Floor on T_cl near the end of a change (as the ego's driver, LateralParams) [s]."""

    def __post_init__(self) -> None:
        for name in ("lane_change_duration_s", "min_horizon_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"CompetitorParams.{name} must be positive, got {v}")


@dataclass(frozen=True, slots=True)
class Encounter:
    """The encounter in progress."""

    competitor_id: str
    aggressiveness_q: float
    started_s: float
    """Simulation time of the first answer [s]."""
    accel_mps2: float
    """C's acceleration by the game this step (before SUMO's own limits) [m/s^2]."""
    speed_cmd_mps: float
    """Speed commanded to SUMO for the next step [m/s]."""


@dataclass(frozen=True, slots=True)
class EncounterRecord:
    """A finished encounter."""

    competitor_id: str
    aggressiveness_q: float
    started_s: float
    ended_s: float
    reason: EndReason
    min_accel_mps2: float
    """Lowest acceleration C chose during the encounter [m/s^2]."""
    max_accel_mps2: float
    """Highest acceleration C chose [m/s^2]."""


class CompetitorWorld(Protocol):
    """What the controller needs of the world (``SumoWorld`` has it; tests use a fake)."""

    egos: Mapping[str, object]
    params: object

    def command_speed(self, vehicle_id: str, speed_mps: float) -> None: ...

    def release(self, vehicle_id: str) -> None: ...


def _car_relative(n: Neighbour, ego_length_m: float, ahead: bool) -> Car:
    """A neighbour as a game car (the values of a ``CarState``), its centre relative to the
    ego's centre (ego at s = 0)."""
    offset = n.gap_m + 0.5 * (ego_length_m + n.length_m)
    return (float(offset if ahead else -offset), float(max(n.speed_mps, 0.0)),
            float(n.accel_mps2), float(n.length_m))  # fmt: skip


def _ego_length_m(world: CompetitorWorld, ego_id: str) -> float:
    try:
        return float(world.egos[ego_id].body.length_m)
    except KeyError:
        raise KeyError(f"unknown ego vehicle id {ego_id!r}") from None


class CompetitorController:
    """A ``Responder``: the SUMO follower in the ego's target lane answers by the game."""

    def __init__(
        self,
        rng: Generator,
        params: CompetitorParams | None = None,
        aggressiveness: Mapping[str, float] | None = None,
    ) -> None:
        """``aggressiveness`` fixes q for given vehicle ids (scripted scenarios); every other
        car draws its q from the population (Fig. 3.14)."""
        self.params = params or CompetitorParams()
        self._root_seed = int(rng.integers(0, 2**63))
        self._q: dict[str, float] = {}
        for vid, q in (aggressiveness or {}).items():
            if not math.isfinite(q):
                raise ValueError(f"aggressiveness of {vid!r} must be finite, got {q}")
            self._q[vid] = float(q)
        self._policies: dict[str, CompetitorPolicy] = {}
        self.encounter: Encounter | None = None
        self._lo = math.inf
        self._hi = -math.inf
        self.history: list[EncounterRecord] = []
        """Finished encounters, oldest first."""

    # ------------------------------------------------------------------ public

    def aggressiveness_of(self, vehicle_id: str) -> float:
        """q of a SUMO vehicle, drawn on first use and kept for the episode."""
        q = self._q.get(vehicle_id)
        if q is None:
            seq = np.random.SeedSequence(self._root_seed, spawn_key=tuple(vehicle_id.encode()))
            q = sample_q(np.random.default_rng(seq), self.params.game.aggressiveness)
            self._q[vehicle_id] = q
        return q

    @property
    def competitor_id(self) -> str:
        """Id of the car answering now ('' when none)."""
        return "" if self.encounter is None else self.encounter.competitor_id

    def trace_row(self) -> dict[str, object]:
        """Encounter state for a trace row."""
        e = self.encounter
        return {
            "competitor_id": "" if e is None else e.competitor_id,
            "competitor_q": math.nan if e is None else e.aggressiveness_q,
            "competitor_accel_cmd_mps2": math.nan if e is None else e.accel_mps2,
        }

    def step(self, world: CompetitorWorld, snapshot: WorldSnapshot, driver: object) -> None:
        """Answer the ego's lane change of this step, or end the encounter."""
        decision = getattr(driver, "last_decision", None)
        target = None
        if decision is not None and decision.changing:
            target = int(decision.target_lane)
        if target is None or target == snapshot.lane_index:
            if self.encounter is not None:
                self._end(world, snapshot.time_s, "aborted" if target is None else "done")
            return
        if snapshot.adjacent_lane_index != target:
            raise ValueError(
                f"target lane {target} is neither the ego's lane {snapshot.lane_index} nor the "
                f"adjacent lane {snapshot.adjacent_lane_index}"
            )
        comp = snapshot.adjacent_follower
        if comp is not None and comp.vehicle_id in world.egos:
            comp = None  # another instrumented car: its own driver decides
        if self.encounter is not None and (comp is None or comp.vehicle_id != self.competitor_id):
            self._end(world, snapshot.time_s, "lost")
        if comp is None:
            return
        a = self._answer(world, snapshot, comp, target)
        dt = float(world.params.step_s)
        v_cmd = max(comp.speed_mps + a * dt, 0.0)
        world.command_speed(comp.vehicle_id, v_cmd)
        started = snapshot.time_s if self.encounter is None else self.encounter.started_s
        if self.encounter is None:
            self._lo, self._hi = math.inf, -math.inf
        self._lo, self._hi = min(self._lo, a), max(self._hi, a)
        q = self.aggressiveness_of(comp.vehicle_id)
        self.encounter = Encounter(comp.vehicle_id, q, started, a, v_cmd)

    def release_all(self, world: CompetitorWorld, time_s: float) -> None:
        """End any encounter (the episode ends): C goes back to SUMO."""
        if self.encounter is not None:
            self._end(world, time_s, "aborted")

    # ------------------------------------------------------------------ internals

    def _policy(self, vehicle_id: str) -> CompetitorPolicy:
        pol = self._policies.get(vehicle_id)
        if pol is None:
            p = self.params
            pol = CompetitorPolicy(
                self.aggressiveness_of(vehicle_id),
                p.game,
                p.lane_change_duration_s,
                p.min_horizon_s,
            )
            self._policies[vehicle_id] = pol
        return pol

    def _answer(
        self, world: CompetitorWorld, snap: WorldSnapshot, comp: Neighbour, target: int
    ) -> float:
        length = _ego_length_m(world, snap.ego_id)
        speed = snap.pose.speed_mps
        if not (math.isfinite(speed) and math.isfinite(snap.accel_mps2)):
            raise ValueError(f"ego {snap.ego_id!r} speed or acceleration is not finite")
        ego = (0.0, float(max(speed, 0.0)), float(snap.accel_mps2), length)
        lw = snap.lane_width_m
        to_go = abs(lane_centre_m(target, lw) - snap.pose.lateral_m)
        a_car = snap.adjacent_leader
        b_car = snap.leader
        return self._policy(comp.vehicle_id).answer(
            _car_relative(comp, length, ahead=False),
            ego,
            True,
            to_go,
            lw,
            _car_relative(a_car, length, ahead=True) if a_car is not None else None,
            _car_relative(b_car, length, ahead=True) if b_car is not None else None,
        )

    def _end(self, world: CompetitorWorld, time_s: float, reason: EndReason) -> None:
        e = self.encounter
        assert e is not None
        world.release(e.competitor_id)
        self.history.append(
            EncounterRecord(
                e.competitor_id, e.aggressiveness_q, e.started_s, time_s, reason, self._lo, self._hi
            )
        )
        self.encounter = None


__all__ = [
    "CompetitorController",
    "CompetitorParams",
    "Encounter",
    "EncounterRecord",
]
