"""The "human": the driver that drives the ego in experiments (issue 4, item 7).

Longitudinal: a virtual reference car (the driver's intended trajectory) follows the real leader
with the smaller of the ACC-like acceleration (section 3.3.1) and the modified Gipps acceleration
(eq. 1.1), or with the lane-change game's acceleration while one is negotiated; the pedal driver
of section 2.2.5 tracks that trajectory (PID of eq. 2.12-2.13, one foot, 0.6 s pedal switch) and
brakes by eq. 2.10-2.11 against the real leader, and against the reference when the car runs
ahead of it. The reference is kept within ``max_reference_offset_m`` of the car: a driver does
not try to win back a large lag or lose a large lead.

Lateral: from a lateral driver (``ua_sumo.drivers.lane_change.LateralDriver``) when one is
given; without one the human keeps its lane with a PD law on the lateral offset.

Reactions to UA (Fig. 2.7-2.8): the human notices UA only from what it feels, never from a
fault label. Its internal model of the car is an *upper bound* on the acceleration its own pedals
can give (``expected_accel_mps2``), taken from the car it drives: the steady acceleration of that
plant over accelerator, speed and grade (``ua_sumo.drivers.car_model``, measured once from the
plant model: launch and creep in first gear, every gear, coasting and engine braking), at the
most the accelerator it has pressed over the last moments (a peak hold covers the engine lag, a
kick-down and a gear shift), plus a margin. A driver is not surprised by its own car: a
hand-set model 2-3 times too weak in first gear made the human notice "UA" at every launch of
the full vehicle. The brake only ever lowers the acceleration, so it does not enter the bound.
The surplus of felt over expected acceleration, held above
``notice_threshold_mps2`` for ``notice_persistence_s``, is noticed. A UA therefore shows up at
once when it is large, and at the latest when the driver lifts off because the car runs ahead
of where the driver wants it and the car keeps accelerating. After ``reaction_delay_s`` the
driver is shocked: no pedal for ``shock_s``. Then it brakes, hard or not; if, once the brake is
held for ``ineffective_after_s``, the car still does not slow (acceleration above
``slowing_mps2``: brakes weak or lost), it presses the brake fully. When the surplus has been
gone for ``release_after_s`` (or the car has stopped) it drives normally again.

Stops: stopped behind a stopped leader (or with nowhere to go), the driver holds the brake
(``standstill_hold_decel_mps2``, pressed in over the last half metre per second), so the creep of
the automatic gearbox does not roll it into the leader; it pulls away only once the leader is
moving off and has left room (``pull_away_gap_m`` beyond the standstill gap).

Styles (Fig. 2.11, section 2.4.1): driver one changes the accelerator smoothly, driver two
frequently; ``pedal_changes_per_minute`` counts the reversals of the accelerator.

Desired speed: the human drives at its own desired speed (``desired_speed_factor`` times the
limit); beside it runs the estimator of section 3.3.3 (eq. 3.30-3.31, Fig. 3.16) on the car's
speed, whose value the lateral driver compares with the true one (``model_disagrees`` drives
the multiple-enqueue rule) and the trace reports.

Compiled: the numeric part of a step (the intended trajectory, the internal model and UA
reaction, the pedals) runs as one numba kernel (``ua_sumo.drivers._human_kernel``) on the
driver's state kept in an array; ``HumanDriver(compiled=False)`` runs the Python methods
instead, which the kernel equals float for float (``tests/drivers/test_human_kernel.py``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from ua_sumo.constants import MPH_TO_MPS, STEP_S
from ua_sumo.drivers import _human_kernel as hk
from ua_sumo.drivers.acc import AccParams, AccState, Mode, acc_step
from ua_sumo.drivers.car_model import CarAt, CarModel, car_model
from ua_sumo.drivers.desired_speed import (
    DesiredSpeedParams,
    DesiredSpeedState,
    initial_desired_speed,
    update_desired_speed,
)
from ua_sumo.drivers.gipps import GippsParams, target_accel_mps2
from ua_sumo.drivers.pedals import (
    Foot,
    PedalDemand,
    PedalParams,
    PedalState,
    brake_demand_for,
    combine,
    initial_state,
    move_foot,
    pedal_map_for,
    pedal_step,
    revision_due,
    rule_c_pedal_demand,
)
from ua_sumo.signals import DriverCommand, Neighbour, PlantOutput, WorldSnapshot
from ua_sumo.vehicle._jit import HAVE_NUMBA
from ua_sumo.vehicle.pedal import pedal_for_force


class Style(enum.Enum):
    """Driving styles of Fig. 2.11."""

    SMOOTH = "smooth"
    """Driver one: changes the accelerator smoothly."""
    FREQUENT = "frequent"
    """Driver two: changes the accelerator frequently."""


class Reaction(enum.Enum):
    """Phase of the driver's reaction to unexpected acceleration."""

    NORMAL = "normal"
    NOTICED = "noticed"
    SHOCK = "shock"
    BRAKING = "braking"


@dataclass(frozen=True, slots=True)
class UaReactionParams:
    """How a driver notices and answers unintended acceleration (Fig. 2.7-2.8)."""

    notice_threshold_mps2: float = 0.6
    """Surplus of felt over expected acceleration that the driver notices [m/s^2] (about
    0.06 g, the order of the human threshold for a change of longitudinal acceleration)."""
    notice_persistence_s: float = 0.3
    """How long the surplus must last to be noticed [s]."""
    reaction_delay_s: float = 0.8
    """From noticing to acting [s]."""
    shock_s: float = 1.0
    """Hesitation with neither pedal pressed (Fig. 2.8) [s]."""
    brake_hard: bool = True
    """Whether the driver brakes hard (``hard_brake``) or moderately (``soft_brake``)."""
    hard_brake: float = 0.9
    """Brake pedal of a hard reaction [0, 1]."""
    soft_brake: float = 0.4
    """Brake pedal of a moderate reaction [0, 1]."""
    ineffective_after_s: float = 0.8
    """Time the brake is held at its level after which a car that is not slowing makes the
    driver brake fully [s]."""
    slowing_mps2: float = -1.0
    """Acceleration below which the driver feels the car slowing [m/s^2]."""
    release_after_s: float = 1.5
    """Time without surplus after which the driver drives normally again [s]."""
    peak_hold_s: float = 0.6
    """Internal model: time constant over which the acceleration the pressed accelerator can
    give is still expected (engine lag, kick-down, gear shift) [s]."""
    model_margin_mps2: float = 0.15
    """Internal model: the expected acceleration is the car model's plus this (the car's state
    between two table points, a gear held a little longer than in the measuring runs)
    [m/s^2]."""
    model_margin_fraction: float = 0.1
    """... plus this share of the pull over coasting the pedal gives [-]."""

    def __post_init__(self) -> None:
        for name in ("notice_threshold_mps2", "peak_hold_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"UaReactionParams.{name} must be finite and > 0, got {v}")
        for name in ("hard_brake", "soft_brake"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise ValueError(f"UaReactionParams.{name} must be in (0, 1], got {v}")
        for name in ("model_margin_mps2", "model_margin_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"UaReactionParams.{name} must be finite and >= 0, got {v}")

    def expected_accel_mps2(self, coast_mps2: float, pull_mps2: float) -> float:
        """The bound of the internal model from the car's coasting and the pull over coasting
        of the pedal (both from the car model) [m/s^2]."""
        return coast_mps2 + pull_mps2 * (1.0 + self.model_margin_fraction) + self.model_margin_mps2


@dataclass(frozen=True, slots=True)
class HumanParams:
    """One driver: the longitudinal models' parameters and the driver's own traits."""

    desired_speed_factor: float = 1.0
    """Desired speed over the speed limit [-]."""
    aggressiveness_q: float = 0.0
    """Aggressiveness q, standard Gaussian over drivers (Fig. 3.14) [-]."""
    style: Style = Style.SMOOTH
    """Pedal style of Fig. 2.11."""
    pedal_noise_std: float = 0.005
    """Standard deviation of the noise on each throttle revision [0, 1]."""
    gipps: GippsParams = field(default_factory=GippsParams)
    acc: AccParams = field(default_factory=AccParams)
    pedals: PedalParams = field(default_factory=PedalParams)
    ua: UaReactionParams = field(default_factory=UaReactionParams)
    reference_brake_time_s: float = 2.0
    """When the car runs ahead of its intended trajectory, the driver brakes to lose its
    surplus speed over the reference in about this time (a deceleration capped at
    ``pedals.comfort_decel_mps2``) [s]."""
    reference_brake_gain_1ps2: float = 0.1
    """... plus this deceleration per metre it is ahead beyond the slack [1/s^2]."""
    reference_slack_m: float = 1.0
    """Lead over the reference that the driver tolerates before braking towards it [m]."""
    max_reference_offset_m: float = 8.0
    """Largest distance kept between the car and its reference trajectory [m]."""
    anticipation_gap_s: float = 0.5
    """Early braking for a closing leader aims to match its speed this time headway (at the
    leader's speed) behind it [s]."""
    anticipation_min_decel_mps2: float = 0.5
    """Below this needed deceleration the driver lets the car coast instead [m/s^2]."""
    anticipation_lift_decel_mps2: float = 0.3
    """From this needed deceleration on the driver keeps off the accelerator (coasting gives
    about this much): behind a leader coming to a stop the PID, chasing a reference that had
    lagged, pressed the accelerator while the stop was already near [m/s^2]."""
    leader_margin_m: float = 1.0
    """Braking for a leader (eq. 2.10 and the anticipation) is held to what the kinematics
    need: the deceleration that keeps this gap, plus ``anticipation_gap_s`` at the leader's
    speed, to the leader (matching its speed, or stopping behind the point where it stops)
    [m] ..."""
    leader_need_factor: float = 1.5
    """... times this factor, for the revision interval and the foot's lag [-]. Eq. 2.10 reads
    only the inverse time to collision, so near a stop (2-3 m/s, 3-5 m of gap) it asked for
    40-50 % of full braking where 1-1.5 m/s^2 stops the car, and the anticipation, aiming at
    exactly the standstill gap, asked for up to 7 m/s^2 in the last metre: the human braked
    beyond -4 m/s^2 just before standstills behind a calm leader. Behind a leader that brakes
    hard the need, and so the cap, is large."""
    standstill_speed_mps: float = 0.5
    """Below this speed, with the leader stopped (or the intended trajectory at rest), the
    driver holds the brake [m/s]."""
    standstill_hold_decel_mps2: float = 3.0
    """Deceleration the held brake would give beyond coasting: it holds the car against the
    creep of the automatic gearbox and a grade [m/s^2]."""
    pull_away_gap_m: float = 2.0
    """Stopped behind a leader, the driver pulls away only once the leader is moving and the
    gap exceeds the standstill gap of rule a by this [m]."""
    ego_width_m: float = 1.8
    """Width of the own car (``ua_sumo.sim.sumo_world.EgoBody``): with the body this close to
    the other lane, its leader counts too [m]."""
    lane_gain_radpm: float = 0.06
    """Fallback lane keeping: steering-wheel angle per metre of lateral error [rad/m]."""
    heading_gain: float = 1.5
    """Fallback lane keeping: steering-wheel angle per radian of heading error [-]."""
    max_brake_force_n: float = 800.0
    """Most force the driver's foot puts on the brake pedal [N] (drawn per driver by
    ``ua_sumo.drivers.population``); the pedal travel it reaches is
    ``ua_sumo.vehicle.pedal.pedal_for_force`` of it, far beyond normal braking's."""
    panic_force_factor: float = 1.25
    """Factor on ``max_brake_force_n`` while braking against UA (panic) [-]."""
    max_pull_share: float = 0.7
    """Most of its car's pull a driver uses in normal driving: the share of what full pedal adds
    to coasting at the car's speed on the grade it is on (``CarModel.pedal_for_share``). The
    intended trajectory accelerates no faster than that share gives, and eq. 2.12's ``u`` (a
    share of the pull) is held at it, so the accelerator goes no further. Up a 7 % climb at
    25 m/s coasting gives about -1.1 m/s^2 and full pedal (a kick-down to second) +1.8 m/s^2:
    a plan that ignored the grade asked for what only full throttle gives, and the PID held
    the pedal on the floor for about 10 s to win back the lag; with the share the plan asks
    for at most 1.0 m/s^2 there (0.7 at 30 m/s), at 0.6-0.7 of the pedal. On a level road the
    share leaves 1.7 m/s^2 at 25 m/s and 1.3 m/s^2 at 30 m/s, more than the leads of normal
    driving ask; below about 15 m/s ``PedalParams.max_drive_accel_mps2`` binds first. Our
    choice, not the dissertation's: it gives the climb case of ``ua_sumo.normal_driving`` no
    full throttle while the tests of level-road following are unchanged [-]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.desired_speed_factor) and self.desired_speed_factor > 0):
            raise ValueError(f"desired_speed_factor must be > 0, got {self.desired_speed_factor}")
        if not (math.isfinite(self.pedal_noise_std) and self.pedal_noise_std >= 0):
            raise ValueError(f"pedal_noise_std must be >= 0, got {self.pedal_noise_std}")
        if not math.isfinite(self.aggressiveness_q):
            raise ValueError(f"aggressiveness_q must be finite, got {self.aggressiveness_q}")
        if not (math.isfinite(self.max_brake_force_n) and self.max_brake_force_n > 0):
            raise ValueError(f"max_brake_force_n must be > 0, got {self.max_brake_force_n}")
        if not (math.isfinite(self.panic_force_factor) and self.panic_force_factor >= 1):
            raise ValueError(f"panic_force_factor must be >= 1, got {self.panic_force_factor}")
        if not 0.0 < self.max_pull_share <= 1.0:
            raise ValueError(f"max_pull_share must be in (0, 1], got {self.max_pull_share}")


class LateralDecisionLike(Protocol):
    """The fields of ``ua_sumo.drivers.lane_change.LateralDecision`` that the human reads."""

    steering_wheel_rad: float
    target_lane: int
    changing: bool
    accel_request_mps2: float | None
    model_disagrees: bool


class LateralDriverLike(Protocol):
    """The agreed interface of ``ua_sumo.drivers.lane_change.LateralDriver``."""

    def reset(self, snapshot: WorldSnapshot) -> None: ...

    def step(
        self,
        snapshot: WorldSnapshot,
        plant: PlantOutput,
        desired_speed_mps: float,
        *,
        reference_desired_speed_mps: float | None = None,
    ) -> LateralDecisionLike: ...


class HumanState(NamedTuple):
    """Everything the human carries from one step to the next (an immutable named tuple: two
    are built every 50 Hz step, and a frozen dataclass of 16 fields costs about six times as
    much to build)."""

    time_s: float
    reference_m: float
    """Position of the reference trajectory (front bumper, along the road) [m]."""
    reference_speed_mps: float
    acc: AccState
    pedals: PedalState
    desired: DesiredSpeedState
    """Estimator of the desired speed (section 3.3.3)."""
    reaction: Reaction = Reaction.NORMAL
    phase_time_s: float = 0.0
    """Time spent in the current reaction phase [s]."""
    pedal_peak_mps2: float = 0.0
    """Peak hold of the acceleration over coasting the pressed accelerator can give [m/s^2]."""
    expected_accel_mps2: float = 0.0
    """Internal model: the most acceleration the driver expects from its pedals [m/s^2]."""
    surplus_time_s: float = 0.0
    """How long the surplus has been above the notice threshold [s]."""
    calm_time_s: float = 0.0
    """How long the surplus has been below half the threshold while reacting [s]."""
    brake_level: float = 0.0
    """Brake pedal the driver holds in the braking phase [0, 1]."""
    brake_held_s: float = 0.0
    """Time the brake pedal has been at (90 % of) its level in the braking phase [s]."""
    surplus_mps2: float = 0.0
    """Felt minus expected acceleration (for logs) [m/s^2]."""


# The members as module constants: an Enum member read from its class costs about ten plain
# attribute reads in Python 3.11, and a step tests the reaction and the mode several times.
_NORMAL, _NOTICED, _SHOCK, _BRAKING = (
    Reaction.NORMAL, Reaction.NOTICED, Reaction.SHOCK, Reaction.BRAKING
)  # fmt: skip
_FOLLOWING, _FOOT_BRAKE = Mode.FOLLOWING, Foot.BRAKE
_NORMALS_BLOCK = 250
"""Pedal-noise draws taken from the generator at once (5 s at 50 Hz)."""
# The kernel's codes of the enumerations (``_human_kernel``: declaration order).
_FEET, _MODES, _REACTIONS = tuple(Foot), tuple(Mode), tuple(Reaction)
_FOOT_CODE = {f: k for k, f in enumerate(_FEET)}
_MODE_CODE = {m: k for k, m in enumerate(_MODES)}
_REACTION_CODE = {r: k for k, r in enumerate(_REACTIONS)}
_REACTION_VALUES = tuple(r.value for r in _REACTIONS)
_SAFE_SPEED_MPS = 10.0 * MPH_TO_MPS
"""Rule a's speed per car length (``pedals.safe_distance_m``)."""


class HumanDriver:
    """The "human" (satisfies ``ua_sumo.components.Driver``)."""

    def __init__(
        self,
        params: HumanParams,
        rng: np.random.Generator,
        lateral: LateralDriverLike | None = None,
        desired_speed: DesiredSpeedParams | None = None,
        car: CarModel | None = None,
        compiled: bool = HAVE_NUMBA,
    ) -> None:
        self.params = params
        self.rng = rng
        self.lateral = lateral
        self.desired_speed_params = desired_speed or DesiredSpeedParams()
        self._car = car
        self.compiled = compiled
        """Whether ``step`` runs its numeric part in the compiled kernel
        (``ua_sumo.drivers._human_kernel``) or in the Python of ``_advance_reference``,
        ``_perceive`` and ``_pedals`` (the reference: the same floats)."""
        # The state: in the kernel's array (``_st``, and its values after the last step in
        # ``_vals``) or as a ``HumanState`` (``_obj``), whichever was written last; ``state``
        # builds the named tuple from the array only when it is read (building it each
        # step would cost as much as the kernel).
        self._obj: HumanState | None = None
        self._st = np.zeros(hk.ST_SIZE)
        self._vals: list[float] = []
        self._in_array = False
        self._time_s = 0.0
        self._desired: DesiredSpeedState | None = None
        self._model: np.ndarray | None = None
        self._model_of: tuple = ()
        self.last_decision: LateralDecisionLike | None = None
        # The most pedal travel the foot reaches, normally and in a UA panic (fixed per driver:
        # computed once, not at every step).
        self._max_brake = pedal_for_force(params.max_brake_force_n)
        self._panic_brake = pedal_for_force(params.max_brake_force_n * params.panic_force_factor)
        # The pedal noise's standard normals, drawn from ``rng`` a block at a time: a
        # generator's normals are one sequence however many are asked at once, so each step
        # gets the draw a call per step would give (a call costs several times a list read).
        # ``rng`` is the driver's own stream; its state runs up to a block ahead of the steps.
        self._normals: list[float] = []
        self._normal_next = 0

    @property
    def state(self) -> HumanState | None:
        """Everything the human carries from one step to the next (None before ``reset``)."""
        s = self._obj
        if s is None and self._desired is not None:
            v = self._vals
            s = self._obj = HumanState(
                self._time_s, v[hk.S_REF_M], v[hk.S_REF_V],
                AccState(_MODES[int(v[hk.S_ACC_MODE])], v[hk.S_ACC_INTEGRAL],
                         v[hk.S_ACC_PREV_ERROR]),
                PedalState(_FEET[int(v[hk.S_FOOT])], *v[hk.S_SWITCH_LEFT : hk.S_SINCE + 1]),
                self._desired, _REACTIONS[int(v[hk.S_REACTION])],
                *v[hk.S_PHASE : hk.N_STATE],
            )  # fmt: skip
        return s

    @state.setter
    def state(self, s: HumanState | None) -> None:
        self._obj, self._in_array = s, False
        self._desired = None if s is None else s.desired
        self._time_s = 0.0 if s is None else s.time_s

    def _load_array(self) -> None:
        """Write ``_obj`` into the kernel's state array."""
        s = self._obj
        assert s is not None
        a, pd = s.acc, s.pedals
        self._st[: hk.N_STATE] = (
            s.reference_m, s.reference_speed_mps,
            _MODE_CODE[a.mode], a.integral_m, a.prev_error_mps,
            _FOOT_CODE[pd.foot], *pd[1:],
            _REACTION_CODE[s.reaction], *s[HumanState._fields.index("phase_time_s") :],
        )  # fmt: skip
        self._in_array = True

    def _kernel_model(self) -> np.ndarray:
        """The kernel's parameters and car model of this driver (packed once per params and
        car)."""
        p, car = self.params, self.car
        of = self._model_of
        if self._model is None or of[0] is not p or of[1] is not car:
            self._model = hk.pack_model(p, car, self._max_brake, self._panic_brake, _SAFE_SPEED_MPS)
            self._model_of = (p, car)
        return self._model

    @property
    def car(self) -> CarModel:
        """What the driver knows of its car: the ``CarModel`` it was given, else that of the
        default plant (the full vehicle), measured on first use."""
        if self._car is None:
            self._car = car_model("vehicle")
        return self._car

    def desired_speed_mps(self, snapshot: WorldSnapshot) -> float:
        """The driver's own (true) desired speed [m/s]."""
        return self.params.desired_speed_factor * snapshot.speed_limit_mps

    @property
    def estimated_desired_speed_mps(self) -> float:
        """The estimator's value of the desired speed (eq. 3.31) [m/s]."""
        if self._desired is None:
            raise RuntimeError("HumanDriver.reset must be called first")
        return self._desired.estimate_mps

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        pose = snapshot.pose
        pedals = initial_state(plant.accel_pedal)
        if self._held_at_stop(pose.s_m, pose.speed_mps, _leader(snapshot, None)):
            # Starting stopped behind a stopped leader: the foot is already on the brake.
            hold = self._hold_pedal(pose.speed_mps)
            pedals = pedals._replace(foot=_FOOT_BRAKE, brake_cmd=hold, brake_pedal=hold)
        self.state = HumanState(
            time_s=snapshot.time_s,
            reference_m=pose.s_m,
            reference_speed_mps=pose.speed_mps,
            acc=AccState(),
            pedals=pedals,
            desired=initial_desired_speed(
                snapshot.speed_limit_mps, self.desired_speed_params, snapshot.time_s
            ),
        )
        self.last_decision = None
        if self.lateral is not None:
            self.lateral.reset(snapshot)

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        if self._desired is None:
            raise RuntimeError("HumanDriver.step called before reset")
        p = self.params
        dt = snapshot.time_s - self._time_s
        dt = STEP_S if dt <= 0.0 else dt
        x, v = snapshot.pose.s_m, snapshot.pose.speed_mps
        grade = snapshot.grade
        felt = plant.long_accel_mps2
        # One test per step: a sum of finite values is finite (_check_inputs names the
        # culprit, or finds none when only the sum overflowed).
        if not math.isfinite(x + v + felt + grade):
            _check_inputs(x, v, felt, grade)
        desired = p.desired_speed_factor * snapshot.speed_limit_mps  # desired_speed_mps

        decision = None
        if self.lateral is not None:
            decision = self.lateral.step(
                snapshot, plant, desired, reference_desired_speed_mps=self._desired.estimate_mps
            )
        self.last_decision = decision
        leader = _leader(snapshot, decision, p.ego_width_m)
        # A desired speed that is not finite and > 0 takes the Python, which names it.
        if self.compiled and 0.0 < desired < math.inf:
            return self._step_compiled(snapshot, dt, x, v, grade, felt, desired, leader, decision)
        return self._step_python(snapshot, plant, dt, x, v, grade, desired, leader, decision)

    def _step_compiled(
        self,
        snapshot: WorldSnapshot,
        dt: float,
        x: float,
        v: float,
        grade: float,
        felt: float,
        desired: float,
        leader: Neighbour | None,
        decision: LateralDecisionLike | None,
    ) -> DriverCommand:
        """``step``'s numeric part in the kernel (the same floats as ``_step_python``)."""
        p = self.params
        model = self._kernel_model()
        if not self._in_array:
            self._load_array()
        st = self._st
        # rng.normal(0.0, std) is 0.0 + std * standard_normal() in numpy's C code: the same
        # draw and the same float (drawn after the lateral step, as in _step_python).
        jitter = 0.0 + p.pedal_noise_std * self._standard_normal()
        req = None if decision is None else decision.accel_request_mps2
        # Floats throughout (a test's snapshot may hold ints): one compiled signature.
        if leader is None:
            lead = (False, 0.0, 0.0, 0.0)
        else:
            lead = (True, float(leader.gap_m), float(leader.speed_mps), float(leader.accel_mps2))
        hk.human_step(
            model, st, float(dt), float(x), float(v), float(grade), float(felt), float(desired),
            *lead, req is not None, 0.0 if req is None else float(req), float(jitter),
        )  # fmt: skip
        vals = self._vals = st.tolist()
        following = vals[hk.S_ACC_MODE] == hk.FOLLOWING
        disagrees = decision is not None and decision.model_disagrees
        self._desired = update_desired_speed(
            self._desired, self.desired_speed_params, snapshot.time_s, v, following, disagrees
        )
        self._time_s = snapshot.time_s
        self._obj = None
        steer = decision.steering_wheel_rad if decision is not None else self._keep_lane(snapshot)
        return DriverCommand(vals[hk.O_ACCEL], vals[hk.O_BRAKE], steer)

    def _step_python(
        self,
        snapshot: WorldSnapshot,
        plant: PlantOutput,
        dt: float,
        x: float,
        v: float,
        grade: float,
        desired: float,
        leader: Neighbour | None,
        decision: LateralDecisionLike | None,
    ) -> DriverCommand:
        """``step``'s numeric part in Python: the reference of the kernel."""
        p, s = self.params, self.state
        assert s is not None
        # The car model at this speed and grade, located once for the whole step.
        at = self.car.at(v, grade)
        reference = self._advance_reference(s, dt, x, v, desired, leader, decision, grade, at)
        s = self._perceive(s, dt, snapshot, plant, reference, at)
        # rng.normal(0.0, std) is 0.0 + std * standard_normal() in numpy's C code: the same
        # draw and the same float.
        jitter = 0.0 + p.pedal_noise_std * self._standard_normal()
        pedals = self._pedals(s, dt, x, v, leader, jitter, grade)
        following = s.acc.mode is _FOLLOWING
        disagrees = decision is not None and decision.model_disagrees
        est = update_desired_speed(
            s.desired, self.desired_speed_params, snapshot.time_s, v, following, disagrees
        )
        # One positional constructor call (a keyword call or _replace costs twice as much at
        # 50 Hz); same values.
        s = HumanState(
            snapshot.time_s, s.reference_m, s.reference_speed_mps, s.acc, pedals, est,
            s.reaction, s.phase_time_s, s.pedal_peak_mps2, s.expected_accel_mps2,
            s.surplus_time_s, s.calm_time_s, s.brake_level, s.brake_held_s, s.surplus_mps2,
        )  # fmt: skip
        self.state = s
        steer = decision.steering_wheel_rad if decision is not None else self._keep_lane(snapshot)
        # The foot presses the brake no harder than the driver can; harder in a UA panic.
        reach = self._panic_brake if s.reaction is _BRAKING else self._max_brake
        brake = min(pedals.brake_pedal, reach)
        return DriverCommand(pedals.accel_pedal, brake, steer)

    def _standard_normal(self) -> float:
        """The next standard normal of ``rng`` (from the block drawn in advance)."""
        k = self._normal_next
        if k == len(self._normals):
            self._normals, k = self.rng.standard_normal(_NORMALS_BLOCK).tolist(), 0
        self._normal_next = k + 1
        return self._normals[k]

    def trace_row(self) -> dict:
        """The driver's state for the episode trace (``ua_sumo.trace`` driver columns)."""
        if self._desired is None:
            raise RuntimeError("HumanDriver.reset must be called first")
        s = self._obj
        if s is None:  # the kernel's state: read from its values (no HumanState built)
            vals = self._vals
            reaction = _REACTION_VALUES[int(vals[hk.S_REACTION])]
            following = vals[hk.S_ACC_MODE] == hk.FOLLOWING
        else:
            reaction = s.reaction._value_  # .value is a slow descriptor
            following = s.acc.mode is _FOLLOWING  # no Enum hash (slow)
        d = self.last_decision
        mode = "following" if following else "free"
        if d is not None and d.accel_request_mps2 is not None:
            mode = "negotiating"
        elif d is not None and d.changing:
            mode = "changing"
        q_hat = math.nan
        lateral = self.lateral
        active = d is not None and (d.changing or d.accel_request_mps2 is not None)
        if active and getattr(lateral, "has_competitor", False):
            q_hat = lateral.competitor_q_hat  # type: ignore[union-attr]
        return {
            "driver_reaction": reaction,
            "driver_mode": mode,
            "driver_desired_speed_mps": self._desired.estimate_mps,
            "driver_target_lane": -1 if d is None else d.target_lane,
            "driver_lane_changing": False if d is None else bool(d.changing),
            "competitor_q_hat": q_hat,
        }

    # ------------------------------------------------------------------ longitudinal

    def _advance_reference(
        self,
        s: HumanState,
        dt: float,
        x: float,
        v: float,
        desired: float,
        leader: Neighbour | None,
        decision: LateralDecisionLike | None,
        grade: float = 0.0,
        at: CarAt | None = None,
    ) -> tuple[float, float, AccState]:
        """The intended trajectory one step on: its position [m], speed [m/s] and the ACC-like
        model's state. ``at``: the car model at ``v`` and ``grade`` (``CarModel.at``), when the
        caller has it."""
        p = self.params
        vr = s.reference_speed_mps
        gap = lead_v = None
        if leader is not None:
            gap = leader.gap_m + (x - s.reference_m)
            lead_v = leader.speed_mps
        acc_state, acc_out = acc_step(s.acc, p.acc, dt, vr, desired, gap, lead_v)
        accel = min(acc_out.accel_mps2, target_accel_mps2(vr, desired, p.gipps, gap, lead_v))
        if decision is not None and decision.accel_request_mps2 is not None:
            # While the game negotiates, its choice is the driver's longitudinal target, but
            # never faster than car following allows (the game sees the leaders only at T_cl).
            accel = min(decision.accel_request_mps2, accel)
        if accel > 0.0:
            # The plan asks no more of the car than the share of its pull the driver uses,
            # on this grade (up a climb, where the car gives little, the plan speeds up gently).
            accel = min(accel, max(self._pull_accel_mps2(v, grade, at), 0.0))
        new_v = max(vr + accel * dt, 0.0)
        ref = s.reference_m + 0.5 * (vr + new_v) * dt
        ref = min(max(ref, x - p.max_reference_offset_m), x + p.max_reference_offset_m)
        if self._held_at_stop(x, v, leader):
            # Stopped with no room to go: the intended trajectory waits where the car is.
            ref, new_v = min(ref, x), 0.0
        return ref, new_v, acc_state

    def _pull_accel_mps2(self, v: float, grade: float, at: CarAt | None = None) -> float:
        """Acceleration of ``max_pull_share`` of the car's pull at ``v`` on ``grade`` (the
        car model's coasting plus that share of what full pedal adds; ``at``, the model at
        ``v`` and ``grade``, when the caller has it) [m/s^2]."""
        at = at or self.car.at(v, grade)
        return at.coast + self.params.max_pull_share * (at.full - at.coast)

    def _hold_pedal(self, v: float) -> float:
        """Brake held at a stop: half of it at ``standstill_speed_mps``, all of it at rest
        (the whole hold at once stopped the car with a jolt)."""
        p = self.params
        ramp = 1.0 - 0.5 * min(max(v, 0.0) / p.standstill_speed_mps, 1.0)
        return self.car.brake_pedal_for(p.standstill_hold_decel_mps2, 0.0) * ramp

    def _held_at_stop(self, x: float, v: float, leader: Neighbour | None) -> bool:
        """Whether the car is (nearly) stopped and stays so: the leader is stopped or has not
        yet left room to pull away (``pull_away_gap_m`` beyond rule a's standstill gap)."""
        p = self.params
        if v >= p.standstill_speed_mps or leader is None:
            return False
        room = p.pedals.standstill_gap_m + p.pull_away_gap_m
        return leader.speed_mps < p.standstill_speed_mps or leader.gap_m < room

    def _pedals(
        self,
        s: HumanState,
        dt: float,
        x: float,
        v: float,
        leader: Neighbour | None,
        jitter: float,
        grade: float = 0.0,
    ) -> PedalState:
        p = self.params
        if s.reaction is _SHOCK:
            return move_foot(s.pedals, p.pedals, dt, 0.0, 0.0)
        if s.reaction is _BRAKING:
            return move_foot(s.pedals, p.pedals, dt, 0.0, s.brake_level)
        error = s.reference_m - x
        if not revision_due(s.pedals, p.pedals, dt):
            # Between revisions the foot only moves towards what it holds: pedal_step reads the
            # demands and the pedal map at a revision only, so they are not built here.
            return pedal_step(s.pedals, p.pedals, dt, error, s.reference_speed_mps - v)
        car = self.car
        demands = [PedalDemand()]
        if leader is not None:
            # Eq. 2.10's position as a fraction of the pedal that brakes the car fully.
            full = car.full_brake_pedal
            rule_c = rule_c_pedal_demand(v, leader.speed_mps, leader.gap_m, p.pedals, full)
            early = self._anticipation(v, leader, grade)
            brake = max(rule_c.brake_pedal, early.brake_pedal)
            if brake > 0.0:
                # The margin grows like the anticipation's: at speed (a cut-in) the cap leaves
                # the early braking alone; it binds in the last metres before a stop.
                margin = p.leader_margin_m + p.anticipation_gap_s * leader.speed_mps
                need = p.leader_need_factor * self._needed_decel_mps2(v, leader, margin)
                brake = min(brake, self._brake_for(need, v, grade).brake_pedal)
            demands.append(PedalDemand(lift=rule_c.lift or early.lift, brake_pedal=brake))
        if self._held_at_stop(x, v, leader):
            demands.append(PedalDemand(lift=True, brake_pedal=self._hold_pedal(v)))
        if error < -p.reference_slack_m and v > s.reference_speed_mps:
            # Ahead of the intended trajectory: brake as a person does, with a comfortable
            # deceleration turned into a pedal by what the driver knows of its brakes. (The
            # eq. 2.11 form against a virtual car a few metres ahead asked for full braking
            # whenever the reference slowed a little faster than coasting.)
            decel = (v - s.reference_speed_mps) / p.reference_brake_time_s + (
                p.reference_brake_gain_1ps2 * (-error - p.reference_slack_m)
            )
            decel = min(decel, p.pedals.comfort_decel_mps2)
            demands.append(self._brake_for(decel, v, grade))
        press = pedal_map_for(car, v, grade, p.pedals)
        share = p.max_pull_share
        out = pedal_step(
            s.pedals,
            p.pedals,
            dt,
            error,
            s.reference_speed_mps - v,
            combine(*demands),
            jitter,
            pedal_map=lambda u: press(min(u, share)),
        )
        if out.throttle_cmd > share and car.pedal_for_share(share, v, grade) < car.pedal_for_accel(
            p.pedals.max_drive_accel_mps2, v, grade
        ):
            # Where the share, not the launch cap, stops the foot (up a climb): u is a share of
            # the pull, and the driver's intent stops where its foot does, so a long lag does
            # not wind it up beyond the share and delay the lift-off.
            out = out._replace(throttle_cmd=share)
        return out

    def _anticipation(self, v: float, leader: Neighbour, grade: float) -> PedalDemand:
        """Brake early for a closing leader (a cut-in, a slower car ahead) with the constant
        deceleration that matches its speed ``anticipation_gap_s`` behind it (kinematics,
        closing^2 / (2 margin)), or, behind a leader that is slowing, the deceleration that
        stops the car the standstill gap behind the point where the leader will stop
        (v^2 / (2 (gap - s0 + v_lead^2 / (2 b_lead)))); a driver does not wait for the safe
        distance of rule a and then brake by eq. 2.10 at the ABS limit (seen at every stop
        behind a slowing leader: -6 m/s^2 at the end)."""
        p = self.params
        s0 = p.pedals.standstill_gap_m
        closing = v - leader.speed_mps
        decel = 0.0
        margin = leader.gap_m - s0 - p.anticipation_gap_s * leader.speed_mps
        if closing > 0.0 and margin > 0.0:
            decel = closing * closing / (2.0 * margin)
        lead_decel = -leader.accel_mps2
        if lead_decel > 0.3 and v > 0.0:
            room = leader.gap_m - s0 + leader.speed_mps**2 / (2.0 * lead_decel)
            if room > 0.0:
                decel = max(decel, v * v / (2.0 * room))
        # Up a climb coasting slows the car by the grade's share more than on the level (-1.1
        # against -0.4 m/s^2 at 30 m/s on 7 %), so the driver lifts off only for that much
        # more: behind a leader easing off at -0.5 m/s^2 the lift that suits the level made the
        # car fall back at -1.1 m/s^2, then chase the leader.
        car = self.car
        climb = max(car.coast_accel_mps2(v, 0.0) - car.coast_accel_mps2(v, grade), 0.0)
        lift = decel >= p.anticipation_lift_decel_mps2 + climb
        if decel < p.anticipation_min_decel_mps2:
            # Coasting does it (or, within the margin, eq. 2.10 decides); no more accelerator.
            return PedalDemand(lift=lift)
        demand = self._brake_for(decel, v, grade)
        return PedalDemand(lift=lift or demand.brake_pedal > 0.0, brake_pedal=demand.brake_pedal)

    @staticmethod
    def _needed_decel_mps2(v: float, leader: Neighbour, margin_m: float) -> float:
        """The constant deceleration that keeps ``margin_m`` to the leader: the harder of
        matching its speed (closing^2 / (2 room)) and, while it brakes, stopping behind the
        point where it will stop (v^2 / (2 (room + v_lead^2 / (2 b_lead)))); infinite once
        the gap is down to the margin [m/s^2]."""
        room = leader.gap_m - margin_m
        if room <= 0.0:
            return math.inf
        closing = v - leader.speed_mps
        need = closing * closing / (2.0 * room) if closing > 0.0 else 0.0
        lead_decel = -leader.accel_mps2
        if lead_decel > 0.3:
            need = max(need, v * v / (2.0 * (room + leader.speed_mps**2 / (2.0 * lead_decel))))
        return need

    def _brake_for(self, decel_mps2: float, v: float, grade: float) -> PedalDemand:
        """The brake pedal that gives ``decel_mps2`` in all: what coasting does not give,
        through the driver's model of its car."""
        return PedalDemand(
            brake_pedal=brake_demand_for(-decel_mps2, v, grade, self.car).brake_pedal
        )

    # ------------------------------------------------------------------ UA reaction

    def _perceive(
        self,
        s: HumanState,
        dt: float,
        snapshot: WorldSnapshot,
        plant: PlantOutput,
        reference: tuple[float, float, AccState],
        at: CarAt | None = None,
    ) -> HumanState:
        """The reaction to UA one step on, in the state with the intended trajectory
        ``reference`` (``_advance_reference``) put in; ``at``: the car model at the snapshot's
        speed and grade, when the caller has it."""
        ua = self.params.ua
        v = max(snapshot.pose.speed_mps, 0.0)
        # Upper bound of what the driver's own pedals can give, from its car's model: coasting
        # on the slope it sees plus the pull of the accelerator pressed over the last moments
        # (peak hold). Braking only lowers the acceleration, so an unexplained surplus is never
        # hidden by the brake model.
        at = at or self.car.at(v, snapshot.grade)
        coast = at.coast
        now = at.accel(s.pedals.accel_pedal) - coast
        # Pressing is expected at once; lifting off only after the car's lag (a kick-down or
        # the converter in a low gear keeps pulling for about a second).
        peak = max(now, now + (s.pedal_peak_mps2 - now) * math.exp(-dt / ua.peak_hold_s))
        expected = ua.expected_accel_mps2(coast, peak)
        surplus = plant.long_accel_mps2 - expected
        above = surplus > ua.notice_threshold_mps2
        at_level = s.reaction is _BRAKING and s.pedals.brake_pedal >= 0.9 * s.brake_level
        ref_m, ref_v, acc = reference
        # Positional, in HumanState's field order (see step).
        s = HumanState(
            s.time_s, ref_m, ref_v, acc, s.pedals, s.desired, s.reaction, s.phase_time_s + dt,
            peak,  # pedal_peak_mps2
            expected,  # expected_accel_mps2
            s.surplus_time_s + dt if above else 0.0,  # surplus_time_s
            0.0 if surplus > 0.5 * ua.notice_threshold_mps2 else s.calm_time_s + dt,  # calm
            s.brake_level,
            s.brake_held_s + dt if at_level else 0.0,  # brake_held_s
            surplus,  # surplus_mps2
        )  # fmt: skip
        if s.reaction is _NORMAL:
            if s.surplus_time_s >= ua.notice_persistence_s:
                return s._replace(reaction=_NOTICED, phase_time_s=0.0)
            return s
        if s.reaction is _NOTICED:
            if s.phase_time_s >= ua.reaction_delay_s:
                return s._replace(reaction=_SHOCK, phase_time_s=0.0)
            return s
        if s.reaction is _SHOCK:
            if s.phase_time_s >= ua.shock_s:
                level = ua.hard_brake if ua.brake_hard else ua.soft_brake
                return s._replace(
                    reaction=_BRAKING, phase_time_s=0.0, brake_level=level, calm_time_s=0
                )
            return s
        # Braking: the check runs only once the brake has been held at its level long enough
        # for the car to answer; a working brake then slows it well below ``slowing_mps2``.
        if s.brake_held_s >= ua.ineffective_after_s and plant.long_accel_mps2 > ua.slowing_mps2:
            s = s._replace(brake_level=1.0)
        braked_s = s.phase_time_s - self.params.pedals.pedal_switch_s
        if (s.calm_time_s >= ua.release_after_s and braked_s > ua.release_after_s) or (
            snapshot.pose.speed_mps < 0.5
        ):
            x, v = snapshot.pose.s_m, snapshot.pose.speed_mps
            return s._replace(
                reaction=_NORMAL,
                phase_time_s=0.0,
                reference_m=x,
                reference_speed_mps=v,
                acc=AccState(),
                pedals=s.pedals._replace(throttle_cmd=0.0, throttle_held=0.0),
                surplus_time_s=0.0,
                brake_held_s=0.0,
            )
        return s

    # ------------------------------------------------------------------ lateral fallback

    def _keep_lane(self, snapshot: WorldSnapshot) -> float:
        p = self.params
        centre = (snapshot.lane_index - 0.5) * snapshot.lane_width_m
        error = centre - snapshot.pose.lateral_m
        steer = p.lane_gain_radpm * error - p.heading_gain * snapshot.pose.heading_rad
        return min(max(steer, -1.0), 1.0)


def _leader(
    snapshot: WorldSnapshot, decision: LateralDecisionLike | None, width_m: float = 1.8
) -> Neighbour | None:
    """The car to follow: the own-lane leader, and the other lane's leader while changing or
    while the body is within 0.3 m of the lane line (the boundary is at lateral 0)."""
    own, adjacent = snapshot.leader, snapshot.adjacent_leader
    # A car of the other lane alongside (gap <= 0) is no car to follow.
    if adjacent is None or not adjacent.gap_m > 0.0:
        return own
    changing = (
        decision is not None and decision.changing and decision.target_lane != snapshot.lane_index
    )
    if not (changing or abs(snapshot.pose.lateral_m) < 0.5 * width_m + 0.3):
        return own
    # The nearer of the two; on a tie the own-lane leader (min's first).
    return adjacent if own is None or adjacent.gap_m < own.gap_m else own


def _check_inputs(x: float, v: float, accel: float, grade: float) -> None:
    """Name the first input of ``HumanDriver.step`` that is not finite."""
    if not (math.isfinite(x) and math.isfinite(v) and math.isfinite(accel)):
        raise ValueError(f"snapshot/plant not finite: s={x}, v={v}, a={accel}")
    if not math.isfinite(grade):
        raise ValueError(f"snapshot grade not finite: {grade}")


def following_mode(driver: HumanDriver) -> bool:
    """Whether the driver's ACC-like model is in car-following mode (for the estimator)."""
    return driver.state is not None and driver.state.acc.mode is _FOLLOWING


def pedal_changes_per_minute(
    accel_pedal: np.ndarray, dt_s: float = STEP_S, min_swing: float = 0.02
) -> float:
    """Reversals of the accelerator per minute (Fig. 2.11's "changed throttle positions").

    A reversal is counted when the pedal has moved by at least ``min_swing`` (fraction of
    travel) against its previous direction since the last turning point (hysteresis, so sensor-
    sized wiggles do not count).
    """
    x = np.asarray(accel_pedal, dtype=float)
    if x.ndim != 1 or x.size < 2 or not np.all(np.isfinite(x)):
        raise ValueError("accel_pedal must be a finite 1-D series of at least two samples")
    if not (dt_s > 0 and min_swing > 0):
        raise ValueError(f"dt_s and min_swing must be > 0, got {dt_s}, {min_swing}")
    count, direction, extreme = 0, 0, float(x[0])
    for value in x[1:].tolist():
        if direction == 0:
            if abs(value - extreme) >= min_swing:
                direction, extreme = (1 if value > extreme else -1), value
        elif direction * (value - extreme) > 0:
            extreme = value
        elif direction * (extreme - value) >= min_swing:
            count += 1
            direction, extreme = -direction, value
    return count * 60.0 / ((x.size - 1) * dt_s)


def build_human_driver(
    rng: np.random.Generator, params: HumanParams | None = None, car: CarModel | None = None
) -> HumanDriver:
    """The human of an episode: ``params`` or one drawn from the population with ``rng``, with
    a lateral driver (lane changes, section 3.3.2) of the driver's own aggressiveness q; ``car``
    is what it knows of the plant it drives (``car_model(plant)``; the full vehicle's when
    None)."""
    from ua_sumo.drivers.lane_change import LateralDriver, LateralParams
    from ua_sumo.drivers.population import draw_human

    if params is None:
        params = draw_human(rng)
    lateral = LateralDriver(LateralParams(), params.aggressiveness_q, rng)
    return HumanDriver(params, rng, lateral, car=car)
