"""The model-based detector (eq. 3.32-3.35): its maths on hand-made inputs, and the copy in the
loop against a faithful driver, a driver that does not answer UA, and the offline twin."""

import dataclasses
import math

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.detect.model_based import (
    ModelBasedCore,
    ModelBasedDetector,
    ModelBasedParams,
    StepInput,
    detect_trace,
    detector_value,
    params_fingerprint,
    update_q,
)
from ua_sumo.detect.rational import RationalDriver, RoadInfo
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.sensors.gps import GpsParams
from ua_sumo.sensors.neighbours import MISSING, LocaliserParams, NeighbourReading, SensedCar
from ua_sumo.sensors.neighbours import NeighbourSensorParams as NSP
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import EgoPose
from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
from ua_sumo.sim.observers import TraceRecorder
from ua_sumo.sim.scripted import LeadTraceWorld, ReplayDriver
from ua_sumo.vehicle._jit import HAVE_NUMBA
from ua_sumo.vehicle.single_track import SingleTrackPlant

P = ModelBasedParams()
LIMIT = 30.0
ROAD = RoadInfo(0.0, 0.0, LIMIT, 3.5)


def test_detector_value_is_eq_3_35():
    assert detector_value(3.0, 4.0, 1.0, 1.0) == pytest.approx(5.0)
    assert detector_value(3.0, 1.0, 1.0, 4.0) == pytest.approx(math.sqrt(13.0))
    assert detector_value(-3.0, -1.0, 1.0, 4.0) == detector_value(3.0, 1.0, 1.0, 4.0)


def test_update_q_is_eq_3_34_with_forgetting():
    q = update_q(1.0, (2.0, 1.0, 0.0), 1.0, P)
    expected = (
        math.exp(-3.0 / 20.0) * 1.0
        + P.kpx_per_m * (2.0 - 1.0)
        + P.kix_per_m * 2.0
        + P.kdx_per_m * (2.0 - 2.0 * 1.0 + 0.0)
        + P.kiy_per_change * 1.0
    )
    assert q == pytest.approx(expected)
    assert update_q(2.9, (50.0, 0.0, 0.0), 3.0, P) == P.q_limit
    assert update_q(-2.9, (-50.0, 0.0, 0.0), -3.0, P) == -P.q_limit
    # No deviation: q decays geometrically to zero.
    q = 2.0
    for _ in range(40):
        q = update_q(q, (0.0, 0.0, 0.0), 0.0, P)
    assert q == pytest.approx(2.0 * math.exp(-120.0 / 20.0))


def drive_core(s_of_t, lateral_of_t, seconds, core=None, speed_of_t=None, accel=0.0):
    """Feed the core a hand-made car on a free straight road: position, lateral offset and speed
    as functions of time (the snapshot at the start of each tick), a measured acceleration."""
    core = core or ModelBasedCore(ModelBasedParams(threshold=1.0))
    out = []
    for k in range(round(seconds / STEP_S)):
        t = k * STEP_S
        nb = NeighbourReading(t, s_of_t(t), lateral_of_t(t), 0.0, 0, MISSING, MISSING, MISSING,
                              MISSING)  # fmt: skip
        v = speed_of_t(t) if speed_of_t else LIMIT
        out.append(core.step(StepInput(t, nb, ROAD, v, v, 0.0, 0.0, accel)))
    return core, out


def _follow_steadily(params, seconds=40.0, headway_s=1.5, v=25.0):
    """A car following a leader at ``headway_s`` at constant speed (the limit just above, so
    the copy does not want to pass); the core's outputs (the Python core, whose copy can be
    read; the compiled one gives the same floats, tests/detect/test_rational_kernel.py)."""
    core = ModelBasedCore(params, compiled=False)
    road = RoadInfo(0.0, 0.0, v + 1.0, 3.5)
    lead = SensedCar(1, headway_s * v, 0.0, 0.0, 4.5, 0, True)
    out = []
    for k in range(round(seconds / STEP_S)):
        t = k * STEP_S
        nb = NeighbourReading(t, 100.0 + v * t, -1.75, 0.0, 0, lead, MISSING, MISSING, MISSING)
        out.append(core.step(StepInput(t, nb, road, v, v, 0.0, 0.0, 0.0)))
    return core, np.array([o[3] for o in out])


def test_the_copy_follows_at_the_drivers_own_headway():
    # Our addition to 3.30-3.31: the copy estimates the driver's headway (1.5 s) and keeps it.
    p = ModelBasedParams(threshold=1.0)
    core, dfx = _follow_steadily(p)
    assert core.copy.model.headway.estimate_mps == pytest.approx(1.5)
    assert np.abs(dfx[-500:]).max() < 0.05
    # Eq. 3.9's three seconds as printed: the copy drops back in every window.
    rational = dataclasses.replace(p.rational, headway=None)
    core, dfx = _follow_steadily(dataclasses.replace(p, rational=rational))
    assert core.copy.model.headway is None
    assert dfx[-500:].max() > 1.0


def _leader_appears(params, v=21.0, appears_s=4.0, seconds=6.0):
    """A car at 21 m/s, far below the desired-speed estimate (the limit, 30 m/s), with no
    leader until ``appears_s``, then one at 2 s at its own speed; the copy's accelerations
    (the Python core's, whose copy can be read)."""
    core = ModelBasedCore(params, compiled=False)
    road = RoadInfo(0.0, 0.0, 30.0, 3.5)
    out = []
    for k in range(round(seconds / STEP_S)):
        t = k * STEP_S
        lead = SensedCar(1, 2.0 * v, 0.0, 0.0, 4.5, 0, True) if t >= appears_s else MISSING
        nb = NeighbourReading(t, 100.0 + v * t, -1.75, 0.0, 0, lead, MISSING, MISSING, MISSING)
        core.step(StepInput(t, nb, road, v, v, 0.0, 0.0, 0.0))
        out.append((t, core.copy.accel_mps2))
    return np.array(out)


def test_the_copys_pid_goes_on_bumpless_when_a_leader_appears():
    # The reset at 3 s aligned the PID to the car's 0 m/s^2 against a 9 m/s free error; the
    # switch to following (Fig. 3.4) must not turn that integral into hard braking.
    p = ModelBasedParams()
    a = _leader_appears(p)
    after = a[(a[:, 0] >= 4.0) & (a[:, 0] < 5.0), 1]
    assert after.min() > -0.5
    jumping = dataclasses.replace(p.rational, bumpless_mode_switch=False)
    a = _leader_appears(dataclasses.replace(p, rational=jumping))
    assert a[(a[:, 0] >= 4.0) & (a[:, 0] < 5.0), 1].min() < -3.0


def test_bumpless_reset_follows_a_car_that_slows_steadily():
    # A car losing 0.5 m/s^2 (a climb it does not compensate), from the limit. The printed
    # reading's copy holds the limit: D_fx = -t^2 / 4, -2.22 m at 2.98 s, and again after the
    # reset. The bumpless copy starts at the car's -0.5 m/s^2 and only its PID's correction
    # towards the desired speed separates them: about half the error in every window.
    a = -0.5
    ends = {}
    for bumpless in (False, True):
        core = ModelBasedCore(ModelBasedParams(threshold=1.0, bumpless_reset=bumpless))
        core, out = drive_core(lambda t: 100.0 + LIMIT * t + 0.5 * a * t * t, lambda t: -1.75,
                               6.0, core, speed_of_t=lambda t: LIMIT + a * t, accel=a)  # fmt: skip
        ends[bumpless] = (out[149][3], out[299][3])
    assert ends[False][0] == pytest.approx(0.5 * a * 2.98**2, rel=0.02)
    assert ends[False][1] < -1.5
    for k in (0, 1):
        assert ends[False][k] < ends[True][k] < 0.0
        assert abs(ends[True][k]) < 0.55 * abs(ends[False][k])


def test_a_car_that_keeps_the_rational_speed_deviates_by_nothing():
    core, out = drive_core(lambda t: 100.0 + LIMIT * t, lambda t: -1.75, 12.0)
    assert max(abs(o[3]) for o in out) < 1e-6  # D_fx
    assert max(abs(o[4]) for o in out) < 1e-9  # D_fy
    assert abs(core.q) < 1e-6
    assert not any(o[0] for o in out)


def test_ex_of_a_car_accelerating_away_from_the_copy():
    # The car gains 2 m/s^2 over the copy (which holds the speed limit): D_fx = t^2, so the
    # window's mean (3.32) over t = 0.02 .. 3.00 is 0.0004 * sum(k^2) / 150 = 3.0302 m.
    core, out = drive_core(
        lambda t: 100.0 + LIMIT * t + t * t, lambda t: -1.75, 3.02, speed_of_t=lambda t: LIMIT
    )
    ends = [i for i, o in enumerate(out) if o[10]]
    assert ends == [150]
    ex = out[150][7]
    assert ex == pytest.approx(0.0004 * (150 * 151 * 301 / 6) / 150, rel=1e-4)
    assert out[150][8] == 0.0  # ey
    gain = P.kpx_per_m + P.kix_per_m + P.kdx_per_m  # first window: e(t_{k-1}) = e(t_{k-2}) = 0
    assert core.q == pytest.approx(gain * ex, rel=1e-4)
    # Eq. 3.35 just before the reset: D_fx = 2.98^2; the score is the value.
    assert out[149][2] == pytest.approx(2.98**2, rel=1e-3)
    assert out[149][1] == out[149][2] and out[149][0]
    # The same car falling behind the copy: the same value, but a zero score and no warning
    # (forward_only); with the symmetric value the score is the value and it warns.
    _, out = drive_core(lambda t: 100.0 + LIMIT * t - t * t, lambda t: -1.75, 3.0)
    assert out[149][2] == pytest.approx(2.98**2, rel=1e-3)
    assert out[149][1] == 0.0 and not any(o[0] for o in out)
    both = ModelBasedCore(ModelBasedParams(threshold=1.0, forward_only=False))
    _, out = drive_core(lambda t: 100.0 + LIMIT * t - t * t, lambda t: -1.75, 3.0, both)
    assert out[149][2] == pytest.approx(2.98**2, rel=1e-3)
    assert out[149][1] == out[149][2] and out[149][0]


def test_an_unexplained_lane_change_counts_in_ey():
    def lateral(t):
        return -1.75 + 3.5 * min(max((t - 0.5) / 2.0, 0.0), 1.0)

    core, out = drive_core(lambda t: 100.0 + LIMIT * t, lateral, 3.02)
    assert out[150][10] and out[150][8] == 1.0  # ey = car's changes - copy's = 1
    assert core.q == pytest.approx(P.kiy_per_change, abs=1e-3)
    # D_fy is the car's lateral move; its weight w2 = 4: value = 2 * 3.5 at the window's end.
    assert out[149][4] == pytest.approx(3.5, abs=1e-3)
    assert out[149][2] == pytest.approx(7.0, abs=2e-3)
    w2 = ModelBasedCore(ModelBasedParams(threshold=1.0, w2_per_m2=1.0))
    _, out = drive_core(lambda t: 100.0 + LIMIT * t, lateral, 3.02, w2)
    assert out[149][2] == pytest.approx(3.5, abs=2e-3)


def test_q_decays_to_zero_when_nothing_deviates():
    core = ModelBasedCore(P)
    core, _ = drive_core(lambda t: 100.0 + LIMIT * t, lambda t: -1.75, 0.1, core)
    core.q = 2.0
    core, _ = drive_core(lambda t: 100.0 + LIMIT * (t + 0.1), lambda t: -1.75, 60.0, core)
    # Windows close at t = 3, 6, ..., 57 s (the last tick starts at 59.98 s): 19 of them.
    assert core.q == pytest.approx(2.0 * P.q_forget**19, rel=1e-3)
    assert core.q < 0.12


# --------------------------------------------------------------------------- in the loop

EXACT_SENSORS = SensorParams(
    speed_noise_std_mps=0.0,
    yaw_rate_noise_std_radps=0.0,
    long_accel_noise_std_mps2=0.0,
    gps=GpsParams(horizontal_noise_std_mps=0.0, vertical_noise_std_mps=0.0),
)
# The copy's driver state carried over its resets (the reading as printed): a faithful driver's
# copy then stays on it exactly. The bumpless reset is tested on hand-made inputs above.
EXACT = ModelBasedParams(
    sensing=NSP.exact(), localiser=LocaliserParams.exact(), threshold=1.5, bumpless_reset=False
)


def lead_world(seconds: float) -> LeadTraceWorld:
    """A lead slower than the limit with a slow speed wave: the rational driver catches up,
    overtakes it in the passing lane and comes back."""
    n = round(seconds / STEP_S)
    t = np.arange(n + 1) * STEP_S
    v = 25.0 + 3.0 * np.sin(2.0 * math.pi * t / 20.0)
    x = 120.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * STEP_S)])
    return LeadTraceWorld(x, v, 4.5, STEP_S)


def run(driver, seconds, ua, params=EXACT, sensors=EXACT_SENSORS):
    world = lead_world(seconds)
    n = world.ticks
    suite = SensorSuite(sensors)
    suite.reset(np.random.default_rng(1))
    det = ModelBasedDetector(params)
    det.reset(np.random.default_rng(2))
    fc = FaultConfig(kind="ua_blocks" if ua else "none", start_s=5.0, block_probability=0.6,
                     magnitude_min=0.3)  # fmt: skip
    fault = build_fault(fc, horizon_s=seconds)
    fault.reset(np.random.default_rng(3))
    start = EgoPose(50.0, world.road.lane_lateral_m(0), 0.0, 25.0)
    stack = EgoStack("ego", SingleTrackPlant(), driver, start, fault=fault, sensors=suite,
                     detectors=(det,))  # fmt: skip
    rec = TraceRecorder(n)
    start_egos(world, [stack])
    run_loop(world, [stack], n, [rec], stop_on_collision=False)
    return rec.frame("ego")


@pytest.fixture(scope="module")
def faithful():
    return run(RationalDriver(), 30.0, ua=False)


def test_the_copy_follows_a_faithful_driver_exactly(faithful):
    f = faithful
    assert f.lane.max() == 1 and f.lane.iloc[-1] == 0  # it overtook and came back
    assert f.mbdet_dfx_m.abs().max() < 1e-3
    assert f.mbdet_dfy_m.abs().max() < 1e-3
    assert f.mbdet_value.max() < 2e-3
    assert f.mbdet_q.abs().max() < 1e-3
    assert (f.mbdet_ey == 0).all() and not f.mbdet_warning.any()
    assert f.mbdet_window_end.sum() == 9  # every 3 s


def test_ua_on_a_driver_that_does_not_answer_it_grows_the_errors(faithful):
    # The faithful driver's pedals replayed open loop: with no fault the car does what it did
    # (errors stay ~0); with UA the car runs ahead of the copy, D_fx grows, q rises, warnings.
    calm = run(ReplayDriver.from_trace(faithful), 30.0, ua=False)
    assert calm.mbdet_dfx_m.abs().max() < 1e-3
    ua = run(ReplayDriver.from_trace(faithful), 30.0, ua=True)
    on = ua.ua_active.to_numpy()
    assert on.mean() > 0.2
    assert ua.mbdet_dfx_m.max() > 3.0
    assert ua.mbdet_q.max() > 0.5
    assert ua.mbdet_warning.any() and not calm.mbdet_warning.any()
    # The first warning comes after the first UA onset.
    first_ua = ua.time_s[on].iloc[0]
    assert ua.time_s[ua.mbdet_warning].iloc[0] > first_ua


def test_offline_twin_gives_identical_columns_with_noisy_sensors():
    f = run(RationalDriver(), 12.0, ua=True, params=ModelBasedParams(), sensors=SensorParams())
    off = detect_trace(f)
    for c in off.columns:
        a, b = off[c].to_numpy(), f[c].to_numpy()
        same = (a == b) | (np.isnan(a.astype(float)) & np.isnan(b.astype(float)))
        assert same.all(), c
    # Other weights on the same sensed inputs give other values: the offline path recomputes.
    other = detect_trace(f, ModelBasedParams(w2_per_m2=0.0))
    assert not np.array_equal(other.mbdet_value.to_numpy(), f.mbdet_value.to_numpy())


def test_offline_twin_is_the_online_run_bit_for_bit_on_a_faithful_exact_run(faithful):
    # Issue 11: "offline 2.09 m against 1.5e-5 m online in the first window" was the offline
    # path run with the defaults on a trace recorded with EXACT. With the recorded parameters
    # the replay is the online run bit for bit, from the first tick and its first reset on,
    # for the printed reset and for the default bumpless one.
    bumpless = dataclasses.replace(EXACT, bumpless_reset=True)
    for params, f in ((EXACT, faithful), (bumpless, run(RationalDriver(), 30.0, False, bumpless))):
        off = detect_trace(f, params)
        assert len(off.columns) == 12
        for c in off.columns:
            np.testing.assert_array_equal(off[c].to_numpy(), f[c].to_numpy(), err_msg=c)
        assert (f.mbdet_params_crc == params_fingerprint(params)).all()
        first = (f.mbdet_snapshot_time_s <= 3.0).to_numpy()  # the first window and its reset
        assert f.mbdet_window_end[first].sum() == 1 and f.mbdet_window_end.iloc[150]
    # The defaults are another detector: their bumpless reset starts the copy's PID at the
    # car's 2 m/s^2 where the faithful driver's starts afresh. Without parameters the trace's
    # fingerprint refuses them; given explicitly, they replay with the reported difference.
    with pytest.raises(ValueError, match="recorded with other ModelBasedParams"):
        detect_trace(faithful)
    first = (faithful.mbdet_snapshot_time_s < 3.0).to_numpy()
    dfx = detect_trace(faithful, ModelBasedParams()).mbdet_dfx_m.to_numpy()
    assert np.abs(dfx[first]).max() > 1.0 > 1e-3 > faithful.mbdet_dfx_m.abs().max()


def test_params_fingerprint_covers_what_the_offline_path_uses():
    exact_sensing = dataclasses.replace(P, sensing=NSP.exact(), localiser=LocaliserParams.exact())
    assert params_fingerprint(exact_sensing) == params_fingerprint(P)  # online-only parts
    assert params_fingerprint(dataclasses.replace(P, w2_per_m2=1.0)) != params_fingerprint(P)
    rational = dataclasses.replace(P.rational, headway=None)
    assert params_fingerprint(dataclasses.replace(P, rational=rational)) != params_fingerprint(P)
    assert params_fingerprint(ModelBasedParams()) == params_fingerprint(P)


def test_offline_refuses_a_trace_without_the_sensed_columns():
    import pandas as pd

    with pytest.raises(ValueError, match="lacks columns"):
        detect_trace(pd.DataFrame({"meas_speed_mps": [1.0]}))


@pytest.mark.parametrize("kw", [dict(window_s=0.0), dict(w1_per_m2=-1.0), dict(q_decay_s=0.0)])
def test_bad_params_are_refused(kw):
    with pytest.raises(ValueError, match="ModelBasedParams"):
        ModelBasedParams(**kw)


# The detector in the loop (the copy overtakes the lead: the game without a competitor), then
# its core on hand-made readings with cars in the other lane (the game with a competitor C,
# C's answer and the estimate of eq. 3.29), and the offline twin.
_DETECTOR_RUN = """
import numpy as np
from ua_sumo.detect.model_based import ModelBasedCore, ModelBasedDetector, ModelBasedParams
from ua_sumo.detect.model_based import StepInput
from ua_sumo.detect.rational import RoadInfo
from ua_sumo.drivers.human import build_human_driver
from ua_sumo.drivers.population import draw_human
from ua_sumo.sensors.neighbours import MISSING, NeighbourReading, SensedCar
from ua_sumo.sensors.suite import SensorSuite
from ua_sumo.signals import EgoPose
from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
from ua_sumo.sim.scripted import LeadTraceWorld
from ua_sumo.vehicle import make_plant

t = np.arange(1001) * 0.02
v = 24.0 + 2.0 * np.sin(t / 3.0)
x = 90.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.02)])
world = LeadTraceWorld(x, v, 4.5, 0.02)
det = ModelBasedDetector(ModelBasedParams())
det.reset(np.random.default_rng(1))
suite = SensorSuite()
suite.reset(np.random.default_rng(2))
rng = np.random.default_rng(3)
driver = build_human_driver(rng, draw_human(rng))
stack = EgoStack("ego", make_plant("vehicle"), driver, EgoPose(20.0, -1.75, 0.0, 27.0),
                 sensors=suite, detectors=(det,))
start_egos(world, [stack])
run_loop(world, [stack], 1000, (), stop_on_collision=False)

core = ModelBasedCore(ModelBasedParams())
ref = ModelBasedCore(ModelBasedParams(), compiled=False)
road = RoadInfo(0.01, 0.0005, 30.0, 3.5)
for k in range(400):
    b = SensedCar(1, 30.0 - 0.02 * k, -6.0, 0.0, 4.5, 0, True)
    a = SensedCar(2, 60.0, 2.0, 0.1, 4.5, 1, True)
    c = SensedCar(3, 30.0 + 0.01 * k, -1.0 + 0.3 * (k % 7), 0.5 * (k % 3) - 0.5, 4.5, 1, True)
    nb = NeighbourReading(k * 0.02, 100.0 + 28.0 * k * 0.02, -1.75, 0.0, 0, b, MISSING, a, c)
    core.step(StepInput(k * 0.02, nb, road, 28.0, 28.0, 0.0, 0.0, 0.0))
    ref.step(StepInput(k * 0.02, nb, road, 28.0, 28.0, 0.0, 0.0, 0.0))
"""


def _signatures_added(body: str, warm: bool) -> dict:
    """In a fresh interpreter (no kernel compiled by another test stands in): warm or not, run
    ``body``, return the kernel signatures it added (``ua_sumo.kernels.signatures``)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = (
        "import json\nfrom ua_sumo import kernels\n"
        + ("kernels.warm_all()\n" if warm else "")
        + "before = kernels.signatures()\n"
        + body
        + "\nafter = kernels.signatures()\n"
        "print(json.dumps({k: sorted(set(v) - set(before.get(k, ()))) for k, v in after.items()"
        " if set(v) - set(before.get(k, ()))}))\n"
    )
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", script], cwd=root, capture_output=True,
                         text=True, timeout=600, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not HAVE_NUMBA, reason="without numba nothing is compiled")
def test_the_detector_compiles_nothing_after_warm_all():
    assert _signatures_added(_DETECTOR_RUN, warm=True) == {}
    # The check can fail: without warming, the same run adds the copy's and the game's kernels.
    cold = _signatures_added(_DETECTOR_RUN, warm=False)
    for name in ("_rational_kernel.core_step", "rational._copy_kernel", "_game_kernel.solve",
                 "_game_kernel.competitor_best", "_game_kernel.follower_cell"):  # fmt: skip
        assert any(k.endswith(name) for k in cold), name


def test_speed_score_is_the_speed_error_while_the_car_leads(faithful):
    # score_kind="speed" scores D_v = car speed - copy speed (start of the tick) where D_fx > 0;
    # the position score is the value of 3.35 there. Online, in the loop.
    params = dataclasses.replace(EXACT, score_kind="speed", speed_threshold_mps=1.0)
    ua = run(ReplayDriver.from_trace(faithful), 30.0, ua=True, params=params)
    leads = ua.mbdet_dfx_m.to_numpy() > 0.0
    np.testing.assert_array_equal(ua.mbdet_score, np.where(leads, ua.mbdet_dv_mps, 0.0))
    np.testing.assert_array_equal(ua.mbdet_warning, ua.mbdet_score >= 1.0)
    f = faithful
    np.testing.assert_array_equal(f.mbdet_score, np.where(f.mbdet_dfx_m > 0, f.mbdet_value, 0.0))
    # UA makes the car faster than the copy within the window; the faithful car is not.
    assert ua.mbdet_dv_mps.max() > 1.0 and ua.mbdet_warning.any()
    assert f.mbdet_dv_mps.abs().max() < 1e-3
