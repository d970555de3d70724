"""Chapter 3's experiments regenerated, and the numbers the chapter does not give.

    python -m ua_sumo.detect.model_report [--quick] [--out outputs/model_based] [--workers 2]
                                          [--cascade DIR] [--episodes-per-case N]

Seeded SUMO episodes (human driver, full vehicle, background traffic) on all three circuits, the
model-based detector ``mbdet`` online in the loop (its sensed inputs recorded, so every other
setting is evaluated offline on the same inputs with ``model_based.detect_trace``), the data-driven
cascade run offline on the recorded oversampled channels (``online.detect_trace``, identical to
the online detector), and the fused detector (``fusion``). Cases:

* ``normal``: no fault (Fig. 3.19); ``ua3``: random 3-s UA blocks (Fig. 3.20); ``ua7``: 7-s UA
  blocks (Fig. 3.21); ``ua7_poor``: 7-s UA with a driver who controls the car badly (slow to
  notice and react, noisy pedal, Fig. 3.22);
* item 4 of the issue: ``careful``: 3-s UA with a driver who notices early and brakes gently
  (little position error); ``pattern``: normal driving with sudden gas-pedal ramps (a driver who
  changes pattern suddenly, no fault); ``gas_increasing``: UA while the gas pedal rises (the
  ``gas_increasing`` condition of section 2.5.2 with ramps, the settings of
  ``experiments/condition_gas_increasing.toml``).

Episodes are cached under ``<out>/episodes`` (a rerun with the same settings reuses them).
Metrics (``ua_sumo.detect.metrics``): event detection rate and precision (2.18-2.19), reaction
time (2.30), false alarms per hour, with Wilson and bootstrap intervals. A warning within
``GRACE_S`` after a UA event ends belongs to it (the copy carries the car's lead until its next
reset), for every detector alike. Thresholds and the fusion's combiner are fitted on the
episodes of two circuits and evaluated on the third (each circuit held out in turn: held-out
roads, and every episode has its own driver drawn from its seed).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pandas as pd

from ua_sumo.faults.config import FaultConfig

ROADS = ("oval_climb", "twisty_rolling", "flat_hill")
GRACE_S = 3.0
"""Warnings up to this long after a UA event's end count as its own, not as false alarms [s]."""
STEP_S = 0.02

KEEP_COLUMNS = (
    "time_s", "s_m", "lateral_m", "lane", "speed_mps", "accel_mps2", "accel_pedal_cmd",
    "brake_pedal_cmd", "ua_active", "fault_event_id", "fault_magnitude", "driver_reaction",
    "collision",
)  # fmt: skip


@dataclass(frozen=True, slots=True)
class Case:
    """One kind of episode."""

    name: str
    faults: FaultConfig
    gas_ramps: bool = False
    driver: str = ""
    """'' the drawn human; 'careful' or 'poor' (its UA reaction replaced, see ``_driver``)."""
    doc: str = ""


GAS_INCREASING_FAULTS = FaultConfig(
    kind="gas_increasing", mechanism="ua_pedal", start_s=5.0, square_amplitude=0.5,
    square_on_s=3.0, condition_onset_rate_per_s=0.2, brake_effectiveness=0.5,
)  # fmt: skip
"""The ``[faults]`` of ``experiments/condition_gas_increasing.toml`` (the simulator set's third
test condition, tested equal): 3-s pulses of half the pedal travel while the gas pedal rises."""


def cases() -> dict[str, Case]:
    ua3 = FaultConfig(kind="ua_blocks", start_s=10.0, block_s=3.0, block_probability=0.2,
                      magnitude_min=0.2, magnitude_max=0.5)  # fmt: skip
    ua7 = replace(ua3, block_s=7.0, block_probability=0.25)
    rising = GAS_INCREASING_FAULTS
    return {
        c.name: c
        for c in (
            Case("normal", FaultConfig(), doc="normal driving (Fig. 3.19)"),
            Case("ua3", ua3, doc="random 3-s UA, 20-50 % pedal (Fig. 3.20)"),
            Case("ua7", ua7, doc="7-s UA (Fig. 3.21)"),
            Case("ua7_poor", ua7, driver="poor", doc="7-s UA, a driver with poor control (3.22)"),
            Case("careful", ua3, driver="careful", doc="3-s UA, a driver who brakes carefully"),
            Case("pattern", FaultConfig(), gas_ramps=True, doc="no fault, sudden gas ramps"),
            Case(
                "gas_increasing",
                rising,
                gas_ramps=True,
                doc="UA while the gas pedal rises (section 2.5.2's third test)",
            ),
        )
    }


@dataclass(frozen=True, slots=True)
class Spec:
    """One episode of the study."""

    case: str
    road: str
    index: int
    seed: int
    duration_s: float

    @property
    def stem(self) -> str:
        return f"{self.case}_{self.road}_{self.index:02d}_{self.seed}_{self.duration_s:g}"


def plan(quick: bool, per_case: int, seed: int = 20261216) -> list[Spec]:
    """The episodes: every case on every road, ``per_case`` each (quick: one short each)."""
    if quick:
        return [Spec(c, "oval_climb", 0, seed, 30.0) for c in ("normal", "ua7")]
    out = []
    for ci, c in enumerate(cases()):
        n = per_case * (2 if c == "normal" else 1)  # more normal driving for false alarms/h
        for r in ROADS:
            out += [Spec(c, r, i, seed + 1000 * ci + i, 75.0) for i in range(n)]
    return out


def _driver(kind: str, seed: int, plant: str):
    """The episode's human (drawn as ``make_driver`` draws it) with its UA reaction replaced."""
    from ua_sumo.drivers.car_model import car_model
    from ua_sumo.drivers.human import UaReactionParams, build_human_driver
    from ua_sumo.drivers.population import draw_human

    rng = np.random.default_rng(seed)
    params = draw_human(rng)
    if kind == "careful":
        # Notices a small surplus at once and brakes gently: the car stays near its path.
        ua = UaReactionParams(notice_threshold_mps2=0.3, notice_persistence_s=0.1,
                              reaction_delay_s=0.3, shock_s=0.0, brake_hard=False,
                              soft_brake=0.25)  # fmt: skip
        params = replace(params, ua=ua)
    elif kind == "poor":
        # Slow to notice, long shock, noisy foot: the car runs far off its path.
        ua = UaReactionParams(notice_threshold_mps2=1.2, notice_persistence_s=0.8,
                              reaction_delay_s=1.5, shock_s=2.0, brake_hard=False)  # fmt: skip
        params = replace(params, ua=ua, pedal_noise_std=0.03)
    else:
        raise ValueError(f"unknown driver override {kind!r}")
    return build_human_driver(rng, params, car=car_model(plant))


def run_spec(spec: Spec) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One episode in its own SUMO: (trace with the mbdet columns, oversampled channels)."""
    from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams
    from ua_sumo.road import load_road, net_path
    from ua_sumo.sim.episode import (
        EpisodeParams,
        EpisodeSeeds,
        build_stack,
        driver_sources,
        run_stacks,
    )
    from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
    from ua_sumo.sim.traffic import TrafficParams

    case = cases()[spec.case]
    params = EpisodeParams(road=spec.road, duration_s=spec.duration_s, gas_ramps=case.gas_ramps,
                           keep_oversampled=True)  # fmt: skip
    seeds = EpisodeSeeds.of_episode(spec.seed, spec.index)
    road = load_road(spec.road)
    traffic = TrafficParams(insert_speed_mps=15.0)
    world = SumoWorld(road, net_path(spec.road), traffic, seeds.sumo,
                      np.random.default_rng(seeds.traffic), SumoParams())  # fmt: skip
    with world:
        world.start(ego_s_m=params.ego_start_s_m, duration_s=params.duration_s)
        det = ModelBasedDetector(ModelBasedParams())
        stack = build_stack(params, road, seeds, 0, case.faults, None, detectors=[det])
        if case.driver:
            from ua_sumo.drivers.gas_ramps import GasRampDriver

            driver = _driver(case.driver, seeds.for_ego(0).driver, params.plant)
            if isinstance(stack.driver, GasRampDriver):
                stack.driver.inner = driver
            else:
                stack.driver = driver
            stack.sources = driver_sources(stack.driver, stack.responders)
        ep = run_stacks(world, [stack], params)
    trace = ep.trace
    keep = [c for c in KEEP_COLUMNS if c in trace.columns]
    keep += [c for c in trace.columns if c.startswith(("meas_", "mbdet_"))]
    return trace[keep].copy(), ep.oversampled


def _run_cached(spec: Spec, folder: Path) -> Path:
    path = folder / f"{spec.stem}.parquet"
    if not path.exists():
        trace, over = run_spec(spec)
        over = over.drop(columns=["time_s"]).add_prefix("os_")
        frame = pd.concat([trace.reset_index(drop=True), over.reset_index(drop=True)], axis=1)
        tmp = path.with_suffix(".part")
        frame.to_parquet(tmp)
        tmp.rename(path)
    return path


def run_all(specs: Sequence[Spec], folder: Path, workers: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    # Only the episodes not cached go to the pool: a worker process per cached episode only
    # to find its file cost about 2 s of CPU each on a loaded machine.
    todo = [s for s in specs if not (folder / f"{s.stem}.parquet").exists()]
    if workers <= 1 or len(todo) <= 1:
        for s in todo:
            _run_cached(s, folder)
    else:
        ctx = get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, max_tasks_per_child=1) as pool:
            for f in [pool.submit(_run_cached, s, folder) for s in todo]:
                f.result()
    return [folder / f"{s.stem}.parquet" for s in specs]


# --------------------------------------------------------------------------- analysis


@dataclass(slots=True)
class Episode:
    spec: Spec
    frame: pd.DataFrame
    scores: dict[str, np.ndarray] = field(default_factory=dict)
    """Per detector: its score on every row (held between decisions for the cascade)."""
    warnings: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def ua(self) -> np.ndarray:
        return self.frame["ua_active"].to_numpy(bool)

    @property
    def time_s(self) -> np.ndarray:
        return self.frame["time_s"].to_numpy(float)


def grace_mask(ua: np.ndarray, grace_steps: int) -> np.ndarray:
    """Normal rows within ``grace_steps`` after a UA event's end."""
    out = np.zeros(len(ua), dtype=bool)
    ends = np.nonzero(ua[:-1] & ~ua[1:])[0] + 1
    for e in ends:
        out[e : e + grace_steps] = True
    return out & ~ua


def false_alarm_events(ua: np.ndarray, warning: np.ndarray, grace: np.ndarray) -> int:
    """Runs of warnings on normal rows outside the grace periods."""
    w = warning & ~ua & ~grace
    return int(np.sum(w[1:] & ~w[:-1]) + (1 if len(w) and w[0] else 0))


@dataclass(frozen=True, slots=True)
class Scores:
    """Event metrics of one detector over a set of episodes, with 95 % intervals."""

    n_events: int
    n_detected: int
    n_false_alarms: int
    """False-alarm events (runs of warnings outside UA and its grace)."""
    normal_h: float
    reaction_s: tuple[float, float, float]
    """Median reaction time and its bootstrap interval [s]."""

    @property
    def detection_rate(self) -> float:
        return self.n_detected / self.n_events if self.n_events else math.nan

    @property
    def precision(self) -> float:
        d = self.n_detected + self.n_false_alarms
        return self.n_detected / d if d else math.nan

    @property
    def fa_per_h(self) -> float:
        return self.n_false_alarms / self.normal_h if self.normal_h > 0 else math.nan

    def fa_interval(self) -> tuple[float, float]:
        """Exact Poisson 95 % interval of the false-alarm rate [1/h]."""
        from scipy.stats import chi2

        k, h = self.n_false_alarms, self.normal_h
        if h <= 0:
            return math.nan, math.nan
        lo = 0.0 if k == 0 else chi2.ppf(0.025, 2 * k) / 2
        return lo / h, chi2.ppf(0.975, 2 * k + 2) / 2 / h


def score_detector(episodes: Sequence[Episode], name: str, rng: np.random.Generator) -> Scores:
    from ua_sumo.detect.metrics import bootstrap_median_interval, event_score, reaction_times

    n_ev = n_det = n_fa = 0
    normal_steps = 0
    reactions = []
    g = round(GRACE_S / STEP_S)
    for ep in episodes:
        ua, w = ep.ua, ep.warnings[name]
        grace = grace_mask(ua, g)
        e = event_score(ua, w)
        n_ev += e.n_error
        n_det += e.n_detected
        n_fa += false_alarm_events(ua, w, grace)
        normal_steps += int(np.sum(~ua & ~grace))
        reactions += list(reaction_times(ua, w, ep.time_s, onset_offset_s=STEP_S))
    med = bootstrap_median_interval(np.array(reactions), rng)
    return Scores(n_ev, n_det, n_fa, normal_steps * STEP_S / 3600.0, med)


FA_BUDGET_PER_H = 10.0
"""The chosen threshold of each detector: the lowest whose false-alarm events per hour on the
training roads' normal driving stay within this budget [1/h]."""


def load_episodes(specs: Sequence[Spec], paths: Sequence[Path]) -> list[Episode]:
    return [Episode(s, pd.read_parquet(p)) for s, p in zip(specs, paths, strict=True)]


def _oversampled(frame: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in frame.columns if c.startswith("os_")]
    return frame[cols].rename(columns=lambda c: c[3:])


def add_cascade(episodes: Sequence[Episode], weights: str | None) -> dict | None:
    """The cascade's columns on every episode (offline twin of the online detector); its card,
    or None when no trained cascade is available."""
    from ua_sumo.detect.default import load_default
    from ua_sumo.detect.online import detect_trace

    try:
        model, card = load_default(weights)
    except FileNotFoundError as err:
        print(f"model_report: no cascade ({err}); fusion left out", file=sys.stderr)
        return None
    steps = round(model.features.point_interval_s / STEP_S)
    for ep in episodes:
        cols = detect_trace(ep.frame, _oversampled(ep.frame), model, "seqdet", steps)
        for c in cols.columns:
            ep.frame[c] = cols[c].to_numpy()
        # Hold the decision of each point until the next one (its row stays the decision row).
        ep.scores["seqdet"] = _held(ep.frame["seqdet_score"].to_numpy(float),
                                    ep.frame["seqdet_decided"].to_numpy(bool))  # fmt: skip
        ep.warnings["seqdet"] = ep.frame["seqdet_warning"].to_numpy(bool)
    return card


CASCADE_PEAK_GRID = (0.95, 0.96, 0.97, 0.98, 0.99, 0.995, 0.998)
"""Thresholds of the cascade's peak classifier above the shipped one at which the cascade is
run again (its own trade of detection against false alarms), so that the fused detector can be
compared with the cascade alone at the same false-alarm rate [-]."""


def _cascade_warnings(job: tuple[str, str | None, float]) -> np.ndarray:
    """The cascade's warnings on one cached episode with its peak threshold set to ``t``."""
    from ua_sumo.detect.default import load_default
    from ua_sumo.detect.online import detect_trace

    path, weights, t = job
    model, _ = load_default(weights)
    model = replace(model, peak=model.peak.with_threshold(t))
    frame = pd.read_parquet(path)
    steps = round(model.features.point_interval_s / STEP_S)
    return detect_trace(frame, _oversampled(frame), model, "seqdet", steps)[
        "seqdet_warning"
    ].to_numpy(bool)


def add_cascade_front(
    episodes: Sequence[Episode], paths: Sequence[Path], weights: str | None, workers: int
) -> list[tuple[float, str]]:
    """The cascade rerun (offline, exactly its online chain, hold-off included) at each
    threshold of ``CASCADE_PEAK_GRID`` above its own: warnings under ``seqdet@<t>``. Returns
    (threshold, key) in rising order, the shipped threshold (key ``seqdet``) first."""
    from ua_sumo.detect.default import load_default

    base = load_default(weights)[0].peak.threshold
    ts = [t for t in CASCADE_PEAK_GRID if t > base]
    jobs = [(str(p), weights, t) for t in ts for p in paths]
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            results = list(pool.map(_cascade_warnings, jobs, chunksize=4))
    else:
        results = [_cascade_warnings(j) for j in jobs]
    it = iter(results)
    for t in ts:
        for ep in episodes:
            ep.warnings[f"seqdet@{t:g}"] = next(it)
    return [(base, "seqdet"), *((t, f"seqdet@{t:g}") for t in ts)]


def match_false_alarms(
    train: Sequence[Episode], front: Sequence[tuple[float, str]], budget_per_h: float
) -> tuple[float, str]:
    """The lowest threshold of the cascade's ``front`` whose false alarms per hour on ``train``
    stay within ``budget_per_h``; the highest threshold when none does."""
    for t, key in front:
        if warning_fa_per_h(train, key) <= budget_per_h:
            return t, key
    return front[-1]


def warning_fa_per_h(episodes: Sequence[Episode], key: str) -> float:
    """False-alarm events per hour of normal rows of detector ``key``'s warnings."""
    return _fa_per_h(episodes, [ep.warnings[key] for ep in episodes])


def _fa_per_h(episodes: Sequence[Episode], warnings: Sequence[np.ndarray]) -> float:
    """False-alarm events per hour of normal rows (UA and its grace left out), one warning
    array per episode."""
    g = round(GRACE_S / STEP_S)
    n_fa, steps = 0, 0
    for ep, w in zip(episodes, warnings, strict=True):
        ua = ep.ua
        grace = grace_mask(ua, g)
        n_fa += false_alarm_events(ua, w, grace)
        steps += int(np.sum(~ua & ~grace))
    return n_fa / (steps * STEP_S / 3600.0) if steps else math.nan


def _held(values: np.ndarray, decided: np.ndarray) -> np.ndarray:
    out = np.zeros(len(values))
    last = 0.0
    for i, (v, d) in enumerate(zip(values, decided, strict=True)):
        if d:
            last = v if math.isfinite(v) else 0.0
        out[i] = last
    return out


def fa_rate(episodes: Sequence[Episode], score_key: str, threshold: float) -> float:
    """False-alarm events per hour with warnings where the score reaches ``threshold``."""
    return _fa_per_h(episodes, [ep.scores[score_key] >= threshold for ep in episodes])


def choose_threshold(episodes: Sequence[Episode], key: str, grid: np.ndarray) -> float:
    """Lowest threshold of ``grid`` within the false-alarm budget on ``episodes``."""
    for t in np.sort(grid):
        if fa_rate(episodes, key, t) <= FA_BUDGET_PER_H:
            return float(t)
    return float(np.max(grid))


def _plot_time(ep: Episode, path: Path, title: str, threshold: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f, t = ep.frame, ep.time_s
    fig, ax = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    ua = ep.ua
    for a in ax:
        for lo, hi in _runs(ua):
            a.axvspan(t[lo], t[hi - 1], color="tab:red", alpha=0.15, lw=0)
    ax[0].plot(t, f["speed_mps"], lw=1)
    ax[0].set_ylabel("speed [m/s]")
    ax[1].plot(t, f["mbdet_dfx_m"], lw=1, label="D_fx (car - copy)")
    ax[1].plot(t, f["mbdet_dfy_m"], lw=1, label="D_fy")
    ax[1].set_ylabel("[m]")
    ax[1].legend(loc="upper left", fontsize=8)
    ax[2].plot(t, f["mbdet_q"], lw=1.2, color="tab:purple")
    ax[2].set_ylabel("aggressiveness q")
    ax[3].plot(t, f["mbdet_value"], lw=1, label="detector value (3.35)")
    ax[3].axhline(threshold, color="k", ls="--", lw=0.8, label=f"threshold {threshold:g}")
    ax[3].set_ylabel("[m]")
    ax[3].legend(loc="upper left", fontsize=8)
    ax[3].set_xlabel("time [s] (red: UA active)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    from ua_sumo.detect.metrics import event_runs

    return event_runs(mask)


def _plot_distributions(episodes: Sequence[Episode], path: Path) -> dict[str, float]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ua_sumo.detect.metrics import threshold_curves

    ua = np.concatenate([e.ua for e in episodes])
    val = np.concatenate([e.frame["mbdet_value"].to_numpy(float) for e in episodes])
    sc = np.concatenate([e.scores["mbdet"] for e in episodes])
    trial = np.concatenate([np.full(len(e.ua), i) for i, e in enumerate(episodes)])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    bins = np.linspace(0, max(np.quantile(val, 0.995), 1.0), 60)
    for rows, lab in ((~ua, "normal rows"), (ua, "UA rows")):
        if rows.any():  # an empty density histogram divides by zero
            ax[0].hist(val[rows], bins, density=True, alpha=0.6, label=lab)
    ax[0].set_xlabel("detector value (3.35) [m]")
    ax[0].set_ylabel("density")
    ax[0].legend()
    aucs = {}
    grid = np.quantile(sc, np.linspace(0, 1, 80))
    labels = (("mbdet_printed", "model-based, PID as printed"),
              ("mbdet_symmetric", "model-based, symmetric"), ("mbdet", "model-based (default)"),
              ("seqdet", "cascade"), ("fused_gate", "fused: gate"),
              ("fused_logistic", "fused: logistic"))  # fmt: skip
    for key, lab in labels:
        if key not in episodes[0].scores:
            continue
        s = np.concatenate([e.scores[key] for e in episodes])
        g = np.unique(np.quantile(s, np.linspace(0, 1, 80)))
        c = threshold_curves(ua, s, g, trial)
        aucs[key] = c.roc_auc
        ax[1].plot(c.fpr, c.tpr, label=f"{lab} (AUC {c.roc_auc:.2f})")
    del grid
    ax[1].plot([0, 1], [0, 1], "k:", lw=0.8)
    ax[1].set_xlabel("false-positive rate (rows)")
    ax[1].set_ylabel("true-positive rate (rows)")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return aucs


def _fmt_scores(sc: Scores) -> str:
    from ua_sumo.detect.metrics import wilson_interval

    lo, hi = wilson_interval(sc.n_detected, sc.n_events)
    plo, phi = wilson_interval(sc.n_detected, sc.n_detected + sc.n_false_alarms)
    flo, fhi = sc.fa_interval()
    med, rlo, rhi = sc.reaction_s
    return (
        f"{sc.n_detected}/{sc.n_events} = {sc.detection_rate:.2f} [{lo:.2f}, {hi:.2f}] | "
        f"{sc.precision:.2f} [{plo:.2f}, {phi:.2f}] | "
        f"{med:.2f} [{rlo:.2f}, {rhi:.2f}] | "
        f"{sc.n_false_alarms} in {sc.normal_h:.2f} h = {sc.fa_per_h:.1f} [{flo:.1f}, {fhi:.1f}]"
    )


HEADER = ("| set | detector | events detected = DR [95 % CI] | precision [CI] | "
          "median reaction [s] [CI] | false alarms in normal driving = per h [CI] |\n"
          "|---|---|---|---|---|---|\n")  # fmt: skip


def _set_warnings(episodes: Sequence[Episode], key: str, threshold: float) -> None:
    for ep in episodes:
        ep.warnings[key] = ep.scores[key] >= threshold


def _fusion_candidates(train: Sequence[Episode]) -> dict[str, object]:
    """Fit the two combiners on the training episodes (``fused_*`` scores on every episode)."""
    from ua_sumo.detect.fusion import FusionParams, fit_logistic

    feats = np.concatenate([
        np.column_stack([e.scores["seqdet"], _held(e.frame["seqdet_warning"].to_numpy(float),
                         e.frame["seqdet_decided"].to_numpy(bool)), e.scores["mbdet"],
                         e.frame["mbdet_q"].to_numpy(float)])
        for e in train
    ])  # fmt: skip
    ua = np.concatenate([e.ua for e in train])
    coef = fit_logistic(feats, ua)
    return {"logistic": FusionParams(kind="logistic", coef=coef), "gate": FusionParams()}


def _merit(sc: Scores) -> float:
    """What the combiners are chosen by: event DR minus false alarms per hour / 100."""
    dr = sc.detection_rate if math.isfinite(sc.detection_rate) else 0.0
    fa = sc.fa_per_h if math.isfinite(sc.fa_per_h) else 0.0
    return dr - fa / 100.0


def _choose_gate(train: Sequence[Episode], base, t_mb: float, rng: np.random.Generator):
    """The gate's confirmation level, memory and solo level chosen on the training episodes
    (by ``_merit``); solo at twice the model's threshold is in effect no solo branch."""
    from dataclasses import replace as dc_replace

    best, best_m = base, -math.inf
    for gate_m in (0.5, 1.0, 2.0, 4.0):
        for hold_s in (1.0, 3.0):
            for solo in (t_mb, 2.0 * t_mb):
                fp = dc_replace(base, gate_m=gate_m, hold_s=hold_s, solo_m=solo)
                m = _merit(_train_score(train, fp, rng))
                if m > best_m:
                    best, best_m = fp, m
    return best


def _apply_fusion(episodes: Sequence[Episode], params, key: str) -> None:
    from ua_sumo.detect.fusion import fuse_columns

    for ep in episodes:
        cols = fuse_columns(ep.frame, params, name=key)
        ep.scores[key] = cols[f"{key}_score"].to_numpy(float)
        ep.warnings[key] = cols[f"{key}_warning"].to_numpy(bool)


def mb_variants() -> dict:
    """The other readings of the model-based detector scored beside the default (key: label,
    params)."""
    from ua_sumo.detect.model_based import ModelBasedParams
    from ua_sumo.detect.rational import RationalParams

    return {
        "mbdet_printed": ("model-based, copy's PID carried over its resets (as printed)",
                          ModelBasedParams(bumpless_reset=False)),
        "mbdet_t0": ("model-based, eq. 3.9's 3-s headway (no estimate of the driver's)",
                     ModelBasedParams(rational=RationalParams(headway=None))),
        "mbdet_switch": ("model-based, the ACC's PID jumping at its mode switches",
                         ModelBasedParams(rational=RationalParams(bumpless_mode_switch=False))),
        "mbdet_symmetric": ("model-based, symmetric value of 3.35 with w2 = 1",
                            ModelBasedParams(forward_only=False, w2_per_m2=1.0)),
        "mbdet_speed": ("model-based, speed error D_v while the car leads (our addition)",
                        ModelBasedParams(score_kind="speed")),
    }  # fmt: skip


def _is_speed(params) -> bool:
    return params is not None and params.score_kind == "speed"


def _train_score(train: Sequence[Episode], params, rng: np.random.Generator) -> Scores:
    _apply_fusion(train, params, "fused_fit")
    return score_detector(train, "fused_fit", rng)


def _counts(ep: Episode, key: str) -> tuple[int, int, int, float]:
    """(UA events, detected, false-alarm events, normal hours) of one episode."""
    from ua_sumo.detect.metrics import event_score

    ua, w = ep.ua, ep.warnings[key]
    grace = grace_mask(ua, round(GRACE_S / STEP_S))
    e = event_score(ua, w)
    return (e.n_error, e.n_detected, false_alarm_events(ua, w, grace),
            float(np.sum(~ua & ~grace)) * STEP_S / 3600.0)  # fmt: skip


def paired_gain(
    episodes: Sequence[Episode], a: str, b: str, rng: np.random.Generator, n_boot: int = 4000
) -> dict[str, tuple[float, float, float]]:
    """Detection rate and false alarms per hour of detector ``a`` minus those of ``b`` on the
    same episodes, each with a 95 % bootstrap interval (episodes resampled, pairs kept)."""
    ca = np.array([_counts(e, a) for e in episodes], float)
    cb = np.array([_counts(e, b) for e in episodes], float)

    def diffs(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ev = ca[idx, 0].sum(axis=-1)
        h = ca[idx, 3].sum(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            dr = (ca[idx, 1].sum(axis=-1) - cb[idx, 1].sum(axis=-1)) / ev
            fa = (ca[idx, 2].sum(axis=-1) - cb[idx, 2].sum(axis=-1)) / h
        return dr, fa

    dr0, fa0 = diffs(np.arange(len(episodes)))
    boot = rng.integers(0, len(episodes), size=(n_boot, len(episodes)))
    dr, fa = diffs(boot)
    out = {}
    for name, point, dist in (("dr", dr0, dr), ("fa_per_h", fa0, fa)):
        lo, hi = np.nanquantile(dist, [0.025, 0.975]) if np.isfinite(dist).any() else (np.nan,) * 2
        out[name] = (float(point), float(lo), float(hi))
    return out


def _miss_text(test: Sequence[Episode], thresholds: dict[str, float]) -> list[str]:
    """Why the model-based detector misses: every UA event's peak value against its
    held-out threshold, the sign of D_fx at the peak, the driver's answer, and ex under UA
    against ex in normal driving."""
    from ua_sumo.detect.metrics import event_runs

    rows = []
    ex_ua, ex_normal = [], []
    for ep in test:
        f, ua = ep.frame, ep.ua
        value = f["mbdet_value"].to_numpy(float)
        dfx = f["mbdet_dfx_m"].to_numpy(float)
        reaction = f["driver_reaction"].to_numpy() if "driver_reaction" in f else None
        for lo, hi in event_runs(ua):
            k = lo + int(np.argmax(value[lo:hi]))
            answered = reaction is not None and bool(np.any(reaction[lo:hi] != "normal"))
            rows.append((value[k], dfx[k], thresholds[ep.spec.road], answered,
                         float(f["accel_pedal_cmd"].iloc[lo:hi].mean()),
                         float(f["brake_pedal_cmd"].iloc[lo:hi].max())))  # fmt: skip
        ends = np.nonzero(f["mbdet_window_end"].to_numpy(bool))[0]
        ex = f["mbdet_ex_m"].to_numpy(float)
        for a, b in zip(ends[:-1], ends[1:], strict=True):
            (ex_ua if ua[a:b].any() else ex_normal).append(ex[b])
    if not rows:
        return []
    r = np.array(rows, float)
    hit = r[:, 0] >= r[:, 2]
    behind = r[:, 1] < 0
    ans = r[:, 3] > 0
    ratio = np.median(r[:, 0] / r[:, 2])

    def q(v) -> str:
        v = np.abs(np.asarray(v, float))
        if not len(v):
            return "-"
        return " / ".join(f"{x:.2f}" for x in np.quantile(v, [0.5, 0.9, 0.99]))

    return [
        "## Why the model-based detector misses UA events (held-out thresholds)", "",
        f"Over {len(r)} UA events: the peak detector value inside the event reaches the "
        f"threshold in {int(hit.sum())}; the median peak is {ratio:.2f} of the threshold. "
        f"At the peak the car is behind the copy (D_fx < 0) in {int(behind.sum())} events: "
        "the driver's answer (lifting off, braking) moves it more than the UA does. The driver "
        f"answered (noticed, shock or braking) in {int(ans.sum())} events; mean accelerator "
        f"pedal during the events {np.mean(r[:, 4]):.2f}, largest brake pedal "
        f"{np.median(r[:, 5]):.2f} (median over events).", "",
        "| events | detected | missed |", "|---|---|---|",
        f"| driver answered ({int(ans.sum())}) | {int((hit & ans).sum())} | "
        f"{int((~hit & ans).sum())} |",
        f"| driver did not answer ({int((~ans).sum())}) | {int((hit & ~ans).sum())} | "
        f"{int((~hit & ~ans).sum())} |", "",
        f"|ex| at the end of a 3-s window (eq. 3.32), median / 90th / 99th percentile: "
        f"windows touching UA {q(ex_ua)} m ({len(ex_ua)} windows), normal windows "
        f"{q(ex_normal)} m ({len(ex_normal)}). The windows' mean error under UA is of the "
        "size of normal driving's: the human's own speed changes (a rational copy that holds "
        "its desired speed does not follow them) and the human's answer to UA give position "
        "errors of the same few metres within one 3-s window.", "",
    ]  # fmt: skip


FOLLOW_BELOW_S = 3.5
"""A window counts as car following when the car's median time headway to its sensed own-lane
leader is below this (the copy's ACC leaves following above t0 + t_eps = 3.5 s) [s]."""
LATERAL_DFY_M = 1.0
"""A window counts as a lateral disagreement when |D_fy| passes this in it (a lane change of
the car or the copy that the other does not make, or the copy's manoeuvre) [m]."""
BIG_SCORE_M = 5.0
"""Peak score of a normal window counted as large (about half the threshold) [m]."""


def ua_free_windows(frame: pd.DataFrame, grace_steps: int) -> list[tuple[int, int]]:
    """The detector's closed 3-s windows (rows a+1..b) with no UA and no grace in them."""
    ua = frame["ua_active"].to_numpy(bool)
    bad = ua | grace_mask(ua, grace_steps)
    ends = np.nonzero(frame["mbdet_window_end"].to_numpy(bool))[0]
    return [(a, b) for a, b in zip(ends[:-1], ends[1:], strict=True) if not bad[a : b + 1].any()]


def window_classes(frame: pd.DataFrame, grace_steps: int) -> pd.DataFrame:
    """The UA-free windows (``ua_free_windows``), each with |ex| at its end (eq. 3.32), its
    peak score and its kind: ``lateral`` (|D_fy| passes ``LATERAL_DFY_M``), else ``following``
    (median sensed headway below ``FOLLOW_BELOW_S``), else ``free``. Reads the detector's own
    columns and the measured speed."""
    dfy = np.abs(frame["mbdet_dfy_m"].to_numpy(float))
    score = frame["mbdet_score"].to_numpy(float)
    ex = frame["mbdet_ex_m"].to_numpy(float)
    p = "mbdet_sense"
    own = frame[f"{p}_leader_valid"].to_numpy(bool) & (
        frame[f"{p}_leader_lane"].to_numpy() == frame[f"{p}_ego_lane"].to_numpy()
    )
    speed = np.maximum(frame["meas_speed_mps"].to_numpy(float), 1.0)
    th = np.where(own, frame[f"{p}_leader_range_m"].to_numpy(float) / speed, np.inf)
    rows = []
    for a, b in ua_free_windows(frame, grace_steps):
        if dfy[a + 1 : b + 1].max() > LATERAL_DFY_M:
            kind = "lateral"
        elif np.median(th[a + 1 : b + 1]) < FOLLOW_BELOW_S:
            kind = "following"
        else:
            kind = "free"
        rows.append((kind, abs(ex[b]), score[a + 1 : b + 1].max()))
    return pd.DataFrame(rows, columns=["kind", "abs_ex_m", "peak_score_m"])


def _normal_error_text(test: Sequence[Episode], variants: dict) -> list[str]:
    """Where the model-based error of normal driving comes from, by kind of window; and how
    many normal windows reach a large score with each reading."""
    g = round(GRACE_S / STEP_S)
    w = pd.concat([window_classes(e.frame, g) for e in test], ignore_index=True)
    if w.empty:
        return []
    total = w.abs_ex_m.sum()
    out = [
        "## Where the error of normal driving comes from", "",
        f"UA-free 3-s windows of every case ({len(w)}), by kind: `lateral`, |D_fy| passes "
        f"{LATERAL_DFY_M:g} m (a lane change of the car or the copy that the other does not "
        f"make, or the copy's manoeuvre); `following`, the car's median headway to its sensed "
        f"leader below {FOLLOW_BELOW_S:g} s; `free`, the rest.", "",
        f"| kind | windows | median abs(ex) [m] | 90th pct [m] | share of the summed abs(ex) | "
        f"windows with a peak score >= {BIG_SCORE_M:g} m |", "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for kind in ("lateral", "following", "free"):
        k = w[w.kind == kind]
        if len(k):
            out.append(
                f"| {kind} | {len(k)} | {k.abs_ex_m.median():.2f} | "
                f"{k.abs_ex_m.quantile(0.9):.2f} | {k.abs_ex_m.sum() / total:.2f} | "
                f"{int((k.peak_score_m >= BIG_SCORE_M).sum())} |"
            )
    counts = []
    for key, (label, params) in {"mbdet": ("default", None), **variants}.items():
        if _is_speed(params):
            continue  # a score in m/s: its windows are not comparable
        n = 0
        for e in test:
            sc = e.scores[key]
            n += sum(sc[a + 1 : b + 1].max() >= BIG_SCORE_M for a, b in ua_free_windows(e.frame, g))
        counts.append(f"{label} {n}")
    out += ["", f"UA-free windows with a peak score >= {BIG_SCORE_M:g} m, by reading: "
            + ", ".join(counts) + ".", ""]  # fmt: skip
    return out


HARD_CASES = (("careful", "careful braking during UA"),
              ("pattern", "sudden pattern changes (gas ramps), normal driving"),
              ("gas_increasing", "UA while the gas pedal rises"))  # fmt: skip


def _hard_cases_text(test: Sequence[Episode], rng, names: dict[str, str]) -> list[str]:
    """Item 4: the three hard cases, each detector on its held-out episodes."""
    out = ["## The hard cases (item 4), held-out roads", "", HEADER.rstrip("\n")]
    for case, label in HARD_CASES:
        eps = [e for e in test if e.spec.case == case]
        for k in ("mbdet", "seqdet", "seqdet_matched", "fused_gate", "fused_chosen"):
            if eps and k in eps[0].warnings:
                out.append(f"| {label} | {names[k]} | {_fmt_scores(score_detector(eps, k, rng))} |")
    return [*out, ""]


def analyse(
    specs: Sequence[Spec],
    paths: Sequence[Path],
    out: Path,
    cascade: str | None,
    quick: bool,
    workers: int = 1,
) -> None:
    """Figures, tables and REPORT.md from the cached episodes."""
    from dataclasses import replace as dc_replace

    rng = np.random.default_rng(0)
    from ua_sumo.detect.model_based import ModelBasedParams, detect_trace

    episodes = load_episodes(specs, paths)
    variants = mb_variants()
    for ep in episodes:
        # Offline on the recorded sensed inputs (identical to online): the default detector
        # (its columns replace the recorded ones), then the other readings of mb_variants().
        cols = detect_trace(ep.frame, ModelBasedParams())
        for c in cols.columns:
            ep.frame[c] = cols[c].to_numpy()
        ep.scores["mbdet"] = cols["mbdet_score"].to_numpy(float)
        for key, (_, params) in variants.items():
            ep.scores[key] = detect_trace(ep.frame, params)["mbdet_score"].to_numpy(float)
    card = add_cascade(episodes, cascade)
    has_cascade = card is not None
    front = add_cascade_front(episodes, paths, cascade, workers) if has_cascade else []
    by_case: dict[str, list[Episode]] = {}
    for ep in episodes:
        by_case.setdefault(ep.spec.case, []).append(ep)
    roads = sorted({e.spec.road for e in episodes})
    mb_grid = np.arange(0.5, 30.01, 0.25)
    speed_grid = np.arange(0.05, 10.01, 0.05)  # m/s, for the speed score
    unit = {k: "m/s" if _is_speed(prm) else "m" for k, (_, prm) in variants.items()}
    unit["mbdet"] = "m"
    lines = ["# The model-based UA detector (chapter 3) and the fused detector", ""]
    lines += [
        f"Regenerate: `python -m ua_sumo.detect.model_report{' --quick' if quick else ''}`. "
        f"{len(episodes)} SUMO episodes (human driver, full vehicle, traffic), cases:",
        "",
    ]
    for name, c in cases().items():
        if name in by_case:
            n = len(by_case[name])
            dur = sum(e.time_s[-1] for e in by_case[name]) / 60.0
            lines.append(f"- `{name}`: {c.doc}; {n} episodes, {dur:.1f} min")
    if card is not None:
        source = "the shipped weights" if cascade is None else "the weights given by --cascade"
        lines += ["", f"Cascade: {source}, trained on data set `{card.get('data', '?')}` "
                  f"(seed {card.get('seed', '?')}, {card.get('rows_per_point', '?')} rows per "
                  "point); run offline on the recorded oversampled channels."]  # fmt: skip
    lines += ["", "The dissertation gives no numbers for this detector (section 3.5 shows four "
              "single runs, Fig. 3.19-3.22, and describes them); what it says is beside ours in "
              "the section on the figures.", ""]  # fmt: skip

    # Thresholds and the fusion fitted on the other roads, evaluated on the held-out one.
    held: dict[str, list[Episode]] = {}
    mb_keys = [*variants, "mbdet"]
    chosen: dict[str, list[float]] = {k: [] for k in mb_keys}
    fusion_choice: dict[str, list] = {}
    for r in roads:
        train = [e for e in episodes if e.spec.road != r] or episodes
        test = [e for e in episodes if e.spec.road == r]
        for key in mb_keys:
            grid = speed_grid if unit[key] == "m/s" else mb_grid
            chosen[key].append(choose_threshold(train, key, grid))
            _set_warnings(test, key, chosen[key][-1])
        t_mb = chosen["mbdet"][-1]
        if has_cascade:
            fits = _fusion_candidates(train)
            for kind, fp in fits.items():
                if kind == "gate":
                    fp = _choose_gate(train, fp, t_mb, rng)
                else:
                    # Fitted under its own key: a held-out road's fused_* columns must not be
                    # overwritten when that road trains a later fold.
                    _apply_fusion(train, fp, "fused_fit")
                    grid = np.linspace(0.05, 0.999, 120)
                    th = choose_threshold(train, "fused_fit", grid)
                    fp = dc_replace(fp, threshold=th)
                fusion_choice.setdefault(kind, []).append(fp)
                _apply_fusion(test, fp, f"fused_{kind}")
            # The combiner of this fold chosen on its training roads, by _merit.
            best = max(fits, key=lambda k: _merit(_train_score(train, fusion_choice[k][-1], rng)))
            fusion_choice.setdefault("chosen", []).append(best)
            _apply_fusion(test, fusion_choice[best][-1], "fused_chosen")
            # The cascade alone at the gate's false-alarm rate on the same training roads: a
            # fusion gains only if it detects more than this, not more than the cascade at its
            # own (higher) false-alarm rate.
            _apply_fusion(train, fusion_choice["gate"][-1], "fused_fit")
            t_match, key = match_false_alarms(train, front, warning_fa_per_h(train, "fused_fit"))
            fusion_choice.setdefault("matched", []).append(t_match)
            for ep in test:
                ep.warnings["seqdet_matched"] = ep.warnings[key]
        held[r] = test
    test_all = [e for r in roads for e in held[r]]
    keys = [*mb_keys]
    keys += (["seqdet", "seqdet_matched", "fused_gate", "fused_logistic", "fused_chosen"]
             if has_cascade else [])  # fmt: skip
    names = {"mbdet": "model-based (default)", "seqdet": "cascade (2.4.4)",
             "seqdet_matched": "cascade at the gate's false-alarm rate",
             "fused_gate": "fused: gate", "fused_logistic": "fused: logistic",
             "fused_chosen": "fused: combiner chosen per fold"}  # fmt: skip
    names.update({k: label for k, (label, _) in variants.items()})

    # Figures 3.19-3.22.
    lines += ["## Figures 3.19-3.22 regenerated", ""]
    t_show = float(np.median(chosen["mbdet"]))
    for case, fig, said in (
        ("normal", "3.19", "aggressiveness stays low, detector curve relatively flat"),
        ("ua3", "3.20", "aggressiveness keeps increasing and reaches a big value before it "
         "decays; detector values relatively high when UA occurs"),
        ("ua7", "3.21", "the relationship between errors and detector values is more obvious"),
        ("ua7_poor", "3.22", "a driver who could not control the car well: aggressiveness much "
         "higher than in the first 7-s test"),
    ):  # fmt: skip
        if case not in by_case:
            continue
        ep = by_case[case][0]
        png = out / f"fig_{fig.replace('.', '_')}_{case}.png"
        _plot_time(ep, png, f"{case} ({ep.spec.road}): cf. Fig. {fig}", t_show)
        f = ep.frame
        lines += [
            f"### Fig. {fig}: {cases()[case].doc}", "",
            f"![{case}]({png.name})", "",
            f"Dissertation: {said}. Ours ({ep.spec.road}): q in [{f.mbdet_q.min():.2f}, "
            f"{f.mbdet_q.max():.2f}], detector value median {f.mbdet_value.median():.2f} m, "
            f"99th percentile {f.mbdet_value.quantile(0.99):.2f} m"
            + (f", under UA median {f.mbdet_value[ep.ua].median():.2f} m" if ep.ua.any() else "")
            + ".", "",
        ]  # fmt: skip
    for case, key in (("ua7", "ua7_poor"),):
        if case in by_case and key in by_case:
            qa = np.mean([e.frame.mbdet_q.max() for e in by_case[case]])
            qb = np.mean([e.frame.mbdet_q.max() for e in by_case[key]])
            lines += [f"Peak q, mean over episodes: `{case}` {qa:.2f}, `{key}` {qb:.2f}.", ""]

    # Distributions and ROC.
    aucs = _plot_distributions(test_all, out / "distributions_roc.png")
    lines += ["## Distributions and ROC (held-out roads, all cases)", "",
              "![distributions and ROC](distributions_roc.png)", "",
              "Row-wise ROC AUC: " + ", ".join(f"{names.get(k, k)} {v:.3f}"
                                              for k, v in aucs.items()), ""]  # fmt: skip

    # Event metrics per case, held-out.
    lines += [
        "## Event detection at the chosen thresholds (each road held out in turn)", "",
        f"Thresholds: the lowest with at most {FA_BUDGET_PER_H:g} false-alarm events per hour "
        "on the other two roads' normal rows (UA-free rows of every case, minus "
        f"{GRACE_S:g} s after each UA event). Model-based thresholds chosen (road held out: "
        + ", ".join(roads) + "): default " + ", ".join(f"{t:g} m" for t in chosen["mbdet"])
        + "".join(f"; {variants[k][0]} " + ", ".join(f"{t:g} {unit[k]}" for t in chosen[k])
                  for k in variants)
        + ". The cascade keeps its own trained thresholds. A false alarm is a run of "
        "warning rows; DR counts an event detected when a warning falls inside it (2.18); "
        "precision = detected / (detected + false-alarm runs); reaction time (2.30).", "",
    ]  # fmt: skip
    lines.append(HEADER.rstrip("\n"))
    groups = [("all cases", test_all)] + [(c, [e for e in test_all if e.spec.case == c])
                                           for c in cases() if c in by_case]  # fmt: skip
    for label, eps in groups:
        for k in keys:
            if not eps or k not in eps[0].warnings:
                continue
            sc = score_detector(eps, k, rng)
            lines.append(f"| {label} | {names[k]} | {_fmt_scores(sc)} |")
    lines.append("")
    lines += _miss_text(test_all, dict(zip(roads, chosen["mbdet"], strict=True)))
    lines += _normal_error_text(test_all, variants)
    if has_cascade:
        lines += _hard_cases_text(test_all, rng, names)
        lines += _fusion_text(test_all, fusion_choice, rng, names)
        lines += _front_text(test_all, front, out / "cascade_front.png", rng)
    lines += _cost_text(measure_cost(1 if quick else 3, 5.0 if quick else 10.0))
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")


def _front_text(
    test_all: Sequence[Episode],
    front: Sequence[tuple[float, str]],
    png: Path,
    rng: np.random.Generator,
) -> list[str]:
    """The cascade's detection against its false alarms over its peak threshold on the held-out
    roads, with the fused detectors' points beside it (table and plot)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = ["## The cascade's own trade of detection against false alarms", "",
           "The cascade rerun offline (its exact online chain, hold-off included) with its "
           "peak classifier's threshold raised, pooled over the held-out roads. A fused point "
           "above this curve detects more than the cascade alone at its false-alarm rate.", "",
           HEADER.rstrip("\n")]  # fmt: skip
    pts = []
    for t, key in front:
        sc = score_detector(test_all, key, rng)
        pts.append((sc.fa_per_h, sc.detection_rate))
        out.append(f"| peak threshold {t:.3f} | cascade | {_fmt_scores(sc)} |")
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(*zip(*pts, strict=True), "o-", label="cascade over its peak threshold")
    for key, mark in (("fused_gate", "s"), ("fused_logistic", "^"), ("mbdet", "x")):
        if key in test_all[0].warnings:
            sc = score_detector(test_all, key, rng)
            ax.plot(sc.fa_per_h, sc.detection_rate, mark, ms=9, label=key)
    ax.set_xlabel("false alarms per hour of normal driving")
    ax.set_ylabel("event detection rate (2.18)")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [*out, "", f"![cascade front]({png.name})", ""]


def _fusion_text(test_all, fusion_choice, rng, names) -> list[str]:
    out = ["## Fusion: which combiner, and its gain", ""]
    kinds = ("seqdet", "seqdet_matched", "mbdet", "fused_gate", "fused_logistic", "fused_chosen")
    res = {k: score_detector(test_all, k, rng) for k in kinds}
    for k, v in res.items():
        out.append(f"- {names[k]}: DR {v.detection_rate:.2f}, false alarms {v.fa_per_h:.1f}/h, "
                   f"precision {v.precision:.2f}")  # fmt: skip
    picks = fusion_choice.get("chosen", [])
    if picks:
        out.append(f"- combiner chosen on each fold's training roads (by DR - FA/h/100): "
                   f"{', '.join(picks)}")  # fmt: skip
    for fp in fusion_choice.get("gate", []):
        out.append(f"- gate chosen on the training roads: gate_m {fp.gate_m:g} m, hold_s "
                   f"{fp.hold_s:g} s, solo_m {fp.solo_m:g} m")  # fmt: skip
    matched = fusion_choice.get("matched", [])
    if matched:
        out.append("- the cascade's peak threshold matching the gate's false alarms on each "
                   f"fold's training roads: {', '.join(f'{t:.3f}' for t in matched)}")  # fmt: skip
    coefs = [fp.coef for fp in fusion_choice.get("logistic", [])]
    if coefs:
        mean = np.mean(np.array(coefs), axis=0)
        out.append(f"- logistic coefficients (b0, s_c, w_c, s_m, q), mean over the three fits: "
                   f"{', '.join(f'{c:.2f}' for c in mean)}")  # fmt: skip
    out += ["", "Gain over each detector alone on the held-out roads (paired bootstrap over "
            "episodes, 95 %):", "", "| fused | against | DR gain [CI] | false alarms/h gain [CI] |",
            "|---|---|---|---|"]  # fmt: skip
    for a in ("fused_gate", "fused_logistic", "fused_chosen"):
        for b in ("seqdet", "seqdet_matched", "mbdet"):
            g = paired_gain(test_all, a, b, rng)
            (d, dlo, dhi), (f, flo, fhi) = g["dr"], g["fa_per_h"]
            out.append(f"| {names[a]} | {names[b]} | {d:+.2f} [{dlo:+.2f}, {dhi:+.2f}] | "
                       f"{f:+.1f} [{flo:+.1f}, {fhi:+.1f}] |")  # fmt: skip
    return [*out, ""]


def measure_cost(rounds: int = 3, seconds: float = 20.0) -> dict[str, float]:
    """Median microseconds per 50 Hz step of the loop's phases with the model-based detector
    online: the human driver on the full vehicle behind a lead on the scripted road (no SUMO),
    ``rounds`` interleaved runs. Returns the medians of the detector, driver and plant phases."""
    from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams
    from ua_sumo.sensors.suite import SensorSuite
    from ua_sumo.signals import EgoPose
    from ua_sumo.sim.episode import make_driver
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.scripted import LeadTraceWorld
    from ua_sumo.vehicle import make_plant

    n = round(seconds / STEP_S)
    t = np.arange(n + 1) * STEP_S
    v = 24.0 + 3.0 * np.sin(2.0 * math.pi * t / 15.0)
    x = 80.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * STEP_S)])
    phases: dict[str, list[float]] = {"detectors": [], "driver": [], "plant": []}
    for r in range(rounds):
        world = LeadTraceWorld(x, v, 4.5, STEP_S)
        suite = SensorSuite()
        suite.reset(np.random.default_rng(r))
        det = ModelBasedDetector(ModelBasedParams())
        det.reset(np.random.default_rng(r))
        driver = make_driver("human", np.random.default_rng(r))
        start = EgoPose(20.0, world.road.lane_lateral_m(0), 0.0, 24.0)
        stack = EgoStack("ego", make_plant("vehicle"), driver, start, sensors=suite,
                         detectors=(det,))  # fmt: skip
        start_egos(world, [stack])
        res = run_loop(world, [stack], n, (), stop_on_collision=False, profile=True)
        for k in phases:
            phases[k].append(res.phase_s[k] / res.steps * 1e6)
    return {k: float(np.median(vals)) for k, vals in phases.items()}


def _cost_text(cost: dict[str, float] | None) -> list[str]:
    if cost is None:
        return []
    d, h, pl = cost["detectors"], cost["driver"], cost["plant"]
    return [
        "## Cost per 50 Hz step", "",
        f"Median of interleaved rounds (`measure_cost`), human driver on the full vehicle: "
        f"model-based detector {d:.0f} us, human driver {h:.0f} us, full-vehicle plant "
        f"{pl:.0f} us per step; the detector costs {d / h:.2f}x the driver and {d / pl:.2f}x "
        "the plant. Absolute figures are from a shared 2-core machine under load (ratios are "
        "the measure); the issue's target is 50 us on one core.", "",
    ]  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ua_sumo.detect.model_report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--out", default="outputs/model_based", help="report folder")
    ap.add_argument("--quick", action="store_true", help="two short episodes (a smoke test)")
    ap.add_argument("--workers", type=int, default=2, help="SUMO processes in parallel")
    ap.add_argument(
        "--episodes-per-case",
        type=int,
        default=1,
        help="episodes per case and road (normal driving: twice as many)",
    )
    ap.add_argument(
        "--cascade",
        default="",
        help="weights folder of the data-driven cascade (default: the shipped one)",
    )
    args = ap.parse_args(argv)
    if args.episodes_per_case < 1 or args.workers < 0:
        ap.error("--episodes-per-case must be >= 1 and --workers >= 0")
    out = Path(args.out)
    specs = plan(args.quick, args.episodes_per_case)
    print(f"model_report: {len(specs)} episodes into {out}", file=sys.stderr)
    paths = run_all(specs, out / "episodes", args.workers)
    analyse(specs, paths, out, args.cascade or None, quick=args.quick, workers=args.workers)
    print(f"model_report: wrote {out / 'REPORT.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
