"""A scripted world without SUMO: a lead car replaying a known trajectory on a straight road.

The car-following data sets of section 2.2 (``ua_sumo.datasets.car_following``) and the
normal-driving checks run the egos behind such a lead through the same loop as the SUMO
episodes (``ua_sumo.sim.loop``). The road is straight, flat and two lanes wide; every car drives
in the inner lane. Each ego sees as its leader the nearest car ahead (the lead or another ego)
and as its follower the nearest one behind, with bumper-to-bumper gaps, so several egos form a
platoon behind the lead. A contact is a gap of zero or less after a step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from functools import lru_cache

import numpy as np
import pandas as pd

from ua_sumo.road import GradeProfile, GradeSection, Road, RoadDesign, Straight, build_road
from ua_sumo.signals import DriverCommand, EgoPose, Neighbour, PlantOutput, WorldSnapshot
from ua_sumo.sim.world import Collision, EgoBody, VehicleBox

LEAD_ID = "lead"


@lru_cache(maxsize=8)
def straight_road(length_m: float, speed_limit_mps: float = 36.0) -> Road:
    """A straight, flat, open two-lane road of ``length_m`` starting at s = 0."""
    design = RoadDesign(
        name="straight",
        description="straight flat two-lane road of the scripted worlds",
        plan=(Straight(length_m),),
        profile=GradeProfile((GradeSection(None, 0.0),)),
        speed_limit_mps=speed_limit_mps,
        closed=False,
    )
    return build_road(design, step_m=5.0)


class LeadTraceWorld:
    """A lead car whose front bumper and speed are given at every tick (implements
    ``ua_sumo.sim.world.World``).

    ``lead_front_m[k]`` and ``lead_speed_mps[k]`` are the lead's front-bumper position along the
    road [m] and speed [m/s] at time ``k * step_s``, for k = 0 .. n (one more than the ticks).
    ``free_road`` makes the same world without a lead."""

    def __init__(
        self,
        lead_front_m: np.ndarray,
        lead_speed_mps: np.ndarray,
        lead_length_m: float,
        step_s: float,
        road: Road | None = None,
    ) -> None:
        self.lead_front_m = np.asarray(lead_front_m, float)
        self.lead_speed_mps = np.asarray(lead_speed_mps, float)
        if self.lead_front_m.shape != self.lead_speed_mps.shape or self.lead_front_m.ndim != 1:
            raise ValueError("lead positions and speeds must be 1-D arrays of one length")
        if not (np.isfinite(self.lead_front_m).all() and np.isfinite(self.lead_speed_mps).all()):
            raise ValueError("lead positions and speeds must be finite")
        self.lead_length_m = float(lead_length_m)
        self.step_s = float(step_s)
        # Room for an ego that leaves the lead behind (past it after a contact) at 45 m/s.
        length = float(self.lead_front_m.max()) + self.ticks * self.step_s * 45.0 + 500.0
        self.road = road or straight_road(math.ceil(length / 100.0) * 100.0)
        self.k = 0
        self.time_s = 0.0
        self.has_lead = True
        self._egos: dict[str, tuple[EgoPose, float, EgoBody]] = {}

    @classmethod
    def free_road(cls, ticks: int, step_s: float, length_m: float = 20_000.0) -> LeadTraceWorld:
        """A straight road of ``length_m`` with no lead, for ``ticks`` ticks."""
        world = cls(np.zeros(ticks + 1), np.zeros(ticks + 1), 0.0, step_s, straight_road(length_m))
        world.has_lead = False
        return world

    @property
    def ticks(self) -> int:
        """How many ticks the lead's trajectory covers."""
        return len(self.lead_front_m) - 1

    def lead_accel_mps2(self, k: int) -> float:
        """The lead's acceleration over tick ``k`` [m/s^2]."""
        k = min(k, self.ticks - 1)
        return float(self.lead_speed_mps[k + 1] - self.lead_speed_mps[k]) / self.step_s

    # ------------------------------------------------------------------ World

    def add_ego(self, ego_id: str, pose: EgoPose, body: EgoBody) -> None:
        if ego_id in self._egos or ego_id == LEAD_ID:
            raise ValueError(f"ego {ego_id!r} already exists")
        self._egos[ego_id] = (pose, 0.0, body)

    def begin(self) -> None:
        pass

    def _cars(self) -> list[tuple[str, float, float, float, float]]:
        """(id, front, rear, speed, accel) of every car now."""
        k = self.k
        front = float(self.lead_front_m[k])
        cars = []
        if self.has_lead:
            cars.append(
                (
                    LEAD_ID,
                    front,
                    front - self.lead_length_m,
                    float(self.lead_speed_mps[k]),
                    self.lead_accel_mps2(k),
                )
            )
        for ego_id, (pose, accel, body) in self._egos.items():
            half = 0.5 * body.length_m
            cars.append((ego_id, pose.s_m + half, pose.s_m - half, pose.speed_mps, accel))
        return cars

    def snapshots(self) -> dict[str, WorldSnapshot]:
        cars = self._cars()
        out = {}
        for ego_id, (pose, accel, _) in self._egos.items():
            me = next(c for c in cars if c[0] == ego_id)
            leader = follower = None
            for other in cars:
                if other[0] == ego_id:
                    continue
                ahead = other[1] >= me[1]  # its front is ahead of ours (overlap: a contact)
                gap = other[2] - me[1] if ahead else me[2] - other[1]
                near = Neighbour(other[0], gap, other[3], other[4], 0, other[1] - other[2])
                if ahead and (leader is None or gap < leader.gap_m):
                    leader = near
                elif not ahead and (follower is None or gap < follower.gap_m):
                    follower = near
            point = self.road.at(pose.s_m)
            out[ego_id] = WorldSnapshot(
                time_s=self.time_s,
                ego_id=ego_id,
                pose=pose,
                accel_mps2=accel,
                lane_index=self.road.lane_of(pose.lateral_m),
                grade=point.grade,
                curvature_1pm=point.curvature_1pm,
                speed_limit_mps=self.road.speed_limit_mps,
                lane_width_m=self.road.lane_width_m,
                leader=leader,
                follower=follower,
                adjacent_lane_index=1,
                adjacent_leader=None,
                adjacent_follower=None,
                sumo_speed_mps=pose.speed_mps,
                sumo_lane_index=0,
            )
        return out

    def set_poses(self, poses: Mapping[str, tuple[EgoPose, float]]) -> None:
        for ego_id, (pose, accel) in poses.items():
            if ego_id not in self._egos:
                raise KeyError(f"unknown ego vehicle id {ego_id!r}")
            if not (math.isfinite(pose.s_m) and math.isfinite(pose.speed_mps)):
                raise ValueError(f"ego {ego_id!r} pose is not finite: {pose}")
            self._egos[ego_id] = (pose, accel, self._egos[ego_id][2])

    def step(self) -> None:
        if self.k >= self.ticks:
            raise RuntimeError(f"the lead's trajectory ends after {self.ticks} ticks")
        self.k += 1
        self.time_s = self.k * self.step_s

    def gap_m(self, ego_id: str) -> float:
        """Bumper-to-bumper gap from the ego to the car ahead of it now [m] (the snapshot's
        leader gap, without building the snapshots)."""
        cars = self._cars()
        me = next(c for c in cars if c[0] == ego_id)
        ahead = [o[2] - me[1] for o in cars if o[0] != ego_id and o[1] >= me[1]]
        return min(ahead) if ahead else math.inf

    def collisions(self, ego_id: str) -> list[Collision]:
        cars = self._cars()
        me = next(c for c in cars if c[0] == ego_id)
        hits = []
        for other in cars:
            # Touching or overlapping: no positive gap on either side.
            if other[0] != ego_id and other[2] - me[1] <= 0.0 and me[2] - other[1] <= 0.0:
                hits.append(Collision(self.time_s, ego_id, other[0], "scripted"))
        return hits

    def vehicle_boxes(self) -> dict[str, VehicleBox]:
        boxes = {}
        for vid, front, rear, _, _ in self._cars():
            centre = 0.5 * (front + rear)
            x, y, z, heading, _, _ = self.road.frame_at(centre, self.road.lane_lateral_m(0))
            boxes[vid] = (x, y, z, heading, front - rear, 1.8)
        return boxes


class ReplayDriver:
    """A driver that replays its controls open loop: ``command_at(time_s)`` gives the command
    of the tick starting at ``time_s`` (a scripted test input, or a recorded driver's pedals and
    steering replayed so that two runs differ only by what acts after the driver)."""

    def __init__(self, command_at: Callable[[float], DriverCommand]) -> None:
        self.command_at = command_at

    @classmethod
    def from_trace(cls, trace: pd.DataFrame) -> ReplayDriver:
        """Replay the driver columns (``accel_pedal_cmd``, ``brake_pedal_cmd``,
        ``steering_wheel_rad``) of a recorded trace, each row at the start time of its tick."""
        step = float(trace["time_s"].diff().median())
        starts = trace["time_s"].to_numpy() - step
        cols = trace[["accel_pedal_cmd", "brake_pedal_cmd", "steering_wheel_rad"]].to_numpy()

        def command_at(time_s: float) -> DriverCommand:
            i = int(np.clip(np.searchsorted(starts, time_s + 1e-9 * step) - 1, 0, len(cols) - 1))
            a, b, sw = cols[i]
            return DriverCommand(float(a), float(b), float(sw))

        return cls(command_at)

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        pass

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        return self.command_at(snapshot.time_s)
