"""The compiled step against reference numbers on hard cases whose grade, steering and pedals
change at every step, so that work wrongly taken out of the sub-step loop or out of the call
(a value kept from the previous call's inputs, a stale table bracket, a tyre coefficient in the
wrong place) shows at once.

The reference (``data/kernel_reference.json``) holds, for each case, the mean over the steps of
every entry of the state and last-sub-step outputs (``Vehicle._work``) and of every
``PlantOutput`` scalar, as the kernel of commit d821a07 computed them, before the kernel's
parameters were read into locals and the grade's trigonometry left the sub-step loop. Those
changes were bit for bit; the tolerance only covers other platforms' libm (last-bit
differences that the dynamics carry along: a steering or grade one bit off moves these means
by at most 2e-11 relative), far below what any wrong input gives (the previous step's grade
in place of this one's: 3e-2 and more).

Regenerate (only when the plant's maths changes on purpose, saying so in the commit):
``python tests/vehicle/test_kernel_reference.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle

REFERENCE = Path(__file__).parent / "data" / "kernel_reference.json"
OUTPUT_FIELDS = ("throttle", "engine_rpm", "speed_mps", "yaw_rate_radps", "long_accel_mps2",
                 "vx_mps", "vy_mps", "vz_mps", "gear", "engine_torque_nm",
                 "brake_torque_nm")  # fmt: skip


def _wave(i: int, period: int, lo: float, hi: float) -> float:
    return lo + (hi - lo) * 0.5 * (1.0 + math.sin(2.0 * math.pi * i / period))


def cases() -> dict[str, tuple[float, float, list[PlantInput]]]:
    """(start speed, start grade, inputs): every case moves the grade and the steering at every
    step; between them they launch, climb through the grade logic, stop with ABS, stand and
    roll on a grade, change lanes, and use every input of ``PlantInput``."""
    rng = np.random.default_rng(11)
    out: dict[str, tuple[float, float, list[PlantInput]]] = {}
    # Full-throttle launch up a rolling 3-9 % climb while weaving: every upshift meets the
    # grade logic at a grade that differs from the last step's.
    out["launch up a rolling climb"] = (0.0, 0.06, [
        PlantInput(1.0 if i < 600 else 0.6, 0.0, 0.3 * math.sin(i / 23.0),
                   _wave(i, 170, 0.03, 0.09))
        for i in range(1000)
    ])  # fmt: skip
    # ABS stop from 30 m/s in a lane change on a grade that changes every step, then standing
    # on it with the brake held.
    out["ABS stop in a lane change"] = (30.0, 0.0, [
        PlantInput(0.0, 1.0, 1.2 * math.sin(math.pi * i / 60.0) * (i < 120),
                   _wave(i, 37, -0.04, 0.04))
        for i in range(350)
    ])  # fmt: skip
    # Stop-and-go on a 2-10 % grade: gas, a firm stop (wheels locked below the ABS speed),
    # standing on the brake, brake released (roll-back), gas again; steering jitter throughout.
    stop_go = []
    for i in range(1200):
        ph = (i // 100) % 4
        gas, brake = ((0.45, 0.0), (0.0, 0.7), (0.0, 0.7), (0.0, 0.0))[ph]
        stop_go.append(PlantInput(gas, brake, 0.05 * math.sin(i / 7.0), _wave(i, 90, 0.02, 0.10)))
    out["stop and go on a grade"] = (0.0, 0.06, stop_go)
    # Lane changes at 25 m/s with throttle waves over rolling hills.
    out["lane changes over hills"] = (25.0, 0.0, [
        PlantInput(_wave(i, 130, 0.1, 0.6), 0.0, 1.5 * math.sin(2.0 * math.pi * i / 150.0),
                   _wave(i, 400, -0.05, 0.05))
        for i in range(900)
    ])  # fmt: skip
    # Every other input: the torque error and the wheel-speed fault (eq. 2.17, 2.14), brake
    # effectiveness, brake assist and the throttle limit, each switching on and off.
    faults = []
    a, st = 0.3, 0.0
    for i in range(1000):
        a = min(max(a + rng.normal(0.0, 0.04), 0.0), 1.0)
        st = 0.97 * st + rng.normal(0.0, 0.06)
        faults.append(PlantInput(
            a, 0.5 * (700 <= i < 800), st, 0.03 * math.sin(i / 41.0),
            engine_torque_offset_nm=80.0 * (100 <= i < 300),
            drive_wheel_speed_offset_mps=0.1 * (350 <= i < 500),
            brake_effectiveness=0.5 if 650 <= i < 760 else 1.0,
            assist_brake=0.6 * (760 <= i < 820),
            throttle_limit=0.0 if 560 <= i < 620 else 1.0,
        ))  # fmt: skip
    out["faults and mitigation"] = (8.0, 0.0, faults)
    return out


def run_case(v0: float, grade: float, inputs: list[PlantInput]) -> dict[str, list[float]]:
    """Means over the steps of the work array's entries and the output scalars."""
    car = Vehicle()
    car.reset(v0, grade)
    work = np.zeros(car._work.shape[0])
    outs = np.zeros(len(OUTPUT_FIELDS))
    for inp in inputs:
        o = car.step(inp, STEP_S)
        work += car._work
        outs += [float(getattr(o, f)) for f in OUTPUT_FIELDS]
    n = len(inputs)
    return {"work": (work / n).tolist(), "output": (outs / n).tolist()}


@pytest.mark.parametrize("name", list(cases()))
def test_step_matches_the_reference(name):
    ref = json.loads(REFERENCE.read_text())[name]
    got = run_case(*cases()[name])
    for key in ("work", "output"):
        r, g = np.array(ref[key]), np.array(got[key])
        # Entries near zero (vy on a straight, unused accumulators) get an absolute floor.
        scale = np.maximum(np.abs(r), 1e-6)
        worst = int(np.argmax(np.abs(g - r) / scale))
        np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-15, err_msg=f"{name}: {key}[{worst}]")


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    data = {name: run_case(*case) for name, case in cases().items()}
    REFERENCE.write_text(json.dumps(data, indent=0) + "\n")
    print(f"wrote {REFERENCE}")
