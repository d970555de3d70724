"""Understeer gradient (single-track and full model), energy balance, sub-step convergence."""

import math

import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle, VehicleParams
from ua_sumo.vehicle.single_track import (
    SingleTrackParams,
    SingleTrackState,
    derivatives,
    predict,
)

V = 20.0
DELTA = 0.01


def _steady_yaw_rate(p: SingleTrackParams, v: float = V) -> float:
    """r = v delta / (L + K_us v^2)."""
    return v * DELTA / (p.wheelbase_m + p.understeer_gradient_rad_per_mps2 * v**2)


def test_single_track_matches_understeer_formula():
    p = SingleTrackParams.from_vehicle(VehicleParams())
    assert p.understeer_gradient_rad_per_mps2 > 0.0  # the sedan understeers
    drag = 0.5 * 1.225 * p.drag_area_m2 * V * V
    s = predict(SingleTrackState(vx_mps=V), drag, DELTA, 6.0, 0.01, p)[-1]
    assert s.yaw_rate_radps == pytest.approx(_steady_yaw_rate(p), rel=0.01)


def test_single_track_earth_frame_transform():
    p = SingleTrackParams()
    d = derivatives(SingleTrackState(yaw_rad=math.pi / 2, vx_mps=10.0, vy_mps=1.0), 0.0, 0.0, p)
    assert d[0] == pytest.approx(-1.0) and d[1] == pytest.approx(10.0)
    straight = predict(SingleTrackState(vx_mps=10.0), 0.0, 0.0, 2.0, 0.02, p)[-1]
    assert straight.y_m == 0.0 and straight.x_m > 19.0


def test_full_model_yaw_rate_agrees_in_linear_range():
    car = Vehicle()
    car.reset(V, 0.0)
    sw = DELTA * car.params.body.steering_ratio
    pedal = 0.12
    for _ in range(round(8.0 / STEP_S)):  # hold the speed with a P controller on the pedal
        out = car.step(PlantInput(pedal, 0.0, sw, 0.0), STEP_S)
        pedal = min(max(pedal + 0.02 * (V - out.vx_mps), 0.0), 1.0)
    assert out.vx_mps == pytest.approx(V, abs=0.5)
    r_ana = _steady_yaw_rate(SingleTrackParams.from_vehicle(car.params), out.vx_mps)
    assert out.yaw_rate_radps == pytest.approx(r_ana, rel=0.06)
    assert car.state.roll_rad > 0.0  # rolls out of the left turn


def test_energy_balance_over_a_drive():
    car = Vehicle()
    car.reset(5.0, 0.0)
    ke0 = car.kinetic_energy_j
    plan = [
        (PlantInput(0.5, 0.0, 0.0, 0.04), 6.0),
        (PlantInput(0.3, 0.0, 1.0, 0.04), 4.0),
        (PlantInput(0.0, 0.3, -0.5, -0.02), 3.0),
    ]
    for inp, sec in plan:
        for _ in range(round(sec / STEP_S)):
            car.step(inp, STEP_S)
    e = car.energy
    losses = e.brake_loss + e.rolling_loss + e.slip_loss + e.drag_loss
    gain = car.kinetic_energy_j - ke0 + e.grade_work
    assert e.drive > 1e5
    assert e.drive == pytest.approx(gain + losses, rel=0.01)
    # Engine side: crank work = engine KE change + converter, line and wheel-drive work.
    assert e.engine > e.drive > 0.0 and e.converter_loss > 0.0 and e.driveline_loss > 0.0


def _final_speed(h: float) -> tuple[float, float]:
    car = Vehicle(VehicleParams(substep_s=h))
    car.reset(17.0, 0.0)
    for i in range(100):
        car.step(PlantInput(0.3, 0.0, 0.8 if i > 20 else 0.0, 0.0), STEP_S)
    return car.state.vx_mps, car.state.yaw_rate_radps


def test_halving_substep_shrinks_error_first_order():
    ref = _final_speed(1.25e-4)
    errs = [abs(_final_speed(h)[1] - ref[1]) for h in (2e-3, 1e-3, 5e-4)]
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.35)
    assert errs[1] / errs[2] == pytest.approx(2.0, rel=0.35)
    assert errs[1] < 2e-3 * abs(ref[1])  # the default 1 ms step (measured 1.3e-3)
