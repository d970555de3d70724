"""Lead-car speed traces for car-following runs (section 2.2.4, Fig. 2.5).

The dissertation drove its lead cars with measured freeway speeds from Mobile Century (I-880),
which cannot be shipped here. Two kinds of trace stand in:

* **Real, public domain:** the US EPA drive cycles HWFET (Highway Fuel Economy Test, 765 s,
  16.5 km, mean 48.3 mph, freeway driving without stops) and UDDS (Urban Dynamometer Driving
  Schedule, 1369 s, 12.0 km, stop and go), from the speed-time schedules of 40 CFR Part 600
  Appendix I and 40 CFR Part 86 Appendix I (works of the US government, public domain). They are
  embedded below as 1 Hz speeds in mph at 0.1 mph resolution, as the EPA publishes them.
* **Synthetic freeway traces** (``synthetic_freeway_trace``): seeded, an Ornstein-Uhlenbeck speed
  around a cruise speed with occasional slow-down waves, acceleration bounded; the statistics
  are those of ``SyntheticTraceParams``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from ua_sumo.constants import MPH_TO_MPS


@dataclass(frozen=True, slots=True)
class LeadTrace:
    """A lead-car speed over time, linearly interpolated between samples."""

    name: str
    time_s: np.ndarray
    """Sample times, strictly increasing, starting at 0 [s]."""
    speed_mps: np.ndarray
    """Speed at the sample times, >= 0 [m/s]."""
    source: str
    """Where the numbers come from."""
    _distance_m: np.ndarray = field(init=False, repr=False, compare=False)
    """Distance covered at each sample time (computed once: a replay asks for the position at
    every 50 Hz step) [m]."""

    def __post_init__(self) -> None:
        t, v = np.asarray(self.time_s, float), np.asarray(self.speed_mps, float)
        if t.ndim != 1 or t.shape != v.shape or t.size < 2:
            raise ValueError(f"trace {self.name!r}: time and speed must be 1-D, same length >= 2")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ValueError(f"trace {self.name!r}: time and speed must be finite")
        if np.any(np.diff(t) <= 0) or np.any(v < 0):
            raise ValueError(f"trace {self.name!r}: times must increase and speeds be >= 0")
        # Frozen arrays: a trace is a value, shared between episodes.
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "speed_mps", v)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
        cum.setflags(write=False)
        object.__setattr__(self, "_distance_m", cum)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        """Distance covered over the whole trace (trapezoidal rule) [m]."""
        return float(np.trapezoid(self.speed_mps, self.time_s))

    @property
    def mean_speed_mps(self) -> float:
        """Distance over duration [m/s]."""
        return self.distance_m / self.duration_s

    def speed_at(self, time_s: float | np.ndarray) -> np.ndarray | float:
        """Speed at ``time_s``, held at the end values outside the trace [m/s]."""
        return np.interp(time_s, self.time_s, self.speed_mps)

    def position_at(self, time_s: float | np.ndarray) -> np.ndarray | float:
        """Distance travelled since the start, exact for the piecewise-linear speed [m]."""
        t = np.asarray(time_s, float)
        cum = self._distance_m
        tc = np.clip(t, self.time_s[0], self.time_s[-1])
        i = np.clip(np.searchsorted(self.time_s, tc, side="right") - 1, 0, self.time_s.size - 2)
        h = tc - self.time_s[i]
        v0 = self.speed_mps[i]
        slope = (self.speed_mps[i + 1] - v0) / (self.time_s[i + 1] - self.time_s[i])
        pos = cum[i] + v0 * h + 0.5 * slope * h * h
        # Beyond the ends the car goes on at the end speed.
        pos = pos + np.where(t > self.time_s[-1], (t - self.time_s[-1]) * self.speed_mps[-1], 0.0)
        pos = pos + np.where(t < self.time_s[0], (t - self.time_s[0]) * self.speed_mps[0], 0.0)
        return float(pos) if pos.ndim == 0 else pos


EPA_CYCLES = ("hwfet", "udds")
"""Names accepted by ``epa_cycle``."""


@cache
def epa_cycle(name: str) -> LeadTrace:
    """The EPA drive cycle ``name`` ("hwfet" or "udds") at 1 Hz."""
    key = name.lower()
    if key not in EPA_CYCLES:
        raise ValueError(f"unknown EPA cycle {name!r}; known: {', '.join(EPA_CYCLES)}")
    text, cfr = {
        "hwfet": (_HWFET_MPH, "40 CFR Part 600 Appendix I"),
        "udds": (_UDDS_MPH, "40 CFR Part 86 Appendix I"),
    }[key]
    mph = np.array(text.split(), dtype=float)
    return LeadTrace(
        name=key,
        time_s=np.arange(mph.size, dtype=float),
        speed_mps=mph * MPH_TO_MPS,
        source=f"US EPA {key.upper()} driving schedule ({cfr}), public domain",
    )


@dataclass(frozen=True, slots=True)
class SyntheticTraceParams:
    """Statistics of a synthetic freeway lead-car trace."""

    cruise_speed_mps: float = 27.0
    """Mean speed outside slow-down waves [m/s] (about 60 mph, freeway traffic)."""
    speed_std_mps: float = 1.5
    """Stationary standard deviation of the speed fluctuation [m/s]."""
    correlation_time_s: float = 15.0
    """Correlation time of the fluctuation (Ornstein-Uhlenbeck) [s]."""
    wave_rate_per_s: float = 1.0 / 120.0
    """Rate of slow-down waves (Poisson) [1/s]."""
    wave_min_speed_mps: float = 8.0
    """Lowest speed a wave slows down to [m/s] (drawn uniformly up to ``wave_max_speed_mps``)."""
    wave_max_speed_mps: float = 20.0
    """Highest speed a wave slows down to [m/s]."""
    wave_hold_s: float = 15.0
    """Mean time spent at the wave's low speed (exponential) [s]."""
    max_accel_mps2: float = 1.5
    """Largest acceleration of the lead car [m/s^2]."""
    max_decel_mps2: float = 2.5
    """Largest deceleration of the lead car, a magnitude [m/s^2]."""


def synthetic_freeway_trace(
    rng: np.random.Generator,
    duration_s: float,
    params: SyntheticTraceParams = SyntheticTraceParams(),
    dt_s: float = 0.1,
) -> LeadTrace:
    """A seeded freeway-like speed trace of ``duration_s`` sampled every ``dt_s``."""
    if not (math.isfinite(duration_s) and duration_s > dt_s > 0):
        raise ValueError(f"need duration_s > dt_s > 0, got {duration_s}, {dt_s}")
    p = params
    n = int(round(duration_s / dt_s)) + 1
    decay = math.exp(-dt_s / p.correlation_time_s)
    kick = p.speed_std_mps * math.sqrt(1 - decay**2)
    noise = rng.standard_normal(n)
    fluct = 0.0
    speed = np.empty(n)
    v = p.cruise_speed_mps
    wave_left, wave_speed = 0.0, p.cruise_speed_mps
    for k in range(n):
        fluct = decay * fluct + kick * noise[k]
        if wave_left <= 0.0 and rng.random() < p.wave_rate_per_s * dt_s:
            wave_speed = rng.uniform(p.wave_min_speed_mps, p.wave_max_speed_mps)
            wave_left = rng.exponential(p.wave_hold_s)
        target = wave_speed if wave_left > 0.0 else p.cruise_speed_mps + fluct
        if wave_left > 0.0 and v <= wave_speed + 0.5:
            wave_left -= dt_s  # the hold starts once the low speed is reached
        # Bounded acceleration towards the target keeps the trace drivable.
        step = np.clip(target - v, -p.max_decel_mps2 * dt_s, p.max_accel_mps2 * dt_s)
        v = max(v + step, 0.0)
        speed[k] = v
    return LeadTrace(
        name="synthetic_freeway",
        time_s=np.arange(n) * dt_s,
        speed_mps=speed,
        source="synthetic (ua_sumo.drivers.lead_traces.synthetic_freeway_trace)",
    )


_HWFET_MPH = """
0 0 0 2 4.9 8.1 11.3 14.5 17.3 19.6 21.8 24 25.8 27.1 28 29 30 30.7 31.5 32.2 32.9 33.5 34.1
34.6 34.9 35.1 35.7 35.9 35.8 35.3 34.9 34.5 34.6 34.8 35.1 35.7 36.1 36.2 36.5 36.7 36.9 37
37 37 37 37 37 37.1 37.3 37.8 38.6 39.3 40 40.7 41.4 42.2 42.9 43.5 44 44.3 44.5 44.8 44.9
45 45.1 45.4 45.7 46 46.3 46.5 46.8 46.9 47 47.1 47.2 47.3 47.2 47.1 47 46.9 46.9 46.9 47
47.1 47.1 47.2 47.1 47 46.9 46.5 46.3 46.2 46.3 46.5 46.9 47.1 47.4 47.7 48 48.2 48.5 48.8
49.1 49.2 49.1 49.1 49 49 49.1 49.2 49.3 49.4 49.5 49.5 49.5 49.4 49.1 48.9 48.6 48.4 48.1
47.7 47.4 47.3 47.5 47.8 47.9 48 47.9 47.9 47.9 48 48 48 47.9 47.3 46 43.3 41.2 39.5 39.2 39
39 39.1 39.5 40.1 41 42 43.1 43.7 44.1 44.3 44.4 44.6 44.7 44.9 45.2 45.7 45.9 46.3 46.8
46.9 47 47.1 47.6 47.9 48 48 47.9 47.8 47.3 46.7 46.2 45.9 45.7 45.5 45.4 45.3 45 44 43.1
42.2 41.5 41.5 42.1 42.9 43.5 43.9 43.6 43.3 43 43.1 43.4 43.9 44.3 44.6 44.9 44.8 44.4 43.9
43.4 43.2 43.2 43.1 43 43 43.1 43.4 43.9 44 43.5 42.6 41.5 40.7 40 40 40.3 41 42 42.7 43.1
43.2 43.4 43.9 44.3 44.7 45.1 45.4 45.8 46.5 46.9 47.2 47.4 47.3 47.3 47.2 47.2 47.2 47.1 47
47 46.9 46.8 46.9 47 47.2 47.5 47.9 48 48 48 48 48 48.1 48.2 48.2 48.1 48.6 48.9 49.1 49.1
49.1 49.1 49.1 49 48.9 48.2 47.7 47.5 47.2 46.7 46.2 46 45.8 45.6 45.4 45.2 45 44.7 44.5
44.2 43.5 42.8 42 40.1 38.6 37.5 35.8 34.7 34 33.3 32.5 31.7 30.6 29.6 28.8 28.4 28.6 29.5
31.4 33.4 35.6 37.5 39.1 40.2 41.1 41.8 42.4 42.8 43.3 43.8 44.3 44.7 45 45.2 45.4 45.5 45.8
46 46.1 46.5 46.8 47.1 47.7 48.3 49 49.7 50.3 51 51.7 52.4 53.1 53.8 54.5 55.2 55.8 56.4
56.9 57 57.1 57.3 57.6 57.8 58 58.1 58.4 58.7 58.8 58.9 59 59 58.9 58.8 58.6 58.4 58.2 58.1
58 57.9 57.6 57.4 57.2 57.1 57 57 56.9 56.9 56.9 57 57 57 57 57 57 57 57 57 56.9 56.8 56.5
56.2 56 56 56 56.1 56.4 56.7 56.9 57.1 57.3 57.4 57.4 57.2 57 56.9 56.6 56.3 56.1 56.4 56.7
57.1 57.5 57.8 58 58 58 58 58 58 57.9 57.8 57.7 57.7 57.8 57.9 58 58.1 58.4 58.9 59.1 59.4
59.8 59.9 59.9 59.8 59.6 59.4 59.2 59.1 59 58.9 58.7 58.6 58.5 58.4 58.4 58.3 58.2 58.1 58
57.9 57.9 57.9 57.9 57.9 58 58.1 58.1 58.2 58.2 58.2 58.1 58 58 58 58 58 58 57.9 57.9 58
58.1 58.1 58.2 58.3 58.3 58.3 58.2 58.1 58 57.8 57.5 57.1 57 56.6 56.1 56 55.8 55.5 55.2
55.1 55 54.9 54.9 54.9 54.9 54.9 54.9 55 55 55 55 55 55 55.1 55.1 55 54.9 54.9 54.8 54.7
54.6 54.4 54.3 54.3 54.2 54.1 54.1 54.1 54 54 54 54 54 54 54 54 54.1 54.2 54.5 54.8 54.9 55
55.1 55.2 55.2 55.3 55.4 55.5 55.6 55.7 55.8 55.9 56 56 56 56 56 56 56 56 56 56 56 56 56 56
55.9 55.9 55.9 55.8 55.6 55.4 55.2 55.1 55 54.9 54.6 54.4 54.2 54.1 53.8 53.4 53.3 53.1 52.9
52.6 52.4 52.2 52.1 52 52 52 52 52.1 52 52 51.9 51.6 51.4 51.1 50.7 50.3 49.8 49.3 48.7 48.2
48.1 48 48 48.1 48.4 48.9 49 49.1 49.1 49 49 48.9 48.6 48.3 48 47.9 47.8 47.7 47.9 48.3 49
49.1 49 48.9 48 47.1 46.2 46.1 46.1 46.2 46.9 47.8 49 49.7 50.6 51.5 52.2 52.7 53 53.6 54
54.1 54.4 54.7 55.1 55.4 55.4 55 54.5 53.6 52.5 50.2 48.2 46.5 46.2 46 46 46.3 46.8 47.5
48.2 48.8 49.5 50.2 50.7 51.1 51.7 52.2 52.5 52.1 51.6 51.1 51 51 51.1 51.4 51.7 52 52.2
52.5 52.8 52.7 52.6 52.3 52.3 52.4 52.5 52.7 52.7 52.4 52.1 51.7 51.1 50.5 50.1 49.8 49.7
49.6 49.5 49.5 49.7 50 50.2 50.6 51.1 51.6 51.9 52 52.1 52.4 52.9 53.3 53.7 54.2 54.5 54.8
55 55.5 55.9 56.1 56.3 56.4 56.5 56.7 56.9 57 57.3 57.7 58.2 58.8 59.1 59.2 59.1 58.8 58.5
58.1 57.7 57.3 57.1 56.8 56.5 56.2 55.5 54.6 54.1 53.7 53.2 52.9 52.5 52 51.3 50.5 49.5 48.5
47.6 46.8 45.6 44.2 42.5 39.2 35.9 32.6 29.3 26.8 24.5 21.5 19.5 17.4 15.1 12.4 9.7 7 5 3.3
2 0.7 0 0 0
"""

_UDDS_MPH = """
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 3 5.9 8.6 11.5 14.3 16.9 17.3 18.1 20.7 21.7 22.4
22.5 22.1 21.5 20.9 20.4 19.8 17 14.9 14.9 15.2 15.5 16 17.1 19.1 21.1 22.7 22.9 22.7 22.6
21.3 19 17.1 15.8 15.8 17.7 19.8 21.6 23.2 24.2 24.6 24.9 25 24.6 24.5 24.7 24.8 24.7 24.6
24.6 25.1 25.6 25.7 25.4 24.9 25 25.4 26 26 25.7 26.1 26.7 27.5 28.6 29.3 29.8 30.1 30.4
30.7 30.7 30.5 30.4 30.3 30.4 30.8 30.4 29.9 29.5 29.8 30.3 30.7 30.9 31 30.9 30.4 29.8 29.9
30.2 30.7 31.2 31.8 32.2 32.4 32.2 31.7 28.6 25.3 22 18.7 15.4 12.1 8.8 5.5 2.2 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 3.3 6.6 9.9 13.2 16.5 19.8
22.2 24.3 25.8 26.4 25.7 25.1 24.7 25 25.2 25.4 25.8 27.2 26.5 24 22.7 19.4 17.7 17.2 18.1
18.6 20 22.2 24.5 27.3 30.5 33.5 36.2 37.3 39.3 40.5 42.1 43.5 45.1 46 46.8 47.5 47.5 47.3
47.2 47 47 47 47 47 47.2 47.4 47.9 48.5 49.1 49.5 50 50.6 51 51.5 52.2 53.2 54.1 54.6 54.9
55 54.9 54.6 54.6 54.8 55.1 55.5 55.7 56.1 56.3 56.6 56.7 56.7 56.5 56.5 56.5 56.5 56.5 56.5
56.4 56.1 55.8 55.1 54.6 54.2 54 53.7 53.6 53.9 54 54.1 54.1 53.8 53.4 53 52.6 52.1 52.4 52
51.9 51.7 51.5 51.6 51.8 52.1 52.5 53 53.5 54 54.9 55.4 55.6 56 56 55.8 55.2 54.5 53.6 52.5
51.5 51.5 51.5 51.1 50.1 50 50.1 50 49.6 49.5 49.5 49.5 49.1 48.6 48.1 47.2 46.1 45 43.8
42.6 41.5 40.3 38.5 37 35.2 33.8 32.5 31.5 30.6 30.5 30 29 27.5 24.8 21.5 20.1 19.1 18.5 17
15.5 12.5 10.8 8 4.7 1.4 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1 4.3 7.6 10.9 14.2 17.3 20 22.5 23.7
25.2 26.6 28.1 30 30.8 31.6 32.1 32.8 33.6 34.5 34.6 34.9 34.8 34.5 34.7 35.5 36 36 36 36 36
36 36.1 36.4 36.5 36.4 36 35.1 34.1 33.5 31.4 29 25.7 23 20.3 17.5 14.5 12 8.7 5.4 2.1 0 0 0
0 0 0 2.6 5.9 9.2 12.5 15.8 19.1 22.4 25 25.6 27.5 29 30 30.1 30 29.7 29.3 28.8 28 25 21.7
18.4 15.1 11.8 8.5 5.2 1.9 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 3.3 6.6 9.9 13.2 16.5 19.8
23.1 26.4 27.8 29.1 31.5 33 33.6 34.8 35.1 35.6 36.1 36 36.1 36.2 36 35.7 36 36 35.6 35.5
35.4 35.2 35.2 35.2 35.2 35.2 35.2 35 35.1 35.2 35.5 35.2 35 35 35 34.8 34.6 34.5 33.5 32
30.1 28 25.5 22.5 19.8 16.5 13.2 10.3 7.2 4 1 0 0 0 0 0 0 1.2 3.5 5.5 6.5 8.5 9.6 10.5 11.9
14 16 17.7 19 20.1 21 22 23 23.8 24.5 24.9 25 25 25 25 25 25 25.6 25.8 26 25.6 25.2 25 25 25
24.4 23.1 19.8 16.5 13.2 9.9 6.6 3.3 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 3.3 6.6 9.9 13 14.6
16 17 17 17 17.5 17.7 17.7 17.5 17 16.9 16.6 17 17.1 17 16.6 16.5 16.5 16.6 17 17.6 18.5
19.2 20.2 21 21.1 21.2 21.6 22 22.4 22.5 22.5 22.5 22.7 23.7 25.1 26 26.5 27 26.1 22.8 19.5
16.2 12.9 9.6 6.3 3 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 2 4.5 7.8 10.2 12.5
14 15.3 17.5 19.6 21 22.2 23.3 24.5 25.3 25.6 26 26.1 26.2 26.2 26.4 26.5 26.5 26 25.5 23.6
21.4 18.5 16.4 14.5 11.6 8.7 5.8 3.5 2 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1.4 3.3 4.4 6.5 9.2 11.3
13.5 14.6 16.4 16.7 16.5 16.5 18.2 19.2 20.1 21.5 22.5 22.5 22.1 22.7 23.3 23.5 22.5 21.6
20.5 18 15 12 9 6.2 4.5 3 2.1 0.5 0.5 3.2 6.5 9.6 12.5 14 16 18 19.6 21.5 23.1 24.5 25.5
26.5 27.1 27.6 27.9 28.3 28.6 28.6 28.3 28.2 28 27.5 26.8 25.5 23.5 21.5 19 16.5 14.9 12.5
9.4 6.2 3 1.5 1.5 0.5 0 3 6.3 9.6 12.9 15.8 17.5 18.4 19.5 20.7 22 23.2 25 26.5 27.5 28 28.3
28.9 28.9 28.9 28.8 28.5 28.3 28.3 28.3 28.2 27.6 27.5 27.5 27.5 27.5 27.5 27.5 27.6 28 28.5
30 31 32 33 33 33.6 34 34.3 34.2 34 34 33.9 33.6 33.1 33 32.5 32 31.9 31.6 31.5 30.6 30 29.9
29.9 29.9 29.9 29.6 29.5 29.5 29.3 28.9 28.2 27.7 27 25.5 23.7 22 20.5 19.2 19.2 20.1 20.9
21.4 22 22.6 23.2 24 25 26 26.6 26.6 26.8 27 27.2 27.8 28.1 28.8 28.9 29 29.1 29 28.1 27.5
27 25.8 25 24.5 24.8 25.1 25.5 25.7 26.2 26.9 27.5 27.8 28.4 29 29.2 29.1 29 28.9 28.5 28.1
28 28 27.6 27.2 26.6 27 27.5 27.8 28 27.8 28 28 28 27.7 27.4 26.9 26.6 26.5 26.5 26.5 26.3
26.2 26.2 25.9 25.6 25.6 25.9 25.8 25.5 24.6 23.5 22.2 21.6 21.6 21.7 22.6 23.4 24 24.2 24.4
24.9 25.1 25.2 25.3 25.5 25.2 25 25 25 24.7 24.5 24.3 24.3 24.5 25 25 24.6 24.6 24.1 24.5
25.1 25.6 25.1 24 22 20.1 16.9 13.6 10.3 7 3.7 0.4 0 0 0 2 5.3 8.6 11.9 15.2 17.5 18.6 20
21.1 22 23 24.5 26.3 27.5 28.1 28.4 28.5 28.5 28.5 27.7 27.5 27.2 26.8 26.5 26 25.7 25.2 24
22 21.5 21.5 21.8 22.5 23 22.8 22.8 23 22.7 22.7 22.7 23.5 24 24.6 24.8 25.1 25.5 25.6 25.5
25 24.1 23.7 23.2 22.9 22.5 22 21.6 20.5 17.5 14.2 10.9 7.6 4.3 1 0 0 0 0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1.2 4 7.3 10.6 13.9 17 18.5 20 21.8 23 24 24.8 25.6 26.5
26.8 27.4 27.9 28.3 28 27.5 27 27 26.3 24.5 22.5 21.5 20.6 18 15 12.3 11.1 10.6 10 9.5 9.1
8.7 8.6 8.8 9 8.7 8.6 8 7 5 4.2 2.6 1 0 0.1 0.6 1.6 3.6 6.9 10 12.8 14 14.5 16 18.1 20 21
21.2 21.3 21.4 21.7 22.5 23 23.8 24.5 25 24.9 24.8 25 25.4 25.8 26 26.4 26.6 26.9 27 27 27
26.9 26.8 26.8 26.5 26.4 26 25.5 24.6 23.5 21.5 20 17.5 16 14 10.7 7.4 4.1 0.8 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 2.1 5.4 8.7 12 15.3 18.6 21.1 23 23.5 23 22.5 20 16.7 13.4 10.1 6.8 3.5
0.2 0 0 0 0 0 0 0 0 0 0 0.2 1.5 3.5 6.5 9.8 12 12.9 13 12.6 12.8 13.1 13.1 14 15.5 17 18.6
19.7 21 21.5 21.8 21.8 21.5 21.2 21.5 21.8 22 21.9 21.7 21.5 21.5 21.4 20.1 19.5 19.2 19.6
19.8 20 19.5 17.5 15.5 13 10 8 6 4 2.5 0.7 0 0 0 0 0 0 0 0 1 1 1 1 1 1.6 3 4 5 6.3 8 10 10.5
9.5 8.5 7.6 8.8 11 14 17 19.5 21 21.8 22.2 23 23.6 24.1 24.5 24.5 24 23.5 23.5 23.5 23.5
23.5 23.5 24 24.1 24.5 24.7 25 25.4 25.6 25.7 26 26.2 27 27.8 28.3 29 29.1 29 28 24.7 21.4
18.1 14.8 11.5 8.2 4.9 1.6 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1.5 4.8 8.1
11.4 13.2 15.1 16.8 18.3 19.5 20.3 21.3 21.9 22.1 22.4 22 21.6 21.1 20.5 20 19.6 18.5 17.5
16.5 15.5 14 11 8 5.2 2.5 0 0 0
"""
