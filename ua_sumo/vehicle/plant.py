"""The higher-fidelity ego vehicle as a ``ua_sumo.components.Plant``.

``Vehicle(params).step(inp, dt_s)`` integrates powertrain, brakes, tyres and body over one
50 Hz step in fixed sub-steps (compiled kernel in ``_kernel``) and returns a ``PlantOutput``
with the 11 sensor channels of section 2.3.4; ``Vehicle.state`` and ``Vehicle.energy`` give
the full state and the energy ledger as named, frozen values.

Brakes are Coulomb friction that sticks (a braked car on a grade stands still on its tyres'
carcass springs), with ABS on by default (``BrakeParams.abs_enabled``).
``PlantInput.drive_wheel_speed_offset_mps`` (eq. 2.14) acts as extra drive-tyre slip for as
long as it is set; see ``_kernel`` for that reading.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2, STEP_S
from ua_sumo.signals import PlantInput, PlantOutput
from ua_sumo.vehicle import _kernel as k
from ua_sumo.vehicle._jit import compiled_entry
from ua_sumo.vehicle.params import RPM_TO_RADPS, VehicleParams, midsize_sedan

LEVERS = ("N", "D")

_SETTLED: dict[bytes, tuple[np.ndarray, float]] = {}
"""``Vehicle._settle``'s results by what they are a function of (the car's parameters, the state
before it, speed, grade, settle time): the state after it and the pedal. Every episode of a
Monte Carlo run starts the same car at the same speed on the same grade, so a worker settles
it once (1700 steps, 0.1-0.4 s) instead of once an episode. Bounded, cleared when full."""
_SETTLED_MAX = 16


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Full state of the vehicle model (ISO body axes: x forward, y left, z up)."""

    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    wheel_speed_radps: tuple[float, float, float, float]
    """FL, FR, RL, RR [rad/s]."""
    engine_speed_radps: float
    throttle: float
    """Throttle opening after the tau_e lag [0, 1]."""
    brake_pressure_pa: float
    booster_vacuum_pa: float
    roll_rad: float
    """Positive: right side down (body rolls out of a left turn)."""
    roll_rate_radps: float
    pitch_rad: float
    """Positive: nose down."""
    pitch_rate_radps: float
    gear: int
    gear_target: int
    shift_time_s: float
    """Time into the current shift; negative when no shift is running [s]."""
    lockup: float
    """Lock-up clutch engagement [0, 1]."""
    fuel_cut: bool
    long_accel_mps2: float
    lat_accel_mps2: float
    distance_m: float
    """Distance travelled along the body x axis since reset [m]."""
    time_s: float
    tyre_slip: tuple[float, float, float, float]
    """Transient longitudinal slip kappa' of each tyre, FL FR RL RR [-]."""
    abs_pressure_factor: tuple[float, float, float, float]
    """Share of the line pressure that the ABS lets through to each wheel [0, 1]."""


@dataclass(frozen=True, slots=True)
class EnergyLedger:
    """Energy flows integrated since reset [J]."""

    engine: float
    """Work of the engine torque on the crank."""
    converter_loss: float
    """Dissipated in the converter fluid and lock-up clutch."""
    driveline_loss: float
    """Dissipated in gears and shift clutches."""
    drive: float
    """Work of the drive torque on the front wheels."""
    brake_loss: float
    rolling_loss: float
    slip_loss: float
    """Dissipated by tyre slip (longitudinal, lateral, aligning)."""
    drag_loss: float
    grade_work: float
    """Work against the grade force = gain of potential energy."""
    fault_work: float = 0.0
    """Work of the drive-wheel speed fault (eq. 2.14) on the body."""


def _pack(vp: VehicleParams) -> np.ndarray:
    b, t, e, c, gb, br = vp.body, vp.tyre, vp.engine, vp.converter, vp.gearbox, vp.brakes
    values = {
        "mass": b.mass_kg, "sprung_mass": b.sprung_mass_kg, "h": b.cg_height_m,
        "twf": b.track_front_m, "twr": b.track_rear_m, "lf": b.cg_to_front_m,
        "lr": b.cg_to_rear_m, "muf": b.unsprung_front_kg, "mur": b.unsprung_rear_kg,
        "huf": b.unsprung_height_front_m, "hur": b.unsprung_height_rear_m,
        "iz": b.yaw_inertia_kgm2, "ix": b.roll_inertia_kgm2, "iy": b.pitch_inertia_kgm2,
        "d_roll": b.roll_arm_m, "d_pitch": b.pitch_arm_m,
        "k_roll_f": b.roll_stiffness_front_nmprad, "k_roll_r": b.roll_stiffness_rear_nmprad,
        "c_roll_f": b.roll_damping_front_nmsprad, "c_roll_r": b.roll_damping_rear_nmsprad,
        "k_pitch": b.pitch_stiffness_nmprad, "c_pitch": b.pitch_damping_nmsprad,
        "drag_k": 0.5 * AIR_DENSITY_KGPM3 * b.drag_coefficient * b.frontal_area_m2,
        "iw_f": b.wheel_inertia_front_kgm2, "iw_r": b.wheel_inertia_rear_kgm2,
        "steer_ratio": b.steering_ratio,
        "radius": t.radius_m, "f_rr": t.rolling_resistance, "v_th": t.low_speed_threshold_mps,
        "je": e.inertia_kgm2, "tau_e": e.throttle_lag_s, "idle_rpm": e.idle_rpm,
        "idle_base": e.idle_base_throttle, "idle_gain": e.idle_gain,
        "idle_max": e.idle_max_throttle, "fc_on": e.fuel_cut_on_rpm,
        "fc_off": e.fuel_cut_off_rpm, "redline": e.redline_rpm,
        "vac_max": e.max_manifold_vacuum_pa, "flow_k0": e.throttle_flow_gain[0],
        "flow_k1": e.throttle_flow_gain[1],
        "lock_max": c.lockup_torque_nm, "lock_slip": c.lockup_slip_radps,
        "tau_lock": c.lockup_time_s, "tau_unlock": c.lockup_release_time_s,
        "lock_gear": c.lockup_min_gear,
        "lock_v": c.lockup_min_speed_mps, "lock_thr": c.lockup_max_throttle,
        "final_drive": gb.final_drive, "eta": gb.efficiency,
        "hyst": gb.downshift_hysteresis_mps, "shift_t": gb.shift_time_s,
        "shift_dip": gb.shift_torque_dip, "n_gears": gb.n_gears,
        "grade_reserve": gb.grade_reserve_mps2,
        "tau_b": br.lag_s, "pedal_k": br.pedal_force_per_travel_n, "pedal_ratio": br.pedal_ratio,
        "boost": br.boost_ratio, "diaphragm": br.diaphragm_area_m2,
        "a_mc": br.master_cylinder_area_m2, "p_max": br.max_pressure_pa,
        "kb_f": br.front_gain_nm_per_pa, "kb_r": br.rear_gain_nm_per_pa,
        "refill": br.booster_refill_s, "vac_use": br.vacuum_use_per_stroke,
        "abs_on": br.abs_enabled, "abs_dump": br.abs_dump_slip_factor,
        "abs_apply": br.abs_apply_slip_factor, "abs_tdump": br.abs_dump_time_s,
        "abs_tapply": br.abs_apply_time_s, "abs_vmin": br.abs_min_speed_mps,
        "peak_slip": t.peak_slip_ratio, "c_carc": t.long_carcass_stiffness_n_per_m,
        "d_carc": t.long_carcass_damping_ns_per_m, "c_slip": t.long_stiffness_per_load,
        "g": GRAVITY_MPS2, "pedal_knee": br.pedal_knee, "pedal_full": br.full_pedal_force_n,
    }  # fmt: skip
    return np.array([float(values[name]) for name in k.PARAM_NAMES])


_OUT_AT = np.array([k.X_THR, k.X_WE, k.X_R, k.X_AX, k.X_VX, k.X_VY, k.X_GEAR,
                    *(k.N_STATE + i for i in (k.A_TE, *range(k.A_TB0, k.A_TB0 + 4)))])  # fmt: skip
"""Where ``_output`` reads its scalars in the state+outputs array (``Vehicle._work``)."""
_WHEEL_AT = np.array([k.A_FX0, k.A_FY0, k.A_FZ0, k.A_TW0])[:, None] + np.arange(4)
"""The aux blocks of the per-wheel outputs (tyre forces Fx, Fy, Fz and the wheel torques)."""


def _check_input(inp: PlantInput) -> None:
    # The common case in two comparisons a field (NaN fails them); the full check names the
    # cause.
    if (
        0.0 <= inp.accel_pedal <= 1.0
        and 0.0 <= inp.brake_pedal <= 1.0
        and 0.0 <= inp.brake_effectiveness <= 1.0
        and 0.0 <= inp.assist_brake <= 1.0
        and 0.0 <= inp.throttle_limit <= 1.0
        and math.isfinite(inp.steering_wheel_rad)
        and math.isfinite(inp.grade)
        and math.isfinite(inp.engine_torque_offset_nm)
        and math.isfinite(inp.drive_wheel_speed_offset_mps)
    ):
        return
    vals = (inp.accel_pedal, inp.brake_pedal, inp.steering_wheel_rad, inp.grade,
            inp.engine_torque_offset_nm, inp.drive_wheel_speed_offset_mps,
            inp.brake_effectiveness, inp.assist_brake, inp.throttle_limit)  # fmt: skip
    names = ("accel_pedal", "brake_pedal", "steering_wheel_rad", "grade",
             "engine_torque_offset_nm", "drive_wheel_speed_offset_mps",
             "brake_effectiveness", "assist_brake", "throttle_limit")  # fmt: skip
    bad = [n for n, v in zip(names, vals, strict=True) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"PlantInput has non-finite values: {', '.join(bad)}")
    for name in ("accel_pedal", "brake_pedal", "brake_effectiveness", "assist_brake",
                 "throttle_limit"):  # fmt: skip
        v = getattr(inp, name)
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"PlantInput.{name} must be in [0, 1], got {v}")


def _advance_entry(work: np.ndarray, model: np.ndarray, h: float):
    """``_kernel.advance``'s entry for ``Vehicle.step``'s argument types (two float64 arrays, an
    int, floats): ``compiled_entry``; the step passes ``float()`` of every input."""
    return compiled_entry(k.advance, (work, model, 0, *(float(h),) * (1 + k.N_INPUT)))


class Vehicle:
    """Full FWD sedan: engine, converter, 5-speed automatic, brakes with booster, Pacejka tyres,
    body with roll, pitch and load transfer. Satisfies ``ua_sumo.components.Plant``."""

    def __init__(self, params: VehicleParams | None = None) -> None:
        self.params = params if params is not None else midsize_sedan()
        vp = self.params
        self._model = k.pack_model(
            _pack(vp), vp.tyre.as_tuple(), vp.engine.map_throttle, vp.engine.map_rpm,
            vp.engine.torque_map_nm, vp.converter.speed_ratio, vp.converter.capacity_table,
            vp.converter.torque_ratio_table, vp.gearbox.ratios, vp.gearbox.upshift_closed_mps,
            vp.gearbox.upshift_open_mps,
        )  # fmt: skip
        # Views of the packed model (the grade logic's helpers take them one by one).
        (self._p, self._tp, self._map_thr, self._map_rpm, self._map_tq, self._tc_sr,
         self._tc_cap, self._tc_tr, self._ratios, self._up_lo, self._up_hi) = k.unpack_model(
            self._model
        )  # fmt: skip
        # State and last sub-step's outputs in one array (``_kernel.advance``), as two views.
        self._work = np.zeros(k.N_STATE + k.N_AUX)
        self._x = self._work[: k.N_STATE]
        self._aux = self._work[k.N_STATE :]
        self._grade = 0.0
        self._last = PlantInput(0.0, 0.0, 0.0, 0.0)
        self._dt_s, self._n_sub = math.nan, 0  # the last step length and its sub-steps
        self._advance = _advance_entry(self._work, self._model, self.params.substep_s)
        self.reset(0.0, 0.0)

    def __getstate__(self) -> dict:
        # The compiled entry is machine code, which pickles not: found again on load.
        return {key: v for key, v in self.__dict__.items() if key != "_advance"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._advance = _advance_entry(self._work, self._model, self.params.substep_s)

    # ------------------------------------------------------------------ Plant interface
    def reset(
        self, speed_mps: float, grade: float, lever: str = "D", steady: bool = True
    ) -> PlantOutput:
        """Start rolling straight at ``speed_mps`` on ``grade`` with the lever in ``lever``.

        With ``steady`` (in D above 1 m/s) the car starts in equilibrium: the accelerator pedal
        that holds the speed is found and the engine, converter and tyre states are settled at
        it, so an episode does not open with a throttle-lag transient; the returned output
        carries that pedal, for a driver to start from."""
        if not (math.isfinite(speed_mps) and math.isfinite(grade)):
            raise ValueError(f"reset: speed_mps={speed_mps} and grade={grade} must be finite")
        if speed_mps < 0.0:
            raise ValueError(f"reset: speed_mps must be >= 0, got {speed_mps}")
        vp = self.params
        x = self._x
        x[:] = 0.0
        x[k.X_VX] = speed_mps
        x[k.X_W0 : k.X_W0 + 4] = speed_mps / vp.tyre.radius_m
        x[k.X_SHIFT_T] = -1.0
        x[k.X_VAC] = vp.engine.max_manifold_vacuum_pa * 0.85
        x[k.X_ABS0 : k.X_ABS0 + 4] = 1.0
        self.set_lever(lever)
        gear = 0
        if lever == "D":
            gear = int(k.initial_gear(self._p, self._map_rpm, self._map_tq, self._ratios,
                                      self._up_lo, self._up_hi, float(speed_mps),
                                      float(grade)))  # fmt: skip
        x[k.X_GEAR] = x[k.X_GEAR_TARGET] = gear
        idle = vp.engine.idle_rpm * RPM_TO_RADPS
        wt = self._ratios[gear - 1] * vp.gearbox.final_drive * x[k.X_W0] if gear else 0.0
        x[k.X_WE] = max(idle, wt)
        self._grade = float(grade)
        self._last = PlantInput(0.0, 0.0, 0.0, float(grade))
        self._aux[:] = 0.0
        if steady and lever == "D" and speed_mps > 1.0:
            self._settle(speed_mps, float(grade))
        return self._output(self._last)

    def _settle(self, speed_mps: float, grade: float, settle_s: float = 2.0) -> None:
        """Bisect the pedal at which the car no longer accelerates once the lags have settled
        (``settle_s``), then keep that state with the velocities scaled onto ``speed_mps``.
        Downhill, where even a closed throttle accelerates, the pedal is 0 (braking is the
        driver's business). A settle this process has done before is taken from ``_SETTLED``."""
        # The packed model (every table exactly) and the parameters' repr: the sub-step is a
        # parameter the model does not hold.
        key = b"".join(
            (
                self._model.tobytes(),
                repr(self.params).encode(),
                self._work.tobytes(),
                struct.pack("3d", speed_mps, grade, settle_s),
            )
        )
        known = _SETTLED.get(key)
        if known is not None:
            self._work[:] = known[0]
            self._last = PlantInput(known[1], 0.0, 0.0, grade)
            return
        base = self._x.copy()
        steps = round(settle_s / STEP_S)

        def accel(pedal: float) -> float:
            self._x[:] = base
            inp = PlantInput(pedal, 0.0, 0.0, grade)
            for _ in range(steps):
                self.step(inp, STEP_S)
            return float(self._x[k.X_AX])

        if accel(0.0) >= 0.0:
            pedal = 0.0
        elif accel(1.0) <= 0.0:
            pedal = 1.0
        else:
            lo, hi = 0.0, 1.0
            for _ in range(14):  # pedal to about 1e-4
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if accel(mid) > 0.0 else (mid, hi)
            pedal = 0.5 * (lo + hi)
        accel(pedal)
        x = self._x
        scale = speed_mps / float(x[k.X_VX])
        for i in (k.X_VX, k.X_WE, *range(k.X_W0, k.X_W0 + 4)):
            x[i] *= scale
        x[k.X_DIST] = x[k.X_TIME] = 0.0
        x[k.X_E_ENGINE : k.X_E_GRADE + 1] = 0.0
        x[k.X_E_FAULT] = 0.0
        self._last = PlantInput(pedal, 0.0, 0.0, grade)
        if len(_SETTLED) >= _SETTLED_MAX:
            _SETTLED.clear()
        _SETTLED[key] = (self._work.copy(), pedal)

    def step(self, inp: PlantInput, dt_s: float) -> PlantOutput:
        """Advance by ``dt_s`` (a whole number of sub-steps) under ``inp``."""
        _check_input(inp)
        if dt_s != self._dt_s:  # the sub-step count, checked once per step length
            h = self.params.substep_s
            n_sub = round(dt_s / h)
            if n_sub < 1 or abs(n_sub * h - dt_s) > 1e-9:
                raise ValueError(f"dt_s={dt_s} is not a whole number of sub-steps of {h} s")
            self._dt_s, self._n_sub = dt_s, n_sub
        # Floats always (an int would make numba compile another signature in the episode).
        self._advance(self._work, self._model, self._n_sub, self.params.substep_s,
                      float(inp.accel_pedal), float(inp.brake_pedal),
                      float(inp.steering_wheel_rad), float(inp.grade),
                      float(inp.engine_torque_offset_nm), float(inp.drive_wheel_speed_offset_mps),
                      float(inp.brake_effectiveness), float(inp.assist_brake),
                      float(inp.throttle_limit))  # fmt: skip
        self._grade = inp.grade
        self._last = inp
        return self._output(inp)

    # ------------------------------------------------------------------ extras
    def set_lever(self, lever: str) -> None:
        """Selector lever: "D" (drive, automatic shifting) or "N" (neutral)."""
        if lever not in LEVERS:
            raise ValueError(f"unknown lever position {lever!r}; expected one of {LEVERS}")
        self._x[k.X_LEVER] = 1.0 if lever == "D" else 0.0

    @property
    def state(self) -> VehicleState:
        x = self._x
        return VehicleState(
            x[k.X_VX], x[k.X_VY], x[k.X_R], tuple(x[k.X_W0 : k.X_W0 + 4].tolist()),
            x[k.X_WE], x[k.X_THR], x[k.X_PRESS], x[k.X_VAC], x[k.X_ROLL], x[k.X_ROLL_RATE],
            x[k.X_PITCH], x[k.X_PITCH_RATE], int(x[k.X_GEAR]), int(x[k.X_GEAR_TARGET]),
            x[k.X_SHIFT_T], x[k.X_LOCK], bool(x[k.X_FUEL_CUT] > 0.5), x[k.X_AX], x[k.X_AY],
            x[k.X_DIST], x[k.X_TIME], tuple(x[k.X_KAP0 : k.X_KAP0 + 4].tolist()),
            tuple(x[k.X_ABS0 : k.X_ABS0 + 4].tolist()),
        )  # fmt: skip

    @property
    def energy(self) -> EnergyLedger:
        x = self._x
        return EnergyLedger(
            *(float(v) for v in x[k.X_E_ENGINE : k.X_E_GRADE + 1]), fault_work=float(x[k.X_E_FAULT])
        )

    @property
    def kinetic_energy_j(self) -> float:
        """Kinetic energy of body (translation, yaw), wheels and engine [J]."""
        x, b = self._x, self.params.body
        w = x[k.X_W0 : k.X_W0 + 4]
        return 0.5 * (
            b.mass_kg * (x[k.X_VX] ** 2 + x[k.X_VY] ** 2)
            + b.yaw_inertia_kgm2 * x[k.X_R] ** 2
            + b.wheel_inertia_front_kgm2 * (w[0] ** 2 + w[1] ** 2)
            + b.wheel_inertia_rear_kgm2 * (w[2] ** 2 + w[3] ** 2)
        )

    @property
    def engine_kinetic_energy_j(self) -> float:
        return 0.5 * self.params.engine.inertia_kgm2 * self._x[k.X_WE] ** 2

    @property
    def slip(self) -> tuple[np.ndarray, np.ndarray]:
        """Transient slip ratios kappa' (eq. 2.9 in steady state) and slip angles (A.1) of the
        last sub-step, FL FR RL RR."""
        a = self._aux
        return a[k.A_SIG0 : k.A_SIG0 + 4].copy(), a[k.A_ALP0 : k.A_ALP0 + 4].copy()

    @property
    def aligning_moment_nm(self) -> np.ndarray:
        return self._aux[k.A_MZ0 : k.A_MZ0 + 4].copy()

    def _output(self, inp: PlantInput) -> PlantOutput:
        # The scalars read as Python floats in one call (indexing numpy scalars one by one
        # costs more than the rest) and the per-wheel arrays as the rows of one new array: the
        # values of PlantOutput's fields as it defines them.
        # Rows taken by index: unpacking the array by iteration costs twice as much.
        thr, we, r, ax, vx, vy, gear, te, b0, b1, b2, b3 = self._work[_OUT_AT].tolist()
        wheels = self._aux[_WHEEL_AT]
        return PlantOutput(
            inp.accel_pedal, thr, inp.brake_pedal, inp.steering_wheel_rad, we / RPM_TO_RADPS,
            math.hypot(vx, vy), r, ax, vx, vy, vx * math.sin(math.atan(inp.grade)), int(gear),
            te, wheels[3], wheels[0], wheels[1], wheels[2],
            # magnitude: a holding brake resists roll-back with a negative wheel torque (summed
            # in order, as numpy sums four values)
            abs(b0) + abs(b1) + abs(b2) + abs(b3),
        )  # fmt: skip
