"""The fundamental diagram of the background traffic, measured in SUMO, and its stop-and-go waves.

    python -m ua_sumo.sim.fundamental --road oval_climb --out outputs/fd
    python -m ua_sumo.sim.fundamental --config experiments/density_sweep.toml --out outputs/fd

Bare SUMO traffic (no ego) on a circuit is started at each density of a sweep with the start plan
of ``ua_sumo.sim.traffic`` (every vehicle at the Krauss equilibrium speed of its lane's spacing),
left to settle, then sampled every ``sample_s``. On a closed ring the density is exact (N vehicles
on L metres of each lane); the flow follows from Edie's definitions over the sampled trajectories,
q = (distance driven by all vehicles) / (lane length x time), i.e. density x space-mean speed.

Stop-and-go waves are read off the space-time speed field V(t, x) (mean speed of the vehicles in
each cell at each sample, both lanes), less each cell's mean over time (a climb that slows
everybody is the road, not a wave): their amplitude is the swing of V in one place (5th to 95th
percentile over time, median over the cells), their speed the shift c that best maps the field
onto itself one ``wave_lag_s`` later, V(t + T, x + c T) ~ V(t, x) (circular in x; the peak of the
correlation, refined by a parabola through its neighbours). Congestion waves travel against the
traffic, so c < 0. The shift is measured at half, one and one and a half ``wave_lag_s``: a wave
keeps its speed over all three, a jam standing at a climb or the noise of the drivers' dawdling
does not (``DensityPoint.waves``).

The report sets the measured diagram beside the model's own equilibrium (the triangle of
``ua_sumo.sim.traffic.equilibrium_flow_veh_per_h_lane``) and freeway figures (``REFERENCES``),
each with the source it was found in; the one figure no source was found for says so. They are
orders of magnitude to compare with, not fitted.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ua_sumo.road import CIRCUIT_NAMES, load_road, net_path
from ua_sumo.sim.traffic import (
    TrafficParams,
    congested_wave_speed_mps,
    critical_density_veh_per_km_lane,
    equilibrium_flow_veh_per_h_lane,
    free_speed_mps,
    jam_density_veh_per_km_lane,
)

DEFAULT_DENSITIES = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 65.0, 80.0, 100.0)
"""Vehicles per km per lane of the default sweep (free flow to 80 % of jam density)."""


@dataclass(frozen=True, slots=True)
class Reference:
    """One published freeway figure and where it was found."""

    quantity: str
    value: str
    source: str
    found: bool = True
    """False: quoted from memory, no source found to check it against."""


REFERENCES = (
    Reference(
        "capacity [veh/h/lane]",
        "2,400 pc/h/ln",
        "HCM level-of-service criteria for basic freeway segments, FFS 70-75 mi/h, LOS E "
        "(Table 6.2 of a transportation-engineering text, reproduced at "
        "essaywritingpros.com/2023/05/17/service-measure/)",
    ),
    Reference(
        "capacity [veh/h/lane]",
        "1,800-2,400",
        "J.-P. Rodrigue, The Geography of Transport Systems, 'Critical Density and Critical "
        "Speed' (people.hofstra.edu/geotrans/eng/methods/critspeedcap.html)",
    ),
    Reference(
        "capacity [veh/h/lane]",
        "about 2,000",
        "A. J. Leslie, Analysis of Traffic Flow and Capacity at the Beck Street Work Zone, "
        "M.Sc. thesis, Brigham Young University 2012: 'a typical one freeway lane capacity'",
    ),
    Reference(
        "critical density [veh/km/lane]",
        "28 pc/km/ln (45 pc/mi/ln)",
        "the HCM table above: the highest density of LOS E, where the flow is 2,400",
    ),
    Reference(
        "jam density [veh/km/lane]",
        "about 124-155 (200-250 per lane-mile)",
        "Fiveable, Transportation Systems Engineering, 'Jam density' "
        "(fiveable.me/key-terms/transportation-systems-engineering/jam-density)",
    ),
    Reference(
        "jam density [veh/km/lane]",
        "about 150-220 (cars only, 4.5-6.5 m each)",
        "Govur University, Transportation Engineering flashcard on jam density "
        "(university.govur.com/courses/transportation-engineering)",
    ),
    Reference(
        "stop-and-go wave speed [km/h]",
        "about -20, cars stopping",
        "Sugiyama et al. 2008, New J. Phys. 10 033001: 22 cars on a 230 m circuit (about 96 "
        "veh/km), asked to cruise at 30 km/h; the jam 'travelled backwards through the ring of "
        "vehicles at roughly 20 km/h' (New Scientist, 4 March 2008, quoted at "
        "gopher.conman.org Phlog 2009/08/25)",
    ),
    Reference(
        "stop-and-go wave speed [km/h]",
        "about -15",
        "Treiber & Kesting, Traffic Flow Dynamics (Springer 2013): quoted from memory, not "
        "found in a source searched",
        found=False,
    ),
)
"""Freeway figures beside the measured diagram; ``found`` False marks a figure from memory."""

HCM_CAPACITY_VEH_PER_H_LANE = 2400.0
"""HCM basic-freeway capacity at a free-flow speed of 70 mi/h or more (``REFERENCES``)
[pc/h/ln]."""
HCM_CRITICAL_DENSITY_VEH_PER_KM_LANE = 45.0 / 1.609344
"""HCM density at capacity, 45 pc/mi/ln (``REFERENCES``) [pc/km/ln]."""
JAM_DENSITY_BAND_VEH_PER_KM_LANE = (124.0, 155.0)
"""200-250 vehicles per lane-mile (``REFERENCES``) [1/km]."""


@dataclass(frozen=True, slots=True)
class FundamentalParams:
    """One fundamental-diagram sweep."""

    road: str = "oval_climb"
    """Circuit (``ua_sumo.road.CIRCUIT_NAMES``)."""
    densities_veh_per_km_lane: tuple[float, ...] = DEFAULT_DENSITIES
    warmup_s: float = 120.0
    """Simulated time before sampling starts, for the start plan to settle [s]."""
    measure_s: float = 240.0
    """Simulated time sampled [s]."""
    sample_s: float = 1.0
    """Sampling interval of the trajectories [s]."""
    step_s: float = 0.2
    """SUMO step [s]: the background drivers' own action step, so nothing they decide is lost;
    a step costs the same, so this is half the work of 0.1 s."""
    cell_m: float = 25.0
    """Shortest cell of the space-time speed field [m] (longer where fewer than about four
    vehicles would share one)."""
    wave_lag_s: float = 20.0
    """Time shift over which the wave speed is measured [s]."""
    max_wave_speed_mps: float = 12.0
    """Largest |c| searched (waves faster than 43 km/h are not congestion waves) [m/s]."""
    seed: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "densities_veh_per_km_lane", tuple(self.densities_veh_per_km_lane))
        if self.road not in CIRCUIT_NAMES:
            raise ValueError(f"fundamental.road must be a circuit ({', '.join(CIRCUIT_NAMES)})")
        if not self.densities_veh_per_km_lane or min(self.densities_veh_per_km_lane) <= 0:
            raise ValueError("fundamental.densities_veh_per_km_lane must be positive")
        if self.wave_lag_s < self.sample_s or self.measure_s <= self.wave_lag_s:
            raise ValueError("fundamental: need sample_s <= wave_lag_s < measure_s")


@dataclass(frozen=True, slots=True)
class DensityPoint:
    """What one density of the sweep measured."""

    density_veh_per_km_lane: float
    """Vehicles per km per lane: the planned count over both lanes' length [1/km]."""
    vehicles: int
    flow_veh_per_h_lane: float
    """Edie flow per lane, both lanes averaged [veh/h]."""
    mean_speed_mps: float
    """Space-mean speed [m/s]."""
    equilibrium_flow_veh_per_h_lane: float
    """The Krauss equilibrium's flow at this density [veh/h]."""
    amplitude_mps: float
    """How far the speed swings in one place: the 5th to 95th percentile of a cell's speed over
    the measurement, median over the cells [m/s]."""
    stopped_share: float
    """Fraction of vehicle samples below 1 m/s [-]."""
    wave_speed_mps: float
    """Speed of the speed pattern along the road (negative: upstream) [m/s]."""
    wave_correlation: float
    """Correlation of the field with itself shifted by the wave [-]; near 1 for a clean wave."""
    wave_speed_range_mps: float
    """Spread (largest less smallest) of the wave speeds measured over half, one and one and a
    half ``wave_lag_s`` [m/s]: small for a pattern that keeps one speed."""
    wall_s: float
    """Wall time of this density [s]."""

    @property
    def waves(self) -> bool:
        """A speed pattern that travels upstream at one speed: faster than 1 m/s against the
        traffic, the same within 20 % over the three lags. (Random dawdling decorrelates the
        field within tens of seconds, so the correlation itself falls with the lag even for
        clear waves: on twisty_rolling at 60 /km/lane 0.60, 0.46 and 0.34 at 10, 20 and 30 s,
        all at -23 km/h. A jam standing at a climb moves at about 0.)"""
        return self.wave_speed_mps < -1.0 and self.wave_speed_range_mps <= 0.2 * abs(
            self.wave_speed_mps
        )

    @property
    def stop_and_go(self) -> bool:
        """Upstream waves that swing the speed by more than 3 m/s in one place."""
        return self.waves and self.amplitude_mps > 3.0


def speed_field(
    s_m: Sequence[np.ndarray],
    speed_mps: Sequence[np.ndarray],
    road_length_m: float,
    cell_m: float,
) -> np.ndarray:
    """Mean speed per cell per sample, shape (samples, cells); a cell with nobody in it takes
    the sample's mean speed (it matters in light traffic only) [m/s]."""
    cells = max(1, round(road_length_m / cell_m))
    out = np.empty((len(s_m), cells))
    for i, (s, v) in enumerate(zip(s_m, speed_mps, strict=True)):
        k = np.minimum(
            (np.asarray(s) % road_length_m / road_length_m * cells).astype(int), cells - 1
        )
        total = np.bincount(k, weights=v, minlength=cells)
        count = np.bincount(k, minlength=cells)
        mean = float(np.mean(v)) if len(v) else 0.0
        out[i] = np.where(count > 0, total / np.maximum(count, 1), mean)
    return out


def wave_speed(
    field_mps: np.ndarray, cell_m: float, lag_samples: int, sample_s: float, max_speed_mps: float
) -> tuple[float, float]:
    """(c [m/s], correlation [-]) of the shift that best maps the field onto itself
    ``lag_samples`` later: the maximum over cell shifts j of corr(V(t, x), V(t + lag, x + j))."""
    f = field_mps - field_mps.mean()
    a, b = f[:-lag_samples], f[lag_samples:]
    lag_s = lag_samples * sample_s
    reach = max(1, math.ceil(max_speed_mps * lag_s / cell_m))
    shifts = np.arange(-reach, reach + 1)
    norm = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    if norm == 0.0:
        return 0.0, 0.0
    # b rolled by -j puts V(t + lag, x + j) at column x.
    corr = np.array([float(np.sum(a * np.roll(b, -j, axis=1))) / norm for j in shifts])
    i = int(np.argmax(corr))
    j = float(shifts[i])
    if 0 < i < len(shifts) - 1:  # parabola through the peak and its neighbours
        lo, mid, hi = corr[i - 1], corr[i], corr[i + 1]
        den = lo - 2 * mid + hi
        if den < 0:
            j += 0.5 * (lo - hi) / den
    c = min(max(j * cell_m / lag_s, -max_speed_mps), max_speed_mps)
    return c, float(corr[i])


def wave_speeds(
    field_mps: np.ndarray, cell_m: float, lag_s: float, sample_s: float, max_speed_mps: float
) -> tuple[float, float, float]:
    """(c [m/s], correlation [-]) of ``wave_speed`` at ``lag_s``, and the range of c [m/s] over
    half, one and one and a half ``lag_s`` (each at most half the samples); infinite where a
    peak lies at the edge of the searched speeds (the pattern's speed is not measured)."""
    found = []
    for factor in (0.5, 1.0, 1.5):
        lag = max(1, min(round(factor * lag_s / sample_s), len(field_mps) // 2))
        found.append(wave_speed(field_mps, cell_m, lag, sample_s, max_speed_mps))
    c, corr = found[1]
    if any(abs(v) >= 0.99 * max_speed_mps for v, _ in found):
        return c, corr, math.inf
    return c, corr, max(v for v, _ in found) - min(v for v, _ in found)


def measure(
    params: FundamentalParams,
    density_veh_per_km_lane: float,
    traffic: TrafficParams | None = None,
    lateral_resolution_m: float = 1.8,
    keep_field: bool = False,
) -> tuple[DensityPoint, np.ndarray | None]:
    """Run bare SUMO traffic at one density and measure it (see the module docstring)."""
    from ua_sumo.sim.sumo_world import SumoParams, SumoWorld

    road = load_road(params.road)
    traffic = replace(traffic or TrafficParams(), density_veh_per_km_lane=density_veh_per_km_lane)
    sumo = SumoParams(step_s=params.step_s, lateral_resolution_m=lateral_resolution_m)
    t0 = time.perf_counter()
    world = SumoWorld(
        road, net_path(params.road), traffic, params.seed, np.random.default_rng(params.seed), sumo
    )
    every = max(1, round(params.sample_s / params.step_s))
    positions, speeds = [], []
    with world:
        plan = world.start(ego_s_m=0.0, duration_s=params.warmup_s + params.measure_s + 10.0)
        for _ in range(round(params.warmup_s / params.step_s)):
            world.step()
        for k in range(round(params.measure_s / params.step_s)):
            world.step()
            if k % every == every - 1:
                s, _, v = world.background_positions()
                positions.append(s)
                speeds.append(v)
    n = len(plan)
    lane_length_km = road.length_m / 1000.0
    density = n / (2 * lane_length_km)
    mean_speed = float(np.mean([np.mean(v) for v in speeds]))
    # Cells long enough for about 4 vehicles (both lanes), so light traffic's spread of desired
    # speeds between single cars does not read as waves.
    cell = max(params.cell_m, 4.0 / (2.0 * density / 1000.0))
    field = speed_field(positions, speeds, road.length_m, cell)
    # What stands still is the road (a climb, a curve), not a wave: take each cell's mean out.
    moving = field - field.mean(axis=0)
    # Long cells need a longer lag for the search to resolve speeds below the largest one.
    lag_s = max(params.wave_lag_s, 3.0 * cell / params.max_wave_speed_mps)
    c, corr, c_range = wave_speeds(moving, cell, lag_s, params.sample_s, params.max_wave_speed_mps)
    all_v = np.concatenate(speeds)
    point = DensityPoint(
        density_veh_per_km_lane=density,
        vehicles=n,
        flow_veh_per_h_lane=3600.0 * density / 1000.0 * mean_speed,
        mean_speed_mps=mean_speed,
        equilibrium_flow_veh_per_h_lane=equilibrium_flow_veh_per_h_lane(
            density, traffic, road.speed_limit_mps
        ),
        amplitude_mps=float(
            np.median(np.percentile(field, 95, axis=0) - np.percentile(field, 5, axis=0))
        ),
        stopped_share=float(np.mean(all_v < 1.0)),
        wave_speed_mps=c,
        wave_correlation=corr,
        wave_speed_range_mps=c_range,
        wall_s=time.perf_counter() - t0,
    )
    return point, (field if keep_field else None)


def sweep(
    params: FundamentalParams,
    traffic: TrafficParams | None = None,
    lateral_resolution_m: float = 1.8,
    progress: bool = False,
) -> tuple[list[DensityPoint], dict[float, np.ndarray]]:
    """Measure every density of the sweep, in order; the speed fields come back by density."""
    points, fields = [], {}
    for d in params.densities_veh_per_km_lane:
        point, field = measure(params, d, traffic, lateral_resolution_m, keep_field=True)
        points.append(point)
        fields[point.density_veh_per_km_lane] = field
        if progress:
            print(
                f"{params.road}: {d:6.1f} /km/lane  q {point.flow_veh_per_h_lane:6.0f} veh/h/lane"
                f"  v {point.mean_speed_mps:5.1f} m/s  waves {point.wave_speed_mps * 3.6:+6.1f} "
                f"km/h, amplitude {point.amplitude_mps:4.1f} m/s  ({point.wall_s:.0f} s)",
                flush=True,
            )
    return points, fields


# ---------------------------------------------------------------- report


def _table(points: list[DensityPoint]) -> list[str]:
    rows = [
        "| density [veh/km/lane] | vehicles | flow [veh/h/lane] | equilibrium flow [veh/h/lane] "
        "| mean speed [m/s] | stopped [%] | wave speed [km/h] | wave corr. "
        "| wave speed range [km/h] | amplitude [m/s] | upstream waves | stop-and-go |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in points:
        rows.append(
            f"| {p.density_veh_per_km_lane:.1f} | {p.vehicles} | {p.flow_veh_per_h_lane:.0f} "
            f"| {p.equilibrium_flow_veh_per_h_lane:.0f} | {p.mean_speed_mps:.1f} "
            f"| {100 * p.stopped_share:.0f} | {3.6 * p.wave_speed_mps:+.1f} "
            f"| {p.wave_correlation:.2f} | {3.6 * p.wave_speed_range_mps:.1f} "
            f"| {p.amplitude_mps:.1f} "
            f"| {'yes' if p.waves else 'no'} | {'yes' if p.stop_and_go else 'no'} |"
        )
    return rows


def write_report(
    params: FundamentalParams,
    traffic: TrafficParams,
    points: list[DensityPoint],
    fields: dict[float, np.ndarray],
    out_dir: Path,
    command: str = "",
) -> tuple[Path, Path]:
    """Write ``fd_<road>.md``, ``fd_<road>.png``, ``fd_<road>.csv`` and the speed fields
    ``fd_<road>_fields.npz`` (one array per density, samples x cells) into ``out_dir``."""
    road = load_road(params.road)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"fd_{params.road}"
    png = out_dir / f"{stem}.png"
    _plot(params, traffic, road.length_m, road.speed_limit_mps, points, fields, png)
    import pandas as pd

    frame = pd.DataFrame(
        [{**_asdict(p), "waves": p.waves, "stop_and_go": p.stop_and_go} for p in points]
    )
    frame.to_csv(out_dir / f"{stem}.csv", index=False)
    # The speed fields, for measuring the waves again without rerunning SUMO.
    np.savez_compressed(
        out_dir / f"{stem}_fields.npz", **{f"{d:.3f}": f for d, f in fields.items()}
    )
    limit = road.speed_limit_mps
    cap_point = max(points, key=lambda p: p.flow_veh_per_h_lane)
    waves = [p for p in points if p.waves]
    lines = [
        f"# Fundamental diagram: {params.road}",
        "",
        f"Bare SUMO traffic (no ego) on {params.road} ({road.length_m / 1000:.2f} km, two lanes, "
        f"limit {limit:.0f} m/s), {100 * traffic.truck_share:.0f} % trucks, "
        f"{traffic.car_follow_model} car following, step {params.step_s} s; each density "
        f"settles for {params.warmup_s:.0f} s and is sampled every {params.sample_s} s for "
        f"{params.measure_s:.0f} s (seed {params.seed}).",
        *([f"Command: `{command}`", ""] if command else [""]),
        f"![flow against density]({png.name})",
        "",
        *_table(points),
        "",
        "## Against the model and freeway figures",
        "",
        "| quantity | this circuit, measured | Krauss equilibrium (model) | freeway figures |",
        "|---|---|---|---|",
        f"| capacity [veh/h/lane] | {cap_point.flow_veh_per_h_lane:.0f} "
        f"(at {cap_point.density_veh_per_km_lane:.0f} /km) "
        f"| {equilibrium_flow_veh_per_h_lane(critical_density_veh_per_km_lane(traffic, limit), traffic, limit):.0f} "  # noqa: E501
        f"| {_cited('capacity [veh/h/lane]')} |",
        f"| critical density [veh/km/lane] | {cap_point.density_veh_per_km_lane:.0f} "
        f"| {critical_density_veh_per_km_lane(traffic, limit):.1f} "
        f"| {_cited('critical density [veh/km/lane]')} |",
        f"| jam density [veh/km/lane] | (start plan refuses above) "
        f"{jam_density_veh_per_km_lane(traffic):.1f} "
        f"| {jam_density_veh_per_km_lane(traffic):.1f} "
        f"| {_cited('jam density [veh/km/lane]')} |",
        f"| free-flow speed [m/s] | {points[0].mean_speed_mps:.1f} "
        f"(at {points[0].density_veh_per_km_lane:.0f} /km) "
        f"| {free_speed_mps(traffic, limit):.1f} | the limit and a little more |",
        "| stop-and-go wave speed [km/h] | "
        + (
            ", ".join(f"{3.6 * p.wave_speed_mps:+.0f}" for p in waves)
            + " (densities "
            + ", ".join(f"{p.density_veh_per_km_lane:.0f}" for p in waves)
            + ")"
            if waves
            else "no upstream waves measured"
        )
        + " | none (the deterministic equilibrium is stable) "
        f"| {_cited('stop-and-go wave speed [km/h]')} |",
        "",
        "Notes. Density is exact on a ring (vehicles over both lanes' length); the flow is "
        "density x space-mean speed of the sampled vehicles (Edie). The model column is the "
        "deterministic Krauss equilibrium of the start plan; the drivers' imperfection (SUMO's "
        f"sigma {traffic.imperfection}, each random slowdown held for "
        f"{traffic.imperfection_step_s} s) lowers the flow below it and is what sets off waves "
        "in a ring that starts homogeneous. Waves: the speed field in cells of at least "
        f"{params.cell_m:.0f} m (about four vehicles each), less each cell's time mean; the "
        "amplitude is the 5-95 % swing of a cell's speed over time (median over cells), the "
        f"wave speed the best self-match of the field after {params.wave_lag_s:.0f} s. "
        "'Upstream waves': a wave speed below -3.6 km/h that stays within 20 % over half, one "
        "and one and a half times that lag (the range column); 'stop-and-go': "
        "such waves with an amplitude above 3 m/s. The freeway figures are for comparison, "
        "not fitted.",
        "",
        "Sources of the freeway figures:",
        "",
        *[
            f"{i}. {r.value} ({r.quantity}): {r.source}"
            + ("" if r.found else " **(quoted from memory)**")
            for i, r in enumerate(REFERENCES, 1)
        ],
        "",
    ]
    md = out_dir / f"{stem}.md"
    md.write_text("\n".join(lines))
    return md, png


def _cited(quantity: str) -> str:
    """The ``REFERENCES`` figures for one quantity with their numbers in the source list."""
    return "; ".join(
        f"{r.value} [{i}]" + ("" if r.found else " (from memory)")
        for i, r in enumerate(REFERENCES, 1)
        if r.quantity == quantity
    )


def _asdict(p: DensityPoint) -> dict[str, float]:
    return {name: getattr(p, name) for name in DensityPoint.__slots__}


def _plot(params, traffic, road_length_m, limit, points, fields, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5), dpi=110)
    jam = jam_density_veh_per_km_lane(traffic)
    rho = np.linspace(0.0, jam, 300)
    ax.plot(
        rho,
        [equilibrium_flow_veh_per_h_lane(r, traffic, limit) for r in rho],
        color="0.4",
        label="Krauss equilibrium (model)",
    )
    d = [p.density_veh_per_km_lane for p in points]
    ax.plot(d, [p.flow_veh_per_h_lane for p in points], "o-", color="C0", label="SUMO, measured")
    sg = [p for p in points if p.waves]
    if sg:
        ax.plot(
            [p.density_veh_per_km_lane for p in sg],
            [p.flow_veh_per_h_lane for p in sg],
            "o",
            mfc="none",
            mec="C3",
            ms=11,
            label="upstream waves",
        )
    ax.axhline(HCM_CAPACITY_VEH_PER_H_LANE, color="C2", ls="--", lw=1, label="HCM capacity [1]")
    ax.axvline(HCM_CRITICAL_DENSITY_VEH_PER_KM_LANE, color="C2", ls=":", lw=1)
    ax.axvspan(*JAM_DENSITY_BAND_VEH_PER_KM_LANE, color="C1", alpha=0.12, label="jam density [5]")
    ax.set_xlabel("density [veh/km/lane]")
    ax.set_ylabel("flow [veh/h/lane]")
    ax.set_title(f"Fundamental diagram, {params.road}")
    ax.set_xlim(0, 155)
    ax.set_ylim(0, None)
    ax.legend(fontsize=8)
    # The space-time field of the densest point with waves (else the densest point).
    show = max(sg or points, key=lambda p: p.amplitude_mps if sg else p.density_veh_per_km_lane)
    field = fields[show.density_veh_per_km_lane]
    im = ax2.imshow(
        field.T,
        origin="lower",
        aspect="auto",
        cmap="RdYlGn",
        vmin=0.0,
        vmax=max(1.0, float(np.percentile(field, 99))),
        extent=(0, field.shape[0] * params.sample_s, 0, road_length_m / 1000.0),
    )
    fig.colorbar(im, ax=ax2, label="speed [m/s]")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("position along the circuit [km]")
    ax2.set_title(
        f"{show.density_veh_per_km_lane:.0f} veh/km/lane: waves {3.6 * show.wave_speed_mps:+.0f} "
        f"km/h, amplitude {show.amplitude_mps:.1f} m/s"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def congested_branch_slope_mps(points: Sequence[DensityPoint]) -> float | None:
    """Least-squares slope dq/drho of the measured diagram past its highest flow [m/s]
    (negative), or None with fewer than two such points.

    Kinematic-wave theory (Lighthill-Whitham-Richards) says a disturbance in congested traffic
    travels at this slope: it is what the wave speed read off the speed field should agree
    with. For the deterministic Krauss triangle it is minus the mean jam spacing over the
    reaction time, -7.98 m / 1 s (-29 km/h) with 10 % trucks.
    """
    cap = max(points, key=lambda p: p.flow_veh_per_h_lane)
    past = [p for p in points if p.density_veh_per_km_lane > cap.density_veh_per_km_lane]
    pts = [cap, *past]
    if len(pts) < 2:
        return None
    rho = np.array([p.density_veh_per_km_lane for p in pts]) / 1000.0  # veh/m
    q = np.array([p.flow_veh_per_h_lane for p in pts]) / 3600.0  # veh/s
    return float(np.polyfit(rho, q, 1)[0])


def write_summary(
    results: dict[str, list[DensityPoint]], traffic: TrafficParams, out_dir: Path
) -> Path:
    """``fd_summary.md`` and ``fd_summary.png``: the circuits' diagrams side by side, with
    capacity, critical density, the congested branch's slope and the waves per circuit."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [
        "| circuit | capacity [veh/h/lane] | at [veh/km/lane] | congested-branch slope [km/h] "
        "| wave speed [km/h] (densities) | amplitude [m/s] | stopped [%] | stop-and-go at |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for road, points in results.items():
        cap = max(points, key=lambda p: p.flow_veh_per_h_lane)
        slope = congested_branch_slope_mps(points)
        dense = [p for p in points if p.density_veh_per_km_lane > cap.density_veh_per_km_lane]
        waves = [p for p in dense if p.waves]
        sg = [p for p in points if p.stop_and_go]
        rows.append(
            f"| {road} | {cap.flow_veh_per_h_lane:.0f} | {cap.density_veh_per_km_lane:.0f} "
            f"| {'-' if slope is None else f'{3.6 * slope:+.0f}'} "
            f"| {', '.join(f'{3.6 * p.wave_speed_mps:+.0f}' for p in waves) or 'none'}"
            f"{' (' + ', '.join(f'{p.density_veh_per_km_lane:.0f}' for p in waves) + ')' if waves else ''} "  # noqa: E501
            f"| {', '.join(f'{p.amplitude_mps:.1f}' for p in dense) or '-'} "
            f"| {', '.join(f'{100 * p.stopped_share:.1f}' for p in dense) or '-'} "
            f"| {', '.join(f'{p.density_veh_per_km_lane:.0f}' for p in sg) or 'none'} |"
        )
    lines = [
        "# Fundamental diagrams of the three circuits",
        "",
        "![flow against density](fd_summary.png)",
        "",
        *rows,
        "",
        "Amplitude and stopped share are listed for each density past the highest flow, in "
        "order. The wave speed is read off the speed field (negative: upstream) where it is "
        "a wave (one upstream speed, within 20 %, at half, one and one and a half the lag); "
        "kinematic-wave theory says it should agree with "
        "the slope of the congested branch. The deterministic Krauss triangle's slope is "
        f"{3.6 * congested_wave_speed_mps(traffic):+.0f} km/h (minus the mean jam spacing over "
        "the reaction time). Freeway figures with sources: each circuit's fd_<circuit>.md.",
        "",
    ]
    md = out_dir / "fd_summary.md"
    md.write_text("\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    for i, (road, points) in enumerate(results.items()):
        ax.plot(
            [p.density_veh_per_km_lane for p in points],
            [p.flow_veh_per_h_lane for p in points],
            "o-",
            color=f"C{i}",
            label=road,
        )
    ax.axhline(HCM_CAPACITY_VEH_PER_H_LANE, color="0.5", ls="--", lw=1, label="HCM capacity")
    ax.axvspan(*JAM_DENSITY_BAND_VEH_PER_KM_LANE, color="C1", alpha=0.12, label="jam density")
    ax.set_xlabel("density [veh/km/lane]")
    ax.set_ylabel("flow [veh/h/lane]")
    ax.set_xlim(0, 155)
    ax.set_ylim(0, None)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "fd_summary.png")
    plt.close(fig)
    return md


# ---------------------------------------------------------------- command


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ua_sumo.sim.fundamental", description=__doc__.splitlines()[0]
    )
    ap.add_argument(
        "--road",
        nargs="+",
        choices=(*CIRCUIT_NAMES, "all"),
        help="circuit(s), or all three (default: the config's road); several also write "
        "fd_summary.md",
    )
    ap.add_argument("--out", type=Path, default=Path("outputs/fd"), help="output folder")
    ap.add_argument(
        "--config",
        type=Path,
        help="experiment config whose [traffic], [sumo] lateral resolution and episode road "
        "are the base of the sweep (e.g. experiments/density_sweep.toml)",
    )
    ap.add_argument("--densities", type=float, nargs="+", help="veh/km/lane to measure")
    defaults = FundamentalParams()
    ap.add_argument("--warmup", type=float, default=defaults.warmup_s, help="[s]")
    ap.add_argument("--measure", type=float, default=defaults.measure_s, help="[s]")
    ap.add_argument("--step", type=float, default=defaults.step_s, help="SUMO step [s]")
    ap.add_argument("--seed", type=int, default=defaults.seed)
    args = ap.parse_args(argv)
    traffic, road, lateral_m = TrafficParams(), defaults.road, 1.8
    if args.config is not None:
        from ua_sumo.experiment import resolve_config

        config = resolve_config(args.config)
        traffic, road = config.traffic, config.episode.road
        lateral_m = config.sumo.lateral_resolution_m
    roads = args.road or [road]
    roads = list(CIRCUIT_NAMES) if "all" in roads else list(dict.fromkeys(roads))
    runs = [
        FundamentalParams(
            road=name,
            densities_veh_per_km_lane=tuple(args.densities or DEFAULT_DENSITIES),
            warmup_s=args.warmup,
            measure_s=args.measure,
            step_s=args.step,
            seed=args.seed,
        )
        for name in roads
    ]  # all checked before the first SUMO run
    command = "python -m ua_sumo.sim.fundamental " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    results = {}
    for params in runs:
        points, fields = sweep(params, traffic, lateral_m, progress=True)
        md, _ = write_report(params, traffic, points, fields, args.out, command.strip())
        results[params.road] = points
        print(f"wrote {md}")
    if len(results) > 1:
        print(f"wrote {write_summary(results, traffic, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
