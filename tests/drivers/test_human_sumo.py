"""The human driver in real SUMO traffic on the full vehicle: 2-minute closed-loop episodes on
each circuit at the default traffic (issue 4, items 5, 7-9)."""

import numpy as np
import pytest

from ua_sumo.drivers.human import build_human_driver
from ua_sumo.road import load_road
from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds, run_episode
from ua_sumo.sim.sumo_world import SumoParams
from ua_sumo.sim.traffic import TrafficParams

pytestmark = pytest.mark.sumo

CIRCUITS = ("oval_climb", "twisty_rolling", "flat_hill")
SEED = 1


def _run(
    road: str, seed: int = SEED, duration_s: float = 120.0, traffic: TrafficParams | None = None
):
    seeds = EpisodeSeeds.spawn(np.random.SeedSequence(seed))
    params = EpisodeParams(driver="human", road=road, duration_s=duration_s)
    out = run_episode(params, traffic or TrafficParams(), SumoParams(), seeds)
    # The same draw as the runner's: the driver's true desired speed.
    human = build_human_driver(np.random.default_rng(seeds.driver))
    desired = human.params.desired_speed_factor * load_road(road).speed_limit_mps
    return out, desired


@pytest.fixture(scope="module")
def episodes():
    return {road: _run(road) for road in CIRCUITS}


@pytest.fixture(scope="module")
def light():
    """A nearly free circuit: one car per km and lane."""
    traffic = TrafficParams(density_veh_per_km_lane=1.0)
    return {road: _run(road, duration_s=60.0, traffic=traffic) for road in CIRCUITS}


@pytest.mark.parametrize("road", CIRCUITS)
def test_no_collision_and_full_length(episodes, road):
    out, _ = episodes[road]
    assert out.collisions == []
    assert len(out.trace) == 6000


@pytest.mark.parametrize("road", CIRCUITS)
def test_keeps_its_lane_and_changes_only_by_decision(episodes, road):
    d = episodes[road][0].trace
    lw = 3.6
    target_centre = (d["driver_target_lane"] - 0.5) * lw
    dev = (d["lateral_m"] - target_centre).abs()
    steady = ~d["driver_lane_changing"]
    assert np.percentile(dev[steady], 95) < 0.3
    # Never in the other lane than the one aimed at, unless a lane change is under way.
    wrong = (d["lane"] != d["driver_target_lane"]) & ~d["driver_lane_changing"]
    assert not wrong.any()


@pytest.mark.parametrize("road", CIRCUITS)
def test_returns_from_the_passing_lane(episodes, road):
    d = episodes[road][0].trace
    lane = d["lane"].to_numpy()
    # Section 2.3.2: no staying in the passing lane; back after each overtaking. How long the
    # driver is in the passing lane depends on how busy the inner lane is (with this seed
    # 21-73 % for a driver who wants 34 m/s); the rule is that it goes back whenever the inner
    # lane has room: never more than 3 s in the passing lane with 100 m free ahead and 30 m
    # behind in the inner lane (measured: at most 2.5 s, the lane change itself included).
    left = lane == 1
    ahead = d["adjacent_leader_gap_m"].fillna(np.inf).to_numpy()
    behind = d["adjacent_follower_gap_m"].fillna(np.inf).to_numpy()
    room = left & (ahead > 100.0) & (behind > 30.0)
    longest = run = 0
    for r in room:
        run = run + 1 if r else 0
        longest = max(longest, run)
    assert longest * 0.02 < 3.0
    assert np.count_nonzero(np.diff(lane) == -1) >= 2


@pytest.mark.parametrize("road", CIRCUITS)
def test_brakes_like_a_person(episodes, road):
    d = episodes[road][0].trace
    # The driver's braking: never harder than -4 m/s^2 unless the leader braked hard (the
    # imperfect SUMO drivers sometimes do: -4.5 m/s^2 for 1 s on flat_hill, answered with
    # -4.04), issue 9's rule: harsh braking only in answer to a harsh lead. A leader braked
    # hard when the same car slowed at more than 3 m/s^2 (over 0.2 s) in the 3 s before.
    # The plant's kick-down shift shock (about -5 m/s^2 for 40 ms, no brake pressed) is not
    # the driver's.
    same = d["leader_id"].eq(d["leader_id"].shift(10))
    lead_accel = (d["leader_speed_mps"].diff(10) / 0.2).where(same)
    harsh_lead = (lead_accel < -3.0).astype(float).rolling(150, min_periods=1).max() > 0
    braking = d["brake_pedal_cmd"] > 0.0
    assert braking.any()
    assert d.loc[braking & ~harsh_lead, "accel_mps2"].min() > -4.0
    # Even in answer to a harsh leader it brakes no harder than the leader did plus 1 m/s^2.
    answering = braking & harsh_lead
    if answering.any():
        assert d.loc[answering, "accel_mps2"].min() > lead_accel.min() - 1.0


@pytest.mark.parametrize("road", CIRCUITS)
def test_speed_sane_on_a_free_circuit(light, road):
    out, desired = light[road]
    d = out.trace
    assert out.collisions == []
    assert d["speed_mps"].min() > 15.0  # no stops
    free = d["leader_gap_m"].isna() | (d["leader_gap_m"] > 150.0)
    free &= (d["grade"].abs() < 0.03) & (d["time_s"] > 15.0)  # 25 m/s at the start
    assert free.mean() > 0.1
    assert abs(d.loc[free, "speed_mps"].mean() - desired) < 0.15 * desired


def test_same_seed_identical_other_seed_different():
    a, _ = _run("flat_hill", 7, 20.0)
    b, _ = _run("flat_hill", 7, 20.0)
    c, _ = _run("flat_hill", 8, 20.0)
    cols = ["s_m", "lateral_m", "speed_mps", "accel_pedal_cmd", "steering_wheel_rad"]
    np.testing.assert_array_equal(a.trace[cols].to_numpy(), b.trace[cols].to_numpy())
    assert not np.array_equal(a.trace["speed_mps"].to_numpy(), c.trace["speed_mps"].to_numpy())
