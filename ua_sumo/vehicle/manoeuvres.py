"""Scripted manoeuvres of the full vehicle and the numbers that judge them (issue 9).

Stops under braking, launches from rest and holding the car against the engine: each drives a
``Vehicle`` at 50 Hz with fixed pedals and returns plain arrays or numbers, so that tests
assert on them and ``python -m ua_sumo.vehicle.manoeuvres`` prints them:

* ``brake_to_stop``: from a speed, hold a brake pedal until the car has stood for a while;
  ``StopRecord`` gives the largest one-step change of acceleration, the overshoot of the
  acceleration after the stop and how far and how fast the car rocks back on its tyres.
* ``holding_force_n``: the least pedal force [N] that keeps the car at rest against a throttle,
  with or without booster vacuum (section 1.3.2: NHTSA's 15-43 lbf with and 175 lbf without).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle.params import VehicleParams, midsize_sedan
from ua_sumo.vehicle.pedal import pedal_for_force
from ua_sumo.vehicle.plant import Vehicle

STOPPED_MPS = 0.05
"""Speed below which a braked car counts as stopped for ``StopRecord.stop_index`` [m/s]."""


def one_step_spikes(accel_mps2: np.ndarray, threshold_mps2: float) -> int:
    """Samples that stand out from both neighbours by more than ``threshold_mps2`` on the same
    side (a one-step spike or a one-step sign flip that returns) [-]."""
    a = np.asarray(accel_mps2)
    up = a[1:-1] - a[:-2]
    down = a[1:-1] - a[2:]
    both = (np.minimum(up, down) > threshold_mps2) | (np.maximum(up, down) < -threshold_mps2)
    return int(both.sum())


@dataclass(frozen=True, slots=True)
class StopRecord:
    """One stop under a constant brake pedal, sampled at 50 Hz."""

    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    distance_m: np.ndarray
    stop_index: int
    """First sample below ``STOPPED_MPS``."""

    @property
    def stop_decel_mps2(self) -> float:
        """Deceleration just before the stop (mean over the 0.2 s before it) [m/s^2]."""
        i = self.stop_index
        return float(-np.mean(self.accel_mps2[max(i - 12, 0) : max(i - 2, 1)]))

    @property
    def max_step_jump_mps2(self) -> float:
        """Largest change of acceleration between two consecutive samples [m/s^2]."""
        return float(np.abs(np.diff(self.accel_mps2)).max())

    @property
    def overshoot_mps2(self) -> float:
        """Largest acceleration after the stop; a car held at rest on a level road has 0, a
        positive value is the carcass springs pushing it forward again after it rocked back
        [m/s^2]."""
        return float(self.accel_mps2[self.stop_index :].max())

    @property
    def back_speed_mps(self) -> float:
        """Fastest backward speed after the stop (>= 0) [m/s]."""
        return float(max(-self.speed_mps[self.stop_index :].min(), 0.0))

    @property
    def rock_back_m(self) -> float:
        """How far the car moves backwards from the furthest point it reached (>= 0) [m]."""
        d = self.distance_m[self.stop_index :]
        return float(d.max() - d[-1]) if d.size else 0.0

    def final_speed_mps(self, seconds: float) -> float:
        """Largest |speed| over the last ``seconds`` of the record [m/s]."""
        return float(np.abs(self.speed_mps[-round(seconds / STEP_S) :]).max())


def brake_to_stop(
    vehicle: Vehicle,
    speed_mps: float,
    brake_pedal: float,
    grade: float = 0.0,
    stand_s: float = 3.0,
    max_s: float = 60.0,
) -> StopRecord:
    """Brake from ``speed_mps`` with a constant pedal in D and stand ``stand_s`` after the stop."""
    vehicle.reset(speed_mps, grade)
    inp = PlantInput(0.0, brake_pedal, 0.0, grade)
    v, a, d = [], [], []
    stop = -1
    for n in range(round(max_s / STEP_S)):
        out = vehicle.step(inp, STEP_S)
        v.append(out.vx_mps)
        a.append(out.long_accel_mps2)
        d.append(vehicle.state.distance_m)
        if stop < 0 and out.vx_mps < STOPPED_MPS:
            stop = n
        if stop >= 0 and n - stop >= round(stand_s / STEP_S):
            break
    if stop < 0:
        raise ValueError(f"brake pedal {brake_pedal} does not stop the car within {max_s} s")
    return StopRecord(np.array(v), np.array(a), np.array(d), stop)


def without_vacuum(params: VehicleParams) -> VehicleParams:
    """The same car with no vacuum for its booster (engine off or vacuum line broken)."""
    return dataclasses.replace(
        params, engine=dataclasses.replace(params.engine, max_manifold_vacuum_pa=0.0)
    )


def holds_at_rest(
    params: VehicleParams,
    pedal_force_n: float,
    accel_pedal: float = 1.0,
    grade: float = 0.0,
    seconds: float = 5.0,
) -> bool:
    """Whether a car at rest in D with the brake pressed at ``pedal_force_n`` stays within 5 cm
    of its place when the accelerator goes to ``accel_pedal`` for ``seconds``."""
    car = Vehicle(params)
    car.reset(0.0, grade)
    brake = pedal_for_force(pedal_force_n, params.brakes)
    hold = PlantInput(0.0, brake, 0.0, grade)
    for _ in range(round(1.0 / STEP_S)):  # pressure settles before the throttle opens
        car.step(hold, STEP_S)
    x0 = car.state.distance_m
    push = PlantInput(accel_pedal, brake, 0.0, grade)
    for _ in range(round(seconds / STEP_S)):
        car.step(push, STEP_S)
        if abs(car.state.distance_m - x0) > 0.05:
            return False
    return True


def holding_force_n(
    params: VehicleParams | None = None,
    accel_pedal: float = 1.0,
    grade: float = 0.0,
    tol_n: float = 2.0,
) -> float:
    """Least pedal force [N] that holds the car at rest against ``accel_pedal`` (bisection)."""
    vp = params if params is not None else midsize_sedan()
    lo, hi = 0.0, vp.brakes.full_pedal_force_n
    if not holds_at_rest(vp, hi, accel_pedal, grade):
        return math.inf
    while hi - lo > tol_n:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holds_at_rest(vp, mid, accel_pedal, grade) else (mid, hi)
    return hi


def main() -> int:
    """Print the stop and holding-force numbers of the default car."""
    car = Vehicle()
    print("stop from v0 with constant brake pedal (D, level road)")
    print("  v0[m/s] pedal  decel  max_jump  overshoot  back_speed  rock_back[mm]  v_after_2s")
    for v0 in (5.0, 15.0, 30.0):
        for pedal in (0.1, 0.2, 0.3, 0.6, 1.0):
            r = brake_to_stop(car, v0, pedal)
            print(
                f"  {v0:6.1f} {pedal:5.2f} {r.stop_decel_mps2:6.2f} {r.max_step_jump_mps2:8.2f}"
                f" {r.overshoot_mps2:9.2f} {r.back_speed_mps:10.3f} {1e3 * r.rock_back_m:12.1f}"
                f" {r.final_speed_mps(1.0):10.1e}"
            )
    vp = midsize_sedan()
    print("pedal force to hold the car at rest against full throttle (D, level road):")
    print(f"  with vacuum    {holding_force_n(vp):7.0f} N")
    print(f"  without vacuum {holding_force_n(without_vacuum(vp)):7.0f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
