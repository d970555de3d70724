"""The model-based detector's compiled core (``detect._rational_kernel``) against its Python
reference (``ModelBasedCore(compiled=False)``), in lockstep: every step's outputs and the whole
state equal to the bit, on hand-made hard cases (lane changes with a competitor and eq. 3.29's
estimate, stop-and-go, neighbours appearing, dropping out and changing, grades, the 3-s reset
with the car in the other lane) and on the full vehicle in the loop (a human driver with UA)."""

import math

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.detect import _rational_kernel as K
from ua_sumo.detect.model_based import (
    ModelBasedCore,
    ModelBasedDetector,
    ModelBasedParams,
    StepInput,
)
from ua_sumo.detect.rational import RoadInfo
from ua_sumo.drivers.acc import Mode
from ua_sumo.sensors.neighbours import MISSING, NeighbourReading, SensedCar
from ua_sumo.vehicle._jit import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the kernel is plain Python without numba")


# --------------------------------------------------------------------------- the two states


def _nb(n, seen_s):
    if n is None:
        return [0.0]
    return [1.0, float(n.vehicle_id[5:]), n.gap_m, n.speed_mps, n.accel_mps2,
            float(n.lane_index), n.length_m, seen_s]  # fmt: skip


def python_state(core: ModelBasedCore) -> dict[str, list[float]]:
    """The reference core's state, named and ordered as ``kernel_state`` gives the kernel's."""
    c = core.copy
    out = {
        "q": [core.q], "ex": list(core.ex_hist), "ey": [core.ey],
        "window": [core.window_start_s, core.sum_dfx, core.n, core.car_changes,
                   core.model_changes, core.car_lane, core.copy_lane],
        "accels": [core.n_accel, *core.accels[: min(core.n_accel, len(core.accels))]],
        "car": [float(c.started), *c._v, c.pose.s_m, c.pose.lateral_m, c.pose.heading_rad,
                c.pose.speed_mps, c.accel_mps2],
    }  # fmt: skip
    if not c.started:
        return out
    m = c.model
    st = m.lateral.state
    pred = st.prediction
    out.update({
        "acc": [m.lateral.q, 1.0 if m.acc.mode is Mode.FOLLOWING else 0.0, m.acc.integral_m,
                m.acc.prev_error_mps],
        "align": [0.0] if m.align_accel_mps2 is None else [1.0, m.align_accel_mps2],
        "last": [0.0] if m._last_command_mps2 is None else [1.0, m._last_command_mps2],
        "slope": [m._slope_grade, m._slope_n],
        "desired": [m.desired.next_sample_s, m.desired.estimate_mps, *m.desired.queue],
        "headway": [] if m.headway is None else [m.headway.next_sample_s,
                                                 m.headway.estimate_mps, *m.headway.queue],
        "lateral": [*st.steer, st.target_lane, st.origin_lane, float(st.changing),
                    st.lane_entered_s],
        "competitor": ([0.0] if st.competitor_id is None else [1.0, float(st.competitor_id[5:])])
                      + [st.competitor_estimate.q_lo, st.competitor_estimate.q_hi],
        "prediction": [0.0] if pred is None else [1.0, float(pred.competitor_id[5:]),
                                                  pred.ego_accel_mps2,
                                                  pred.competitor_accel_mps2],
        "memory_b": _nb(st.last_leader, st.last_leader_s),
        "memory_a": _nb(st.last_adjacent_leader, st.last_adjacent_leader_s),
    })  # fmt: skip
    return out


def kernel_state(core: ModelBasedCore) -> dict[str, list[float]]:
    """The compiled core's state array, read into ``python_state``'s names and order."""
    k = core._kernel
    s, p = k.st, k.p
    o_acc, n_acc = int(p[K.P_OFF_ACC]), int(p[K.P_N_ACC])
    n_seen = min(int(s[K.S_N_ACCEL]), n_acc)
    out = {
        "q": [s[K.S_Q]], "ex": [s[K.S_EX0], s[K.S_EX1], s[K.S_EX2]], "ey": [s[K.S_EY]],
        "window": [s[K.S_WSTART], s[K.S_SUM_DFX], s[K.S_N], s[K.S_CAR_CHANGES],
                   s[K.S_MODEL_CHANGES], s[K.S_CAR_LANE], s[K.S_COPY_LANE]],
        "accels": [s[K.S_N_ACCEL], *s[o_acc : o_acc + n_seen]],
        "car": [s[K.S_STARTED], s[K.S_VX], s[K.S_VY], s[K.S_W], s[K.S_S], s[K.S_LAT],
                s[K.S_HEAD], s[K.S_SPEED], s[K.S_CACCEL]],
    }  # fmt: skip
    if s[K.S_STARTED] == 0.0:
        return out
    o_ds, o_hw = int(p[K.P_OFF_DSQ]), int(p[K.P_OFF_HWQ])
    n_ds, n_hw = int(p[K.P_DS_N]), int(p[K.P_HW_N])

    def memory(o, seen):
        return [0.0] if s[o] == 0.0 else [*s[o : o + K.NB], s[seen]]

    out.update({
        "acc": [s[K.S_LAT_Q], s[K.S_MODE], s[K.S_INTEGRAL], s[K.S_PREV_ERROR]],
        "align": [0.0] if s[K.S_HAS_ALIGN] == 0.0 else [1.0, s[K.S_ALIGN]],
        "last": [0.0] if s[K.S_HAS_LAST] == 0.0 else [1.0, s[K.S_LAST]],
        "slope": [s[K.S_SLOPE_GRADE], s[K.S_SLOPE_N]],
        "desired": [s[K.S_DS_NEXT], s[K.S_DS_MEAN], *s[o_ds : o_ds + n_ds]],
        "headway": [] if p[K.P_HAS_HEADWAY] == 0.0 else [s[K.S_HW_NEXT], s[K.S_HW_MEAN],
                                                         *s[o_hw : o_hw + n_hw]],
        "lateral": [s[K.S_REF], s[K.S_INT], s[K.S_PATH], s[K.S_PATH_RATE], s[K.S_TARGET],
                    s[K.S_ORIGIN], s[K.S_CHANGING], s[K.S_LANE_ENTERED]],
        "competitor": ([0.0] if s[K.S_HAS_CID] == 0.0 else [1.0, s[K.S_CID]])
                      + [s[K.S_QLO], s[K.S_QHI]],
        "prediction": [0.0] if s[K.S_HAS_PRED] == 0.0 else [1.0, s[K.S_PRED_ID],
                                                            s[K.S_PRED_EGO], s[K.S_PRED_COMP]],
        "memory_b": memory(K.S_LL, K.S_LL_S),
        "memory_a": memory(K.S_LA, K.S_LA_S),
    })  # fmt: skip
    return out


def state_differences(ref: ModelBasedCore, fast: ModelBasedCore) -> dict:
    a, b = python_state(ref), kernel_state(fast)
    assert a.keys() == b.keys()
    return {k: (a[k], b[k]) for k in a
            if not np.array_equal(np.asarray(a[k], float), np.asarray(b[k], float),
                                  equal_nan=True)}  # fmt: skip


# --------------------------------------------------------------------------- hand-made cases


def _car(track, range_m, rate, accel, lane, length=4.5):
    return SensedCar(int(track), float(range_m), float(rate), float(accel), length, int(lane),
                     True)  # fmt: skip


def hard_inputs(seed: int, seconds: float) -> list[StepInput]:
    """A car on a two-lane road whose every part moves: its speed goes through stops and
    launches, it changes lanes now and then (and drifts across the line once in a while),
    the grade, curvature and limit change; a slow leader makes the copy want to pass while a
    follower in the other lane, its acceleration changing every second, is the game's
    competitor (eq. 3.29 updates); targets drop out for single steps, disappear for seconds
    and come back as new tracks; the accelerometer is invalid at times."""
    rng = np.random.default_rng(seed)
    n = round(seconds / STEP_S)
    s, v, lane, lat = 100.0, 20.0, 0, -1.75
    v_target, lat_target, next_track = 20.0, -1.75, 10
    tracks = [1, 2, 3, 4]
    gaps = [40.0, 25.0, 60.0, 15.0]
    rates = [-3.0, 0.5, 1.0, 1.5]
    accels = [0.0, 0.0, 0.0, 0.5]
    away = [0, 0, 0, 0]
    road = RoadInfo(0.0, 0.0, 30.0, 3.5)
    out = []
    for k in range(n):
        t = k * STEP_S
        if k % 250 == 0:  # a new speed to reach: stops and launches
            v_target = float(rng.choice([0.0, 8.0, 18.0, 25.0, 30.0], p=[0.2, 0.15, 0.25, 0.2,
                                                                       0.2]))  # fmt: skip
        if k % 400 == 200:  # a lane change of the car (or, once in a while, a drift)
            lane = 1 - lane
            lat_target = (lane - 0.5) * 3.5 if rng.random() < 0.8 else 0.3 * (1 - 2 * lane)
        if k % 500 == 0:
            road = RoadInfo(float(rng.uniform(-0.06, 0.06)), float(rng.uniform(-2e-3, 2e-3)),
                            float(rng.choice([25.0, 30.0, 33.0])), 3.5)  # fmt: skip
        if 750 <= k % 1500 < 1350:
            v_target = 0.0  # a stop of some seconds in every half minute
        a = -3.0 if v_target == 0.0 < v else float(np.clip(v_target - v, -3.0, 2.0))
        v = max(v + a * STEP_S, 0.0)
        s += v * STEP_S
        lat += float(np.clip(lat_target - lat, -1.2 * STEP_S, 1.2 * STEP_S))
        heading = float(np.clip(lat_target - lat, -0.05, 0.05)) * (v > 1.0)
        cars = []
        for i in range(4):
            if k % 50 == 0:
                accels[i] = float(rng.uniform(-2.5, 1.5))
                rates[i] = float(np.clip(rates[i] + rng.normal(0.0, 1.0), -6.0, 6.0))
            if away[i] > 0:
                away[i] -= 1
                if away[i] == 0:  # back, as a new track, somewhere in range
                    tracks[i], next_track = next_track, next_track + 1
                    gaps[i] = float(rng.uniform(5.0, 90.0))
                cars.append(MISSING)
                continue
            gaps[i] = gaps[i] + rates[i] * STEP_S
            if gaps[i] < 1.0 or gaps[i] > 140.0:
                rates[i] = -rates[i]
                gaps[i] = float(np.clip(gaps[i], 1.0, 140.0))
            if rng.random() < 0.002:
                away[i] = int(rng.integers(10, 300))
            if rng.random() < 0.02:  # a single dropout
                cars.append(MISSING)
                continue
            other = i >= 2
            car_lane = (1 - lane) if other else lane
            if rng.random() < 0.01:
                car_lane = lane if other else 1 - lane  # seen in the other lane a moment
            cars.append(_car(tracks[i], gaps[i], rates[i], accels[i], car_lane))
        nb = NeighbourReading(t, s + rng.normal(0.0, 0.05), lat + rng.normal(0.0, 0.05),
                              heading, 1 if lat > 0.0 else 0, *cars)  # fmt: skip
        meas = a + rng.normal(0.0, 0.2) if rng.random() > 0.05 else math.nan
        # A side slip of the size of the speed near standstill: the copy's hypot(v_x, v_y)
        # (its speed at a reset, its drag) meets pairs of comparable size there.
        vy = 0.1 * heading + float(rng.normal(0.0, 0.2)) * min(v, 1.0)
        out.append(StepInput(t, nb, road, v, v, vy, 0.0, meas))
    return out


def lockstep(inputs, params=None, every=1) -> dict[str, float]:
    """Both cores over ``inputs``: each step's outputs equal, the states equal every ``every``
    steps. Returns what the run went through (the test asserts the cases were reached)."""
    params = params or ModelBasedParams()
    ref, fast = ModelBasedCore(params, compiled=False), ModelBasedCore(params, compiled=True)
    seen = dict.fromkeys(("prediction", "estimate", "changing", "following", "stopped",
                          "negotiating", "held_b", "held_a"), 0)  # fmt: skip
    est0 = None
    wk0 = 2 * fast._kernel.n_st  # the work array: the lateral driver's held B and A
    for i, x in enumerate(inputs):
        a, b = ref.step(x), fast.step(x)
        assert repr(a) == repr(b), f"step {i} at {x.time_s} s: {a} != {b}"
        if i % every == 0:
            diff = state_differences(ref, fast)
            assert not diff, f"step {i} at {x.time_s} s: {diff}"
        st = ref.copy.model.lateral.state
        seen["prediction"] += st.prediction is not None
        est = (st.competitor_estimate.q_lo, st.competitor_estimate.q_hi)
        seen["estimate"] += est0 is not None and est != est0 and st.competitor_id is not None
        est0 = est
        seen["changing"] += st.changing
        seen["following"] += ref.copy.model.acc.mode is Mode.FOLLOWING
        seen["stopped"] += x.speed_mps == 0.0  # the car stands (a reset may find it so)
        seen["negotiating"] += st.competitor_id is not None
        wk = fast._kernel.mem[wk0:]
        seen["held_b"] += wk[K.W_HLEAD] != 0.0 and wk[K.W_LEAD] == 0.0
        seen["held_a"] += wk[K.W_HALEAD] != 0.0 and wk[K.W_ALEAD] == 0.0
    seen["fills"] = sum(fast._kernel._filled)
    return seen


@pytest.mark.parametrize(
    ("seed", "seconds"),
    [(0, 40.0), (1, 40.0), (2, 40.0)]
    + [pytest.param(seed, 180.0, marks=pytest.mark.slow) for seed in range(3, 9)],
)
def test_the_compiled_core_is_the_python_core_bit_for_bit_on_hard_cases(seed, seconds):
    seen = lockstep(hard_inputs(seed, seconds))
    # The run reached what it is about: the game with a competitor and its predictions,
    # eq. 3.29's estimate moving, the copy changing lanes, following, standing, the lateral
    # driver holding B and A it lost sight of, and the kernel asking for beta and q values it
    # had not cached.
    cases = ("prediction", "estimate", "changing", "following", "stopped", "held_b", "held_a",
             "fills")  # fmt: skip
    for case in cases:
        assert seen[case] > 0, (case, seen)


def test_the_compiled_core_follows_the_printed_readings_too():
    # Eq. 3.9's t0 instead of the headway estimate, the PID carried over the resets and the
    # mode switch as printed, the symmetric speed score: the same floats.
    import dataclasses

    p = ModelBasedParams()
    rational = dataclasses.replace(p.rational, headway=None, bumpless_mode_switch=False)
    params = dataclasses.replace(p, rational=rational, bumpless_reset=False, forward_only=False,
                                 score_kind="speed", speed_threshold_mps=0.5)  # fmt: skip
    seen = lockstep(hard_inputs(3, 30.0), params)
    assert seen["changing"] > 0 and seen["following"] > 0


def test_a_cache_miss_restarts_the_step_from_its_state():
    # A cold cache: the first step that negotiates asks for beta(q) and starts again; a
    # prefilled wrong value shows the kernel reads the cache (the answer moves).
    inputs = hard_inputs(0, 20.0)
    cold = ModelBasedCore(ModelBasedParams(), compiled=True)
    out = [cold.step(x) for x in inputs]
    assert cold._kernel._filled[0] > 0
    ref = ModelBasedCore(ModelBasedParams(), compiled=False)
    assert [repr(ref.step(x)) for x in inputs] == [repr(o) for o in out]
    wrong = ModelBasedCore(ModelBasedParams(), compiled=True)
    wrong._kernel.cache[0, 0, :] = 0.0  # beta(0) ...
    wrong._kernel.cache[1, 0, :] = 0.95  # ... said to be the most aggressive weight
    assert [repr(wrong.step(x)) for x in inputs] != [repr(o) for o in out]


def test_a_bad_input_is_refused_by_both_cores():
    x = hard_inputs(0, 1.0)
    bad = StepInput(x[5].time_s, x[5].nb, RoadInfo(0.0, math.nan, 30.0, 3.5), *[20.0] * 4)
    for compiled in (False, True):
        core = ModelBasedCore(ModelBasedParams(), compiled=compiled)
        for inp in x[:5]:
            core.step(inp)
        with pytest.raises(ValueError):
            core.step(bad)


# --------------------------------------------------------------------------- in the loop


def _recorded_loop(seconds: float):
    """(reading, snapshot) pairs a detector gets over a drive of the human driver on the
    full vehicle behind a lead with a speed wave, with blocks of UA (the driver brakes
    against them)."""
    from ua_sumo.faults.config import FaultConfig, build_fault
    from ua_sumo.sensors.suite import SensorSuite
    from ua_sumo.signals import EgoPose
    from ua_sumo.sim.episode import make_driver
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.scripted import LeadTraceWorld
    from ua_sumo.vehicle import make_plant

    n = round(seconds / STEP_S)
    t = np.arange(n + 1) * STEP_S
    v = 22.0 + 6.0 * np.sin(2.0 * math.pi * t / 12.0)
    x = 60.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * STEP_S)])
    world = LeadTraceWorld(x, v, 4.5, STEP_S)
    inputs = []

    class Recorder:
        name, columns = "rec", ()

        def reset(self, rng):
            pass

        def step(self, reading, snapshot, context):
            from ua_sumo.components import Detection

            inputs.append((reading, snapshot))
            return Detection(False, 0.0, {})

    fc = FaultConfig(kind="ua_blocks", start_s=4.0, block_probability=0.6, magnitude_min=0.3)
    fault = build_fault(fc, horizon_s=seconds)
    fault.reset(np.random.default_rng(3))
    suite = SensorSuite()
    suite.reset(np.random.default_rng(4))
    start = EgoPose(20.0, world.road.lane_lateral_m(0), 0.0, 22.0)
    stack = EgoStack("ego", make_plant("vehicle"), make_driver("human", np.random.default_rng(5)),
                     start, fault=fault, sensors=suite, detectors=(Recorder(),))  # fmt: skip
    start_egos(world, [stack])
    run_loop(world, [stack], n, (), stop_on_collision=False)
    return inputs


def test_the_compiled_detector_gives_the_python_detectors_rows_in_the_loop():
    inputs = _recorded_loop(15.0)
    dets = [ModelBasedDetector(compiled=c) for c in (False, True)]
    for d in dets:
        d.reset(np.random.default_rng(1))
    windows = 0
    for i, (reading, snapshot) in enumerate(inputs):
        a, b = (d.step(reading, snapshot, {}) for d in dets)
        assert (a.warning, a.score) == (b.warning, b.score)
        assert repr(a.values) == repr(b.values), i
        assert not state_differences(dets[0].core, dets[1].core), i
        windows += a.values["mbdet_window_end"]
    assert windows == 4


# --------------------------------------------------------------------------- the pieces


def test_the_kernels_means_are_pythons_and_numpys():
    rng = np.random.default_rng(0)
    for n in list(range(1, 40)) + [127, 128, 129, 300]:
        for _ in range(30):
            a = rng.normal(0.0, 3.0, n) * 10.0 ** rng.integers(-3, 4)
            assert K._np_mean(a, 0, n) == np.mean(a)
            assert K._py_mean(a, 0, n) == sum(a.tolist()) / n


def test_the_kernels_max_and_min_keep_pythons_first_of_equals():
    for a, b in ((0.0, -0.0), (-0.0, 0.0), (1.0, math.nan), (math.nan, 1.0), (2.0, 1.0)):
        assert repr(K._mx(a, b)) == repr(max(a, b))
        assert repr(K._mn(a, b)) == repr(min(a, b))


def test_the_c_library_functions_of_the_kernel_are_pythons():
    # sin, cos, atan, sqrt inside compiled code against Python's math, on many inputs at the
    # scales the copy meets (speeds, headings, grades); and the kernel's hypot against
    # Python's, which is not the C library's.
    from ua_sumo.vehicle._jit import njit

    @njit
    def four(x, y):  # pragma: no cover - compiled
        return math.sin(y), math.cos(y), math.atan(y), math.sqrt(abs(x))

    @njit
    def libm_hypot(x, y):  # pragma: no cover - compiled
        return math.hypot(x, y)

    rng = np.random.default_rng(1)
    xs = np.concatenate([rng.uniform(-40.0, 40.0, 20000), rng.uniform(-0.5, 0.5, 5000)])
    ys = np.concatenate([rng.uniform(-0.2, 0.2, 10000), rng.uniform(-3.2, 3.2, 10000),
                         rng.uniform(-0.5, 0.5, 5000)])  # fmt: skip
    libm_differs = 0
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        assert four(x, y) == (math.sin(y), math.cos(y), math.atan(y), math.sqrt(abs(x))), (x, y)
        assert K._py_hypot(x, y) == math.hypot(x, y), (x, y)
        libm_differs += libm_hypot(x, y) != math.hypot(x, y)
    # Why the kernel carries its own: the C library's differs.
    assert libm_differs > 0
    for x, y in ((0.0, 0.0), (-0.0, 3.0), (math.inf, math.nan), (math.nan, 1.0),
                 (1e-310, 3e-310), (1e300, 1e300), (5e-324, 0.0)):  # fmt: skip
        assert repr(K._py_hypot(x, y)) == repr(math.hypot(x, y)), (x, y)


def test_a_pickled_compiled_core_steps_as_the_original():
    # The compiled entry is machine code: pickling leaves it out and finds it again.
    import pickle

    inputs = hard_inputs(1, 8.0)
    core = ModelBasedCore(ModelBasedParams(), compiled=True)
    for x in inputs[:200]:
        core.step(x)
    twin = pickle.loads(pickle.dumps(core))
    for x in inputs[200:]:
        assert repr(core.step(x)) == repr(twin.step(x))


def test_the_kernel_takes_pythons_hypot_where_the_copy_does():
    # Body velocities of comparable size, where the C library's hypot and Python's differ in
    # the last bit: the copy's speed at its reset must be Python's (the state is compared to
    # the bit; the C library's there fails this test). The drag's hypot is Python's too, but
    # its last bit is lost in the car's integration, so only _py_hypot's own test covers it.
    from ua_sumo.vehicle._jit import njit

    @njit
    def libm_hypot(x, y):  # pragma: no cover - compiled
        return math.hypot(x, y)

    rng = np.random.default_rng(7)
    pairs = []
    while len(pairs) < 20:
        x, y = float(rng.uniform(0.5, 3.0)), float(rng.uniform(0.3, 2.0))
        if libm_hypot(x, y) != math.hypot(x, y):
            pairs.append((x, y))
    for vx, vy in pairs:
        # No one around, the limit at the copy's speed (the ACC commands almost nothing).
        nb = NeighbourReading(0.0, 100.0, -1.75, 0.0, 0, MISSING, MISSING, MISSING, MISSING)
        road = RoadInfo(0.0, 0.0, math.hypot(vx, vy), 3.5)
        ref = ModelBasedCore(ModelBasedParams(), compiled=False)
        fast = ModelBasedCore(ModelBasedParams(), compiled=True)
        for k in range(3):
            step = StepInput(k * STEP_S, nb._replace(time_s=k * STEP_S), road, vx, vx, vy, 0.0,
                             math.nan)  # fmt: skip
            assert repr(ref.step(step)) == repr(fast.step(step))
            assert not state_differences(ref, fast), (vx, vy, k)
