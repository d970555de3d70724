"""Pedal driver of section 2.2.5: rules a-f and the automatic follower of Fig. 2.5-2.6."""

import math

import numpy as np
import pytest

from ua_sumo.constants import MPH_TO_MPS
from ua_sumo.drivers.gipps import GippsParams, GippsTrack, advance_track
from ua_sumo.drivers.lead_traces import epa_cycle
from ua_sumo.drivers.pedals import (
    Foot,
    PedalDemand,
    PedalParams,
    brake_position,
    brake_theta,
    combine,
    following_demand,
    initial_state,
    pedal_step,
    safe_distance_m,
)
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle.point_mass import PointMassPlant

P = PedalParams()
DT = 0.02


def test_safe_distance_is_one_car_length_per_ten_mph():
    assert safe_distance_m(60 * MPH_TO_MPS, 4.5) == pytest.approx(6 * 4.5)
    assert safe_distance_m(0.0) == 0.0


def test_brake_position_follows_eq_2_10_and_2_11():
    # Closing at 5 m/s with 20 m headway: theta = 0.25 1/s, brake 1 - e^-0.25 = 0.2212.
    theta = brake_theta(25.0, 20.0, 20.0)
    assert theta == pytest.approx(0.25)
    assert brake_position(theta) == pytest.approx(1 - math.exp(-0.25), rel=1e-12)
    assert brake_theta(20.0, 25.0, 20.0) == 0.0  # opening: no brake
    assert brake_position(math.inf) == 1.0
    with pytest.raises(ValueError, match="theta"):
        brake_position(math.nan)


def test_rule_c_brakes_when_closing_and_lifts_otherwise():
    v = 20.0
    near = 0.5 * safe_distance_m(v, P.car_length_m, P.standstill_gap_m)
    assert following_demand(v, 15.0, near, P).theta == pytest.approx(5.0 / near)
    coast = following_demand(v, 22.0, near, P)
    assert coast.theta == 0.0 and coast.lift
    assert following_demand(v, 15.0, 1.01 * safe_distance_m(v, 4.5, 2.0), P) == PedalDemand()
    assert combine(PedalDemand(0.1), PedalDemand(0.3, True)) == PedalDemand(0.3, True)


def test_never_both_pedals_under_random_demands():
    rng = np.random.default_rng(7)
    s = initial_state(0.3)
    both, pressed = 0, {Foot.ACCEL: 0, Foot.BRAKE: 0}
    for _ in range(20000):
        demand = PedalDemand(theta=float(rng.exponential(0.3)) if rng.random() < 0.3 else 0.0)
        s = pedal_step(s, P, DT, float(rng.normal(0, 3)), float(rng.normal(0, 1)), demand)
        both += s.accel_pedal > 0.0 and s.brake_pedal > 0.0
        if s.foot in pressed:
            pressed[s.foot] += 1
    assert both == 0
    assert min(pressed.values()) > 1000  # both pedals were really used


@pytest.mark.parametrize("switch_s", [0.6, 0.9])
def test_switch_between_pedals_takes_the_stated_time(switch_s):
    p = PedalParams(pedal_switch_s=switch_s)
    s = initial_state(0.4)
    t, released, first_brake = 0.0, None, None
    demand = PedalDemand(theta=0.5)
    while first_brake is None:
        s = pedal_step(s, p, DT, 0.0, 0.0, demand)
        t += DT
        if released is None and s.accel_pedal == 0.0 and s.foot is not Foot.ACCEL:
            released = t
        if s.brake_pedal > 0.0:
            first_brake = t
    # The brake demand is seen at the first revision (t = DT) and the foot then travels.
    assert first_brake - DT == pytest.approx(switch_s, abs=DT + 1e-9)
    # Back to the accelerator: the same travel time.
    t0, first_throttle = t, None
    while first_throttle is None:
        s = pedal_step(s, p, DT, 5.0, 2.0, PedalDemand())
        t += DT
        if s.accel_pedal > 0.0:
            first_throttle = t
    # ... after the next revision, which comes at most one reaction time later.
    assert switch_s <= first_throttle - t0 <= switch_s + p.reaction_time_s + 2 * DT


def test_brake_pedal_settles_at_eq_2_10():
    s = initial_state(0.0)
    for _ in range(200):
        s = pedal_step(s, P, DT, 0.0, 0.0, PedalDemand(theta=0.8))
    assert s.foot is Foot.BRAKE
    assert s.brake_pedal == pytest.approx(1 - math.exp(-0.8), rel=1e-3)


def test_throttle_revised_once_per_reaction_time():
    s = initial_state(0.2)
    values = []
    for _ in range(100):
        s = pedal_step(s, P, DT, 0.5, 0.0)
        values.append(s.throttle_cmd)
    changes = np.count_nonzero(np.diff(values))
    assert changes == pytest.approx(100 * DT / P.reaction_time_s, abs=1)


def test_pid_increment_matches_eq_2_12():
    s = initial_state(0.2, error_m=1.0, error_rate_mps=0.1)
    s = pedal_step(s, P, DT, 2.0, 0.4)
    expected = 0.2 + P.k1_per_m * 2.0 + P.k2_per_m * (2.0 - 1.0) + P.k3_s_per_m * (0.4 - 0.1)
    assert s.throttle_cmd == pytest.approx(expected, rel=1e-12)


def test_automatic_follower_tracks_gipps_on_hwfet_without_collision():
    # Fig. 2.5: lead car on the EPA highway cycle, a Gipps car behind it, the pedal driver in
    # a point-mass car tracking the Gipps trajectory; rule c against the real leader.
    lead = epa_cycle("hwfet")
    gp = GippsParams()
    length, desired = 4.5, 30.0
    plant = PointMassPlant()
    out = plant.reset(0.0, 0.0)
    x = -(gp.standstill_margin_m + length)
    track = GippsTrack(x, 0.0)
    s = initial_state()
    errors, min_gap, both = [], math.inf, 0
    for k in range(int(lead.duration_s / DT)):
        t = k * DT
        lead_x, lead_v = float(lead.position_at(t)), float(lead.speed_at(t))
        track = advance_track(track, DT, desired, gp, lead_x, lead_v, length)
        v = out.speed_mps
        gap = lead_x - length - x
        demand = following_demand(v, lead_v, gap, P)
        s = pedal_step(s, P, DT, track.position_m - x, track.speed_mps - v, demand)
        out = plant.step(PlantInput(s.accel_pedal, s.brake_pedal, 0.0, 0.0), DT)
        x += 0.5 * (v + out.speed_mps) * DT
        errors.append(track.position_m - x)
        min_gap = min(min_gap, lead_x - length - x)
        both += s.accel_pedal > 0 and s.brake_pedal > 0
    errors = np.array(errors)
    assert both == 0
    assert min_gap > 1.0
    assert np.sqrt(np.mean(errors**2)) < 3.0
    assert np.max(np.abs(errors)) < 10.0
