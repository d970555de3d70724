import numpy as np
import pytest

from ua_sumo.vehicle.tyre import TyreParams, magic_formula, magic_formula_slope, tyre_forces

TP = TyreParams()
T = TP.as_tuple()


@pytest.mark.parametrize("fz", [2000.0, 4000.0, 7000.0])
def test_force_is_odd_and_zero_at_zero_slip(fz):
    for s in (0.01, 0.08, 0.3, 1.0):
        assert tyre_forces(fz, s, 0.0, T)[0] == pytest.approx(-tyre_forces(fz, -s, 0.0, T)[0])
    for a in (0.01, 0.1, 0.4):
        fy, mz = tyre_forces(fz, 0.0, a, T)[1:3]
        fy_n, mz_n = tyre_forces(fz, 0.0, -a, T)[1:3]
        assert fy == pytest.approx(-fy_n) and mz == pytest.approx(-mz_n)
        assert fy > 0.0 and (a > 0.2 or mz < 0.0)  # force to the left, restoring moment
    assert tyre_forces(fz, 0.0, 0.0, T)[:3] == (0.0, 0.0, 0.0)


def test_peak_is_where_the_magic_formula_peaks():
    fz = 4000.0
    sig = np.linspace(0.0, 0.6, 60001)
    fx = np.array([tyre_forces(fz, s, 0.0, T)[0] for s in sig[::10]])
    s_peak = sig[::10][np.argmax(fx)]
    b = TP.long_stiffness_per_load * fz / (TP.c_x * TP.mu_nominal * fz)
    assert s_peak == pytest.approx(TP.peak_u_x / b, abs=2e-4)
    assert fx.max() == pytest.approx(TP.mu_nominal * fz, rel=1e-6)  # D = mu F_z at the nominal load


def test_slip_stiffness_and_slope():
    fz = 4000.0
    ds = 1e-6
    assert tyre_forces(fz, ds, 0.0, T)[0] / ds == pytest.approx(16.0 * fz, rel=1e-4)  # B C D
    for x in (0.0, 0.05, 0.3):
        num = (
            magic_formula(x + 1e-7, 10.0, 1.65, 1.0, 0.95)
            - magic_formula(x - 1e-7, 10.0, 1.65, 1.0, 0.95)
        ) / 2e-7
        assert magic_formula_slope(x, 10.0, 1.65, 1.0, 0.95) == pytest.approx(num, rel=1e-5)


def test_combined_slip_stays_inside_the_friction_circle():
    fz = 4000.0
    for s in (0.05, 0.2, -0.5):
        for a in (0.03, 0.1, -0.3):
            fx, fy = tyre_forces(fz, s, a, T)[:2]
            assert np.hypot(fx, fy) <= TP.mu_nominal * fz * (1 + 1e-9)
            assert abs(fx) < abs(tyre_forces(fz, s, 0.0, T)[0])
            assert abs(fy) < abs(tyre_forces(fz, 0.0, a, T)[1])


def test_load_sensitivity_lowers_friction_coefficient():
    lo = tyre_forces(2000.0, 0.12, 0.0, T)[0] / 2000.0
    hi = tyre_forces(8000.0, 0.12, 0.0, T)[0] / 8000.0
    assert hi < lo


def test_force_and_slope_together_are_the_two_formulas_bit_for_bit():
    # tyre_forces takes both from one call that shares the arctangents; it must give exactly
    # what the two separate formulas give (the plant's trajectories depend on every bit).
    from ua_sumo.vehicle.tyre import magic_formula_and_slope

    for b, c, d, e in ((11.2, 1.5, 4000.0, -0.5), (10.0, 1.65, 1.0, 0.95)):
        for x in np.linspace(-1.0, 1.0, 401).tolist() + [0.0, 1e-9, -1e-9]:
            f, s = magic_formula_and_slope(x, b, c, d, e)
            assert f == magic_formula(x, b, c, d, e)
            assert s == magic_formula_slope(x, b, c, d, e)
