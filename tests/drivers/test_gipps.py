"""Modified Gipps model (eq. 1.1): closed forms, equilibrium and a hard-braking platoon."""

import math

import numpy as np
import pytest

from ua_sumo.drivers.gipps import (
    GippsParams,
    GippsTrack,
    advance_track,
    braking_speed_mps,
    equilibrium_gap_m,
    free_road_speed_mps,
    target_accel_mps2,
    target_speed_mps,
)

P = GippsParams()


def test_free_road_branch_matches_closed_form():
    v, vd = 12.0, 30.0
    tau, a = P.reaction_time_s, P.max_accel_mps2
    expected = v + 2.5 * a * tau * (1 - v / vd) * math.sqrt(0.025 + v / vd)
    assert free_road_speed_mps(v, vd, P) == pytest.approx(expected, rel=1e-12)
    # From standstill the first step is 2.5 a tau sqrt(0.025), at the desired speed it holds.
    assert free_road_speed_mps(0.0, vd, P) == pytest.approx(2.5 * a * tau * math.sqrt(0.025))
    assert free_road_speed_mps(vd, vd, P) == pytest.approx(vd)
    # Far behind any leader, the braking branch does not bind.
    assert target_speed_mps(v, vd, P, gap_m=1e4, leader_speed_mps=v) == pytest.approx(expected)


def test_free_road_acceleration_peaks_at_a_over_speed_range():
    # Gipps' free-road curve peaks near v/V = 0.3 close to the maximum acceleration a.
    ratios = np.linspace(0.0, 1.0, 2001)
    vd = 30.0
    accel = [(free_road_speed_mps(r * vd, vd, P) - r * vd) / P.reaction_time_s for r in ratios]
    assert ratios[int(np.argmax(accel))] == pytest.approx(0.3, abs=0.02)
    assert max(accel) == pytest.approx(P.max_accel_mps2, rel=0.02)


@pytest.mark.parametrize("v", [5.0, 15.0, 30.0])
@pytest.mark.parametrize("b_hat", [3.4, 4.0])
def test_equilibrium_gap_is_fixed_point_of_braking_branch(v, b_hat):
    p = GippsParams(leader_decel_estimate_mps2=b_hat)
    gap = equilibrium_gap_m(v, p)
    assert braking_speed_mps(v, gap, v, p) == pytest.approx(v, rel=1e-9)
    # Closer than equilibrium the follower slows, further away it may speed up.
    assert braking_speed_mps(v, gap - 1.0, v, p) < v < braking_speed_mps(v, gap + 1.0, v, p)


def test_equilibrium_is_one_car_length_per_ten_mph():
    # B = B_hat and tau = 0.5 s give 2 v tau = 1 s of headway: a 4.47 m car per 10 mph.
    v = 26.8  # 60 mph
    gap = equilibrium_gap_m(v, P) - P.standstill_margin_m
    assert gap == pytest.approx(6 * 4.47, rel=0.01)


def test_unsafe_spacing_brakes_fully_and_never_goes_negative():
    assert braking_speed_mps(30.0, 1.0, 0.0, P) == 0.0
    assert target_accel_mps2(30.0, 30.0, P, gap_m=1.0, leader_speed_mps=0.0) == pytest.approx(
        -P.emergency_decel_mps2
    )


def test_free_road_slowing_stays_within_the_comfortable_b():
    # Far above the desired speed with no leader: the free-road branch asks for more than B, and
    # only a leader (the braking branch) may take the car beyond it.
    assert target_accel_mps2(30.0, 10.0, P) == pytest.approx(-P.max_decel_mps2)
    assert target_accel_mps2(30.0, 10.0, P, gap_m=1e4, leader_speed_mps=30.0) == pytest.approx(
        -P.max_decel_mps2
    )


def test_emergency_limit_below_b_is_refused():
    with pytest.raises(ValueError, match="emergency_decel_mps2"):
        GippsParams(max_decel_mps2=5.0, emergency_decel_mps2=4.0)


@pytest.mark.parametrize(("lead_decel", "lowest_follower_accel"), [(5.0, -4.2), (8.0, -6.2)])
def test_follower_brakes_harder_than_b_behind_a_harder_braking_leader(
    lead_decel, lowest_follower_accel
):
    """From equilibrium at 19 m/s the leader brakes at 5 or 8 m/s^2 (above B_hat = 3.4) to a
    stop. The braking branch then asks for more than B; clipped at B the follower ran into the
    leader (min gap -1.5 m and -12.7 m at 50 Hz). Unclipped it stops at its standstill margin,
    braking at 4.2 / 6.2 m/s^2 at most (a reaction time after the leader: softer than it)."""
    dt, length, v0 = 0.02, 4.5, 19.0
    track = GippsTrack(0.0, v0)
    lead_x, lead_v = equilibrium_gap_m(v0, P) + length, v0
    min_gap, lowest = math.inf, 0.0
    for k in range(int(20.0 / dt)):
        lead_a = -lead_decel if k * dt >= 1.0 else 0.0
        new_lead_v = max(lead_v + lead_a * dt, 0.0)
        lead_x += 0.5 * (lead_v + new_lead_v) * dt
        lead_v = new_lead_v
        new = advance_track(track, dt, 30.0, P, lead_x, lead_v, length)
        lowest = min(lowest, (new.speed_mps - track.speed_mps) / dt)
        track = new
        min_gap = min(min_gap, lead_x - length - track.position_m)
    assert min_gap == pytest.approx(P.standstill_margin_m, abs=0.05)
    assert lowest == pytest.approx(lowest_follower_accel, abs=0.1)
    assert -P.emergency_decel_mps2 <= lowest < -P.max_decel_mps2


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_nan_input_is_rejected(bad):
    with pytest.raises(ValueError, match="speed_mps"):
        target_speed_mps(bad, 30.0, P)
    with pytest.raises(ValueError, match="gap_m"):
        braking_speed_mps(10.0, bad, 10.0, P)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="reaction_time_s"):
        GippsParams(reaction_time_s=0.0)
    with pytest.raises(ValueError, match="desired_speed_mps"):
        free_road_speed_mps(10.0, 0.0, P)


def test_platoon_behind_hard_braking_leader_has_no_collision():
    # Ten followers at equilibrium at 30 m/s; the leader brakes at B_hat to a stop.
    dt, n, length = 0.02, 10, 4.5
    v0 = 30.0
    spacing = equilibrium_gap_m(v0, P) + length
    tracks = [GippsTrack(-i * spacing, v0) for i in range(1, n + 1)]
    lead_pos, lead_v = 0.0, v0
    min_gap = math.inf
    for k in range(int(40.0 / dt)):
        t = k * dt
        lead_a = -P.leader_decel_estimate_mps2 if t > 2.0 else 0.0
        new_lead_v = max(lead_v + lead_a * dt, 0.0)
        lead_pos += 0.5 * (lead_v + new_lead_v) * dt
        lead_v = new_lead_v
        ahead = [(lead_pos, lead_v)] + [(tr.position_m, tr.speed_mps) for tr in tracks[:-1]]
        tracks = [
            advance_track(tr, dt, v0, P, pos, vel, length)
            for tr, (pos, vel) in zip(tracks, ahead, strict=True)
        ]
        gaps = [pos - length - tr.position_m for tr, (pos, _) in zip(tracks, ahead, strict=True)]
        min_gap = min(min_gap, *gaps)
    state = np.array([[tr.position_m, tr.speed_mps] for tr in tracks])
    assert np.all(np.isfinite(state))
    assert min_gap > 0.5
    assert np.all(state[:, 1] < 1e-6)  # everyone stopped
    # At standstill each follower sits near its standstill margin, never inside the leader.
    final_gaps = -np.diff(np.concatenate([[lead_pos], state[:, 0]])) - length
    assert np.all(final_gaps > 0.5)
