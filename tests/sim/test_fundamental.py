"""The fundamental-diagram study: its wave and field measures on fields of known answer, and the
flow SUMO's traffic carries on a circuit against the model and freeway figures."""

import numpy as np
import pytest

from ua_sumo.sim.fundamental import (
    REFERENCES,
    DensityPoint,
    FundamentalParams,
    congested_branch_slope_mps,
    measure,
    speed_field,
    wave_speed,
    wave_speeds,
    write_report,
    write_summary,
)
from ua_sumo.sim.traffic import TrafficParams, congested_wave_speed_mps, free_speed_mps


@pytest.mark.parametrize("c_mps", [-4.2, -5.6, 3.0])
def test_wave_speed_of_a_travelling_wave(c_mps):
    # V(t, x) = 10 + 5 sin(2 pi (x - c t) / lambda) on a 8 km ring, 1 s samples, 25 m cells.
    t = np.arange(300.0)[:, None]
    x = (np.arange(320) * 25.0 + 12.5)[None, :]
    field = 10.0 + 5.0 * np.sin(2 * np.pi * (x - c_mps * t) / 1000.0)
    c, corr = wave_speed(field, 25.0, 20, 1.0, 12.0)
    assert c == pytest.approx(c_mps, abs=0.1)
    assert corr > 0.99


def test_wave_speed_of_noise_has_no_coherence():
    field = np.random.default_rng(0).normal(10.0, 3.0, (300, 320))
    _, corr = wave_speed(field, 25.0, 20, 1.0, 12.0)
    assert abs(corr) < 0.05


def test_speed_field_averages_each_cell_and_fills_empty_ones():
    s = [np.array([10.0, 20.0, 120.0]), np.array([990.0])]
    v = [np.array([4.0, 6.0, 9.0]), np.array([2.0])]
    f = speed_field(s, v, 1000.0, 100.0)
    assert f.shape == (2, 10)
    assert f[0, 0] == pytest.approx(5.0) and f[0, 1] == pytest.approx(9.0)
    assert f[0, 5] == pytest.approx(19.0 / 3.0)  # empty cell: the sample's mean speed
    assert f[1, 9] == pytest.approx(2.0) and f[1, 0] == pytest.approx(2.0)


@pytest.mark.sumo
def test_free_flow_on_oval_climb_and_the_report(tmp_path):
    params = FundamentalParams(road="oval_climb", warmup_s=30.0, measure_s=40.0, seed=3)
    traffic = TrafficParams()
    free, field = measure(params, 5.0, traffic, keep_field=True)
    # Free flow: q = rho v with v near the mix's desired speed (33 m/s limit, 10 % trucks; the
    # 7 % climb slows the trucks).
    assert free.density_veh_per_km_lane == pytest.approx(5.0, abs=0.05)
    assert free.mean_speed_mps == pytest.approx(free_speed_mps(traffic, 33.0), rel=0.1)
    assert free.flow_veh_per_h_lane == pytest.approx(free.equilibrium_flow_veh_per_h_lane, rel=0.1)
    assert not free.stop_and_go and free.stopped_share == 0.0
    md, png = write_report(params, traffic, [free], {free.density_veh_per_km_lane: field}, tmp_path)
    text = md.read_text()
    assert "| 5.0 | 85 |" in text and "125.3" in text
    # Every freeway figure is listed with its source; the one from memory says so.
    for i, ref in enumerate(REFERENCES, 1):
        assert f"{i}. {ref.value} ({ref.quantity}): {ref.source}" in text
        assert f"{ref.value} [{i}]" in text  # and is cited in the comparison table
    assert text.count("(quoted from memory)") == sum(not r.found for r in REFERENCES) == 1
    table = [line for line in text.splitlines() if line.startswith("|")][:3]
    assert len({line.count("|") for line in table}) == 1  # header, rule and row agree
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert (tmp_path / "fd_oval_climb.csv").read_text().count("\n") == 2


@pytest.mark.sumo
@pytest.mark.slow
def test_flow_near_the_critical_density_is_in_the_freeway_band():
    # Near the critical density (24.9 /km/lane) the flow is within the freeway band (HCM
    # capacity 2,400 pc/h/ln; 1,800-2,400 veh/h/lane in Rodrigue; REFERENCES), and below the
    # deterministic equilibrium's 2,880 veh/h/lane: the drivers' imperfection costs capacity.
    params = FundamentalParams(road="oval_climb", warmup_s=60.0, measure_s=120.0, seed=3)
    cap, _ = measure(params, 27.0, TrafficParams())
    assert 1800.0 < cap.flow_veh_per_h_lane < 2600.0
    assert cap.flow_veh_per_h_lane < 0.9 * cap.equilibrium_flow_veh_per_h_lane
    # Well past it the queue carries less: the congested branch.
    jam, _ = measure(params, 60.0, TrafficParams())
    assert jam.flow_veh_per_h_lane < 0.85 * cap.flow_veh_per_h_lane


def _point(density, flow, **kw):
    base = dict(
        density_veh_per_km_lane=density,
        vehicles=round(17 * density),
        flow_veh_per_h_lane=flow,
        mean_speed_mps=flow / 3.6 / density,
        equilibrium_flow_veh_per_h_lane=flow,
        amplitude_mps=0.5,
        stopped_share=0.0,
        wave_speed_mps=0.0,
        wave_correlation=0.0,
        wave_speed_range_mps=0.0,
        wall_s=1.0,
    )
    return DensityPoint(**{**base, **kw})


def test_congested_branch_slope_of_a_triangle():
    # A triangle with its peak of 2,000 veh/h/lane at 25 /km and -20 km/h past it: the slope
    # is fitted from the peak on, the free branch left out.
    points = [_point(10.0, 800.0), _point(25.0, 2000.0)]
    points += [_point(d, 2000.0 - 20.0 * (d - 25.0)) for d in (40.0, 60.0, 80.0)]
    assert congested_branch_slope_mps(points) == pytest.approx(-20.0 / 3.6, rel=1e-9)
    assert congested_branch_slope_mps(points[:2]) is None  # nothing past the peak
    assert congested_wave_speed_mps(TrafficParams()) == pytest.approx(-7.98, abs=0.005)


def test_summary_of_several_circuits(tmp_path):
    results = {
        "oval_climb": [
            _point(25.0, 2000.0),
            _point(60.0, 1300.0, wave_speed_mps=-6.0, wave_correlation=0.8, amplitude_mps=3.5),
        ],
        "flat_hill": [_point(25.0, 1950.0), _point(60.0, 1250.0, stopped_share=0.02)],
    }
    md = write_summary(results, TrafficParams(), tmp_path)
    text = md.read_text()
    rows = [line for line in text.splitlines() if line.startswith("| oval") or "flat_hill" in line]
    assert rows[0] == "| oval_climb | 2000 | 25 | -20 | -22 (60) | 3.5 | 0.0 | 60 |"
    assert rows[1] == "| flat_hill | 1950 | 25 | -20 | none | 0.5 | 2.0 | none |"
    assert "-29 km/h" in text  # the Krauss triangle's slope beside them
    assert (tmp_path / "fd_summary.png").read_bytes()[:4] == b"\x89PNG"


def test_waves_keep_one_speed_over_the_three_lags_and_a_standing_jam_does_not():
    rng = np.random.default_rng(4)
    t = np.arange(200.0)[:, None]
    x = (np.arange(320) * 25.0 + 12.5)[None, :]
    noise = rng.normal(0.0, 1.0, (200, 320))
    # A wave at -6.5 m/s under dawdling noise: one speed at 10, 20 and 30 s.
    moving = 2.0 * np.sin(2 * np.pi * (x + 6.5 * t) / 800.0) + noise
    c, _, spread = wave_speeds(moving - moving.mean(axis=0), 25.0, 20.0, 1.0, 12.0)
    assert c == pytest.approx(-6.5, abs=0.3) and spread < 0.2 * 6.5
    assert _point(60.0, 1300.0, wave_speed_mps=c, wave_speed_range_mps=spread).waves
    # A queue standing at one place (a climb) that grows and shrinks: no travelling wave.
    jam = np.exp(-(((x - 4000.0) / 150.0) ** 2)) * 6.0 * np.sin(2 * np.pi * t / 90.0) + noise
    c, _, spread = wave_speeds(jam - jam.mean(axis=0), 25.0, 20.0, 1.0, 12.0)
    assert not _point(60.0, 1300.0, wave_speed_mps=c, wave_speed_range_mps=spread).waves
    # Noise alone: no wave either.
    c, _, spread = wave_speeds(noise, 25.0, 20.0, 1.0, 12.0)
    assert not _point(60.0, 1300.0, wave_speed_mps=c, wave_speed_range_mps=spread).waves
    # A pattern faster than the search (light traffic's spread of desired speeds) is no wave.
    fast = 2.0 * np.sin(2 * np.pi * (x + 20.0 * t) / 800.0)
    assert wave_speeds(fast, 25.0, 20.0, 1.0, 12.0)[2] == np.inf
    # The rule itself: upstream faster than 1 m/s, and the same within 20 %.
    assert not _point(60.0, 1300.0, wave_speed_mps=-6.0, wave_speed_range_mps=1.3).waves
    assert not _point(60.0, 1300.0, wave_speed_mps=-0.8, wave_speed_range_mps=0.0).waves
    assert not _point(60.0, 1300.0, wave_speed_mps=6.0, wave_speed_range_mps=0.0).waves
