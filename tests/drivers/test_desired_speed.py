"""Desired-speed estimator (section 3.3.3, eq. 3.30-3.31, Fig. 3.16)."""

import math

import pytest

from ua_sumo.drivers.desired_speed import (
    DesiredSpeedParams,
    HeadwayParams,
    initial_desired_speed,
    initial_headway,
    update_desired_speed,
    update_headway,
)

P = DesiredSpeedParams()
DT = 0.02


def run(state, speed_of_t, t0, t1, following=False, disagrees=False):
    t = t0
    while t < t1 - 1e-9:
        t += DT
        state = update_desired_speed(state, P, t, speed_of_t(t), following, disagrees)
    return state


def test_starts_at_speed_limit():
    s = initial_desired_speed(29.0)
    assert s.queue == (29.0,) * 10 and s.estimate_mps == 29.0


def test_tracks_a_step_of_the_desired_speed_in_free_driving():
    # The driver's speed (its desired speed in free driving) steps from 25 to 31 m/s at 60 s.
    s = initial_desired_speed(25.0)
    s = run(s, lambda t: 25.0 if t < 61.0 else 31.0, 0.0, 60.0)
    assert s.estimate_mps == pytest.approx(25.0)
    # A moving average over N = 10 samples 3 s apart: halfway after 15 s, done after 30 s.
    s = run(s, lambda t: 31.0, 60.0, 75.0)
    assert s.estimate_mps == pytest.approx(28.0, abs=0.7)
    s = run(s, lambda t: 31.0, 75.0, 90.0)
    assert s.estimate_mps == pytest.approx(31.0)


def test_following_freezes_the_queue_when_model_and_driver_agree():
    s = initial_desired_speed(30.0)
    s = run(s, lambda t: 18.0, 0.0, 60.0, following=True)
    assert s.estimate_mps == 30.0


def test_disagreement_enqueues_several_copies():
    s0 = initial_desired_speed(30.0)
    s1 = update_desired_speed(s0, P, 3.0, 24.0, following=True, disagrees=True)
    assert s1.queue == (30.0,) * 7 + (24.0,) * 3
    # Converges multi_enqueue times faster than free-driving sampling.
    free = run(s0, lambda t: 24.0, 0.0, 9.0)
    fast = run(s0, lambda t: 24.0, 0.0, 9.0, following=True, disagrees=True)
    assert 30.0 - fast.estimate_mps == pytest.approx(3 * (30.0 - free.estimate_mps))


def test_samples_only_every_three_seconds():
    s = initial_desired_speed(30.0)
    s = update_desired_speed(s, P, 2.9, 10.0, following=False)
    assert s.estimate_mps == 30.0
    s = update_desired_speed(s, P, 3.0, 10.0, following=False)
    assert s.estimate_mps == pytest.approx(28.0)


def test_bad_input_rejected():
    with pytest.raises(ValueError, match="speed_limit_mps"):
        initial_desired_speed(math.nan)
    with pytest.raises(ValueError, match="queue_size"):
        DesiredSpeedParams(queue_size=0)
    with pytest.raises(ValueError, match="finite"):
        update_desired_speed(initial_desired_speed(30.0), P, 3.0, math.inf, False)


H = HeadwayParams()


def test_headway_estimate_is_the_mean_of_steady_following_samples():
    s = initial_headway(H)
    assert s.estimate_mps == pytest.approx(H.initial_s)
    # Not yet due, closing in fast, too far to be following, no leader: nothing enters.
    for t, h, rate in ((0.5, 1.8, 0.0), (1.0, 1.8, -2.5), (2.0, 3.2, 0.0), (3.0, math.inf,
                       math.nan), (4.0, math.nan, 0.0)):  # fmt: skip
        s = update_headway(s, H, t, h, rate)
    assert s.queue == (H.initial_s,) * H.queue_size
    # One sample per second while the car follows steadily at 1.8 s: a moving average.
    t = 4.0
    for _ in range(5):
        t += 1.0
        s = update_headway(s, H, t, 1.8, 0.4)
    assert s.estimate_mps == pytest.approx(0.5 * (H.initial_s + 1.8))
    for _ in range(5):
        t += 1.0
        s = update_headway(s, H, t, 1.8, -0.4)
    assert s.estimate_mps == pytest.approx(1.8)
    # A momentary cut-in is floored.
    s = update_headway(s, H, t + 1.0, 0.1, 0.0)
    assert s.queue[-1] == H.min_headway_s


def test_headway_params_refused():
    with pytest.raises(ValueError, match="queue_size"):
        HeadwayParams(queue_size=0)
    with pytest.raises(ValueError, match="sample_period_s"):
        HeadwayParams(sample_period_s=0.0)


def test_estimate_is_the_mean_of_the_queue_it_holds():
    # The mean is kept at construction; replace() and the updates keep it in step.
    from dataclasses import replace

    from ua_sumo.drivers.desired_speed import DesiredSpeedState

    s = DesiredSpeedState((20.0, 22.0, 27.0), 3.0)
    assert s.estimate_mps == pytest.approx(23.0, abs=1e-12)
    assert replace(s, queue=(10.0, 12.0)).estimate_mps == pytest.approx(11.0, abs=1e-12)
    assert s == DesiredSpeedState((20.0, 22.0, 27.0), 3.0)
