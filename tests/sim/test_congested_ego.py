"""The ego in congested SUMO traffic: the human driver on the full vehicle in a queue at
40 veh/km/lane without a collision, and UA from a standstill in a queue (a common real UA case)
labelled and moving the car."""

from __future__ import annotations

import numpy as np
import pytest

from ua_sumo.faults.config import FaultConfig
from ua_sumo.road import CIRCUIT_NAMES, load_road, net_path
from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds, build_stack, run_episode, run_stacks
from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
from ua_sumo.sim.traffic import CAR, TrafficParams
from ua_sumo.sim.world import EgoBody

pytestmark = pytest.mark.sumo

CONGESTED = TrafficParams(density_veh_per_km_lane=40.0, insert_speed_mps=15.0)
"""Above the critical density (about 25 /km/lane): a queue moving at about 15 m/s with the
drivers' stop-and-go waves in it."""


def _congested(road: str, seed: int, duration_s: float):
    params = EpisodeParams(road=road, duration_s=duration_s, ego_start_speed_mps=15.0)
    return run_episode(params, CONGESTED, SumoParams(), EpisodeSeeds.of_episode(seed, 0))


def _check_congested(result, duration_s: float) -> None:
    trace = result.trace
    assert result.collisions == [], result.collisions
    assert trace["time_s"].iloc[-1] == pytest.approx(duration_s, abs=0.05)  # ran to the end
    assert not trace["collision"].any()
    # In the queue: a leader within 60 m most of the time, never closer than a metre.
    gap = trace["leader_gap_m"].to_numpy()
    assert np.nanmin(gap) > 1.0
    assert np.mean(gap < 60.0) > 0.5


def test_human_ego_in_congested_traffic_short():
    _check_congested(_congested("oval_climb", 3, 20.0), 20.0)


@pytest.mark.slow
@pytest.mark.parametrize("road", CIRCUIT_NAMES)
def test_human_ego_in_congested_traffic_ten_minutes(road):
    # 30,000 ticks with 680-860 background vehicles: about 5-6 CPU minutes each (14-37 minutes
    # of wall time on the project's 2-core machine at a load of 3-12). Measured (seed 1, no
    # collision on any): oval_climb min gap 2.2 m, a leader within 60 m 90 % of the time, 1.3 %
    # of the time stopped in the waves, hardest braking -4.27 m/s^2; twisty_rolling 5.9 m,
    # 83 %, never stopped, -3.12 m/s^2; flat_hill 6.3 m, 93 %, never stopped, -3.17 m/s^2.
    _check_congested(_congested(road, 1, 600.0), 600.0)


def _queue_episode(
    faults: FaultConfig, duration_s: float = 8.0, speed_mps: float = 0.0, boxed_in: bool = False
):
    """The ego in a queue behind two cars on flat_hill (light traffic elsewhere, so the test
    stays fast), all at ``speed_mps`` (0: standing); ``boxed_in`` fills the passing lane beside
    and ahead of the ego with cars at the same speed, so the queue cannot be left; its trace."""
    road_name = "flat_hill"
    road = load_road(road_name)
    world = SumoWorld(
        road,
        net_path(road_name),
        TrafficParams(density_veh_per_km_lane=1.0),
        21,
        np.random.default_rng(21),
        SumoParams(),
    )
    params = EpisodeParams(
        road=road_name, duration_s=duration_s, ego_start_speed_mps=speed_mps, ego_start_s_m=300.0
    )
    body = EgoBody()
    with world:
        world.start(ego_s_m=params.ego_start_s_m, duration_s=duration_s + 5.0)
        # Fronts of the queue ahead: 3 m (standing) or 5 m (crawling) from the ego's nose to the
        # first car's back, the same between the cars.
        gap = 3.0 if speed_mps == 0.0 else 5.0
        first = params.ego_start_s_m + 0.5 * body.length_m + gap + CAR.length_m
        queue = [(f"q{k}", s, 0) for k, s in enumerate((first, first + CAR.length_m + gap))]
        if boxed_in:
            queue += [
                (f"p{k}", params.ego_start_s_m - 20.0 + k * (CAR.length_m + gap), 1)
                for k in range(8)
            ]
        for vid, s, lane in queue:
            world.add_vehicle(vid, s, lane, speed_mps, lane_changes=False)
        world.step()
        for vid, _, _ in queue:
            world.command_speed(vid, speed_mps)
        stack = build_stack(params, road, EpisodeSeeds.of_episode(5, 0), 0, faults, None)
        return run_stacks(world, [stack], params)


def test_ua_from_a_standstill_in_a_queue_is_labelled_and_moves_the_car():
    ua = FaultConfig(kind="ua_square", start_s=3.0, square_amplitude=0.4, square_on_s=2.0)
    base = _queue_episode(FaultConfig()).trace
    hit = _queue_episode(ua)
    trace = hit.trace
    # Without the fault the ego waits in the queue.
    assert base["speed_mps"].max() < 0.3 and not base["ua_active"].any()
    assert base["s_m"].iloc[-1] - base["s_m"].iloc[0] < 0.5
    # With it the label is on from the fault's start on (to the contact or the pulse's end) and
    # off before; the car moves off (seed 5: at 3.6 m/s the driver swerves into the passing lane
    # and clears the stopped car by centimetres, a near miss).
    t = trace["time_s"].to_numpy()
    on = trace["ua_active"].to_numpy()
    assert not on[t < 2.98].any()
    during = (t > 3.02) & (t < 4.98)
    assert on[during].all()
    assert trace.loc[during, "speed_mps"].max() > 1.0
    moved = trace["s_m"].iloc[-1] - trace["s_m"].iloc[0]
    assert moved > 1.0
    assert (trace["accel_pedal"] - trace["accel_pedal_cmd"])[during].min() > 0.35


def test_ua_while_crawling_in_a_queue_is_labelled_and_closes_the_gap():
    # Both lanes crawl at 2 m/s, 5 m apart. Without the fault the ego crawls along; with UA of
    # 0.4 from 3 s on it surges into the car ahead within two seconds (seed 5: the driver
    # notices at 3.5 s, brakes, then freezes in shock; contact at 4.8 s at about 6 m/s).
    ua = FaultConfig(kind="ua_square", start_s=3.0, square_amplitude=0.4, square_on_s=2.0)
    base = _queue_episode(FaultConfig(), 10.0, speed_mps=2.0, boxed_in=True)
    hit = _queue_episode(ua, 10.0, speed_mps=2.0, boxed_in=True)
    b, trace = base.trace, hit.trace
    assert base.collisions == [] and not b["ua_active"].any()
    assert b["time_s"].iloc[-1] > 9.9  # ran to the end
    assert (b["lane"] == 0).all()  # boxed in: it stays in the queue
    assert b["speed_mps"].between(1.0, 3.2).all()  # crawling with the queue
    assert b["leader_gap_m"].min() > 3.0
    t = trace["time_s"].to_numpy()
    on = trace["ua_active"].to_numpy()
    assert not on[t < 2.98].any()
    assert on[t > 3.02].all()  # on from the onset to the contact (or the pulse's end)
    after = t > 3.02
    assert (trace["accel_pedal"] - trace["accel_pedal_cmd"])[after].min() > 0.35
    assert trace.loc[after, "speed_mps"].max() > 4.5  # more than twice the queue's speed
    # The gap the driver kept without the fault closes within two seconds of the onset: to a
    # contact with the car ahead, labelled as UA.
    assert trace["leader_gap_m"].min() < 1.0
    assert hit.collisions and all(":q0:" in c for c in hit.collisions), hit.collisions
    assert float(hit.collisions[0].split(":")[0]) < 5.0
    assert trace["ua_active"].iloc[-1]
