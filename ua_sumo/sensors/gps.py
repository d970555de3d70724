"""GPS receiver velocities and the road-grade estimate of eq. 2.21.

Section 2.3.4: "The longitudinal velocity, lateral velocity and vertical velocity can be
measured by a GPS receiver." A receiver measures the velocity in the earth frame, so its
longitudinal and lateral channels are horizontal (along and across the heading) and its vertical
channel is up. From the plant's body-frame vx, vy (x pitched with the road) and earth vertical
vz: horizontal longitudinal = sign(vx) sqrt(vx^2 - vz^2), lateral = vy (no bank), vertical = vz.

Eq. 2.21 is written in the SAE frame (z down): theta = atan(-V_z / sqrt(V_x^2 + V_y^2)). With
vz up positive, as here, theta = atan2(vz, hypot(vx, vy)); on a road of angle theta driven
straight, vz = v sin(theta) and hypot = v cos(theta), so the estimate is exact without noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ua_sumo.slots import quick_init

_TIME_EPS_S = 1e-9
GPS_NOISE_BATCH = 50
"""Fixes' noise drawn from the generator at once (``GpsReceiver.step``)."""


@dataclass(frozen=True, slots=True)
class GpsParams:
    """The GPS receiver's velocity output (not in the dissertation; typical of a low-cost
    receiver measuring Doppler velocity, Bevly 2004, ref. [74])."""

    rate_hz: float = 50.0
    """Fix rate; values are held between fixes (50 Hz: every step, as the dissertation records
    all channels at 50 Hz) [Hz]."""
    horizontal_noise_std_mps: float = 0.03
    """White noise on each horizontal velocity channel [m/s]."""
    vertical_noise_std_mps: float = 0.05
    """White noise on the vertical velocity [m/s] (vertical GPS is about twice as noisy)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"GpsParams.rate_hz must be > 0, got {self.rate_hz}")
        for name in ("horizontal_noise_std_mps", "vertical_noise_std_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"GpsParams.{name} must be >= 0, got {value}")

    @property
    def period_s(self) -> float:
        """Time between fixes [s]."""
        return 1.0 / self.rate_hz


@quick_init  # built at every fix
@dataclass(frozen=True, slots=True)
class GpsFix:
    """The receiver's output at one step."""

    vx_mps: float
    """Horizontal velocity along the heading [m/s]."""
    vy_mps: float
    """Horizontal velocity across the heading, left positive [m/s]."""
    vz_mps: float
    """Vertical velocity, up positive [m/s]."""
    fresh: bool
    """A new fix in this step (false: the last fix held)."""


def earth_velocity(vx_mps: float, vy_mps: float, vz_mps: float) -> tuple[float, float, float]:
    """Heading-frame earth velocity (horizontal along, horizontal across, up) from the body
    vx, vy and the earth vertical vz (module docstring)."""
    horizontal_sq = max(vx_mps * vx_mps - vz_mps * vz_mps, 0.0)
    return math.copysign(math.sqrt(horizontal_sq), vx_mps), vy_mps, vz_mps


def grade_angle_from_gps(vx_mps: float, vy_mps: float, vz_mps: float) -> float:
    """Road slope angle from GPS velocities, eq. 2.21 with vz up positive [rad]."""
    return math.atan2(vz_mps, math.hypot(vx_mps, vy_mps))


class GpsReceiver:
    """Samples the true earth velocity at ``rate_hz`` with white noise, holding between fixes."""

    def __init__(self, params: GpsParams | None = None) -> None:
        self.params = params or GpsParams()
        self._rng: np.random.Generator | None = None
        self._next_fix_s = -math.inf
        self._last: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self._noise: list[list[float]] = []
        self._noise_at = 0
        self._held: GpsFix | None = None

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._next_fix_s = -math.inf
        self._last = (math.nan, math.nan, math.nan)
        self._noise = []
        self._noise_at = 0
        self._held = None

    def step(self, time_s: float, vx_mps: float, vy_mps: float, vz_mps: float) -> GpsFix:
        """The receiver output at ``time_s`` for the plant's true vx, vy (body) and vz (up)."""
        if self._rng is not None and time_s < self._next_fix_s - _TIME_EPS_S:
            if self._held is None:
                self._held = GpsFix(*self._last, False)
            return self._held
        return GpsFix(*self.sample(time_s, vx_mps, vy_mps, vz_mps))

    def sample(
        self, time_s: float, vx_mps: float, vy_mps: float, vz_mps: float
    ) -> tuple[float, float, float, bool]:
        """``step``'s output as a tuple (vx, vy, vz, fresh), without building the ``GpsFix``
        (the sensor suite's path, every 50 Hz step)."""
        if self._rng is None:
            raise RuntimeError("GpsReceiver needs reset(rng) before step")
        next_fix_s = self._next_fix_s
        if time_s < next_fix_s - _TIME_EPS_S:
            return (*self._last, False)
        # Three normals per fix, drawn GPS_NOISE_BATCH fixes at a time: the generator's
        # normals are one sequence however they are requested, so these are the draws of one
        # call per fix.
        at = self._noise_at
        noise = self._noise
        if at >= len(noise):
            noise = self._noise = self._rng.standard_normal((GPS_NOISE_BATCH, 3)).tolist()
            at = 0
        n0, n1, n2 = noise[at]
        self._noise_at = at + 1
        # earth_velocity written out (its max(x, 0.0) as Python's max compares: 0.0 only
        # where 0.0 > x, NaN kept): one call fewer per fix, the same floats (tested).
        horizontal_sq = vx_mps * vx_mps - vz_mps * vz_mps
        if 0.0 > horizontal_sq:
            horizontal_sq = 0.0
        p = self.params
        h = p.horizontal_noise_std_mps
        last = self._last = (
            math.copysign(math.sqrt(horizontal_sq), vx_mps) + h * n0,
            vy_mps + h * n1,
            vz_mps + p.vertical_noise_std_mps * n2,
        )
        self._held = None
        # Fixes on a fixed grid from the first one, so holding does not drift.
        if next_fix_s == -math.inf:
            next_fix_s = time_s
        self._next_fix_s = next_fix_s + p.period_s
        return (*last, True)


@dataclass(frozen=True, slots=True)
class GradeEstimatorParams:
    """Turning GPS velocities into a grade estimate (eq. 2.21)."""

    min_speed_mps: float = 2.0
    """Below this horizontal speed eq. 2.21 is ill-conditioned (the noise on vz is divided by
    the speed): the estimate is held and flagged invalid [m/s]."""
    filter_tau_s: float = 0.0
    """Time constant of an optional first-order low-pass on the estimate; 0 gives eq. 2.21
    raw, as in the dissertation ("estimation of the road grade using a GPS receiver fluctuates
    sometimes") [s]."""

    def __post_init__(self) -> None:
        for name in ("min_speed_mps", "filter_tau_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"GradeEstimatorParams.{name} must be >= 0, got {value}")


class GradeEstimator:
    """Eq. 2.21 on each fresh GPS fix, with a validity flag and an optional low-pass."""

    def __init__(self, params: GradeEstimatorParams | None = None) -> None:
        self.params = params or GradeEstimatorParams()
        self._estimate = math.nan
        self._last_time_s = math.nan

    def reset(self) -> None:
        self._estimate = math.nan
        self._last_time_s = math.nan

    def step(self, time_s: float, fix: GpsFix) -> tuple[float, bool]:
        """(grade angle [rad], valid). Invalid: no fresh fix, a NaN channel or too slow; the
        last valid estimate is then held (NaN before the first)."""
        return self.update(time_s, fix.vx_mps, fix.vy_mps, fix.vz_mps, fix.fresh)

    def update(
        self, time_s: float, vx_mps: float, vy_mps: float, vz_mps: float, fresh: bool
    ) -> tuple[float, bool]:
        """``step`` on a fix given as its fields (``GpsReceiver.sample``)."""
        speed = math.hypot(vx_mps, vy_mps)
        p = self.params
        if not (fresh and math.isfinite(vz_mps) and speed >= p.min_speed_mps):
            return self._estimate, False
        raw = math.atan2(vz_mps, speed)  # grade_angle_from_gps on the hypot just computed
        tau = p.filter_tau_s
        if tau == 0.0 or math.isnan(self._estimate):
            self._estimate = raw
        else:
            alpha = -math.expm1(-(time_s - self._last_time_s) / tau)
            self._estimate += alpha * (raw - self._estimate)
        self._last_time_s = time_s
        return self._estimate, True
