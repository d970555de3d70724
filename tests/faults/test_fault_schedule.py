"""Random and square-wave schedules (section 2.3.3, 2.5.2)."""

import numpy as np
import pytest

from ua_sumo.faults import (
    BlockScheduleParams,
    FaultEvent,
    FaultSchedule,
    draw_block_schedule,
    square_wave_schedule,
)


def test_block_schedule_lasts_multiples_of_three_seconds_on_the_block_grid():
    params = BlockScheduleParams(start_s=4.0, horizon_s=604.0)
    sched = draw_block_schedule(np.random.default_rng(1), params)
    assert len(sched.events) > 20
    for i, ev in enumerate(sched.events):
        assert ev.event_id == i
        blocks = ev.duration_s / 3.0
        assert blocks == pytest.approx(round(blocks), abs=1e-12) and blocks >= 1
        k = (ev.onset_s - 4.0) / 3.0
        assert k == pytest.approx(round(k), abs=1e-12)
        assert 0.0 <= ev.magnitude < 0.5
        assert ev.end_s <= 604.0 + 1e-9
    # Runs of error blocks merge, so two events are at least one block apart.
    gaps = [b.onset_s - a.end_s for a, b in zip(sched.events, sched.events[1:], strict=False)]
    assert min(gaps) >= 3.0 - 1e-9


def test_block_schedule_statistics_match_the_parameters():
    params = BlockScheduleParams(block_probability=0.3, horizon_s=3.0 * 20000)
    sched = draw_block_schedule(np.random.default_rng(7), params)
    on_fraction = sched.total_duration_s / params.horizon_s
    # Binomial standard error sqrt(0.21 / 20000) = 0.0032; 4.5 sigma.
    assert on_fraction == pytest.approx(0.3, abs=0.015)
    # A run of error blocks starts where a block is on and the one before is off.
    assert len(sched.events) == pytest.approx(20000 * 0.3 * 0.7, rel=0.05)
    mags = np.array([ev.magnitude for ev in sched.events])
    assert mags.mean() == pytest.approx(0.25, abs=0.01)  # uniform on [0, 0.5)


def test_block_schedule_is_a_function_of_the_seed_and_extends_with_the_horizon():
    short = BlockScheduleParams(horizon_s=60.0)
    long = BlockScheduleParams(horizon_s=300.0)
    a = draw_block_schedule(np.random.default_rng(3), short)
    b = draw_block_schedule(np.random.default_rng(3), short)
    c = draw_block_schedule(np.random.default_rng(4), short)
    d = draw_block_schedule(np.random.default_rng(3), long)
    assert a == b
    assert a != c
    # Events that end before the short horizon are the same in the longer schedule.
    inner = [ev for ev in a.events if ev.end_s < 60.0 - 1e-9]
    assert inner and tuple(inner) == d.events[: len(inner)]


def test_probability_zero_and_one():
    never = draw_block_schedule(
        np.random.default_rng(0), BlockScheduleParams(block_probability=0.0)
    )
    always = draw_block_schedule(
        np.random.default_rng(0), BlockScheduleParams(block_probability=1.0, horizon_s=30.0)
    )
    assert never.events == ()
    assert len(always.events) == 1 and always.events[0].duration_s == pytest.approx(30.0)


def test_square_wave_schedule():
    sched = square_wave_schedule(
        amplitude=0.5, period_s=10.0, on_s=3.0, start_s=5.0, horizon_s=50.0
    )
    assert [ev.onset_s for ev in sched.events] == [5.0, 15.0, 25.0, 35.0, 45.0]
    assert {ev.duration_s for ev in sched.events} == {3.0}
    assert {ev.magnitude for ev in sched.events} == {0.5}


def test_event_lookup_is_onset_inclusive_end_exclusive():
    sched = FaultSchedule.from_windows([(1.0, 3.0, 0.2), (6.0, 3.0, 0.4)])
    assert sched.event_at(0.999) is None
    assert sched.event_at(1.0).event_id == 0
    assert sched.event_at(3.98).event_id == 0
    assert sched.event_at(4.0) is None
    assert sched.event_at(6.5).magnitude == 0.4
    assert sched.event_at(9.0) is None


@pytest.mark.parametrize(
    "windows, message",
    [
        ([(0.0, 3.0, 0.1), (2.0, 3.0, 0.1)], "overlap"),
        ([(0.0, 0.0, 0.1)], "duration"),
        ([(float("nan"), 3.0, 0.1)], "onset_s"),
    ],
)
def test_bad_schedules_are_refused(windows, message):
    with pytest.raises(ValueError, match=message):
        FaultSchedule.from_windows(windows)


def test_bad_ids_and_params_are_refused():
    with pytest.raises(ValueError, match="event_id"):
        FaultSchedule((FaultEvent(3, 0.0, 3.0, 0.1),))
    with pytest.raises(ValueError, match="block_probability"):
        BlockScheduleParams(block_probability=1.5)
    with pytest.raises(ValueError, match="magnitude_max"):
        BlockScheduleParams(magnitude_min=0.4, magnitude_max=0.1)
    with pytest.raises(ValueError, match="on_s"):
        square_wave_schedule(period_s=3.0, on_s=3.0)
