"""Driver aggressiveness q and its payoff weight beta(q) (section 3.3.2, Fig. 3.14, eq. 3.24-3.25).

Aggressiveness is a standard-normal score across the driver population (Fig. 3.14: Gaussian,
0 = normal driver, positive = aggressive, negative = timid). The dissertation asks for a
one-to-one map to the weight beta of the space payoff in the total payoff (3.24) without giving
it; we use the probability integral transform, scaled into [beta_min, beta_max]:

    beta(q) = beta_min + (beta_max - beta_min) * Phi((q - mean_q) / std_q)

so beta is uniform over the population, strictly increasing in q (aggressive drivers weigh
space more, 3.25), beta(mean) is the midpoint, and the bounds keep even the extremes caring a
little about both safety and space.

The competitor's aggressiveness is estimated from its observed acceleration (eq. 3.29, Fig. 3.15):
the total payoff is affine in beta for a fixed acceleration, so "the observed acceleration pays
at least as much as the predicted one" is a half-line in beta, hence in q; the estimate moves to
the nearest q of that set. Because the true q lies in the set and the old estimate does not
(the prediction was optimal there), the estimate moves monotonically towards the true value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.random import Generator
from scipy.special import ndtr, ndtri


@dataclass(frozen=True, slots=True)
class AggressivenessParams:
    """Population distribution of aggressiveness and its map to the payoff weight beta."""

    mean_q: float = 0.0
    """Mean aggressiveness of the population, the 'normal' driver (Fig. 3.14) [-]."""
    std_q: float = 1.0
    """Standard deviation of aggressiveness across drivers (Fig. 3.14, unit score) [-]."""
    beta_min: float = 0.05
    """Space-payoff weight of the most timid driver (assumed; 3.25 only bounds it to [0, 1]) [-]."""
    beta_max: float = 0.95
    """Space-payoff weight of the most aggressive driver (assumed) [-]."""
    q_limit: float = 3.0
    """Estimates and samples are clipped to mean_q +- q_limit * std_q [-]."""
    update_threshold_mps2: float = 0.3
    """The estimate is updated only when observed and predicted acceleration differ by more
    than this (section 3.3.2, text after Fig. 3.15) [m/s^2]."""

    def __post_init__(self) -> None:
        if not (self.std_q > 0 and math.isfinite(self.std_q)):
            raise ValueError(f"std_q must be positive and finite, got {self.std_q}")
        if not (0.0 <= self.beta_min < self.beta_max <= 1.0):
            raise ValueError(
                f"need 0 <= beta_min < beta_max <= 1, got {self.beta_min}, {self.beta_max}"
            )
        if not self.q_limit > 0:
            raise ValueError(f"q_limit must be positive, got {self.q_limit}")

    @property
    def q_min(self) -> float:
        return self.mean_q - self.q_limit * self.std_q

    @property
    def q_max(self) -> float:
        return self.mean_q + self.q_limit * self.std_q


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def beta_of_q(q: float, params: AggressivenessParams = AggressivenessParams()) -> float:
    """Weight of the space payoff (eq. 3.24) for aggressiveness ``q``, in [beta_min, beta_max]."""
    q = _finite("aggressiveness q", q)
    z = (q - params.mean_q) / params.std_q
    return params.beta_min + (params.beta_max - params.beta_min) * float(ndtr(z))


def q_of_beta(beta: float, params: AggressivenessParams = AggressivenessParams()) -> float:
    """Inverse of :func:`beta_of_q`, clipped to the estimate range [q_min, q_max]."""
    beta = _finite("beta", beta)
    u = (beta - params.beta_min) / (params.beta_max - params.beta_min)
    lo, hi = float(ndtr(-params.q_limit)), float(ndtr(params.q_limit))
    u = min(max(u, lo), hi)
    return params.mean_q + params.std_q * float(ndtri(u))


def sample_q(rng: Generator, params: AggressivenessParams = AggressivenessParams()) -> float:
    """Draw one driver's aggressiveness from the population (Fig. 3.14), clipped to +-q_limit."""
    q = params.mean_q + params.std_q * rng.standard_normal()
    return float(np.clip(q, params.q_min, params.q_max))


@dataclass(frozen=True, slots=True)
class PayoffTerms:
    """Payoff pieces at one acceleration: U = f_w ((1-b) U_safety + b U_space + 1) - 1 (3.24)."""

    jerk_factor: float
    """f_w of eq. 3.26, in (0, 1] [-]."""
    safety: float
    """U_safety of eq. 3.10 [-]."""
    space: float
    """U_space of eq. 3.18 [-]."""

    def total(self, beta: float) -> float:
        """Total payoff, eq. 3.24."""
        return self.jerk_factor * ((1.0 - beta) * self.safety + beta * self.space + 1.0) - 1.0


@dataclass(frozen=True, slots=True)
class AggressivenessEstimate:
    """Set-membership estimate of a competitor's aggressiveness (eq. 3.29).

    ``q_lo``..``q_hi`` is the range of q consistent with every observation so far; the estimate
    is its midpoint, so it starts at the population mean (a normal driver, Fig. 3.15).
    """

    q_lo: float
    q_hi: float

    @property
    def q_hat(self) -> float:
        return 0.5 * (self.q_lo + self.q_hi)

    @staticmethod
    def initial(params: AggressivenessParams = AggressivenessParams()) -> AggressivenessEstimate:
        return AggressivenessEstimate(params.q_min, params.q_max)


def consistent_q_range(
    observed: PayoffTerms, predicted: PayoffTerms, params: AggressivenessParams
) -> tuple[float, float] | None:
    """Solve eq. 3.29, U(q, observed) >= U(q, predicted), for q within the estimate limits.

    The payoff difference is affine in beta, so the solution is a half-line in beta, mapped to
    q by the inverse of beta(q). None when no q of the limits satisfies it.
    """
    d0 = observed.total(0.0) - predicted.total(0.0)
    d1 = (observed.total(1.0) - predicted.total(1.0)) - d0
    b_lo, b_hi = params.beta_min, params.beta_max
    if abs(d1) < 1e-12:
        return (params.q_min, params.q_max) if d0 >= 0 else None
    b_zero = -d0 / d1
    if d1 > 0:
        lo, hi = max(b_zero, b_lo), b_hi
    else:
        lo, hi = b_lo, min(b_zero, b_hi)
    if lo > hi:
        return None
    return q_of_beta(lo, params), q_of_beta(hi, params)


def update_estimate(
    estimate: AggressivenessEstimate,
    observed: PayoffTerms,
    predicted: PayoffTerms,
    accel_difference_mps2: float,
    params: AggressivenessParams = AggressivenessParams(),
) -> AggressivenessEstimate:
    """One update of the competitor's estimated aggressiveness by eq. 3.29.

    ``observed`` and ``predicted`` are the competitor's payoff terms at its observed and at its
    predicted acceleration (same game situation). Nothing changes when the accelerations differ
    by at most the threshold (0.3 m/s^2). Otherwise the range of consistent q is intersected
    with the solution of the inequality; the true q of a rational competitor is in every such
    set, so the range shrinks around it. If the intersection is empty (the competitor changed
    or is not rational), the newest solution replaces the range; if the inequality has no
    solution at all, nothing changes.
    """
    diff = _finite("accel_difference_mps2", accel_difference_mps2)
    if abs(diff) <= params.update_threshold_mps2:
        return estimate
    sol = consistent_q_range(observed, predicted, params)
    if sol is None:
        return estimate
    lo, hi = max(estimate.q_lo, sol[0]), min(estimate.q_hi, sol[1])
    if lo > hi:
        lo, hi = sol
    return AggressivenessEstimate(lo, hi)
