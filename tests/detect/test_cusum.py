"""CUSUM with the fault size known: run lengths against Siegmund, delay against Lorden."""

import math

import numpy as np
import pytest

from ua_sumo.detect.cusum import (
    CusumParams,
    ExcessCusum,
    alarm_flags,
    cusum,
    fit_pedal_model,
    lorden_delay_bound,
    run_lengths,
    siegmund_arl0,
    siegmund_arl1,
    threshold_for_arl0,
)


@pytest.mark.parametrize(("delta", "h"), [(1.0, 4.0), (0.5, 5.0)])
def test_average_run_lengths_match_siegmund(delta, h):
    p = CusumParams(delta=delta, sigma=1.0, h=h)
    rng = np.random.default_rng(7)
    arl0 = run_lengths(p, 0.0, 800, rng).mean()
    arl1 = run_lengths(p, delta, 3000, rng).mean()
    # Siegmund: 338 and 8.34 samples for (1, 4); 2074 and 36.7 for (0.5, 5).
    assert arl0 == pytest.approx(siegmund_arl0(p), rel=0.08)
    assert arl1 == pytest.approx(siegmund_arl1(p), rel=0.04)


def test_siegmund_known_values_and_scaling():
    p = CusumParams(1.0, 1.0, 4.0)
    assert siegmund_arl0(p) == pytest.approx(338.09, abs=0.01)
    assert siegmund_arl1(p) == pytest.approx(8.343, abs=0.001)
    # Only delta / sigma matters.
    q = CusumParams(0.3, 0.3, 4.0)
    assert siegmund_arl0(q) == pytest.approx(siegmund_arl0(p))
    h = threshold_for_arl0(1000.0, 1.0)
    assert siegmund_arl0(CusumParams(1.0, 1.0, h)) == pytest.approx(1000.0, rel=1e-6)


def test_delay_approaches_lordens_bound_as_false_alarms_get_rarer():
    # The optimal test's delay over log(ARL_0) / KL tends to 1 as ARL_0 grows.
    ratios = []
    for target in (1e2, 1e4, 1e8):
        h = threshold_for_arl0(target, 1.0)
        p = CusumParams(1.0, 1.0, h)
        ratios.append(siegmund_arl1(p) / lorden_delay_bound(target, 1.0))
    assert ratios[0] < ratios[1] < ratios[2] < 1.0
    assert ratios[2] > 0.85


def test_cusum_alarms_soon_after_a_known_change():
    rng = np.random.default_rng(3)
    sigma, delta, onset = 0.4, 0.6, 500
    r = sigma * rng.standard_normal(1000)
    r[onset:] += delta
    p = CusumParams(delta, sigma, threshold_for_arl0(1e5, delta / sigma))
    s, alarm = cusum(r, p)
    assert alarm >= onset  # no false alarm before (ARL_0 is 1e5 samples)
    # Expected delay ~ ARL_1 (about 9 samples here); allow a generous spread.
    assert alarm - onset < 4 * siegmund_arl1(p)
    assert s[alarm] >= p.h and np.all(s >= 0)
    _, none = cusum(sigma * rng.standard_normal(1000), p)
    assert none == -1


def test_pedal_model_recovers_a_linear_law():
    rng = np.random.default_rng(0)
    x = rng.random((500, 4))
    ma = 0.5 + 2.0 * x[:, 0] - 3.0 * x[:, 2] + 0.05 * rng.standard_normal(500)
    m = fit_pedal_model(x, ma, (0, 2))
    np.testing.assert_allclose(m.beta, [0.5, 2.0, -3.0], atol=0.02)
    assert m.sigma == pytest.approx(0.05, rel=0.1)
    assert math.isfinite(m.predict(x[:1])[0])


def test_excess_cusum_alarms_after_h_over_the_excess_and_restarts():
    # r = 0.3 m/s^2 against a drift of 0.1 at 0.1-s points: S grows 0.02 m/s a point, so a
    # threshold of 0.1 m/s is reached at the 5th point (h / ((a - k) tau)), then every 5th.
    c = ExcessCusum(0.1, 0.1 - 1e-12, None, 0.1)
    alarms = [c.push(0.3, 0.0) for _ in range(15)]
    assert [i for i, a in enumerate(alarms) if a] == [4, 9, 14]
    # Below the drift S stays at 0; a residual that is not known leaves S as it is.
    c = ExcessCusum(0.1, 1.0, None, 0.1)
    c.push(0.5, 0.0)
    assert c.s == pytest.approx(0.04)
    c.push(math.nan, 0.0)
    assert c.s == pytest.approx(0.04)
    c.push(0.0, 0.0)
    assert c.s == pytest.approx(0.03)  # 0.04 - 0.1 * 0.1
    for _ in range(3):
        c.push(0.0, 0.0)
    assert c.s == 0.0
    # With the gas gate S grows only while GP_d is above it and is 0 elsewhere.
    g = ExcessCusum(0.1, 1.0, 0.05, 0.1)
    g.push(0.5, 0.2)
    assert g.s == pytest.approx(0.04)
    assert not g.push(5.0, 0.05) and g.s == 0.0
    # With the brake gate S is 0 while BP_d is above it, whatever the residual (a weak brake's
    # excess); at BP_d on the gate it grows again.
    b = ExcessCusum(0.1, 0.1 - 1e-12, None, 0.1, brake_max=0.02)
    b.push(0.5, 0.0, 0.0)
    assert b.s == pytest.approx(0.04)
    assert not any(b.push(0.5, 0.0, 0.3) for _ in range(20)) and b.s == 0.0
    assert [b.push(0.5, 0.0, 0.02) for _ in range(3)] == [False, False, True]
    # Flipped off, the same braking residual alarms.
    nb = ExcessCusum(0.1, 0.1 - 1e-12, None, 0.1)
    assert sum(nb.push(0.5, 0.0, 0.3) for _ in range(20)) == 6


def test_excess_cusum_over_a_series_equals_the_point_by_point_one():
    rng = np.random.default_rng(3)
    r = 0.1 * rng.standard_normal(3000) + np.repeat(rng.uniform(0, 0.4, 30), 100)
    r[rng.random(3000) < 0.05] = math.nan
    gas = np.clip(np.repeat(rng.uniform(-0.3, 1.0, 60), 50), 0, None)
    brake = np.clip(np.repeat(rng.uniform(-1.0, 0.5, 60), 50), 0, None)
    h = np.array([0.05, 0.2, 0.6])
    for gate, bmax in ((None, None), (0.1, None), (None, 0.02), (0.1, 0.02)):
        flags = alarm_flags(r, gas, 0.15, h, gate, 0.1, brake, bmax)
        for i, hh in enumerate(h):
            c = ExcessCusum(0.15, float(hh), gate, 0.1, bmax)
            one = [
                c.push(float(a), float(g), float(k)) for a, g, k in zip(r, gas, brake, strict=True)
            ]
            assert np.array_equal(flags[:, i], one)
        assert flags[:, 0].sum() > flags[:, 2].sum() > 0
    assert (
        alarm_flags(r, gas, 0.15, h, 0.1, 0.1)[:, 0].sum()
        < alarm_flags(r, gas, 0.15, h, None, 0.1)[:, 0].sum()
    )
    assert (
        alarm_flags(r, gas, 0.15, h, None, 0.1, brake, 0.02)[:, 0].sum()
        < alarm_flags(r, gas, 0.15, h, None, 0.1)[:, 0].sum()
    )
    with pytest.raises(ValueError, match="thresholds"):
        alarm_flags(r, gas, 0.15, np.array([0.0]), None, 0.1)
    with pytest.raises(ValueError, match="brake pedal"):
        alarm_flags(r, gas, 0.15, h, None, 0.1, None, 0.02)
