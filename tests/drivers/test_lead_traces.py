"""Lead-car traces: the EPA cycles against their published figures; synthetic traces seeded."""

import numpy as np
import pytest

from ua_sumo.constants import MPH_TO_MPS
from ua_sumo.drivers.lead_traces import (
    LeadTrace,
    SyntheticTraceParams,
    epa_cycle,
    synthetic_freeway_trace,
)

MILE_M = 1609.344


@pytest.mark.parametrize(
    ("name", "duration_s", "miles", "top_mph"),
    [("hwfet", 765.0, 10.26, 59.9), ("udds", 1369.0, 7.45, 56.7)],
)
def test_epa_cycles_match_published_figures(name, duration_s, miles, top_mph):
    c = epa_cycle(name)
    assert c.duration_s == duration_s
    assert c.distance_m == pytest.approx(miles * MILE_M, rel=0.003)
    assert c.speed_mps.max() == pytest.approx(top_mph * MPH_TO_MPS)
    assert c.position_at(c.duration_s) == pytest.approx(c.distance_m, rel=1e-12)


def test_position_is_the_integral_of_speed():
    c = epa_cycle("hwfet")
    t = np.linspace(0.0, c.duration_s, 50001)
    numeric = np.concatenate(
        [[0.0], np.cumsum(np.diff(t) * 0.5 * (c.speed_at(t)[1:] + c.speed_at(t)[:-1]))]
    )
    assert np.max(np.abs(c.position_at(t) - numeric)) < 0.05
    # Past the end the car goes on at its final speed (HWFET ends at rest).
    assert c.position_at(c.duration_s + 10.0) == pytest.approx(c.distance_m)


def test_unknown_cycle_and_bad_traces_are_rejected():
    with pytest.raises(ValueError, match="unknown EPA cycle"):
        epa_cycle("nedc")
    with pytest.raises(ValueError, match="increase"):
        LeadTrace("x", np.array([0.0, 0.0]), np.array([1.0, 1.0]), "test")
    with pytest.raises(ValueError, match="finite"):
        LeadTrace("x", np.array([0.0, 1.0]), np.array([1.0, np.nan]), "test")


def test_synthetic_trace_is_seeded_and_has_its_statistics():
    p = SyntheticTraceParams(wave_rate_per_s=0.0)
    a = synthetic_freeway_trace(np.random.default_rng(3), 3600.0, p)
    b = synthetic_freeway_trace(np.random.default_rng(3), 3600.0, p)
    c = synthetic_freeway_trace(np.random.default_rng(4), 3600.0, p)
    assert np.array_equal(a.speed_mps, b.speed_mps)
    assert not np.array_equal(a.speed_mps, c.speed_mps)
    # Without waves: an OU fluctuation around the cruise speed.
    assert a.speed_mps.mean() == pytest.approx(p.cruise_speed_mps, abs=0.6)
    assert a.speed_mps.std() == pytest.approx(p.speed_std_mps, rel=0.35)


def test_synthetic_waves_slow_down_within_the_acceleration_bounds():
    p = SyntheticTraceParams()
    tr = synthetic_freeway_trace(np.random.default_rng(5), 1800.0, p)
    accel = np.diff(tr.speed_mps) / np.diff(tr.time_s)
    assert accel.max() <= p.max_accel_mps2 + 1e-9
    assert accel.min() >= -p.max_decel_mps2 - 1e-9
    assert tr.speed_mps.min() < p.wave_max_speed_mps + 0.5  # at least one wave in 30 min
