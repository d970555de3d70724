"""The lateral driver and the Appendix C encounters (scripted, no SUMO)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ua_sumo.drivers.encounter import appendix_c_setups, run_encounter
from ua_sumo.drivers.lane_change import LateralDriver, LateralParams, lane_centre_m
from ua_sumo.signals import EgoPose, Neighbour, PlantOutput, WorldSnapshot

LW = 3.5


@pytest.fixture(scope="module")
def results():
    return {name: run_encounter(setup) for name, setup in appendix_c_setups().items()}


def test_aggressive_ego_changes_ahead_of_timid_competitor(results):
    r = results["aggressive_vs_timid"]
    assert not r.collided and r.min_distance_m > 5.0
    assert r.ego_ahead_at_change is True
    assert r.change_completed_time_s < 5.0
    assert r.competitor_accel_mps2[:100].min() < -2.0  # C gives way
    # A timid C yields about as a normal one would (within 0.3 m/s^2): never thought aggressive
    # (during this encounter; the return to the inner lane later meets B as a new competitor).
    back = np.flatnonzero(np.diff(r.target_lane) == -1)
    end = back[0] if back.size else r.time_s.size
    assert r.competitor_q_hat[:end].max() <= 0.0


def test_returns_to_inner_lane_after_overtaking(results):
    # Section 2.3.2: no staying in the passing lane. Having passed B, the ego goes back.
    r = results["aggressive_vs_timid"]
    back = np.flatnonzero(np.diff(r.target_lane) == -1)
    assert back.size, "the ego never headed back to the inner lane"
    assert r.time_s[back[0]] > r.change_completed_time_s
    assert abs(r.ego_lateral_m[-1] - lane_centre_m(0, LW)) < 0.05
    assert not r.collided and r.min_distance_m > 5.0


def test_timid_ego_yields_and_merges_behind(results):
    r = results["timid_vs_aggressive"]
    assert not r.collided and r.min_distance_m > 5.0
    assert r.ego_ahead_at_change is False
    i = np.flatnonzero(r.ego_lateral_m > 0)[0]
    assert r.competitor_s_m[i] - r.ego_s_m[i] > 10.0  # well behind C when it crosses
    assert r.ego_speed_mps[:i].min() < r.ego_speed_mps[0] - 2.0  # it slowed down first


def test_aggressive_ego_competes_then_yields(results):
    r = results["aggressive_vs_more_aggressive"]
    assert not r.collided
    assert r.changing[0]  # starts the change against an assumed normal competitor ...
    first_stop = np.flatnonzero(~r.changing)[0]
    assert r.competitor_accel_mps2[: first_stop + 1].max() > 0.0  # C answers by accelerating
    assert r.competitor_q_hat[first_stop] > 1.0  # recognised as aggressive
    assert r.ego_ahead_at_change is False  # ... and finally merges behind C


def test_estimate_moves_towards_competitor_truth(results):
    for name in ("timid_vs_aggressive", "aggressive_vs_more_aggressive"):
        setup = appendix_c_setups()[name]
        q_hat = results[name].competitor_q_hat
        moved = q_hat[np.flatnonzero(q_hat != 0.0)]
        assert moved.size, name
        assert abs(moved[0] - setup.competitor_q) < abs(0.0 - setup.competitor_q), name


def test_encounter_is_deterministic():
    setup = appendix_c_setups()["aggressive_vs_timid"]
    a, b = run_encounter(setup), run_encounter(setup)
    np.testing.assert_array_equal(a.ego_lateral_m, b.ego_lateral_m)
    np.testing.assert_array_equal(a.competitor_s_m, b.competitor_s_m)


def _snap(lane=0, leader=None, adj_leader=None, adj_follower=None, lateral=None, speed=25.0):
    lat = lane_centre_m(lane, LW) if lateral is None else lateral
    return WorldSnapshot(
        time_s=0.0,
        ego_id="ego",
        pose=EgoPose(0.0, lat, 0.0, speed),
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
        sumo_speed_mps=speed,
        sumo_lane_index=lane,
    )


PLANT = PlantOutput(0, 0, 0, 0, 800, 25, 0, 0, 25, 0, 0, 3, 0)


def _driver(q=0.0):
    return LateralDriver(LateralParams(), q, np.random.default_rng(0))


def test_free_road_keeps_lane_without_request():
    d = _driver()
    s = _snap()
    d.reset(s)
    dec = d.step(s, PLANT, 30.0)
    assert dec.target_lane == 0 and not dec.changing
    assert dec.accel_request_mps2 is None and dec.steering_wheel_rad == 0.0


def test_slow_leader_and_empty_passing_lane_starts_change():
    d = _driver()
    s = _snap(leader=Neighbour("B", 30.0, 20.0, 0.0, 0, 4.5))
    d.reset(s)
    dec = d.step(s, PLANT, 30.0)
    assert dec.changing and dec.target_lane == 1
    assert dec.accel_request_mps2 is None  # nobody to negotiate with
    assert dec.steering_wheel_rad > 0.0  # steers left


def test_leader_at_desired_speed_no_change_and_disagreement_flag():
    d = _driver()
    s = _snap(leader=Neighbour("B", 30.0, 20.0, 0.0, 0, 4.5))
    d.reset(s)
    dec = d.step(s, PLANT, 21.0, reference_desired_speed_mps=30.0)
    assert not dec.changing and dec.model_disagrees


def test_returns_to_inner_lane_when_free():
    d = _driver()
    s = _snap(lane=1, adj_leader=Neighbour("X", 300.0, 25.0, 0.0, 0, 4.5))
    d.reset(s)
    dec = d.step(s, PLANT, 30.0)
    assert dec.changing and dec.target_lane == 0


def test_no_move_across_competitor_alongside():
    d = _driver(q=3.0)
    s = _snap(
        leader=Neighbour("B", 30.0, 20.0, 0.0, 0, 4.5),
        adj_follower=Neighbour("C", 1.0, 26.0, 0.0, 1, 4.5),
    )
    d.reset(s)
    dec = d.step(s, PLANT, 30.0)
    assert not dec.changing and dec.target_lane == 0
    assert dec.accel_request_mps2 is not None and math.isfinite(dec.accel_request_mps2)


def test_bad_input_raises():
    d = _driver()
    with pytest.raises(RuntimeError, match="reset"):
        d.step(_snap(), PLANT, 30.0)
    with pytest.raises(ValueError, match="lateral_m"):
        d.reset(_snap(lateral=float("nan")))
    d.reset(_snap())
    with pytest.raises(ValueError, match="desired_speed_mps"):
        d.step(_snap(), PLANT, float("nan"))
    with pytest.raises(ValueError, match="aggressiveness_q"):
        LateralDriver(LateralParams(), float("inf"), np.random.default_rng(0))


def test_drift_across_the_line_is_no_lane_change():
    # The centre has drifted 0.3 m into the passing lane without a decision: the driver's
    # lane is still the inner one; it steers back (right) and negotiates nothing.
    d = _driver()
    d.reset(_snap())
    s = _snap(lane=1, lateral=0.3, adj_leader=Neighbour("B", 30.0, 20.0, 0.0, 0, 4.5))
    dec = d.step(s, PLANT, 30.0)
    assert dec.target_lane == 0 and not dec.changing
    assert dec.accel_request_mps2 is None
    assert dec.steering_wheel_rad < 0.0


def test_yield_request_is_comfortable(results):
    # The game's grid reaches -6 m/s^2; a person yields with at most yield_decel_mps2.
    limit = LateralParams().yield_decel_mps2
    for name in ("timid_vs_aggressive", "aggressive_vs_more_aggressive"):
        r = results[name]
        assert r.ego_accel_mps2.min() >= -limit - 1e-9, name
    timid = results["timid_vs_aggressive"]
    assert timid.ego_accel_mps2.min() < -1.0  # it does brake to yield


def _returning_driver(params: LateralParams):
    """A driver at 31 m/s in the passing lane that has started its return: the inner lane looked
    free (no A), with a truck C 39 m behind there (oval_climb, seed 1, at 21.6 s)."""
    d = LateralDriver(params, 0.6, np.random.default_rng(0))
    b = Neighbour("B", 110.5, 26.7, 0.7, 1, 4.7)
    c = Neighbour("C", 38.7, 15.8, -0.9, 0, 12.0)
    s = _snap(lane=1, leader=b, adj_follower=c, speed=31.0)
    d.reset(s)
    assert d.step(s, PLANT, 38.4).changing
    return d, b, c


def test_return_is_not_worth_braking_for():
    # The slow truck A (15 m/s, 75 m ahead in the inner lane and braking) comes into view after
    # the return has started: squeezing in behind it means braking in the passing lane (on
    # oval_climb the game asked for -3 m/s^2 and the pedal driver reached -4 m/s^2). The driver
    # goes on in the passing lane instead and returns later.
    def answer(params):
        d, b, c = _returning_driver(params)
        a = Neighbour("A", 75.0, 15.0, -2.0, 0, 12.0)
        s = _snap(lane=1, leader=b, adj_leader=a, adj_follower=c, lateral=1.4, speed=31.0)
        return d.step(replace(s, time_s=1.1, accel_mps2=-1.5), PLANT, 38.4)

    dec = answer(LateralParams())
    assert not dec.changing and dec.target_lane == 1 and dec.accel_request_mps2 is None
    # Flip: a driver that brakes for its return keeps the change and asks for -3 m/s^2.
    eager = answer(LateralParams(return_max_decel_mps2=100.0))
    assert eager.changing and eager.target_lane == 0
    assert eager.accel_request_mps2 == pytest.approx(-3.0)


def test_remembers_a_slow_car_in_the_inner_lane_it_lost_sight_of():
    # SUMO's neighbour search loses cars 50-200 m ahead in the other lane for 0.1-4 s at a time:
    # the inner lane looks free, but a driver remembers the slow car it saw a moment ago.
    def first_return(params):
        d = LateralDriver(params, 0.0, np.random.default_rng(0))
        a = Neighbour("A", 108.0, 15.0, 0.0, 0, 4.5)
        s = _snap(lane=1, adj_leader=a, speed=31.0)
        d.reset(s)
        for k in range(300):  # 6 s; A out of sight after the first step
            s = replace(
                _snap(lane=1, adj_leader=a if k == 0 else None, speed=31.0), time_s=0.02 * k
            )
            if d.step(s, PLANT, 38.4).changing:
                return 0.02 * k
        return math.inf

    remembered = LateralParams().adjacent_memory_s
    assert first_return(LateralParams()) == pytest.approx(remembered, abs=0.03)
    # Flip: without the memory the return starts the moment A drops out of the snapshot.
    assert first_return(LateralParams(adjacent_memory_s=1e-3)) == pytest.approx(0.02)


def _python_steering(state, k, *inputs):
    """The lateral driver's compiled steering call, done by the Python reference."""
    from ua_sumo.drivers.steering import SteeringState, steering_kernel_params, steering_step

    steering = LateralParams().steering
    np.testing.assert_array_equal(k, steering_kernel_params(steering))
    sw, new = steering_step(SteeringState(*state), steering, *inputs)
    return sw, (new.reference_m, new.integral_ms, new.path_m, new.path_rate_mps)


@pytest.mark.parametrize("name", ["aggressive_vs_timid", "timid_vs_aggressive"])
def test_lateral_driver_steers_as_with_the_python_steering_step(name, monkeypatch, results):
    # The encounters (negotiation, yielding, the change and the return) with the driver's
    # compiled steering replaced by the Python reference: identical to the last bit.
    from ua_sumo.drivers import lane_change

    monkeypatch.setattr(lane_change, "steering_step_compiled", _python_steering)
    ref = run_encounter(appendix_c_setups()[name])
    fast = results[name]
    assert ref.changing.any() and (np.diff(ref.target_lane) != 0).sum() >= 1
    for field in ("ego_lateral_m", "ego_s_m", "ego_speed_mps", "ego_accel_mps2",
                  "competitor_s_m", "competitor_q_hat", "changing", "target_lane"):  # fmt: skip
        np.testing.assert_array_equal(getattr(fast, field), getattr(ref, field), err_msg=field)


def test_snapshot_with_held_leaders_equals_dataclasses_replace():
    from ua_sumo.drivers.lane_change import _with_leaders

    b = Neighbour("b", 30.0, 20.0, 0.1, 0, 4.7)
    a = Neighbour("a", 60.0, 28.0, 0.0, 1, 4.5)
    snap = _snap(lane=0, adj_follower=Neighbour("c", 5, 27, 0, 1, 4))
    # Every field distinct, so that a field out of order shows.
    snap = replace(snap, time_s=3.2, accel_mps2=0.3, grade=0.01, curvature_1pm=0.002,
                   speed_limit_mps=31.0, follower=Neighbour("f", 9, 26, 0, 0, 4),
                   sumo_speed_mps=24.5, sumo_lane_index=1)  # fmt: skip
    assert _with_leaders(snap, b, a) == replace(snap, leader=b, adjacent_leader=a)
    assert _with_leaders(snap, None, a) == replace(snap, adjacent_leader=a)
    # The rational copy's named-tuple snapshot keeps its type and gets the same fields.
    from dataclasses import astuple, fields

    from ua_sumo.detect.rational import CopySnapshot

    as_copy = CopySnapshot(*(getattr(snap, f.name) for f in fields(snap)))
    held = _with_leaders(as_copy, b, a)
    assert type(held) is CopySnapshot
    assert tuple(held) == tuple(getattr(replace(snap, leader=b, adjacent_leader=a), f.name)
                                for f in fields(snap))  # fmt: skip
    assert len(astuple(snap)) == len(held)


def test_reused_game_arrays_give_the_encounters_of_fresh_ones(monkeypatch):
    # The driver fills one of two sets of the game's arrays each step, never the one its last
    # prediction holds (eq. 3.29 reads it a step later). Fresh arrays every step give the same
    # encounters bit for bit; overwriting the held set (the bug this guards against) does not.
    from ua_sumo.drivers import lane_change as lc

    def run():
        out = {}
        for name in ("timid_vs_aggressive", "aggressive_vs_timid"):
            r = run_encounter(appendix_c_setups()[name])
            out[name] = (r.ego_s_m, r.ego_lateral_m, r.competitor_s_m, r.competitor_q_hat)
        return out

    reused = run()
    real = lc.matrices_of_cars

    def fresh(*a, into=None, **k):
        return real(*a, **k)

    monkeypatch.setattr(lc, "matrices_of_cars", fresh)
    assert _same(run(), reused)
    monkeypatch.setattr(lc, "matrices_of_cars", real)
    monkeypatch.setattr(lc.LateralDriver, "_free_matrices", lambda self: 0)
    assert not _same(run(), reused)


def _same(a, b):
    return all(np.array_equal(x, y) for k in a for x, y in zip(a[k], b[k], strict=True))
