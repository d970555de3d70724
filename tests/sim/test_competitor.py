"""Bookkeeping of the SUMO competitor controller, against a fake world (no SUMO)."""

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from ua_sumo.drivers.game import CarState
from ua_sumo.drivers.lane_change import CompetitorPolicy, LateralDecision, lane_centre_m
from ua_sumo.signals import EgoPose, Neighbour, WorldSnapshot
from ua_sumo.sim.competitor import CompetitorController, CompetitorParams
from ua_sumo.sim.sumo_world import EgoBody

LW = 3.6
DT = 0.02
EGO_LEN = EgoBody().length_m


class FakeWorld:
    """Records speed commands and releases like SumoWorld's public methods."""

    def __init__(self):
        self.egos = {"ego": SimpleNamespace(body=EgoBody())}
        self.params = SimpleNamespace(step_s=DT)
        self.commands: list[tuple[str, float]] = []
        self.released: list[str] = []

    def command_speed(self, vehicle_id, speed_mps):
        if vehicle_id in self.egos:
            raise KeyError(vehicle_id)
        self.commands.append((vehicle_id, speed_mps))

    def release(self, vehicle_id):
        self.released.append(vehicle_id)


@dataclass
class FakeDriver:
    last_decision: LateralDecision | None = None

    def set(self, changing: bool, target_lane: int) -> None:
        self.last_decision = LateralDecision(0.0, target_lane, changing, None, False)


def _nb(vid, gap, speed=27.0, lane=1, accel=0.0):
    return Neighbour(vid, gap, speed, accel, lane, 4.7)


def _snap(t=0.0, lane=0, lateral=None, adj_follower=None, adj_leader=None, leader=None):
    lat = lane_centre_m(lane, LW) if lateral is None else lateral
    return WorldSnapshot(
        time_s=t,
        ego_id="ego",
        pose=EgoPose(100.0, lat, 0.0, 25.0),
        accel_mps2=0.0,
        lane_index=lane,
        grade=0.0,
        curvature_1pm=0.0,
        speed_limit_mps=30.0,
        lane_width_m=LW,
        leader=leader,
        follower=None,
        adjacent_lane_index=1 - lane,
        adjacent_leader=adj_leader,
        adjacent_follower=adj_follower,
        sumo_speed_mps=25.0,
        sumo_lane_index=lane,
    )


def _controller(seed=3, **fixed):
    return CompetitorController(np.random.default_rng(seed), aggressiveness=fixed or None)


def test_no_encounter_without_a_lane_change_or_without_a_follower():
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    ctl.step(world, _snap(adj_follower=_nb("c1", 10.0)), driver)  # no decision at all
    driver.set(changing=False, target_lane=0)
    ctl.step(world, _snap(adj_follower=_nb("c1", 10.0)), driver)  # keeps its lane
    driver.set(changing=True, target_lane=1)
    ctl.step(world, _snap(adj_follower=None), driver)  # changing, nobody behind
    assert world.commands == [] and world.released == [] and ctl.competitor_id == ""
    assert math.isnan(ctl.trace_row()["competitor_q"])


def test_target_lane_follower_becomes_competitor_and_gets_the_game_answer():
    world, driver = FakeWorld(), FakeDriver()
    ctl = _controller(c1=-1.5)
    driver.set(changing=True, target_lane=1)
    c = _nb("c1", 12.0, speed=27.0, accel=0.2)
    a = _nb("a1", 150.0, speed=28.0)
    ctl.step(world, _snap(adj_follower=c, adj_leader=a), driver)
    assert ctl.competitor_id == "c1"
    ((vid, v_cmd),) = world.commands
    assert vid == "c1"
    # The command is C's speed plus one step of the game's answer (the follower of 3.28),
    # with positions from the gaps: C's centre 12 + (4.8 + 4.7) / 2 behind the ego's.
    to_go = abs(lane_centre_m(1, LW) - lane_centre_m(0, LW))
    expected = CompetitorPolicy(-1.5).accel(
        CarState(-(12.0 + 0.5 * (EGO_LEN + 4.7)), 27.0, 0.2, 4.7),
        CarState(0.0, 25.0, 0.0, EGO_LEN),
        True,
        to_go,
        LW,
        CarState(150.0 + 0.5 * (EGO_LEN + 4.7), 28.0, 0.0, 4.7),
    )
    assert v_cmd == pytest.approx(27.0 + expected * DT, abs=1e-12)
    assert ctl.encounter.accel_mps2 == pytest.approx(expected)
    assert ctl.trace_row()["competitor_id"] == "c1"


def test_timid_competitor_yields_and_aggressive_one_does_not():
    # C close behind and alongside the ego's rear: the timid one brakes, the aggressive one
    # accelerates to hold its space (Fig. 3.8-3.9, Appendix C).
    answers = {}
    for q in (-1.5, 1.5):
        world, driver, ctl = FakeWorld(), FakeDriver(), _controller(c1=q)
        driver.set(changing=True, target_lane=1)
        ctl.step(world, _snap(adj_follower=_nb("c1", 8.0, speed=27.0)), driver)
        answers[q] = ctl.encounter.accel_mps2
    assert answers[-1.5] < 0.0 < answers[1.5]


def test_release_when_ego_crosses_into_target_lane():
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    driver.set(changing=True, target_lane=1)
    ctl.step(world, _snap(t=0.0, adj_follower=_nb("c1", 15.0)), driver)
    # The ego's centre crossed: target lane is its own lane now, C follows it there.
    ctl.step(world, _snap(t=0.02, lane=1, lateral=0.3), driver)
    assert world.released == ["c1"] and ctl.encounter is None
    (rec,) = ctl.history
    assert (rec.competitor_id, rec.reason, rec.started_s, rec.ended_s) == ("c1", "done", 0.0, 0.02)
    assert len(world.commands) == 1


def test_release_when_ego_aborts_and_new_encounter_later():
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    driver.set(changing=True, target_lane=1)
    for k in range(3):
        ctl.step(world, _snap(t=k * DT, adj_follower=_nb("c1", 15.0 - k)), driver)
    driver.set(changing=False, target_lane=0)  # the ego yields
    ctl.step(world, _snap(t=3 * DT, adj_follower=_nb("c1", 12.0)), driver)
    assert world.released == ["c1"] and ctl.history[-1].reason == "aborted"
    ctl.step(world, _snap(t=4 * DT, adj_follower=_nb("c1", 11.0)), driver)
    assert world.released == ["c1"] and len(world.commands) == 3  # nothing while yielding
    driver.set(changing=True, target_lane=1)
    ctl.step(world, _snap(t=5 * DT, adj_follower=_nb("c1", 11.0)), driver)
    assert ctl.competitor_id == "c1" and ctl.encounter.started_s == pytest.approx(5 * DT)


def test_other_follower_replaces_competitor_and_old_one_is_released():
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    driver.set(changing=True, target_lane=1)
    ctl.step(world, _snap(t=0.0, adj_follower=_nb("c1", 15.0)), driver)
    ctl.step(world, _snap(t=DT, adj_follower=_nb("c2", 9.0)), driver)
    assert world.released == ["c1"] and ctl.history[-1].reason == "lost"
    assert ctl.competitor_id == "c2" and world.commands[-1][0] == "c2"
    ctl.step(world, _snap(t=2 * DT, adj_follower=None), driver)
    assert world.released == ["c1", "c2"] and ctl.competitor_id == ""
    ctl.release_all(world, 3 * DT)  # nothing left to release
    assert world.released == ["c1", "c2"]


def test_release_all_ends_the_encounter():
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    driver.set(changing=True, target_lane=1)
    ctl.step(world, _snap(adj_follower=_nb("c1", 15.0)), driver)
    ctl.release_all(world, 1.0)
    assert world.released == ["c1"] and ctl.encounter is None


def test_another_ego_is_never_commanded():
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    world.egos["ego2"] = SimpleNamespace(body=EgoBody())
    driver.set(changing=True, target_lane=1)
    ctl.step(world, _snap(adj_follower=_nb("ego2", 15.0)), driver)
    assert world.commands == [] and ctl.encounter is None


def test_aggressiveness_is_per_vehicle_and_independent_of_meeting_order():
    a, b = _controller(seed=11), _controller(seed=11)
    ids = [f"veh{k}" for k in range(400)]
    qa = [a.aggressiveness_of(v) for v in ids]
    qb = [b.aggressiveness_of(v) for v in reversed(ids)][::-1]
    assert qa == qb  # same seed, same q per id, whatever the order
    assert a.aggressiveness_of("veh7") == qa[7]  # kept for the episode
    other = [_controller(seed=12).aggressiveness_of(v) for v in ids[:20]]
    assert other != qa[:20]
    # Drawn from the population of Fig. 3.14: standard normal (clipped at +-3).
    q = np.array(qa)
    assert abs(q.mean()) < 4 / math.sqrt(len(q))
    assert q.std() == pytest.approx(1.0, abs=0.12)
    assert np.abs(q).max() <= 3.0


def test_fixed_aggressiveness_overrides_the_draw():
    ctl = _controller(seed=1, C=2.0)
    assert ctl.aggressiveness_of("C") == 2.0


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="aggressiveness of 'C'"):
        CompetitorController(np.random.default_rng(0), aggressiveness={"C": math.nan})
    with pytest.raises(ValueError, match="min_horizon_s"):
        CompetitorParams(min_horizon_s=0.0)
    world, driver, ctl = FakeWorld(), FakeDriver(), _controller()
    driver.set(changing=True, target_lane=1)
    snap = _snap(adj_follower=_nb("c1", 15.0))
    bad = WorldSnapshot(**{**_asdict(snap), "ego_id": "ghost"})
    with pytest.raises(KeyError, match="ghost"):
        ctl.step(world, bad, driver)
    with pytest.raises(ValueError, match="finite"):
        ctl.step(world, _snap(adj_follower=_nb("c1", math.nan)), driver)


def _asdict(snap):
    return {name: getattr(snap, name) for name in WorldSnapshot.__dataclass_fields__}
