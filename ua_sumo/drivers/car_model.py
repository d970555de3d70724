"""What a driver knows of its own car, measured once from the plant it drives.

A driver notices UA as the car accelerating by itself (section 2.2.6, Fig. 2.7): the felt
acceleration is more than the driver's own pedals can give. That needs a model of what the pedals
give, and it must be the driver's *own* car: a model 2-3 times too weak in first gear made the
human notice "UA" at every launch of the full vehicle. So the model is measured from the plant
model itself:

- ``accel_mps2(pedal, speed, grade)``: the steady acceleration of the car with the accelerator
  held at ``pedal`` (brake off), over speed and grade. Measured by holding each pedal from
  standstill (launch, creep of the automatic gearbox, every gear the schedule picks on the way)
  up to the top speed or the speed the pedal holds, and by coasting down from the top speed with
  the same pedal to the speed it holds. Each table value is the upper envelope of the samples
  around that speed (the gear shifts, converter and lock-up transients of a constant pedal are
  inside it).
- ``brake_pedal_for(decel, speed)``: the brake pedal that adds ``decel`` to coasting, from brake
  applications at a few speeds.

``car_model(plant)`` builds the model once per plant parameter set (about 1300 simulated
seconds; a few seconds of CPU) and caches it in the process.
"""

from __future__ import annotations

import bisect
import inspect
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ua_sumo.components import Plant
from ua_sumo.signals import PlantInput


@dataclass(frozen=True, slots=True)
class CarModelPlan:
    """Where and how the car model is measured."""

    pedals: tuple[float, ...] = (0.0, 0.04, 0.08, 0.13, 0.2, 0.3, 0.5, 1.0)
    """Accelerator positions of the table [0, 1] (dense at small pedals, where a light foot on
    an automatic already gives most of first gear's pull)."""
    speeds_mps: tuple[float, ...] = (
        0.0, 0.5, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 10.0, 12.5, 15.0, 18.0, 21.0, 24.0, 27.0,
        30.0, 33.0, 36.0,
    )  # fmt: skip
    """Speeds of the table [m/s]."""
    grades: tuple[float, ...] = (-0.08, 0.0, 0.08)
    """Grades of the table, rise over run [-] (the steepest designed roads are 8 %); the grade
    acts on the car mostly as a force, so the table interpolates linearly between them and
    extrapolates beyond."""
    top_speed_mps: float = 36.0
    """A launch ends here; a coast-down starts above it [m/s]."""
    coast_start_margin_mps: float = 3.0
    """A coast-down starts this much above the top speed, so that its start transient (the
    plant starts unsettled) is over before the table's range [m/s]."""
    sample_s: float = 0.1
    """Plant step of the measuring runs [s]."""
    max_run_s: float = 150.0
    """Longest measuring run [s]."""
    steady_accel_mps2: float = 0.1
    """A run ends once the car's acceleration has stayed below this for ``steady_s`` (it
    nears the speed the pedal holds; the table interpolates the rest) [m/s^2]."""
    steady_s: float = 1.0
    """See ``steady_accel_mps2`` [s]."""
    start_transient_s: float = 1.0
    """Samples of a run that starts moving are kept only after this (the plant starts with
    its engine and converter unsettled) [s]."""
    max_starts: int = 4
    """Runs per pedal and grade: a launch, a coast-down from the top, and starts at the lowest
    speed still missing (a pedal may hold the car at two speeds, e.g. engine braking in first
    gear downhill) [-]."""
    brake_pedals: tuple[float, ...] = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.45, 0.7, 1.0)
    """Brake positions of the brake table [0, 1]."""
    brake_speeds_mps: tuple[float, ...] = (10.0, 20.0, 30.0)
    """Speeds of the brake applications [m/s]."""
    brake_hold_s: float = 0.6
    """How long each brake application lasts before it is read (brake lag and booster) [s]."""

    def __post_init__(self) -> None:
        for name in ("pedals", "speeds_mps", "grades", "brake_pedals", "brake_speeds_mps"):
            values = np.asarray(getattr(self, name), float)
            if values.size < 2 or np.any(np.diff(values) <= 0) or not np.all(np.isfinite(values)):
                raise ValueError(f"CarModelPlan.{name} must be increasing, 2 or more values")
        if self.pedals[0] != 0.0 or self.pedals[-1] != 1.0:
            raise ValueError("CarModelPlan.pedals must run from 0 to 1")
        if self.speeds_mps[0] != 0.0:
            raise ValueError("CarModelPlan.speeds_mps must start at 0")


@dataclass(frozen=True, slots=True)
class CarModel:
    """A driver's knowledge of its car: steady acceleration over (pedal, speed, grade) and the
    brake pedal for a deceleration. Values, measured by ``measure_car_model``."""

    pedals: tuple[float, ...]
    speeds_mps: tuple[float, ...]
    grades: tuple[float, ...]
    accel_table_mps2: np.ndarray
    """Steady acceleration with the accelerator held, shape (pedals, speeds, grades) [m/s^2]."""
    brake_pedals: tuple[float, ...]
    brake_speeds_mps: tuple[float, ...]
    brake_decel_table_mps2: np.ndarray
    """Deceleration beyond coasting of each brake position, shape (brake_pedals,
    brake_speeds), non-decreasing along the pedal [m/s^2]."""
    max_brake_decel_mps2: float
    """Largest deceleration beyond coasting the brakes gave (the tyres' limit) [m/s^2]."""
    source: str = ""
    """What it was measured on."""
    _cells: list = field(default_factory=list, repr=False, compare=False)
    _memo: dict = field(default_factory=dict, repr=False, compare=False)
    """The ``CarAt`` of the last few speeds and grades asked."""

    def __post_init__(self) -> None:
        shape = (len(self.pedals), len(self.speeds_mps), len(self.grades))
        if self.accel_table_mps2.shape != shape:
            raise ValueError(f"accel table has shape {self.accel_table_mps2.shape}, not {shape}")
        self.accel_table_mps2.setflags(write=False)
        self.brake_decel_table_mps2.setflags(write=False)
        # Plain nested lists: scalar lookups at 50 Hz are several times faster than numpy's.
        self._cells.append(self.accel_table_mps2.tolist())
        self._cells.append(self.brake_decel_table_mps2.T.tolist())
        self._cells.append(
            self.brake_pedal_for(0.97 * self.max_brake_decel_mps2, self.brake_speeds_mps[-1])
        )

    def at(self, speed_mps: float, grade: float) -> CarAt:
        """The model at one speed and grade: what a driver asks of it several times per step
        (coasting, its pedal, full pedal, the pedal map's search) for the same car state. The
        last few are kept (up to 64; the loop asks at one or two per step)."""
        speed_mps = max(speed_mps, 0.0)
        memo = self._memo
        key = (speed_mps, grade)
        found = memo.get(key)
        if found is None:
            if len(memo) >= 64:
                memo.clear()
            found = memo[key] = CarAt(self, speed_mps, grade)
        return found

    def accel_mps2(self, pedal: float, speed_mps: float, grade: float) -> float:
        """Steady acceleration with the accelerator at ``pedal`` at ``speed_mps`` on ``grade``
        (trilinear; speeds clamp to the table, grades extrapolate linearly) [m/s^2]."""
        return self.at(speed_mps, grade).accel(pedal)

    def coast_accel_mps2(self, speed_mps: float, grade: float) -> float:
        """Acceleration with both pedals released (creep and engine braking included)."""
        return self.at(speed_mps, grade).coast

    def brake_pedal_for(self, decel_mps2: float, speed_mps: float) -> float:
        """Brake pedal that adds ``decel_mps2`` (a magnitude) to coasting at ``speed_mps``
        [0, 1]; linear from zero below the smallest measured position."""
        if not decel_mps2 > 0.0:
            return 0.0
        iv, fv = _locate(self.brake_speeds_mps, speed_mps, clamp=True)
        rows = self._cells[1]
        lo, hi = rows[iv], rows[min(iv + 1, len(rows) - 1)]
        decels = [a + fv * (b - a) for a, b in zip(lo, hi, strict=True)]
        pedals = self.brake_pedals
        if decel_mps2 <= decels[0]:
            return pedals[0] * decel_mps2 / decels[0]
        for i in range(1, len(pedals)):
            if decel_mps2 <= decels[i]:
                span = decels[i] - decels[i - 1]
                f = 1.0 if span <= 0.0 else (decel_mps2 - decels[i - 1]) / span
                return pedals[i - 1] + f * (pedals[i] - pedals[i - 1])
        return 1.0

    def pedal_for_share(self, share: float, speed_mps: float, grade: float) -> float:
        """The accelerator that gives ``share`` of what full pedal adds to coasting at
        ``speed_mps`` on ``grade`` [0, 1]: how a driver who knows its car's pedal map presses
        for a wanted share of its pull (the full vehicle gives half its first-gear pull at a
        tenth of the travel)."""
        return self.at(speed_mps, grade).pedal_for_share(share)

    def pedal_for_accel(self, accel_mps2: float, speed_mps: float, grade: float) -> float:
        """The smallest accelerator whose steady acceleration reaches ``accel_mps2`` (0 when
        coasting does, 1 when no pedal does) [0, 1]."""
        return self.at(speed_mps, grade).pedal_for_accel(accel_mps2)

    @property
    def full_brake_pedal(self) -> float:
        """Smallest brake position that reaches 97 % of the largest deceleration (ABS) [0, 1]."""
        return self._cells[2]


class CarAt:
    """``CarModel`` at one speed and grade (``CarModel.at``): the table's speed and grade
    cells are located once, and coasting, full pedal and the table pedals' values are kept.
    Every value is ``CarModel.accel_mps2``'s trilinear sum term by term, in the same order,
    so it is the same float."""

    __slots__ = ("_pedals", "_table", "_speeds", "_ig", "_fg", "coast", "full", "_grid")

    coast: float
    """Acceleration with both pedals released [m/s^2]."""
    full: float
    """Acceleration with the accelerator on the floor [m/s^2]."""

    def __init__(self, model: CarModel, speed_mps: float, grade: float) -> None:
        iv, fv = _locate(model.speeds_mps, speed_mps, clamp=True)
        # The speed cells with a weight (a zero weight adds no term).
        if fv == 0.0:
            self._speeds: tuple[tuple[int, float], ...] = ((iv, 1.0),)
        elif fv == 1.0:
            self._speeds = ((iv + 1, 1.0),)
        else:
            self._speeds = ((iv, 1.0 - fv), (iv + 1, fv))
        self._ig, self._fg = _locate(model.grades, grade, clamp=False)
        self._pedals = model.pedals
        self._table = model._cells[0]
        self._grid: list[float] | None = None
        # Pedal 0 and pedal 1 are the first and last rows at pedal weight 1.0.
        self.coast = self._row_sum(0, 1.0, 0.0)
        self.full = self._row_sum(len(self._table) - 1, 1.0, 0.0)

    def _row_sum(self, k: int, wp: float, total: float) -> float:
        """``total`` plus pedal row ``k``'s terms at pedal weight ``wp``."""
        row, ig, fg = self._table[k], self._ig, self._fg
        for i, wv in self._speeds:
            cell = row[i]
            total += wp * wv * (cell[ig] + fg * (cell[ig + 1] - cell[ig]))
        return total

    def accel(self, pedal: float) -> float:
        """Steady acceleration with the accelerator at ``pedal`` [m/s^2]."""
        ip, fp = _locate(self._pedals, min(max(pedal, 0.0), 1.0), clamp=True)
        total = 0.0
        if fp != 1.0:
            total = self._row_sum(ip, 1.0 - fp, total)
        if fp != 0.0:
            total = self._row_sum(ip + 1, fp, total)
        return total

    def pedal_for_share(self, share: float) -> float:
        """``CarModel.pedal_for_share`` here [0, 1]."""
        share = min(max(share, 0.0), 1.0)
        if share <= 0.0:
            return 0.0
        return self.pedal_for_accel(self.coast + share * (self.full - self.coast))

    def pedal_for_accel(self, accel_mps2: float) -> float:
        """``CarModel.pedal_for_accel`` here [0, 1]."""
        grid = self._grid
        if grid is None:
            grid = self._grid = [self.accel(p) for p in self._pedals]
        prev_p, prev_a = 0.0, grid[0]
        if accel_mps2 <= prev_a:
            return 0.0
        for pedal, a in zip(self._pedals[1:], grid[1:], strict=True):
            if a >= accel_mps2:
                span = a - prev_a
                f = 1.0 if span <= 0.0 else (accel_mps2 - prev_a) / span
                return prev_p + f * (pedal - prev_p)
            prev_p, prev_a = pedal, a
        return 1.0


def _locate(grid: tuple[float, ...], x: float, clamp: bool) -> tuple[int, float]:
    """Cell index ``i`` and fraction ``f`` of ``x`` between ``grid[i]`` and ``grid[i+1]``."""
    n = len(grid)
    if clamp:
        if x <= grid[0]:
            return 0, 0.0
        if x >= grid[-1]:
            return n - 2, 1.0
    i = min(max(bisect.bisect_right(grid, x) - 1, 0), n - 2)
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


def _run(
    plant: Plant, start_speed_mps: float, pedal: float, grade: float, plan: CarModelPlan
) -> tuple[np.ndarray, np.ndarray]:
    """Hold ``pedal`` from ``start_speed_mps`` until the table's speed range is left or the
    speed is nearly steady; the speeds and accelerations of the samples kept."""
    _reset(plant, start_speed_mps, grade)
    inp = PlantInput(pedal, 0.0, 0.0, grade)
    skip = 0 if start_speed_mps == 0.0 else round(plan.start_transient_s / plan.sample_s)
    top = plan.top_speed_mps + plan.coast_start_margin_mps + 0.5
    speeds, accels = [], []
    steady_s = 0.0
    for k in range(round(plan.max_run_s / plan.sample_s)):
        out = plant.step(inp, plan.sample_s)
        v, a = out.vx_mps, out.long_accel_mps2
        if k >= skip:
            speeds.append(v)
            accels.append(a)
        steady_s = steady_s + plan.sample_s if abs(a) < plan.steady_accel_mps2 else 0.0
        if k >= skip and steady_s >= plan.steady_s:
            break
        if v < -0.5 or v > top or (start_speed_mps > 0.0 and v <= 0.2):
            break
    return np.array(speeds), np.array(accels)


def _envelope(grid: np.ndarray, speeds: np.ndarray, accels: np.ndarray) -> np.ndarray:
    """Upper envelope of the samples around each grid speed (NaN where no sample lies).

    Grid speed ``i`` takes the samples between its two neighbours, so that linear
    interpolation between two grid speeds is never below a sample between them."""
    lower = np.concatenate([[-np.inf], grid[:-1]])
    upper = np.concatenate([grid[1:], [np.inf]])
    out = np.full(grid.size, np.nan)
    for i in range(grid.size):
        inside = (speeds >= lower[i]) & (speeds <= upper[i])
        if inside.any():
            out[i] = accels[inside].max()
    return out


def _reset(plant: Plant, speed_mps: float, grade: float) -> None:
    """Reset without settling where the plant offers it (a settled start costs some 30 s of
    simulated bisection; the measuring runs let their start transient pass instead)."""
    if "steady" in inspect.signature(plant.reset).parameters:
        plant.reset(speed_mps, grade, steady=False)  # type: ignore[call-arg]
    else:
        plant.reset(speed_mps, grade)


def measure_car_model(
    make: Callable[[], Plant], plan: CarModelPlan = CarModelPlan(), source: str = ""
) -> CarModel:
    """Measure a car model on fresh plants from ``make`` (see the module docstring)."""
    plant = make()
    grid = np.asarray(plan.speeds_mps, float)
    table = np.empty((len(plan.pedals), grid.size, len(plan.grades)))
    for ig, grade in enumerate(plan.grades):
        for ip, pedal in enumerate(plan.pedals):
            env = np.full(grid.size, np.nan)
            starts = [0.0, plan.top_speed_mps + plan.coast_start_margin_mps]
            for _ in range(plan.max_starts):
                speeds, accels = _run(plant, starts.pop(0), pedal, grade, plan)
                # A coast-down's start transient lies above the table's top speed.
                keep = speeds <= plan.top_speed_mps + 0.5 * plan.coast_start_margin_mps
                env = np.fmax(env, _envelope(grid, speeds[keep], accels[keep]))
                if not starts:
                    missing = np.flatnonzero(np.isnan(env))
                    if missing.size == 0:
                        break
                    starts.append(float(grid[missing[0]]))
            if np.isnan(env).all():
                raise RuntimeError(f"car model: no samples at pedal {pedal}, grade {grade}")
            known = ~np.isnan(env)
            table[ip, :, ig] = np.interp(grid, grid[known], env[known])
    # More pedal never gives less (the envelope of a constant pedal is a steady value).
    table = np.maximum.accumulate(table, axis=0)
    brake = np.empty((len(plan.brake_pedals), len(plan.brake_speeds_mps)))
    flat = plan.grades.index(0.0) if 0.0 in plan.grades else None
    for iv, v in enumerate(plan.brake_speeds_mps):
        for ib, b in enumerate(plan.brake_pedals):
            _reset(plant, v, 0.0)
            out = None
            for _ in range(round(plan.brake_hold_s / plan.sample_s)):
                out = plant.step(PlantInput(0.0, b, 0.0, 0.0), plan.sample_s)
            assert out is not None
            iv_c, fv_c = _locate(plan.speeds_mps, max(out.vx_mps, 0.0), clamp=True)
            col = table[0, :, flat] if flat is not None else table[0, :, 0]
            coast = col[iv_c] + fv_c * (col[iv_c + 1] - col[iv_c])
            brake[ib, iv] = max(coast - out.long_accel_mps2, 0.0)
    brake = np.maximum.accumulate(brake, axis=0)
    return CarModel(
        pedals=tuple(plan.pedals),
        speeds_mps=tuple(plan.speeds_mps),
        grades=tuple(plan.grades),
        accel_table_mps2=table,
        brake_pedals=tuple(plan.brake_pedals),
        brake_speeds_mps=tuple(plan.brake_speeds_mps),
        brake_decel_table_mps2=brake,
        max_brake_decel_mps2=float(brake.max()),
        source=source,
    )


_CACHE: dict[tuple, CarModel] = {}
_BY_NAME: dict[str, CarModel] = {}


def car_model(plant: Plant | str = "vehicle") -> CarModel:
    """The car model of ``plant`` (a plant, or a ``ua_sumo.vehicle.make_plant`` name), measured
    once per plant type and parameter set in this process."""
    if isinstance(plant, str):
        named = _BY_NAME.get(plant)
        if named is not None:
            return named
        from ua_sumo.vehicle import make_plant

        model = car_model(make_plant(plant))
        _BY_NAME[plant] = model
        return model
    cls, params = type(plant), getattr(plant, "params", None)
    key = (cls.__module__, cls.__qualname__, params)
    model = _CACHE.get(key)
    if model is None:

        def make() -> Plant:
            return cls(params) if params is not None else cls()  # type: ignore[call-arg]

        path = _disk_path(cls, params)
        model = _load(path)
        if model is None:
            model = measure_car_model(make, source=f"{cls.__qualname__} (measured)")
            _save(path, model)
        _CACHE[key] = model
    return model


# The measurement takes tens of seconds of plant steps; every worker process of a Monte Carlo
# would repeat it. It is kept on disk, like numba's kernels, under a key of everything it
# depends on: the plant's class and parameters, the plan, and the source of the plant and of
# this module (a changed model never reads a stale table).


def cache_dir() -> Path:
    """``$UA_SUMO_CACHE``, else ``$XDG_CACHE_HOME/ua_sumo``, else ``~/.cache/ua_sumo``."""
    if os.environ.get("UA_SUMO_CACHE"):
        return Path(os.environ["UA_SUMO_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ua_sumo"


def _disk_path(cls: type, params: object) -> Path:
    import hashlib

    h = hashlib.sha256()
    h.update(repr((cls.__module__, cls.__qualname__, params, CarModelPlan())).encode())
    plant_module = inspect.getmodule(cls)
    folders = {Path(__file__).parent}
    if plant_module is not None:
        folders.add(Path(inspect.getfile(plant_module)).parent)
    for folder in sorted(folders):
        for f in sorted(folder.glob("*.py")):
            h.update(f.read_bytes())
    return cache_dir() / f"car_model_{cls.__qualname__}_{h.hexdigest()[:20]}.npz"


def _save(path: Path, model: CarModel) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.npz")
        np.savez(
            tmp,
            pedals=model.pedals,
            speeds=model.speeds_mps,
            grades=model.grades,
            accel=model.accel_table_mps2,
            brake_pedals=model.brake_pedals,
            brake_speeds=model.brake_speeds_mps,
            brake=model.brake_decel_table_mps2,
            max_brake=model.max_brake_decel_mps2,
            source=model.source,
        )
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home: measure again next time


def _load(path: Path) -> CarModel | None:
    try:
        with np.load(path) as z:
            return CarModel(
                pedals=tuple(z["pedals"].tolist()),
                speeds_mps=tuple(z["speeds"].tolist()),
                grades=tuple(z["grades"].tolist()),
                accel_table_mps2=z["accel"].copy(),
                brake_pedals=tuple(z["brake_pedals"].tolist()),
                brake_speeds_mps=tuple(z["brake_speeds"].tolist()),
                brake_decel_table_mps2=z["brake"].copy(),
                max_brake_decel_mps2=float(z["max_brake"]),
                source=str(z["source"]),
            )
    except (OSError, KeyError, ValueError):
        return None
