"""The full vehicle's output: each per-wheel array is its own block of the last sub-step's
outputs, and a later step leaves an earlier output unchanged."""

import numpy as np

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle import _kernel as k


def test_wheel_arrays_are_the_aux_blocks_and_outlive_the_next_step():
    car = Vehicle()
    car.reset(15.0, 0.02)
    first = car.step(PlantInput(0.4, 0.0, 0.1, 0.02), STEP_S)
    aux = car._aux.copy()
    for name, start in (("tyre_fx_n", k.A_FX0), ("tyre_fy_n", k.A_FY0),
                        ("tyre_fz_n", k.A_FZ0), ("wheel_torque_nm", k.A_TW0)):  # fmt: skip
        assert np.array_equal(getattr(first, name), aux[start : start + 4]), name
    kept = {n: getattr(first, n).copy() for n in ("tyre_fx_n", "tyre_fz_n", "wheel_torque_nm")}
    second = car.step(PlantInput(0.0, 0.6, -0.1, 0.02), STEP_S)
    for name, values in kept.items():
        assert np.array_equal(getattr(first, name), values), name
        assert not np.array_equal(getattr(second, name), values), name
    assert first.brake_torque_nm == 0.0 < second.brake_torque_nm


def test_packed_model_holds_the_parameters_and_tables():
    from ua_sumo.vehicle.plant import _pack

    car = Vehicle()
    vp = car.params
    views = k.unpack_model(car._model)
    expected = (
        _pack(vp),
        np.array(vp.tyre.as_tuple()),
        np.array(vp.engine.map_throttle),
        np.array(vp.engine.map_rpm),
        np.asarray(vp.engine.torque_map_nm),
        np.array(vp.converter.speed_ratio),
        vp.converter.capacity_table,
        vp.converter.torque_ratio_table,
        np.array(vp.gearbox.ratios),
        np.array(vp.gearbox.upshift_closed_mps),
        np.array(vp.gearbox.upshift_open_mps),
    )
    assert len(views) == len(expected)
    for got, want in zip(views, expected, strict=True):
        assert got.shape == np.shape(want) and np.array_equal(got, want)
    assert views[0][k.P["mass"]] == vp.body.mass_kg
    with np.testing.assert_raises(ValueError):  # a table of the wrong length is refused
        k.pack_model(*expected[:9], expected[9][:-1], expected[10])


def test_int_inputs_give_the_float_inputs_result():
    # The plant hands numba floats only: an int field neither changes the result nor makes
    # numba compile another signature of the kernel.
    runs = []
    for inp in (PlantInput(1, 0, 0, 0), PlantInput(1.0, 0.0, 0.0, 0.0)):
        car = Vehicle()
        car.reset(0.0, 0.0)
        for _ in range(20):
            out = car.step(inp, STEP_S)
        runs.append((out.vx_mps, out.engine_rpm, car._x.copy()))
    assert runs[0][0] == runs[1][0] > 0.0 and runs[0][1] == runs[1][1]
    assert np.array_equal(runs[0][2], runs[1][2])
    if hasattr(k.advance, "signatures"):
        assert len(k.advance.signatures) == 1


def _reference_output(car, inp):
    """PlantOutput's fields read one by one from the state and the last sub-step's outputs,
    as the field docs define them (the straightforward reading the step must equal)."""
    import math

    from ua_sumo.vehicle.params import RPM_TO_RADPS

    x, a = car._x, car._aux
    vx, vy = float(x[k.X_VX]), float(x[k.X_VY])
    tb = [float(a[k.A_TB0 + i]) for i in range(4)]
    return {
        "accel_pedal": inp.accel_pedal, "throttle": float(x[k.X_THR]),
        "brake_pedal": inp.brake_pedal, "steering_wheel_rad": inp.steering_wheel_rad,
        "engine_rpm": float(x[k.X_WE]) / RPM_TO_RADPS, "speed_mps": math.hypot(vx, vy),
        "yaw_rate_radps": float(x[k.X_R]), "long_accel_mps2": float(x[k.X_AX]),
        "vx_mps": vx, "vy_mps": vy, "vz_mps": vx * math.sin(math.atan(inp.grade)),
        "gear": int(x[k.X_GEAR]), "engine_torque_nm": float(a[k.A_TE]),
        "wheel_torque_nm": a[k.A_TW0 : k.A_TW0 + 4], "tyre_fx_n": a[k.A_FX0 : k.A_FX0 + 4],
        "tyre_fy_n": a[k.A_FY0 : k.A_FY0 + 4], "tyre_fz_n": a[k.A_FZ0 : k.A_FZ0 + 4],
        "brake_torque_nm": abs(tb[0]) + abs(tb[1]) + abs(tb[2]) + abs(tb[3]),
    }  # fmt: skip


def _hard_scripts():
    """(start speed, grade, inputs per step): a launch with a shift, an ABS stop, stop and go,
    holding and rolling back on a grade, torque and wheel-speed UA, a weak brake with assist,
    steering."""
    launch = [PlantInput(1.0, 0.0, 0.0, 0.0)] * 300
    abs_stop = [PlantInput(0.0, 1.0, 0.05, 0.0)] * 200
    stop_go = [PlantInput(0.6, 0.0, 0.0, 0.01) if (i // 50) % 2 else PlantInput(0.0, 0.5, 0.0,
               0.01) for i in range(300)]  # fmt: skip
    grade = [PlantInput(0.0, 0.4 if i < 100 else 0.0, 0.0, 0.12) for i in range(250)]
    faults = [PlantInput(0.3, 0.0, 0.2, 0.03, 60.0 if i < 100 else 0.0,
                         0.1 if i >= 100 else 0.0) for i in range(200)]  # fmt: skip
    weak = [PlantInput(0.0, 0.5, -0.1, -0.02, brake_effectiveness=0.5, assist_brake=0.2,
                       throttle_limit=0.0)] * 150  # fmt: skip
    return [(0.0, 0.0, launch), (25.0, 0.0, abs_stop), (0.0, 0.01, stop_go), (0.0, 0.12, grade),
            (15.0, 0.03, faults), (20.0, -0.02, weak)]  # fmt: skip


def test_output_is_the_state_read_as_each_field_defines_it():
    # Bit for bit and type for type (Python floats, an int gear), on every step of the hard
    # scripts; the per-wheel arrays are copies, not views of the plant's state.
    car = Vehicle()
    seen = set()
    for v0, grade, inputs in _hard_scripts():
        car.reset(v0, grade)
        for inp in inputs:
            out = car.step(inp, STEP_S)
            for name, want in _reference_output(car, inp).items():
                got = getattr(out, name)
                if isinstance(want, np.ndarray):
                    assert np.array_equal(got, want) and not np.shares_memory(got, car._work)
                else:
                    assert got == want and type(got) is type(want), (name, got, want)
            seen.add((out.gear, out.brake_torque_nm > 0.0, out.speed_mps < 0.1))
    assert {g for g, _, _ in seen} >= {1, 2, 3} and (1, True, True) in seen


def test_a_new_step_length_takes_its_own_sub_steps():
    # The sub-step count is kept per step length: a change of dt_s counts anew, and a length
    # that is no whole number of sub-steps is refused after a good one too.
    halves, whole = Vehicle(), Vehicle()
    for car in (halves, whole):
        car.reset(10.0, 0.0)
    inp = PlantInput(0.4, 0.0, 0.1, 0.0)
    whole.step(inp, STEP_S)
    halves.step(inp, STEP_S / 2)
    assert not np.array_equal(halves._x, whole._x)
    halves.step(inp, STEP_S / 2)
    assert np.array_equal(halves._x, whole._x)
    with np.testing.assert_raises(ValueError):
        halves.step(inp, 0.0105)


def test_step_is_the_kernel_called_with_the_inputs_in_order():
    # The step calls the kernel's compiled entry directly (no type dispatch): it must be the
    # dispatcher's call with PlantInput's fields in their order, on every hard script.
    car = Vehicle()
    h = car.params.substep_s
    for v0, grade, inputs in _hard_scripts():
        car.reset(v0, grade)
        twin = car._work.copy()
        for inp in inputs:
            car.step(inp, STEP_S)
            k.advance(twin, car._model, round(STEP_S / h), h, *map(float, (
                inp.accel_pedal, inp.brake_pedal, inp.steering_wheel_rad, inp.grade,
                inp.engine_torque_offset_nm, inp.drive_wheel_speed_offset_mps,
                inp.brake_effectiveness, inp.assist_brake, inp.throttle_limit)))  # fmt: skip
            assert np.array_equal(car._work, twin)


def test_a_copied_or_pickled_car_steps_as_the_original():
    import copy
    import pickle

    car = Vehicle()
    car.reset(12.0, 0.03)
    twins = (copy.deepcopy(car), pickle.loads(pickle.dumps(car)))
    inp = PlantInput(0.5, 0.0, 0.2, 0.03)
    for _ in range(30):
        car.step(inp, STEP_S)
        for twin in twins:
            twin.step(inp, STEP_S)
    for twin in twins:
        assert np.array_equal(twin._work, car._work) and twin._work is not car._work
