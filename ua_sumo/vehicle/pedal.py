"""The brake pedal's travel-force characteristic: which force a pedal position takes.

A ``PlantInput.brake_pedal`` is a fraction of pedal travel [0, 1]. The force the foot puts on
the pedal at that travel is

    F(b) = k b                                   for b <= b_k,
    F(b) = k b + (F_full - k) ((b - b_k) / (1 - b_k))^2   for b > b_k,

with k = ``BrakeParams.pedal_force_per_travel_n``, b_k = ``pedal_knee`` and F_full =
``full_pedal_force_n``. Up to the knee the pedal is linear with the gain of the earlier model
(500 N at full travel), so every normal application (the drivers' brake models put full
braking of a boosted car at about a third of the travel, 160 N) gives the force and
deceleration it gave before. Beyond the knee the pedal turns progressive, as a real pedal
does once the pads are applied and the line pressure rises: the last part of the travel takes
much more force, up to ``full_pedal_force_n`` at the end stop, above what the strongest
drivers press (``ua_sumo.drivers.population``). So the pedal's end stop no longer caps the
force a driver can put in; the driver's own strength does, through ``pedal_for_force``: a
driver who can push F reaches the travel ``pedal_for_force(F)`` and no further. With the
booster's vacuum gone, holding the car against full throttle takes about 890 N (section 1.3.2:
NHTSA's 175 lbf = 778 N average; ``ua_sumo.vehicle.manoeuvres.holding_force_n``), which the
earlier 500 N end stop kept out of every driver's reach.
"""

from __future__ import annotations

import functools
import math

from ua_sumo.vehicle._jit import njit
from ua_sumo.vehicle.params import BrakeParams


@njit
def pedal_force(b, per_travel_n, knee, full_n):
    """Pedal force [N] at travel ``b`` [0, 1] (the characteristic of the module docstring)."""
    b = min(max(b, 0.0), 1.0)
    if b <= knee:
        return per_travel_n * b
    t = (b - knee) / (1.0 - knee)
    return per_travel_n * b + (full_n - per_travel_n) * t * t


def pedal_force_n(brake_pedal: float, brakes: BrakeParams) -> float:
    """Pedal force [N] at travel ``brake_pedal`` for ``brakes`` (a ``BrakeParams``)."""
    return float(
        pedal_force(
            brake_pedal,
            brakes.pedal_force_per_travel_n,
            brakes.pedal_knee,
            brakes.full_pedal_force_n,
        )
    )


@functools.cache
def _default_brakes() -> BrakeParams:
    return BrakeParams()


def pedal_for_force(force_n: float, brakes: BrakeParams | None = None) -> float:
    """Pedal travel [0, 1] at which the pedal takes ``force_n`` [N]: the inverse of
    ``pedal_force_n``; 1 at and beyond ``full_pedal_force_n``. ``brakes`` defaults to the
    default car's ``BrakeParams``."""
    if brakes is None:
        brakes = _default_brakes()
    if not math.isfinite(force_n) or force_n < 0.0:
        raise ValueError(f"pedal force must be finite and >= 0, got {force_n}")
    k, knee, full = brakes.pedal_force_per_travel_n, brakes.pedal_knee, brakes.full_pedal_force_n
    if force_n >= full:
        return 1.0
    if force_n <= k * knee:
        return force_n / k
    # c t^2 + k (1 - b_k) t + (k b_k - F) = 0 for t = (b - b_k) / (1 - b_k) in (0, 1)
    c = full - k
    bq = k * (1.0 - knee)
    t = 2.0 * (force_n - k * knee) / (bq + math.sqrt(bq * bq + 4.0 * c * (force_n - k * knee)))
    return min(knee + (1.0 - knee) * t, 1.0)
