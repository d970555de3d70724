"""The sensor component: the 11 channels of section 2.3.4 at 50 Hz, with noise and flags.

Per step (after the plant) ``SensorSuite.step`` samples the plant's true values:

* white Gaussian noise of a configured standard deviation on the noisy channels (section
  2.3.3: "white noise is added to noisy sensors like accelerometers"); the dissertation gives no
  levels, the defaults below are typical of ESC sensors and documented per field;
* the noisy channels also oversampled (section 2.4.1: "The sampling rate of noisy signals is set
  to be much higher than that of other signals"): ``oversample_factor`` samples per 50 Hz step,
  at the times t - dt + (k + 1) dt / N, k = 0..N-1, of the truth interpolated linearly from the
  previous step, each with independent noise of the same standard deviation; the last one is
  the 50 Hz value;
* longitudinal, lateral and vertical velocity from the GPS receiver and the grade estimate of
  eq. 2.21 (``gps.py``);
* a true value that is NaN or outside the channel's range is flagged invalid and reported as
  NaN, never passed on as a number.

The pedal sensors measure the pedals the driver moves (GP_d, BP_d): pass the ``DriverCommand``
so that a UA error on the ECU's pedal signal (eq. 2.16) does not show in the pedal channel.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field

import numpy as np

from ua_sumo.sensors import _kernel as _k
from ua_sumo.sensors.channels import CHANNEL_INDEX, CHANNEL_NAMES, CHANNELS
from ua_sumo.sensors.gps import (
    GpsParams,
    GpsReceiver,
    GradeEstimator,
    GradeEstimatorParams,
)
from ua_sumo.signals import DriverCommand, PlantOutput
from ua_sumo.slots import quick_init
from ua_sumo.vehicle._jit import compiled_entry


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Noise levels and sampling of the sensors (levels not in the dissertation)."""

    accel_pedal_noise_std: float = 0.0
    """Accelerator pedal position sensor (digital, noise-free) [fraction of travel]."""
    throttle_noise_std: float = 0.0
    """Throttle position sensor [fraction]."""
    brake_pedal_noise_std: float = 0.0
    """Brake pedal position sensor [fraction of travel]."""
    steering_wheel_noise_std_rad: float = 0.0
    """Steering-angle sensor [rad]."""
    engine_rpm_noise_std: float = 0.0
    """Crankshaft speed sensor [rpm]."""
    speed_noise_std_mps: float = 0.05
    """Overall velocity from the wheel-speed sensors [m/s]."""
    yaw_rate_noise_std_radps: float = 0.005
    """ESC yaw-rate gyro, about 0.3 deg/s [rad/s]."""
    long_accel_noise_std_mps2: float = 0.2
    """ESC longitudinal accelerometer, dominated by body vibration [m/s^2]."""
    oversample_factor: int = 10
    """Samples of each oversampled channel per 50 Hz step (500 Hz) [-]."""
    oversampled_channels: tuple[str, ...] = ("speed_mps", "yaw_rate_radps", "long_accel_mps2")
    """Channels also given oversampled: the noisy non-GPS ones by default."""
    gps: GpsParams = field(default_factory=GpsParams)
    """GPS receiver: rate and noise of vx, vy, vz."""
    grade: GradeEstimatorParams = field(default_factory=GradeEstimatorParams)
    """Grade estimate from the GPS velocities (eq. 2.21)."""

    def __post_init__(self) -> None:
        for name in _NOISE_FIELDS.values():
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SensorParams.{name} must be finite and >= 0, got {value}")
        if not (isinstance(self.oversample_factor, int) and self.oversample_factor >= 1):
            raise ValueError(
                f"SensorParams.oversample_factor must be an integer >= 1, got "
                f"{self.oversample_factor!r}"
            )
        # Accept a list from a TOML config; keep the stored value hashable.
        object.__setattr__(self, "oversampled_channels", tuple(self.oversampled_channels))
        for name in self.oversampled_channels:
            if name not in CHANNEL_INDEX:
                raise ValueError(f"unknown channel {name!r} in oversampled_channels")
            if CHANNELS[CHANNEL_INDEX[name]].gps:
                raise ValueError(f"{name} comes from the GPS receiver and cannot be oversampled")

    def noise_std(self, channel: str) -> float:
        """Noise standard deviation of a non-GPS channel [its unit]."""
        if channel not in _NOISE_FIELDS:
            raise ValueError(f"no noise level for channel {channel!r}")
        return getattr(self, _NOISE_FIELDS[channel])


_NOISE_FIELDS: dict[str, str] = {
    "accel_pedal": "accel_pedal_noise_std",
    "throttle": "throttle_noise_std",
    "brake_pedal": "brake_pedal_noise_std",
    "steering_wheel_rad": "steering_wheel_noise_std_rad",
    "engine_rpm": "engine_rpm_noise_std",
    "speed_mps": "speed_noise_std_mps",
    "yaw_rate_radps": "yaw_rate_noise_std_radps",
    "long_accel_mps2": "long_accel_noise_std_mps2",
}
"""Noise field of each non-GPS channel."""

_BUS_NAMES = tuple(name for name in CHANNEL_NAMES if name in _NOISE_FIELDS)
_N_BUS = len(_BUS_NAMES)
if CHANNEL_NAMES[:_N_BUS] != _BUS_NAMES:  # step() takes the bus channels as the leading ones
    raise AssertionError("the bus channels must lead CHANNEL_NAMES")
_TRUTH = operator.attrgetter(*CHANNEL_NAMES)
_RANGES = tuple((c.min_value, c.max_value) for c in CHANNELS)
_LO = tuple(lo for lo, _ in _RANGES)
_HI = tuple(hi for _, hi in _RANGES)
_ALL_VALID = np.ones(len(CHANNEL_NAMES), dtype=bool)
_ALL_VALID.flags.writeable = False  # shared by every reading whose channels are all valid
NOISE_BATCH = 250
"""Ticks of bus noise drawn from the generator at once. A generator's normals are one
sequence however they are requested, so the readings are those of one draw per tick; one
numpy call per 250 ticks instead of one per tick (tests/sensors: identical readings). The bus
channel's stream is its own, so what a batch draws past the episode's end is used by nothing."""
_N_CHANNELS = len(CHANNEL_NAMES)
_LAYOUT = (CHANNEL_INDEX["accel_pedal"], CHANNEL_INDEX["brake_pedal"], _N_BUS, _N_CHANNELS)
if _LAYOUT != (0, 2, _k.N_BUS, _k.N_CHANNELS):  # the layout the bus kernel is compiled for
    raise AssertionError("the channels differ from the layout of sensors._kernel")
TRACE_KEYS: tuple[str, ...] = (
    *(key for name in CHANNEL_NAMES for key in (f"meas_{name}", f"meas_{name}_valid")),
    "meas_grade_est_rad",
    "meas_grade_valid",
    "meas_gps_fresh",
)
"""The trace columns of a reading (``SensorReading.as_row``, ``trace_values``)."""
_TRACE_ALL_VALID: list[float | bool] = [False] * len(TRACE_KEYS)
_TRACE_ALL_VALID[1 : 2 * _N_CHANNELS : 2] = [True] * _N_CHANNELS
"""``trace_values``' template: every channel's flag valid (the values are filled in)."""


_bus_entry = None
"""The bus kernel's machine-code entry for ``SensorSuite.step``'s argument types, once asked."""


def _bus_kernel(z: np.ndarray, work: np.ndarray, out: np.ndarray):
    """``_kernel.bus_step``'s entry (``compiled_entry``) for the one signature
    ``SensorSuite.step`` calls it with (11 floats, two floats, two bools, an int, float64 arrays
    of 3, 1 and 3 dimensions), at the first call; the step passes its own arrays, and values
    that the entry unboxes with float() (numbers). Kept in the module, not the suite, so that a
    suite pickles and copies as before."""
    global _bus_entry
    if _bus_entry is None:
        example = ((0.0,) * _N_CHANNELS, 0.0, 0.0, True, True, 0, z, work, out)
        _bus_entry = compiled_entry(_k.bus_step, example)
    return _bus_entry


@quick_init  # built once per ego and tick
@dataclass(frozen=True, slots=True)
class SensorReading:
    """What the sensors report at one 50 Hz step. NaN marks an invalid value."""

    time_s: float
    accel_pedal: float
    """Accelerator pedal position GP_d [0, 1]."""
    throttle: float
    """Throttle opening [0, 1]."""
    brake_pedal: float
    """Brake pedal position BP_d [0, 1]."""
    steering_wheel_rad: float
    engine_rpm: float
    speed_mps: float
    """Overall velocity [m/s]."""
    yaw_rate_radps: float
    long_accel_mps2: float
    vx_mps: float
    """GPS horizontal velocity along the heading [m/s]."""
    vy_mps: float
    """GPS horizontal velocity across the heading, left positive [m/s]."""
    vz_mps: float
    """GPS vertical velocity, up positive [m/s]."""
    valid: np.ndarray
    """Validity of the 11 channels in ``CHANNEL_NAMES`` order (bool)."""
    grade_est_rad: float
    """Road slope angle from eq. 2.21, uphill positive [rad] (held when not fresh)."""
    grade_valid: bool
    """The grade estimate was computed in this step from a valid GPS fix."""
    gps_fresh: bool
    """The GPS receiver produced a new fix in this step."""
    oversampled: np.ndarray
    """Shape (len(oversampled_channels), oversample_factor): the oversampled noisy channels,
    oldest sample first, the last one equal to the 50 Hz value."""

    @property
    def grade_est(self) -> float:
        """Grade estimate as rise over run [-]."""
        return math.tan(self.grade_est_rad)

    @property
    def values(self) -> np.ndarray:
        """The 11 channels in ``CHANNEL_NAMES`` order."""
        return np.array([getattr(self, name) for name in CHANNEL_NAMES])

    def is_valid(self, channel: str) -> bool:
        return bool(self.valid[CHANNEL_INDEX[channel]])

    @property
    def invalid_channels(self) -> tuple[str, ...]:
        return tuple(n for n, ok in zip(CHANNEL_NAMES, self.valid, strict=True) if not ok)

    def as_row(self) -> dict[str, float | bool]:
        """Flat trace columns: ``meas_<channel>``, ``meas_<channel>_valid`` and the grade."""
        return dict(zip(TRACE_KEYS, self.trace_values(), strict=True))

    def trace_values(self) -> list[float | bool]:
        """The values of the trace columns ``TRACE_KEYS``, in that order."""
        out: list[float | bool] = _TRACE_ALL_VALID.copy()
        out[0 : 2 * _N_CHANNELS : 2] = _TRUTH(self)
        if self.valid is not _ALL_VALID:  # the shared all-valid flags are in the template
            out[1 : 2 * _N_CHANNELS : 2] = self.valid.tolist()
        out[-3] = self.grade_est_rad
        out[-2] = self.grade_valid
        out[-1] = self.gps_fresh
        return out


class SensorSuite:
    """The sensor component of the episode loop."""

    def __init__(self, params: SensorParams | None = None) -> None:
        self.params = params or SensorParams()
        self.gps = GpsReceiver(self.params.gps)
        self.grade = GradeEstimator(self.params.grade)
        self._std = np.array([self.params.noise_std(n) for n in _BUS_NAMES])
        self._os_index = np.array(
            [_BUS_NAMES.index(n) for n in self.params.oversampled_channels], dtype=int
        )
        self._os_std = self._std[self._os_index]
        n_os = self.params.oversample_factor
        self._n_os_ch = len(self._os_index)
        self._os_shape = (self._n_os_ch, n_os)
        # The bus kernel's constants, state and outputs (``_kernel``), and a view of its
        # outputs: the clean truth of the 11 channels, then the 8 bus measurements.
        self._work = np.zeros(_k.work_size(self._n_os_ch, n_os))
        self._work[_k.W_LO : _k.W_LO + _N_CHANNELS] = _LO
        self._work[_k.W_HI : _k.W_HI + _N_CHANNELS] = _HI
        self._work[_k.W_STD : _k.W_STD + _N_BUS] = self._std
        self._work[_k.W_FRAC : _k.W_FRAC + n_os] = (np.arange(n_os) + 1.0) / n_os
        self._work[_k.W_FRAC + n_os :] = self._os_index
        self._outputs = self._work[_k.W_CLEAN : _k.W_MEAS + _N_BUS]
        self._rng: np.random.Generator | None = None
        self._prev_time_s = math.nan
        self._z = np.empty((0, n_os, _N_BUS))
        self._os = np.empty((0, *self._os_shape))
        self._batch_len = 0
        self._batch_at = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode. The GPS noise draws from its own child stream."""
        bus_rng, gps_rng = rng.spawn(2)
        self._rng = bus_rng
        self.gps.reset(gps_rng)
        self.grade.reset()
        self._prev_time_s = math.nan
        self._z = self._z[:0]
        self._os = self._os[:0]
        self._batch_len = 0
        self._batch_at = 0

    def step(
        self, time_s: float, plant: PlantOutput, command: DriverCommand | None = None
    ) -> SensorReading:
        """Measure ``plant`` at ``time_s``; pedal channels from ``command`` when given.

        Out of range or NaN (which fails both comparisons) is invalid and reported as NaN. The
        bus channels' arithmetic runs in one compiled call (``_kernel.bus_step``, through its
        entry for the one signature: ``_bus_kernel``); floats only."""
        if self._rng is None:
            raise RuntimeError("SensorSuite needs reset(rng) before step")
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite, got {time_s}")
        # The entry unboxes each value with float() (numba's unboxing of a float is
        # PyNumber_Float), so the plant's and the command's values go in as they are.
        truth = _TRUTH(plant)
        # This tick's block of standard normals: the fixed shape (oversample_factor, bus
        # channels) per tick, so the stream does not depend on validity; the kernel multiplies
        # each by its channel's standard deviation, as numpy's products of Python floats.
        j = self._batch_at
        if j >= self._batch_len:
            n_os = self.params.oversample_factor
            self._z = self._rng.standard_normal((NOISE_BATCH, n_os, _N_BUS))
            # The batch's oversampled samples: each tick's block is its reading's array (a
            # C-ordered view, cheaper than a new array per tick; nothing writes it later).
            self._os = np.empty((NOISE_BATCH, *self._os_shape))
            self._batch_len = NOISE_BATCH
            j = 0
        self._batch_at = j + 1
        os_batch = self._os
        bus = _bus_entry or _bus_kernel(self._z, self._work, os_batch)
        if command is None:
            r = bus(truth, 0.0, 0.0, False, time_s > self._prev_time_s, j, self._z, self._work,
                    os_batch)  # fmt: skip
        else:
            r = bus(truth, command.accel_pedal, command.brake_pedal, True,
                    time_s > self._prev_time_s, j, self._z, self._work, os_batch)  # fmt: skip
        self._prev_time_s = time_s
        oversampled = os_batch[j]
        # r: the 8 bus measurements, then the clean GPS truth (vx, vy, vz).
        gx, gy, gz, fresh = self.gps.sample(time_s, r[8], r[9], r[10])
        grade_rad, grade_ok = self.grade.update(time_s, gx, gy, gz, fresh)
        values = (*r[:8], gx, gy, gz)
        # A finite sum has no NaN or infinity in it (these values are far from overflow).
        if math.isfinite(sum(values)):
            valid = _ALL_VALID
        else:
            valid = np.array([math.isfinite(v) for v in values])
        return SensorReading(time_s, *values, valid, grade_rad, grade_ok, fresh, oversampled)
