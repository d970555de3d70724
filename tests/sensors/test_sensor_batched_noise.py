"""The sensors draw their noise many ticks at a time; the readings must be exactly those of
one draw per tick (the straightforward reading of section 2.3.3 written out below), across
batch boundaries, with an invalid tick and a GPS slower than the bus."""

import math

import numpy as np

from ua_sumo.constants import STEP_S
from ua_sumo.sensors import CHANNEL_NAMES, GpsParams, SensorParams, SensorSuite, earth_velocity
from ua_sumo.sensors.channels import CHANNELS
from ua_sumo.sensors.gps import GPS_NOISE_BATCH, grade_angle_from_gps
from ua_sumo.sensors.suite import NOISE_BATCH
from ua_sumo.signals import DriverCommand

PARAMS = SensorParams(
    throttle_noise_std=0.02,
    engine_rpm_noise_std=25.0,
    oversampled_channels=("long_accel_mps2", "engine_rpm", "speed_mps"),
    gps=GpsParams(rate_hz=10.0),
)
BUS = [n for n in CHANNEL_NAMES if not CHANNELS[CHANNEL_NAMES.index(n)].gps]


def reference(outputs, seed, commands=None, times=None, p=PARAMS):
    """Per tick: draw (oversample, bus) normals, add them; GPS: three normals per fix. The
    pedal channels read ``commands`` where given; the interpolation starts from the last tick
    only when time moved forward."""
    bus_rng, gps_rng = np.random.default_rng(seed).spawn(2)
    std = [p.noise_std(n) for n in BUS]
    idx = [BUS.index(n) for n in p.oversampled_channels]
    n_os = p.oversample_factor
    prev, prev_t, last_fix, next_fix, rows = None, math.nan, (math.nan,) * 3, -math.inf, []
    for k, out in enumerate(outputs):
        t = k * STEP_S if times is None else times[k]
        truth = [float(getattr(out, n)) for n in CHANNEL_NAMES]
        if commands is not None:
            truth[0], truth[2] = float(commands[k].accel_pedal), float(commands[k].brake_pedal)
        if not t > prev_t:
            prev = None
        prev_t = t
        clean = [v if c.min_value <= v <= c.max_value else math.nan
                 for v, c in zip(truth, CHANNELS, strict=True)]  # fmt: skip
        z = bus_rng.standard_normal((n_os, len(BUS))).tolist()
        bus = clean[: len(BUS)]
        measured = [a + s * b for a, s, b in zip(bus, std, z[-1], strict=True)]
        start = [bus[i] if prev is None or not math.isfinite(prev[i]) else prev[i] for i in idx]
        over = [[a + (f + 1.0) / n_os * (bus[i] - a) + std[i] * z[f][i] for f in range(n_os)]
                for i, a in zip(idx, start, strict=True)]  # fmt: skip
        prev = bus
        fresh = t >= next_fix - 1e-9
        if fresh:
            e = earth_velocity(*clean[-3:])
            n = gps_rng.standard_normal(3).tolist()
            h, v = p.gps.horizontal_noise_std_mps, p.gps.vertical_noise_std_mps
            last_fix = (e[0] + h * n[0], e[1] + h * n[1], e[2] + v * n[2])
            next_fix = (t if math.isinf(next_fix) else next_fix) + p.gps.period_s
        values = measured + list(last_fix)
        rows.append((values, [math.isfinite(x) for x in values], over, fresh))
    return rows


def test_batched_noise_gives_the_readings_of_one_draw_per_tick(make_output):
    n = 5 * NOISE_BATCH + 7
    assert n // 5 > GPS_NOISE_BATCH  # the GPS (10 Hz) crosses a batch of its own too
    outputs = [
        make_output(speed_mps=20.0 + 0.01 * k, long_accel_mps2=0.5 * math.sin(0.1 * k),
                    engine_rpm=math.nan if k == 60 else 2500.0 + k)
        for k in range(n)
    ]  # fmt: skip
    suite = SensorSuite(PARAMS)
    suite.reset(np.random.default_rng(11))
    got = [suite.step(k * STEP_S, out) for k, out in enumerate(outputs)]
    want = reference(outputs, 11)
    for r, (values, valid, over, fresh) in zip(got, want, strict=True):
        assert np.array_equal(r.values, np.array(values), equal_nan=True)
        assert r.valid.tolist() == valid
        assert np.array_equal(r.oversampled, np.array(over), equal_nan=True)
        assert r.oversampled.flags.c_contiguous
        assert r.gps_fresh == fresh
    assert not got[60].is_valid("engine_rpm") and got[61].is_valid("engine_rpm")
    assert sum(r.gps_fresh for r in got) == math.ceil(n / 5)
    # The grade is eq. 2.21 on each fresh fix.
    fix = [r for r in got if r.gps_fresh][-1]
    assert fix.grade_est_rad == grade_angle_from_gps(fix.vx_mps, fix.vy_mps, fix.vz_mps)
    # An all-valid reading shares a read-only flag array: nothing can change it in place.
    assert not got[0].valid.flags.writeable


def test_pedals_from_the_command_and_a_step_back_in_time(make_output):
    # The pedal channels read the driver's command (out of range: invalid), and after time
    # steps back the oversampled channels start from the current truth: readings equal the
    # per-tick reference, bit for bit.
    n = 2 * NOISE_BATCH + 3
    outputs = [make_output(speed_mps=20.0 + 0.05 * k, accel_pedal=0.9, brake_pedal=0.0,
                           long_accel_mps2=0.3 * math.cos(0.2 * k)) for k in range(n)]  # fmt: skip
    commands = [DriverCommand(1.2 if k == 30 else 0.01 * k, 0.2) for k in range(n)]
    times = [k * STEP_S - (0.5 if k >= 70 else 0.0) for k in range(n)]
    suite = SensorSuite(PARAMS)
    suite.reset(np.random.default_rng(3))
    got = [suite.step(t, out, cmd) for t, out, cmd in zip(times, outputs, commands, strict=True)]
    want = reference(outputs, 3, commands, times)
    for r, (values, valid, over, _) in zip(got, want, strict=True):
        assert np.array_equal(r.values, np.array(values), equal_nan=True)
        assert r.valid.tolist() == valid
        assert np.array_equal(r.oversampled, np.array(over), equal_nan=True)
    assert got[29].accel_pedal == 0.29 and got[29].brake_pedal == 0.2
    assert not got[30].is_valid("accel_pedal") and math.isnan(got[30].accel_pedal)


def test_the_suites_tuple_path_of_the_gps_equals_its_fix_path():
    """``GpsReceiver.sample`` and ``GradeEstimator.update`` (the suite's path) give what
    ``step`` gives, fresh and held, through a NaN and a slow tick."""
    from ua_sumo.sensors.gps import GpsReceiver, GradeEstimator, GradeEstimatorParams

    params = GpsParams(rate_hz=10.0)
    a, b = GpsReceiver(params), GpsReceiver(params)
    a.reset(np.random.default_rng(5))
    b.reset(np.random.default_rng(5))
    ga = GradeEstimator(GradeEstimatorParams(filter_tau_s=0.3))
    gb = GradeEstimator(GradeEstimatorParams(filter_tau_s=0.3))
    fresh_seen = held_seen = 0
    for k in range(3 * GPS_NOISE_BATCH * 5 + 4):
        t = k * STEP_S
        vx = 1.0 if k % 37 == 0 else 20.0 + 0.01 * k
        vz = math.nan if k == 55 else 0.5 * math.sin(0.05 * k)
        fix = a.step(t, vx, 0.1, vz)
        got = b.sample(t, vx, 0.1, vz)
        assert got == (fix.vx_mps, fix.vy_mps, fix.vz_mps, fix.fresh) or (
            math.isnan(got[2]) and math.isnan(fix.vz_mps) and got[3] == fix.fresh
        )
        want_grade = ga.step(t, fix)
        got_grade = gb.update(t, *got)
        assert got_grade == want_grade or (
            math.isnan(got_grade[0]) and math.isnan(want_grade[0]) and got_grade[1] == want_grade[1]
        )
        fresh_seen += fix.fresh
        held_seen += not fix.fresh
    assert fresh_seen > GPS_NOISE_BATCH and held_seen > 3 * fresh_seen


def test_the_bus_kernels_compiled_entry_equals_its_dispatcher(make_output):
    """``SensorSuite.step`` calls the bus kernel's entry for its one signature; on the same
    inputs it writes what numba's dispatcher writes, and it is that entry (not the
    dispatcher) wherever numba is installed."""
    from ua_sumo.sensors import _kernel, suite
    from ua_sumo.vehicle._jit import HAVE_NUMBA

    s = SensorSuite(PARAMS)
    s.reset(np.random.default_rng(2))
    for k in range(3):
        s.step(k * STEP_S, make_output(speed_mps=20.0 + k), DriverCommand(0.3, 0.0))
    entry = suite._bus_entry
    assert entry is not None
    if HAVE_NUMBA:
        assert entry is not _kernel.bus_step and not hasattr(entry, "compile")
    truth = tuple(float(getattr(make_output(speed_mps=21.5), n)) for n in CHANNEL_NAMES)
    outs = []
    for fn in (entry, _kernel.bus_step):
        work, out = s._work.copy(), np.zeros((4, *s._os_shape))
        fn(truth, 0.25, 0.0, True, True, 3, s._z, work, out)
        outs.append((work, out))
    assert np.array_equal(outs[0][0], outs[1][0], equal_nan=True)
    assert np.array_equal(outs[0][1], outs[1][1])
    assert not np.array_equal(outs[0][0], s._work, equal_nan=True)  # the call did write
    # ... into its tick's block of the batch only.
    assert np.all(outs[0][1][3] != 0.0) and not outs[0][1][:3].any()


def test_values_of_other_number_types_and_the_gps_corners(make_output):
    """The suite hands the plant's and the command's values to the bus kernel as they come
    (its entry converts each with float()): numpy scalars, ints and a bool give the readings
    of their float() values. With the default settings (GPS every tick), through a vertical
    speed above the longitudinal one (no horizontal speed), reversing, standstill and NaN, each
    fresh fix's grade is eq. 2.21 on it (``GradeEstimator.step`` on its ``GpsFix``)."""
    p = SensorParams()
    n = NOISE_BATCH + 40
    outputs, commands = [], []
    for k in range(n):
        vx = 20.0 - 0.2 * k if k < 150 else 0.5 * (k - 200)  # zero at k = 100, then reverse
        vz = 25.0 if k == 30 else (math.nan if k == 44 else 0.4 * math.sin(0.05 * k))
        outputs.append(make_output(
            speed_mps=np.float64(abs(vx)), engine_rpm=2000 + k, throttle=np.float32(0.25),
            vx_mps=np.float64(vx), vz_mps=vz, steering_wheel_rad=k % 3 - 1, brake_pedal=False,
        ))  # fmt: skip
        commands.append(DriverCommand(np.float64(0.01 * (k % 50)), 0 if k % 2 else 0.125)
                        if k % 7 else None)  # fmt: skip
    suite = SensorSuite(p)
    suite.reset(np.random.default_rng(21))
    pairs = enumerate(zip(outputs, commands, strict=True))
    got = [suite.step(k * STEP_S, o, c) for k, (o, c) in pairs]
    cmds = [c if c is not None else DriverCommand(o.accel_pedal, o.brake_pedal)
            for o, c in zip(outputs, commands, strict=True)]  # fmt: skip
    want = reference(outputs, 21, cmds, p=p)
    held = math.nan  # eq. 2.21 on each valid fix, held otherwise (``GradeEstimator``)
    for k, (r, (values, valid, over, fresh)) in enumerate(zip(got, want, strict=True)):
        assert np.array_equal(r.values, np.array(values), equal_nan=True), k
        assert r.valid.tolist() == valid
        assert np.array_equal(r.oversampled, np.array(over), equal_nan=True)
        assert r.gps_fresh == fresh is True
        assert all(type(v) is float for v in r.values.tolist())
        ok = math.isfinite(r.vz_mps) and math.hypot(r.vx_mps, r.vy_mps) >= 2.0
        if ok:
            held = grade_angle_from_gps(r.vx_mps, r.vy_mps, r.vz_mps)
        assert r.grade_valid == ok
        assert r.grade_est_rad == held or math.isnan(r.grade_est_rad) and math.isnan(held)
    assert abs(got[30].vx_mps) < 0.2  # no horizontal speed: the noise only
    assert not got[44].is_valid("vz_mps") and not got[44].grade_valid
    assert got[120].vx_mps < -3.0 and got[120].grade_valid and not got[100].grade_valid
