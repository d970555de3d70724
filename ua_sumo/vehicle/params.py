"""Parameters of the higher-fidelity ego vehicle: a midsize front-wheel-drive automatic sedan.

Body numbers come from Table 2.1 of the dissertation; everything it does not give is a typical
value for a 2.4 L four-cylinder midsize sedan (2AZ-FE-class engine, 5-speed automatic), with the
source or the reasoning beside each field. ``midsize_sedan()`` is the default set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ua_sumo.vehicle.tyre import TyreParams

RPM_TO_RADPS = 2.0 * math.pi / 60.0

# Full-load torque curve: 2AZ-FE-class 2.4 L I4, published peaks 218 N m at 4000 rpm and
# 118 kW (158 hp) at 6000 rpm (2007 Camry); the shape between the peaks is assumed.
_MAP_RPM = (600.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0, 4000.0, 4500.0, 5000.0,
            5500.0, 6000.0, 6500.0)  # fmt: skip
_FULL_LOAD_NM = (140.0, 165.0, 180.0, 190.0, 198.0, 205.0, 212.0, 218.0, 216.0, 212.0, 203.0,
                 188.0, 170.0)  # fmt: skip
_MAP_THROTTLE = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)


@dataclass(frozen=True, slots=True)
class EngineParams:
    """Spark-ignition 2.4 L four-cylinder with electronic throttle (section 2.2.1, Figure 2.3)."""

    displacement_m3: float = 2.4e-3
    """Swept volume [m^3]."""
    inertia_kgm2: float = 0.20
    """Crank, flywheel and converter pump inertia [kg m^2] (typical 0.15-0.25)."""
    throttle_lag_s: float = 0.2
    """Engine time constant tau_e of section 2.4.2 (the dissertation gives no number) [s]."""
    map_rpm: tuple[float, ...] = _MAP_RPM
    """Speed grid of the torque map [rpm]."""
    full_load_torque_nm: tuple[float, ...] = _FULL_LOAD_NM
    """Brake torque at wide-open throttle on ``map_rpm`` [N m]."""
    map_throttle: tuple[float, ...] = _MAP_THROTTLE
    """Throttle grid of the torque map [0, 1]."""
    fmep_bar: tuple[float, float, float] = (0.97, 0.15, 0.05)
    """Friction mean effective pressure a + b N + c N^2, N in 1000 rpm (Heywood 1988, ch. 13,
    SI-engine correlation); gives the motoring torque (engine braking) [bar]."""
    throttle_flow_gain: tuple[float, float] = (2.0, 12.0)
    """Load fraction (1 - exp(-k th)) / (1 - exp(-k)) with k = k0 + k1 * 1000 / N: a small
    opening fills the cylinders at low speed but not at high speed (assumed shape) [-]."""
    idle_rpm: float = 700.0
    """Idle-speed target [rpm]."""
    idle_base_throttle: float = 0.007
    """Bypass-air opening that balances friction at idle [0, 1]."""
    idle_gain: float = 0.25
    """Idle controller: extra opening per relative speed deficit [1]."""
    idle_max_throttle: float = 0.06
    """Largest bypass-air opening [0, 1]."""
    fuel_cut_on_rpm: float = 1500.0
    """Fuel is cut above this speed when the accelerator is released [rpm]."""
    fuel_cut_off_rpm: float = 1100.0
    """Fuelling resumes below this speed (hysteresis) [rpm]."""
    redline_rpm: float = 6500.0
    """Rev limiter: fuel cut above this speed [rpm]."""
    max_manifold_vacuum_pa: float = 75.0e3
    """Manifold vacuum at zero load; it falls linearly with load to 0 at wide-open throttle [Pa]."""

    @property
    def torque_map_nm(self) -> np.ndarray:
        """Torque over (throttle, rpm), shape (len(map_throttle), len(map_rpm)) [N m]."""
        rpm = np.asarray(self.map_rpm)
        th = np.asarray(self.map_throttle)[:, None]
        friction = self.friction_torque_nm(rpm)
        k = self.throttle_flow_gain[0] + self.throttle_flow_gain[1] * 1000.0 / rpm
        load = (1.0 - np.exp(-k * th)) / (1.0 - np.exp(-k))
        return load * (np.asarray(self.full_load_torque_nm) + friction) - friction

    def friction_torque_nm(self, rpm):
        """Motoring (friction + pumping) torque T = fmep V_d / (4 pi) [N m]."""
        n = np.asarray(rpm) / 1000.0
        a, b, c = self.fmep_bar
        return (a + b * n + c * n * n) * 1.0e5 * self.displacement_m3 / (4.0 * math.pi)


@dataclass(frozen=True, slots=True)
class TorqueConverterParams:
    """Three-element torque converter with a slipping lock-up clutch.

    Pump torque T_p = (omega_p / K(SR))^2, turbine torque T_t = TR(SR) T_p. Typical curves of a
    passenger-car converter: stall torque ratio 1.9, coupling point 0.86, stall speed about
    2300 rpm at full load with this engine.
    """

    speed_ratio: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 0.86, 0.9, 0.94, 0.97,
                                      0.99, 1.0)  # fmt: skip
    """Speed-ratio grid SR = omega_turbine / omega_pump [-]."""
    k_factor_rpm_per_sqrt_nm: tuple[float, ...] = (160.0, 161.0, 163.0, 167.0, 171.0, 179.0,
                                                   188.0, 200.0, 235.0, 300.0, 520.0,
                                                   math.inf)  # fmt: skip
    """Capacity factor K on the grid (infinite at SR = 1: no torque without slip)
    [rpm/sqrt(N m)]."""
    stall_torque_ratio: float = 1.9
    """Torque ratio at SR = 0; falls linearly to 1 at the coupling point [-]."""
    coupling_point: float = 0.86
    """Speed ratio above which the converter is a fluid coupling (TR = 1) [-]."""
    lockup_torque_nm: float = 450.0
    """Torque capacity of the fully applied lock-up clutch [N m]."""
    lockup_slip_radps: float = 3.0
    """Slip speed at which the clutch reaches 76 % of its capacity (tanh law) [rad/s]."""
    lockup_time_s: float = 0.3
    """Time constant of applying the lock-up clutch [s]."""
    lockup_release_time_s: float = 0.03
    """Time constant of releasing it: transmissions open the lock-up clutch before a shift,
    so the ratio change is taken by the converter, not by a locked driveline (a locked clutch
    at the ratio step of a kick-down gave a -5 m/s^2 jolt) [s]."""
    lockup_min_gear: int = 3
    """Lowest gear with lock-up."""
    lockup_min_speed_mps: float = 15.0
    """Lock-up applies above this speed ..."""
    lockup_max_throttle: float = 0.85
    """... and below this throttle (released for kickdown) [0, 1]."""

    @property
    def capacity_table(self) -> np.ndarray:
        """1/K^2 on the grid [N m / (rad/s)^2]."""
        k = np.asarray(self.k_factor_rpm_per_sqrt_nm) * RPM_TO_RADPS
        return 1.0 / (k * k)

    @property
    def torque_ratio_table(self) -> np.ndarray:
        """TR on the grid [-]."""
        sr = np.asarray(self.speed_ratio)
        tr = self.stall_torque_ratio - (self.stall_torque_ratio - 1.0) * sr / self.coupling_point
        return np.maximum(tr, 1.0)


@dataclass(frozen=True, slots=True)
class GearboxParams:
    """5-speed automatic transaxle with open differential to the front wheels.

    Ratios typical of the 5-speed units fitted to 2.4 L midsize sedans (U250E class).
    """

    ratios: tuple[float, ...] = (3.94, 2.20, 1.41, 1.02, 0.75)
    """Gear ratios, first to top [-]."""
    final_drive: float = 3.24
    """Differential ratio [-]."""
    efficiency: float = 0.92
    """Gearbox and differential efficiency in drive [-]."""
    upshift_closed_mps: tuple[float, ...] = (4.5, 8.0, 12.0, 16.0)
    """Upshift speed 1-2, 2-3, 3-4, 4-5 at closed throttle [m/s]."""
    upshift_open_mps: tuple[float, ...] = (15.5, 27.0, 40.0, 52.0)
    """Upshift speed at wide-open throttle (linear in throttle between) [m/s]."""
    downshift_hysteresis_mps: float = 2.5
    """Downshift when the speed falls this far below the upshift speed [m/s]."""
    shift_time_s: float = 0.5
    """Duration of a shift; the ratio moves smoothly from the old to the new gear over it and
    the gear reported is the old one until it ends [s]."""
    shift_torque_dip: float = 0.7
    """Largest relative loss of transmitted torque during a shift (sine-shaped) [-]."""
    grade_reserve_mps2: float = 0.2
    """Grade logic: an upshift is refused, and the lower gear held, while the next gear at
    full load would leave less than this acceleration over the road load (grade, rolling
    resistance and drag at the current speed; ``_kernel.full_load_reserve_mps2``) and the
    current gear pulls better. Without it the schedule of speed and throttle alone shifted
    into a 5th that cannot hold 25 m/s up a 7 % climb at part throttle: the car slowed, the
    driver pressed, it kicked down, and so on every few seconds. 0.2 m/s^2 is the pull of a
    further 2 % of grade: the gear shifted into can still take a small rise or a gentle
    speed-up at part throttle. It stays below the smallest reserve of any upshift of the level
    road's schedule (0.29 m/s^2, 4-5 at full throttle and 52 m/s), so level-road shifts are
    those of the schedule. A real transmission controller estimates the road load from the
    engine torque minus m a; this one reads the grade the plant is given, the same in steady
    driving. 0 switches the rule off [m/s^2]."""

    @property
    def n_gears(self) -> int:
        return len(self.ratios)


@dataclass(frozen=True, slots=True)
class BrakeParams:
    """Hydraulic brakes: front discs, rear drums, vacuum booster (sections 2.2.1 and 1.3.2).

    Sized so that with vacuum about 160 N (36 lbf) of pedal force holds the car against
    wide-open throttle in first gear and without vacuum about 890 N (200 lbf) does
    (``ua_sumo.vehicle.manoeuvres.holding_force_n``): the NHTSA figures of section 1.3.2 are
    15-43 lbf with and 175 lbf without vacuum. The pedal's travel-force characteristic is in
    ``ua_sumo.vehicle.pedal``.
    """

    lag_s: float = 0.1
    """Brake time constant tau_b of section 2.4.2 (no number given; hydraulic lag) [s]."""
    pedal_force_per_travel_n: float = 500.0
    """Pedal force per unit travel on the linear part of the pedal (the gain of the earlier,
    linear pedal, which ended at 500 N) [N]."""
    pedal_knee: float = 0.5
    """Travel where the pedal turns progressive; normal braking stays below it [0, 1]."""
    full_pedal_force_n: float = 1800.0
    """Pedal force at the end stop (full travel), above what the strongest drivers press, so
    the driver's strength, not the end stop, limits the force [N]."""
    pedal_ratio: float = 4.0
    """Pedal lever ratio [-]."""
    boost_ratio: float = 6.0
    """Output over input force of the booster below run-out [-]."""
    diaphragm_area_m2: float = 0.05
    """Booster diaphragm area (about 250 mm diameter); run-out force = vacuum * area [m^2]."""
    master_cylinder_area_m2: float = 4.45e-4
    """Master cylinder bore area (23.8 mm) [m^2]."""
    max_pressure_pa: float = 12.0e6
    """Largest line pressure [Pa]."""
    front_pad_mu: float = 0.38
    """Disc pad friction coefficient [-]."""
    front_piston_area_m2: float = 2.55e-3
    """Front caliper piston area (57 mm) [m^2]."""
    front_effective_radius_m: float = 0.11
    """Front disc effective radius [m]."""
    rear_brake_factor: float = 2.0
    """Leading-trailing drum brake factor [-]."""
    rear_cylinder_area_m2: float = 2.84e-4
    """Rear wheel-cylinder area (19 mm) [m^2]."""
    rear_drum_radius_m: float = 0.1
    """Rear drum radius [m]."""
    booster_refill_s: float = 0.3
    """Time constant of the check valve refilling the booster from the manifold [s]."""
    vacuum_use_per_stroke: float = 0.25
    """Fraction of the stored vacuum used by one full pedal application [-]."""
    abs_enabled: bool = True
    """Anti-lock braking (a midsize sedan of the dissertation's era has it as standard). The
    brake itself is Coulomb friction with sticking: a wheel at rest stays at rest while the
    torque needed to hold it is within the brake capacity."""
    abs_dump_slip_factor: float = 1.15
    """ABS releases a wheel's pressure when its slip exceeds this multiple of the tyre's peak
    slip [-]."""
    abs_apply_slip_factor: float = 0.85
    """ABS re-applies pressure when the slip falls below this multiple of the peak slip; in
    between it holds the pressure [-]."""
    abs_dump_time_s: float = 0.02
    """Time constant of the pressure release [s]."""
    abs_apply_time_s: float = 0.15
    """Time to re-apply the full pressure from zero (linear rise) [s]."""
    abs_min_speed_mps: float = 2.0
    """ABS works above this wheel speed over ground; below it the brakes act unmodulated [m/s]."""

    def __post_init__(self) -> None:
        if not 0.0 < self.pedal_knee < 1.0:
            raise ValueError(f"brakes.pedal_knee must be in (0, 1), got {self.pedal_knee}")
        if not 0.0 < self.pedal_force_per_travel_n < self.full_pedal_force_n:
            raise ValueError(
                "brakes: need 0 < pedal_force_per_travel_n < full_pedal_force_n (a progressive "
                f"pedal), got {self.pedal_force_per_travel_n} and {self.full_pedal_force_n}"
            )

    @property
    def front_gain_nm_per_pa(self) -> float:
        """Disc torque per line pressure: 2 mu A r [N m/Pa]."""
        return 2.0 * self.front_pad_mu * self.front_piston_area_m2 * self.front_effective_radius_m

    @property
    def rear_gain_nm_per_pa(self) -> float:
        """Drum torque per line pressure: BF A r [N m/Pa]."""
        return self.rear_brake_factor * self.rear_cylinder_area_m2 * self.rear_drum_radius_m


@dataclass(frozen=True, slots=True)
class BodyParams:
    """Chassis (Table 2.1 where given; typical midsize-sedan values otherwise)."""

    mass_kg: float = 1450.0
    """Total mass m (Table 2.1) [kg]."""
    cg_height_m: float = 0.5
    """Height h of the sprung-mass centre of gravity (Table 2.1) [m]."""
    track_front_m: float = 1.585
    """TW_f (Table 2.1) [m]."""
    track_rear_m: float = 1.575
    """TW_r (Table 2.1) [m]."""
    cg_to_front_m: float = 1.07
    """L_f (Table 2.1) [m]."""
    cg_to_rear_m: float = 1.605
    """L_r (Table 2.1) [m]."""
    unsprung_front_kg: float = 95.0
    """m_uf (Table 2.1) [kg]."""
    unsprung_rear_kg: float = 95.0
    """m_ur (Table 2.1) [kg]."""
    unsprung_height_front_m: float = 0.3
    """h_uf, about the wheel-centre height [m]."""
    unsprung_height_rear_m: float = 0.3
    """h_ur [m]."""
    yaw_inertia_kgm2: float = 2500.0
    """I_z, about m L_f L_r for a sedan [kg m^2]."""
    roll_inertia_kgm2: float = 500.0
    """I_x of the sprung mass [kg m^2]."""
    pitch_inertia_kgm2: float = 2200.0
    """I_y of the sprung mass [kg m^2]."""
    roll_arm_m: float = 0.45
    """d_roll: sprung CoG above the roll axis [m]."""
    pitch_arm_m: float = 0.45
    """d_pitch: sprung CoG above the pitch axis [m]."""
    roll_stiffness_front_nmprad: float = 60000.0
    """K_rollf [N m/rad] (with K_rollr about 3.4 deg of roll per g)."""
    roll_stiffness_rear_nmprad: float = 40000.0
    """K_rollr [N m/rad]."""
    roll_damping_front_nmsprad: float = 4000.0
    """D_rollf [N m s/rad]."""
    roll_damping_rear_nmsprad: float = 3000.0
    """D_rollr [N m s/rad]."""
    pitch_stiffness_nmprad: float = 120000.0
    """K_pitch [N m/rad]."""
    pitch_damping_nmsprad: float = 10000.0
    """D_pitch [N m s/rad]."""
    drag_coefficient: float = 0.28
    """C_D of eq. 2.22 (midsize sedan) [-]."""
    frontal_area_m2: float = 2.2
    """A of eq. 2.22 [m^2]."""
    wheel_inertia_front_kgm2: float = 1.2
    """Front wheel, tyre, brake disc, half-shaft and (lumped) turbine and gear-train inertia
    [kg m^2]."""
    wheel_inertia_rear_kgm2: float = 0.9
    """Rear wheel, tyre and drum inertia [kg m^2]."""
    steering_ratio: float = 16.0
    """Steering-wheel angle over road-wheel angle (parallel steer, no Ackermann) [-]."""

    @property
    def wheelbase_m(self) -> float:
        """WB = L_f + L_r [m]."""
        return self.cg_to_front_m + self.cg_to_rear_m

    @property
    def sprung_mass_kg(self) -> float:
        """m_c = m - m_uf - m_ur [kg]."""
        return self.mass_kg - self.unsprung_front_kg - self.unsprung_rear_kg


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Everything the full vehicle model needs."""

    body: BodyParams = field(default_factory=BodyParams)
    tyre: TyreParams = field(default_factory=TyreParams)
    engine: EngineParams = field(default_factory=EngineParams)
    converter: TorqueConverterParams = field(default_factory=TorqueConverterParams)
    gearbox: GearboxParams = field(default_factory=GearboxParams)
    brakes: BrakeParams = field(default_factory=BrakeParams)
    substep_s: float = 1.0e-3
    """Integrator sub-step, 20 per 50 Hz step (convergence test in
    tests/vehicle/test_lateral_energy_integration.py) [s]."""

    def __post_init__(self) -> None:
        for name in ("mass_kg", "yaw_inertia_kgm2", "wheel_inertia_front_kgm2"):
            if not getattr(self.body, name) > 0.0:
                raise ValueError(f"body.{name} must be positive")
        if not 0.0 < self.substep_s <= 0.005:
            raise ValueError(f"substep_s must be in (0, 0.005] s, got {self.substep_s}")
        if len(self.gearbox.upshift_closed_mps) != self.gearbox.n_gears - 1:
            raise ValueError("gearbox: need one upshift speed per gear change")
        reserve = self.gearbox.grade_reserve_mps2
        if not (math.isfinite(reserve) and reserve >= 0):
            raise ValueError(f"gearbox.grade_reserve_mps2 must be finite and >= 0, got {reserve}")
        if len(self.engine.full_load_torque_nm) != len(self.engine.map_rpm):
            raise ValueError("engine: full_load_torque_nm and map_rpm differ in length")


def midsize_sedan() -> VehicleParams:
    """Default set: Table 2.1 body with a 2.4 L / 5-speed FWD powertrain (sources per field)."""
    return VehicleParams()
