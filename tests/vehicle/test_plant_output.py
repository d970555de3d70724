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
