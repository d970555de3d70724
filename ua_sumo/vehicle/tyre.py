"""Pacejka Magic Formula tyre (dissertation Appendix A, eqs. A.10-A.13) with combined slip.

The dissertation says only that B, C, D, E "are functions of tire normal forces". Here the
peak D = mu(F_z) F_z with a linear load sensitivity of mu, the slip stiffness B C D is
proportional to F_z (longitudinal) or follows Pacejka's sin(2 atan(F_z / F_z,peak)) law
(cornering), and C, E are constants. Combined slip uses normalised slips (each slip divided
by the slip where its pure-slip curve peaks), so each force reduces exactly to A.10/A.11 in
pure slip and the resultant never exceeds the friction ellipse.

Transient longitudinal slip (``_kernel``): the force is evaluated at a slip state kappa' that
follows the eq. 2.9 slip through a relaxation length sigma (Pacejka 2012, ch. 7):
sigma dkappa'/dt + |V_x| kappa' = omega r - V_x, sigma = (dF_x/dkappa) / c_x. Above
V_threshold its steady state is exactly eq. 2.9; at standstill sigma kappa' is the carcass
deflection, so a braked tyre is a spring (with damping d_x below V_threshold) that holds a car
on a grade instead of the slow creep that the V_threshold branch of eq. 2.9 (a pure damper)
gives. Because sigma shrinks with the slope of the force curve, a sliding tyre keeps no more
deflection than its peak force allows.

Sign convention ISO (x forward, y left): a positive slip angle produces a force to the left and
a negative (restoring) aligning moment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ua_sumo.vehicle._jit import njit


def _peak_u(c: float, e: float) -> float:
    """u = B x at the peak of D sin(C atan(u - E (u - atan u))): root of the inner argument."""
    target = math.tan(math.pi / (2.0 * c))
    lo, hi = 0.0, 1.0e3
    for _ in range(200):  # bisection: the inner function rises monotonically for E <= 1
        mid = 0.5 * (lo + hi)
        if mid - e * (mid - math.atan(mid)) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True, slots=True)
class TyreParams:
    """One tyre: 215/60 R16 class passenger-car tyre on dry asphalt.

    Shape factors C are the values Pacejka quotes as typical for passenger-car tyres
    (C_x 1.65, C_y 1.3, C_z 2.4 class); stiffnesses and load sensitivity are typical values
    for this tyre size (not given in the dissertation).
    """

    radius_m: float = 0.315
    """Effective rolling radius r of eq. 2.9 [m]."""
    nominal_load_n: float = 4000.0
    """Reference normal load F_z0 for the load sensitivity [N]."""
    mu_nominal: float = 1.0
    """Peak friction coefficient at the nominal load (dry asphalt) [-]."""
    mu_load_sensitivity: float = 0.1
    """Relative drop of the peak friction per unit relative load increase [-]."""
    long_stiffness_per_load: float = 16.0
    """Longitudinal slip stiffness B_x C_x D_x divided by F_z [1 per unit slip]."""
    cornering_stiffness_max_n_per_rad: float = 95000.0
    """Maximum of the cornering stiffness B_y C_y D_y over load [N/rad]."""
    cornering_stiffness_peak_load_n: float = 8000.0
    """Load at which the cornering stiffness is largest [N]."""
    c_x: float = 1.5
    """Shape factor C_x of eq. A.10 [-]."""
    e_x: float = -0.5
    """Curvature factor E_x of eq. A.10. With C_x = 1.5 and slip stiffness 16 F_z the force
    peaks at 14 % slip and a locked wheel keeps 77 % of the peak, typical of a passenger tyre on
    dry asphalt (sliding over peak friction 0.75-0.8), which is why ABS shortens a stop [-]."""
    c_y: float = 1.3
    """Shape factor C_y of eq. A.11 [-]."""
    e_y: float = -0.5
    """Curvature factor E_y of eq. A.11 [-]."""
    c_z: float = 2.4
    """Shape factor C_z of eq. A.13 [-]."""
    b_z: float = 10.0
    """Stiffness factor B_z of eqs. A.12-A.13 [1/rad]."""
    e_z: float = -1.0
    """Curvature factor E_z of eq. A.12 [-]."""
    pneumatic_trail_m: float = 0.03
    """Pneumatic trail at zero slip angle, fixes D_z = t C_alpha / (B_z C_z) [m]."""
    rolling_resistance: float = 0.012
    """Rolling-resistance coefficient f_r (passenger tyre on asphalt, 0.010-0.015) [-]."""
    low_speed_threshold_mps: float = 1.0
    """V_threshold of eq. 2.9 (not given in the dissertation; chosen): the slip-angle
    denominator below it, and the speed below which the carcass damping fades in [m/s]."""
    long_carcass_stiffness_n_per_m: float = 4.0e5
    """Longitudinal stiffness c_x of the carcass between rim and contact patch, a typical
    passenger-car value (several hundred kN/m, Pacejka, Tire and Vehicle Dynamics, 3rd ed.,
    2012, ch. 7); relaxation length sigma = (dF_x/dkappa) / c_x, 0.16 m at 4 kN [N/m]."""
    long_carcass_damping_ns_per_m: float = 2.4e4
    """Longitudinal damping d_x at the contact patch, acting below V_threshold only. With c_x
    it damps the fore-aft bounce of the car on its braked tyres (5.3 Hz: a quarter of the
    1450 kg car on c_x) critically, 2 sqrt(c_x m / 4) = 2.4e4; it stands for the fore-aft
    damping of tyre and suspension together, which the body model has no degree of freedom
    for. At half of it (1.2e4, and scaled down with the slope of the force curve) a car
    stopped by its brakes rocked back at 0.1-0.2 m/s and its acceleration overshot to
    +2.8 m/s^2 after a 7.5 m/s^2 stop [N s/m]."""

    @property
    def peak_u_x(self) -> float:
        """B_x times the slip ratio at the peak of the longitudinal curve [-]."""
        return _peak_u(self.c_x, self.e_x)

    @property
    def peak_slip_ratio(self) -> float:
        """Slip ratio where the longitudinal force peaks at the nominal load [-]."""
        return self.peak_u_x * self.c_x * self.mu_nominal / self.long_stiffness_per_load

    @property
    def peak_u_y(self) -> float:
        """B_y times the slip angle at the peak of the lateral curve [-]."""
        return _peak_u(self.c_y, self.e_y)

    def as_tuple(self) -> tuple[float, ...]:
        """The coefficients in the order ``tyre_forces`` expects."""
        return (
            self.nominal_load_n,
            self.mu_nominal,
            self.mu_load_sensitivity,
            self.long_stiffness_per_load,
            self.cornering_stiffness_max_n_per_rad,
            self.cornering_stiffness_peak_load_n,
            self.c_x,
            self.e_x,
            self.c_y,
            self.e_y,
            self.c_z,
            self.b_z,
            self.e_z,
            self.pneumatic_trail_m,
            self.peak_u_x,
            self.peak_u_y,
        )


@njit
def magic_formula(x, b, c, d, e):
    """D sin(C atan(B x - E (B x - atan(B x)))) (eqs. A.10, A.11)."""
    u = b * x
    return d * math.sin(c * math.atan(u - e * (u - math.atan(u))))


@njit
def magic_formula_slope(x, b, c, d, e):
    """Derivative of ``magic_formula`` with respect to x."""
    u = b * x
    phi = u - e * (u - math.atan(u))
    dphi = b * (1.0 - e + e / (1.0 + u * u))
    return d * math.cos(c * math.atan(phi)) * c / (1.0 + phi * phi) * dphi


@njit
def magic_formula_and_slope(x, b, c, d, e):
    """``magic_formula`` and ``magic_formula_slope`` at the same x, sharing their two
    arctangents (the same operations in the same order: the same bits as the two calls)."""
    u = b * x
    atan_u = math.atan(u)
    phi = u - e * (u - atan_u)
    atan_phi = math.atan(phi)
    dphi = b * (1.0 - e + e / (1.0 + u * u))
    force = d * math.sin(c * atan_phi)
    return force, d * math.cos(c * atan_phi) * c / (1.0 + phi * phi) * dphi


@njit
def cornering_stiffness(fz, c_max, fz_peak):
    """Cornering stiffness B_y C_y D_y = c_max sin(2 atan(F_z / F_z,peak)) [N/rad]."""
    if fz <= 0.0:
        return 0.0
    return c_max * math.sin(2.0 * math.atan(fz / fz_peak))


@njit
def tyre_forces(fz, sigma, alpha, tp):
    """Tyre forces for normal load ``fz`` [N], slip ratio ``sigma`` and slip angle ``alpha``.

    ``tp`` is ``TyreParams.as_tuple()``. Returns (F_x [N], F_y [N], M_z [N m], dF_x/dsigma [N]).
    The slope is that of the pure-slip curve at the combined slip (for the implicit wheel update).
    """
    if fz <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    fz0 = tp[0]
    mu = tp[1] * (1.0 - tp[2] * (fz - fz0) / fz0)
    if mu < 0.1 * tp[1]:
        mu = 0.1 * tp[1]
    d = mu * fz
    cx, ex, cy, ey, cz, bz, ez = tp[6], tp[7], tp[8], tp[9], tp[10], tp[11], tp[12]
    c_alpha = cornering_stiffness(fz, tp[4], tp[5])
    bx = tp[3] * fz / (cx * d)
    by = c_alpha / (cy * d)
    sx_peak = tp[14] / bx
    sy_peak = tp[15] / by
    nx = sigma / sx_peak
    ny = alpha / sy_peak
    s = math.sqrt(nx * nx + ny * ny)
    # Aligning moment (A.12, A.13); D_z from the pneumatic trail at zero slip.
    dz = tp[13] * c_alpha / (bz * cz)
    phi = (1.0 - ez) * alpha + ez / bz * math.atan(bz * alpha)
    mz0 = -dz * math.sin(cz * math.atan(bz * phi))
    if s < 1e-12:
        return 0.0, 0.0, mz0, magic_formula_slope(0.0, bx, cx, d, ex)
    fx0, slope = magic_formula_and_slope(s * sx_peak, bx, cx, d, ex)
    fy0 = magic_formula(s * sy_peak, by, cy, d, ey)
    fx = fx0 * nx / s
    fy = fy0 * ny / s
    fy_pure = magic_formula(alpha, by, cy, d, ey)
    mz = mz0 * fy / fy_pure if abs(fy_pure) > 1e-9 else mz0
    return fx, fy, mz, slope


@njit
def rising_branch_slip(fz, sigma, alpha, tp):
    """The slip on the rising branch of the curve (|slip| up to the peak) whose F_x equals the
    force at ``sigma``; ``sigma`` itself where it is not beyond the peak.

    A tyre that slides past the peak (a locked wheel) and then stops sliding keeps its force,
    now carried by the elastic deflection of the carcass, which the rising branch represents
    (``_kernel``: the transient slip at standstill is the carcass spring).
    """
    if fz <= 0.0 or sigma == 0.0:
        return sigma
    fz0 = tp[0]
    mu = tp[1] * (1.0 - tp[2] * (fz - fz0) / fz0)
    if mu < 0.1 * tp[1]:
        mu = 0.1 * tp[1]
    s_peak = tp[14] * tp[6] * mu / tp[3]  # the pure-slip peak, u_peak / B_x
    mag = abs(sigma)
    if mag <= s_peak:
        return sigma
    sign = 1.0 if sigma > 0.0 else -1.0
    target = abs(tyre_forces(fz, sigma, alpha, tp)[0])
    lo, hi = 0.0, s_peak
    for _ in range(40):  # bisection: |F_x| rises monotonically up to the peak
        mid = 0.5 * (lo + hi)
        if abs(tyre_forces(fz, sign * mid, alpha, tp)[0]) < target:
            lo = mid
        else:
            hi = mid
    return sign * 0.5 * (lo + hi)
