"""The human driver's compiled step (``drivers._human_kernel``) equals its Python reference
(``HumanDriver(compiled=False)``: ``_advance_reference``, ``_perceive``, ``_pedals``) bit for
bit, on the full vehicle, in the hard cases: a launch behind a stopped leader, stop-and-go, a
leader's hard stop, a cut-in, grades changing every tick, a climb, UA with every reaction
phase (a weak brake makes the driver press fully), and a lateral driver that negotiates (the
game's acceleration request) and changes lanes.

Both drivers get the same snapshot and plant output at every step, from one closed loop run by
the Python driver's pedals, and every step's command and whole state (``HumanState``, named
tuples and enumerations included) must be equal: equal floats, not close ones.
"""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from ua_sumo.drivers import _human_kernel as hk
from ua_sumo.drivers.car_model import car_model
from ua_sumo.drivers.gipps import target_accel_mps2
from ua_sumo.drivers.human import HumanDriver, HumanParams, UaReactionParams
from ua_sumo.drivers.pedals import PedalParams
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, WorldSnapshot
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle._jit import HAVE_NUMBA

DT = 0.02
LIMIT = 27.0
LENGTH = 4.5


def _snapshot(t, x, v, a, lead, grade, lane=0, lateral=-1.75):
    leader = None
    if lead is not None:
        gap, lead_v, lead_a = lead
        leader = Neighbour("lead", gap, lead_v, lead_a, lane, LENGTH)
    return WorldSnapshot(
        time_s=t, ego_id="ego", pose=EgoPose(x, lateral, 0.0, v), accel_mps2=a, lane_index=lane,
        grade=grade, curvature_1pm=0.0, speed_limit_mps=LIMIT, lane_width_m=3.5, leader=leader,
        follower=None, adjacent_lane_index=1, adjacent_leader=None, adjacent_follower=None,
        sumo_speed_mps=v, sumo_lane_index=lane,
    )  # fmt: skip


@dataclass
class _Decision:
    steering_wheel_rad: float
    target_lane: int
    changing: bool
    accel_request_mps2: float | None
    model_disagrees: bool


class _ScriptedLateral:
    """A lateral driver that negotiates (an acceleration request) and changes lanes on a
    schedule; it draws from the driver's generator as the real one may."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def reset(self, snapshot):
        pass

    def step(self, snapshot, plant, desired_speed_mps, *, reference_desired_speed_mps=None):
        t = snapshot.time_s
        k = int(t / 2.0) % 4
        request = None
        if k == 1:
            request = -1.5 + 0.5 * math.sin(t)
        elif k == 2:
            request = 0  # an int, as a game's corner choice may be
        if t % 7.0 < DT:
            self.rng.standard_normal()
        return _Decision(0.01 * math.sin(t), 1 if k == 3 else 0, k == 3, request, k >= 2)


def _lead_stop_and_go(t):
    """(speed, acceleration) of a leader: standing, a launch, a cruise, a hard stop (-8),
    standing, a launch, slowing, and a crawl."""
    for t0, t1, v0, v1 in ((0, 3, 0, 0), (3, 9, 0, 15), (9, 15, 15, 15), (15, 16.9, 15, 0),
                           (16.9, 21, 0, 0), (21, 27, 0, 12), (27, 33, 12, 12), (33, 36, 12, 3),
                           (36, 99, 3, 3)):  # fmt: skip
        if t < t1:
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0), (v1 - v0) / (t1 - t0)
    return 3.0, 0.0


def _run_pair(params, seed, duration_s, lead_of, grade_of, ua_of=None, lateral=False,
              v0=0.0, gap0=8.0, brake_effectiveness=1.0):  # fmt: skip
    """The loop with the Python driver's pedals; the compiled driver is stepped beside it on
    the same inputs. Returns the reactions seen and counts of what the steps did."""
    car = car_model("vehicle")
    plant = Vehicle()
    rng_py, rng_k = np.random.default_rng(seed), np.random.default_rng(seed)
    py = HumanDriver(params, rng_py, _ScriptedLateral(rng_py) if lateral else None, car=car,
                     compiled=False)  # fmt: skip
    kd = HumanDriver(params, rng_k, _ScriptedLateral(rng_k) if lateral else None, car=car,
                     compiled=True)  # fmt: skip
    out = plant.reset(v0, grade_of(0))
    x, lead_x = 0.0, gap0
    lead = lead_of(0.0)
    snap = _snapshot(0.0, x, v0, 0.0, (gap0, *lead) if lead else None, grade_of(0))
    py.reset(snap, out)
    kd.reset(snap, out)
    seen = {"reactions": set(), "held": 0, "braked": 0, "revisions": 0, "lifted": 0}
    for k in range(1, round(duration_s / DT)):
        t = k * DT
        lead = lead_of(t)
        if lead is not None:
            lead_x += lead[0] * DT
        g = grade_of(k)
        gap = lead_x - x
        snap = _snapshot(t, x, out.speed_mps, out.long_accel_mps2,
                         None if lead is None else (gap, *lead), g)  # fmt: skip
        cmd = py.step(snap, out)
        cmd_k = kd.step(snap, out)
        assert cmd_k == cmd, (k, cmd_k, cmd)
        s, s_k = py.state, kd.state
        assert s_k == s, (k, [(f, a, b) for f, a, b in zip(s._fields, s_k, s, strict=True)
                              if a != b])  # fmt: skip
        assert type(cmd_k.accel_pedal) is float and type(cmd_k.brake_pedal) is float
        assert kd.trace_row() == py.trace_row()
        seen["reactions"].add(s.reaction.value)
        seen["held"] += s.pedals.foot.value == "brake" and out.speed_mps < 0.05
        seen["braked"] += cmd.brake_pedal > 0.05
        seen["revisions"] += s.pedals.since_revision_s == 0.0
        seen["lifted"] += s.pedals.since_revision_s == 0.0 and s.pedals.throttle_cmd == 0.0
        torque = ua_of(t) if ua_of else 0.0
        inp = PlantInput(cmd.accel_pedal, cmd.brake_pedal, 0.0, g, torque,
                         brake_effectiveness=brake_effectiveness)  # fmt: skip
        v_old = out.speed_mps
        out = plant.step(inp, DT)
        x += 0.5 * (v_old + out.speed_mps) * DT
    return seen


pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="without numba the kernel is Python")


def test_stop_and_go_with_hard_stops_on_changing_grades():
    def grade_of(k):
        return 0.0 if k < 400 else 0.07 * math.sin(k * 0.37) if k < 1300 else -0.05

    seen = _run_pair(HumanParams(), 4, 45.0, _lead_stop_and_go, grade_of)
    assert seen["held"] > 100 and seen["braked"] > 200 and seen["lifted"] > 10


def test_cut_in_and_a_climb_with_a_frequent_driver():
    # A slower car cuts in 9 m ahead at 20 s; up to 8 % (the throttle share binds there).
    def lead_of(t):
        return None if t < 20.0 else (12.0, -2.5 if t < 23.0 else 0.0)

    def grade_of(k):
        return min(0.08, k * DT * 0.004)

    p = HumanParams(
        desired_speed_factor=1.1, pedal_noise_std=0.02, pedals=PedalParams(pedal_lag_s=0.05)
    )
    seen = _run_pair(p, 7, 35.0, lead_of, grade_of, v0=20.0, gap0=9.0)
    assert seen["braked"] > 20 and seen["revisions"] > 60


def test_ua_reactions_with_a_weak_brake_and_a_negotiating_lateral_driver():
    # Torque UA from 10 s with a weak brake: noticed, shock, braking, brake fully, then it
    # ends and the driver drives normally again; a lateral driver asks for accelerations.
    ua = UaReactionParams(brake_hard=False)
    seen = _run_pair(
        HumanParams(ua=ua), 9, 40.0, lambda t: None, lambda k: 0.02, v0=22.0,
        ua_of=lambda t: 400.0 if 10.0 <= t < 18.0 else 0.0, lateral=True,
        brake_effectiveness=0.3,
    )  # fmt: skip
    assert seen["reactions"] == {"normal", "noticed", "shock", "braking"}


def test_the_state_written_from_outside_is_what_the_kernel_steps_from():
    # A state set between steps (as a test or a tool may) is loaded into the kernel's array.
    car = car_model("vehicle")
    plant = Vehicle()
    out = plant.reset(15.0, 0.0)
    drivers = [HumanDriver(HumanParams(), np.random.default_rng(1), car=car, compiled=c)
               for c in (False, True)]  # fmt: skip
    snap = _snapshot(0.0, 0.0, 15.0, 0.0, (30.0, 10.0, 0.0), 0.0)
    for d in drivers:
        d.reset(snap, out)
        d.step(_snapshot(0.02, 0.3, 15.0, 0.0, (29.9, 10.0, 0.0), 0.0), out)
        d.state = d.state._replace(reference_m=5.0, pedal_peak_mps2=1.5)
    for k in range(2, 40):
        snap = _snapshot(k * DT, 0.3 * k, 15.0, 0.1, (30.0 - 0.1 * k, 10.0, 0.0), 0.0)
        cmds = [d.step(snap, out) for d in drivers]
        assert cmds[0] == cmds[1] and drivers[0].state == drivers[1].state


def test_squares_are_the_c_librarys_pow():
    # Python's x**2 is pow(x, 2.0), not x * x: they differ in the last bit for some values,
    # and the kernel must give Python's (it raises to a run-time TWO). At these leader speeds
    # eq. 1.1's braking branch with x * x gives another acceleration than Python's.
    p = HumanParams().gipps
    model = hk.pack_model(HumanParams(), car_model("vehicle"), 0.8, 1.0, 4.4704)

    def multiplied(lead_v, gap, v=20.0):
        b, tau = p.max_decel_mps2, p.reaction_time_s
        r = b**2 * tau**2 + b * (
            2.0 * (gap - p.standstill_margin_m) - 2.0 * v * tau
            + lead_v * lead_v / p.leader_decel_estimate_mps2
        )  # fmt: skip
        return (max(-b * tau + math.sqrt(r), 0.0) - v) / tau

    speeds = np.random.default_rng(3).uniform(5.0, 25.0, 50_000).tolist()
    cases = [(lv, gap) for lv in speeds for gap in (20.0, 30.0)
             if multiplied(lv, gap) != target_accel_mps2(20.0, 27.0, p, gap, lv)]  # fmt: skip
    assert len(cases) > 20
    for lead_v, gap in cases:
        got = hk._gipps_accel(model, 20.0, 27.0, True, gap, lead_v)
        assert got == target_accel_mps2(20.0, 27.0, p, gap, lead_v)
    # The same in the needed deceleration behind a braking leader and the anticipation.
    driver = HumanDriver(HumanParams(), np.random.default_rng(0), compiled=False,
                         car=car_model("vehicle"))  # fmt: skip
    odd = [lv for lv in np.random.default_rng(4).uniform(1.0, 30.0, 100_000).tolist()
           if lv**2 != lv * lv]  # fmt: skip
    assert len(odd) > 30
    c = hk._at(model, 22.0, 0.0)
    for lead_v in odd:
        for gap, lead_a, margin in ((15.0, -0.7, 3.0), (8.0, -4.0, 2.5), (30.0, -1.3, 6.0)):
            leader = Neighbour("lead", gap, lead_v, lead_a, 0, LENGTH)
            need = hk._needed_decel(model, 22.0, gap, lead_v, lead_a, margin)
            assert need == driver._needed_decel_mps2(22.0, leader, margin)
            want = driver._anticipation(22.0, leader, 0.0)
            got = hk._anticipation(model, c, c, 22.0, gap, lead_v, lead_a)
            assert got == (want.lift, want.brake_pedal)


def test_the_kernels_parts_equal_the_python_they_replace():
    # Random speeds (a little negative too), grades beyond the table's, leaders near and far,
    # braking and not: the car model's reads, the anticipation, the needed deceleration and
    # the brake for a deceleration, each against its Python.
    car = car_model("vehicle")
    params = HumanParams()
    driver = HumanDriver(params, np.random.default_rng(0), car=car, compiled=False)
    model = hk.pack_model(params, car, 0.8, 1.0, 4.4704)
    rng = np.random.default_rng(5)
    lifts = brakes = 0
    for _ in range(3000):
        v, grade = float(rng.uniform(-0.5, 40.0)), float(rng.uniform(-0.12, 0.12))
        gap, lead_v = float(rng.uniform(-1.0, 80.0)), float(rng.uniform(0.0, 35.0))
        lead_a = float(rng.uniform(-9.0, 2.0))
        pedal, share = float(rng.uniform(-0.1, 1.1)), float(rng.uniform(-0.1, 1.1))
        accel, decel = float(rng.uniform(-3.0, 4.0)), float(rng.uniform(-1.0, 12.0))
        c, c_level = hk._at(model, v, grade), hk._at(model, v, 0.0)
        at = car.at(v, grade)
        assert hk._coast(model, c) == at.coast and hk._full(model, c) == at.full
        assert hk._accel(model, c, pedal) == at.accel(pedal)
        assert hk._pedal_for_share(model, c, share) == at.pedal_for_share(share)
        assert hk._pedal_for_accel(model, c, accel) == at.pedal_for_accel(accel)
        assert hk._brake_pedal_for(model, decel, v) == car.brake_pedal_for(decel, v)
        assert hk._brake_for(model, c, decel, v) == driver._brake_for(decel, v, grade).brake_pedal
        leader = Neighbour("lead", gap, lead_v, lead_a, 0, LENGTH)
        want = driver._anticipation(v, leader, grade)
        assert hk._anticipation(model, c, c_level, v, gap, lead_v, lead_a) == (
            want.lift,
            want.brake_pedal,
        )
        margin = float(rng.uniform(0.0, 20.0))
        need = hk._needed_decel(model, v, gap, lead_v, lead_a, margin)
        assert need == driver._needed_decel_mps2(v, leader, margin)
        lifts += want.lift
        brakes += want.brake_pedal > 0.0
    assert lifts > 300 and brakes > 300
