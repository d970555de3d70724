"""The three lane-change encounters of Appendix C (Fig. C-2..C-4) in SUMO.

The ego (red car) drives behind a slow car B in the inner lane and wants to pass; the
competitor C (orange car) follows close behind in the passing lane; A drives far ahead of C.
The ego has a ``LateralDriver`` with the given aggressiveness and a simple longitudinal law
(the game's acceleration while it negotiates, else a speed and gap keeper) on the point-mass
plant; C is a SUMO car answered by ``CompetitorController`` with its own aggressiveness; A and
B are SUMO cars held at constant speed. No other traffic. Positions and speeds are those of
``ua_sumo.drivers.encounter.appendix_c_setups`` (the point-mass version).
"""

import math
from dataclasses import dataclass, field

import libsumo
import numpy as np
import pytest

from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2
from ua_sumo.drivers.encounter import EncounterSetup, appendix_c_setups
from ua_sumo.drivers.lane_change import LateralDriver, LateralParams
from ua_sumo.road import load_road, net_path
from ua_sumo.signals import DriverCommand
from ua_sumo.sim.competitor import CompetitorController
from ua_sumo.sim.episode import Episode, EpisodeParams
from ua_sumo.sim.sumo_world import EgoBody, SumoWorld
from ua_sumo.sim.traffic import CAR, TrafficParams
from ua_sumo.vehicle.point_mass import PointMassParams, PointMassPlant

pytestmark = pytest.mark.sumo

ROAD = "flat_hill"  # flat for the first 650 m: the encounters need no grade
EGO_START_M = 100.0
DURATION_S = 14.0
EGO = EgoBody()


class GameDriver:
    """LateralDriver plus a speed/gap keeper, turned into pedals by inverting the point mass."""

    def __init__(self, q: float, desired_mps: float, time_gap_s: float, plant: PointMassParams):
        self.lateral = LateralDriver(
            LateralParams(ego_length_m=EGO.length_m), q, np.random.default_rng(0)
        )
        self.desired, self.time_gap, self.plant = desired_mps, time_gap_s, plant
        self.last_decision = None

    def reset(self, snapshot, plant):
        self.lateral.reset(snapshot)

    def _keep(self, v, leader):
        a = 0.5 * (self.desired - v)
        if leader is not None:
            a = min(
                a,
                0.2 * (leader.gap_m - 2.0 - self.time_gap * v) + 0.6 * (leader.speed_mps - v),
            )
        return a

    def step(self, snap, plant):
        dec = self.lateral.step(snap, plant, self.desired)
        self.last_decision = dec
        v = snap.pose.speed_mps
        if dec.accel_request_mps2 is not None:
            a = dec.accel_request_mps2
        else:
            a = self._keep(v, snap.leader)
            if dec.changing and dec.target_lane != snap.lane_index:
                a = min(a, self._keep(v, snap.adjacent_leader))
        a = float(np.clip(a, -6.0, 4.0))
        p = self.plant
        gamma = math.atan(snap.grade)
        resist = (
            0.5 * AIR_DENSITY_KGPM3 * p.drag_coefficient * p.frontal_area_m2 * v * v
            + p.rolling_resistance * p.mass_kg * GRAVITY_MPS2 * math.cos(gamma)
            + p.mass_kg * GRAVITY_MPS2 * math.sin(gamma)
        )
        force = p.mass_kg * a + resist
        if force >= 0.0:
            drive = min(p.max_drive_force_n, p.max_drive_power_w / max(v, 1.0))
            return DriverCommand(min(force / drive, 1.0), 0.0, dec.steering_wheel_rad)
        return DriverCommand(0.0, min(-force / p.max_brake_force_n, 1.0), dec.steering_wheel_rad)


@dataclass
class Recorder:
    """A responder that holds A and B at constant speed and records every car each step."""

    start_front_m: dict[str, float]
    speeds: dict[str, float]
    controller: CompetitorController
    rows: list[dict] = field(default_factory=list)

    def step(self, world, snap, driver):
        for vid, v in self.speeds.items():
            world.command_speed(vid, v)
        row = {
            "t": snap.time_s,
            "ego_s": snap.pose.s_m,
            "ego_lat": snap.pose.lateral_m,
            "ego_lane": snap.lane_index,
            "ego_v": snap.pose.speed_mps,
            "changing": driver.last_decision.changing,
            "comp": self.controller.competitor_id,
            "comp_a_cmd": (
                math.nan
                if self.controller.encounter is None
                else self.controller.encounter.accel_mps2
            ),
            "q_hat": driver.lateral.competitor_q_hat,
        }
        for vid, s0 in self.start_front_m.items():
            # Front bumper along the road: the start plus SUMO's odometer (flat and straight
            # here, so the 3-D and plan lengths agree); stored as the centre.
            row[f"{vid}_s"] = s0 + libsumo.vehicle.getDistance(vid) - 0.5 * CAR.length_m
            row[f"{vid}_lane"] = libsumo.vehicle.getLaneIndex(vid)
            row[f"{vid}_v"] = libsumo.vehicle.getSpeed(vid)
            row[f"{vid}_a"] = libsumo.vehicle.getAcceleration(vid)
        self.rows.append(row)


@dataclass
class Outcome:
    rows: dict[str, np.ndarray]
    collisions: list[str]
    controller: CompetitorController

    def first_in_target(self) -> int:
        idx = np.flatnonzero(self.rows["ego_lane"] == 1)
        assert idx.size, "the ego never reached the passing lane"
        return int(idx[0])

    def bumper_gap(self, vid: str) -> np.ndarray:
        """Gap between the ego and ``vid`` along the road, whoever leads [m]."""
        d = np.abs(self.rows[f"{vid}_s"] - self.rows["ego_s"])
        return d - 0.5 * (EGO.length_m + CAR.length_m)


def run_case(setup: EncounterSetup) -> Outcome:
    road = load_road(ROAD)
    world = SumoWorld(
        road,
        net_path(ROAD),
        TrafficParams(density_veh_per_km_lane=0.0),
        seed=5,
        rng=np.random.default_rng(5),
    )
    with world:
        world.start(ego_s_m=EGO_START_M, duration_s=DURATION_S + 5.0)
        fronts = {}
        for vid, car in (
            ("C", setup.competitor),
            ("A", setup.target_leader),
            ("B", setup.origin_leader),
        ):
            front = EGO_START_M + car.s_m + 0.5 * CAR.length_m
            desired = car.desired_speed_mps or car.speed_mps
            world.add_vehicle(
                vid,
                front,
                car.lane,
                car.speed_mps,
                speed_factor=desired / road.speed_limit_mps,
                lane_changes=False,
            )
            fronts[vid] = front
        controller = CompetitorController(
            np.random.default_rng(0), aggressiveness={"C": setup.competitor_q}
        )
        held = {
            "A": setup.target_leader.speed_mps,
            "B": setup.origin_leader.speed_mps,
        }
        recorder = Recorder(fronts, held, controller)
        driver = GameDriver(
            setup.ego_q,
            setup.ego.desired_speed_mps or setup.ego.speed_mps,
            setup.time_gap_s,
            PointMassParams(),
        )
        episode = Episode(world, PointMassPlant(), driver, responders=[controller, recorder])
        out = episode.run(
            EpisodeParams(
                road=ROAD,
                duration_s=DURATION_S,
                ego_start_s_m=EGO_START_M,
                ego_start_speed_mps=setup.ego.speed_mps,
                ego_start_lane=setup.ego.lane,
            )
        )
        assert not out.trace["collision"].any(), out.collisions
    rows = {k: np.array([r[k] for r in recorder.rows]) for k in recorder.rows[0]}
    return Outcome(rows, out.collisions, controller)


@pytest.fixture(scope="module")
def outcomes():
    return {name: run_case(setup) for name, setup in appendix_c_setups().items()}


def _order(o: Outcome, k: int, lane: int) -> list[str]:
    """Cars in ``lane`` at step ``k``, front first."""
    r = o.rows
    cars = [(r["ego_s"][k], "ego")] if r["ego_lane"][k] == lane else []
    cars += [(r[f"{v}_s"][k], v) for v in "ABC" if r[f"{v}_lane"][k] == lane]
    return [name for _, name in sorted(cars, reverse=True)]


def _change_done(o: Outcome) -> int:
    """First step in the passing lane with the change finished."""
    r = o.rows
    k = o.first_in_target()
    return k + int(np.flatnonzero(~r["changing"][k:])[0])


def _min_gap_in_lane(o: Outcome, vid: str, lane: int) -> float:
    """Smallest bumper gap to ``vid`` while the ego's body reaches into ``lane``."""
    lat = o.rows["ego_lat"]
    half = 0.5 * EGO.width_m
    reaches = lat + half > 0.0 if lane == 1 else lat - half < 0.0
    return float(o.bumper_gap(vid)[reaches].min())


@pytest.mark.parametrize("name", list(appendix_c_setups()))
def test_no_collision_and_commands_reach_sumo(outcomes, name):
    o = outcomes[name]
    assert o.collisions == []
    assert _min_gap_in_lane(o, "B", 0) > 5.0
    assert _min_gap_in_lane(o, "A", 1) > 5.0
    # What the game chose for C is what SUMO drove one step later, within the car's limits.
    r = o.rows
    k = np.flatnonzero(np.isfinite(r["comp_a_cmd"][:-1]) & (r["comp"][:-1] == "C"))
    assert k.size
    expected = np.clip(r["comp_a_cmd"][k], -CAR.comfort_decel_mps2, CAR.max_accel_mps2)
    np.testing.assert_allclose(r["C_a"][k + 1], expected, atol=1e-6)


def test_aggressive_ego_changes_ahead_of_timid_competitor(outcomes):
    o = outcomes["aggressive_vs_timid"]
    first = o.controller.history[0]
    assert (first.competitor_id, first.reason) == ("C", "done")  # C answered until the ego crossed
    assert first.max_accel_mps2 < -2.0  # the timid C gave way all along (Fig. C-2)
    assert _order(o, _change_done(o), 1) == ["A", "ego", "C"]
    assert _min_gap_in_lane(o, "C", 1) > 10.0
    # At the end the ego has passed B and is back in the inner lane, C still behind it.
    end = -1
    assert _order(o, end, 0) == ["ego", "B"] and _order(o, end, 1) == ["A", "C"]
    assert o.rows["ego_s"][end] > o.rows["C_s"][end]


def test_timid_ego_yields_and_merges_behind_aggressive_competitor(outcomes):
    o = outcomes["timid_vs_aggressive"]
    r = o.rows
    k = o.first_in_target()
    assert r["ego_v"][:k].min() < r["ego_v"][0] - 5.0  # it slowed down to let C pass (Fig. C-3)
    assert r["C_s"][k] - r["ego_s"][k] > 10.0  # well behind C when it crosses
    assert _order(o, _change_done(o), 1) == ["A", "C", "ego"]
    assert _order(o, -1, 1) == ["A", "C", "ego"]
    assert _min_gap_in_lane(o, "C", 1) > 10.0


def test_less_aggressive_ego_competes_then_yields(outcomes):
    o = outcomes["aggressive_vs_more_aggressive"]
    r = o.rows
    first = o.controller.history[0]
    # The ego starts the change against an assumed normal driver; C answers by accelerating;
    # the ego reads it as aggressive and gives in (Fig. C-4).
    assert r["changing"][0] and first.competitor_id == "C" and first.reason == "aborted"
    assert first.max_accel_mps2 > 0.0
    stop = int(np.flatnonzero(~r["changing"])[0])
    assert r["q_hat"][stop] > 1.0
    k = o.first_in_target()
    assert r["C_s"][k] > r["ego_s"][k]
    assert _order(o, -1, 1) == ["A", "C", "ego"]
    assert _min_gap_in_lane(o, "C", 1) > 10.0
