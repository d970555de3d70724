"""Data cards: ``DATACARD.md`` and ``datacard.json``, computed from a data set's own files.

Everything on the card is read back from ``episodes/epNNNN.parquet`` (and the
``.oversampled.parquet`` beside them): trials, drivers, roads, time points and their interval,
UA events and points, fault kinds, collisions, columns with units. Nothing on it comes from the
configuration except the name and seed that the files' metadata also carry, so a card always
agrees with the files it sits beside. It holds no wall-clock time: the same data give the
same card, byte for byte.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ua_sumo.trace import COLUMNS, Column

SPLIT_COLUMNS: tuple[Column, ...] = (
    Column("trial_id", "i4", "-", "split unit: the trial (episode index)"),
    Column("driver_id", "i4", "-", "split unit: the simulated driver (population index)"),
    Column("road", "str", "-", "road design the trial drove on"),
)
"""Columns the experiment adds to an episode trace of a data set."""


def _registry() -> dict[str, Column]:
    from ua_sumo.datasets.car_following import CAR_FOLLOWING_COLUMNS

    reg = {c.name: c for c in COLUMNS}
    reg.update({c.name: c for c in SPLIT_COLUMNS})
    reg.update({c.name: c for c in CAR_FOLLOWING_COLUMNS})
    return reg


def _oversampled_unit(name: str, reg: dict[str, Column]) -> tuple[str, str]:
    base, _, k = name.rpartition("_os")
    unit = reg[f"meas_{base}"].unit if f"meas_{base}" in reg else "?"
    return unit, f"oversampled noisy {base}, sample {k} of the interval (oldest first)"


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of every run of true values."""
    padded = np.concatenate([[False], flags.astype(bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


DRIVER_MODEL_CHANGES: tuple[str, ...] = (
    "Automatic driver (Gipps + PID, section 2.2.5): brakes towards its Gipps reference as well "
    "as lifting off, with PID anti-windup and a pedal map taken from the car; before, it coasted "
    "far ahead of its reference and then braked at the ABS limit (case D hit the lead).",
    "Gipps law (eq. 1.1): the braking branch may brake harder than the comfortable B, up to "
    "the tyres' limit, when the leader brakes harder than expected.",
    "Human driver: its expectation of its own car (launch, creep, gears, grades, brakes) is "
    "measured on the plant it drives (ua_sumo.drivers.car_model), so it no longer notices UA "
    "at every launch of the full vehicle; brake hold at standstill; it pulls away only with "
    "room; pedal force and panic factor per driver.",
    "Human driver: braking for a leader (eq. 2.10 and the early braking) is held to 1.5 times the "
    "deceleration the kinematics need, and it keeps off the accelerator once a stop ahead "
    "needs braking (before: beyond -4 m/s^2 about 7 times per hour just before standstills "
    "behind a calm leader).",
    "Human driver population: desired time gap t0 of the ACC-like model drawn per driver "
    "around 1.4 s (1.1-2.5 s) after published headway data, instead of the three-second rule "
    "(median time gap while following: 2.9 s before).",
    "Human driver, lane changes: it keeps the other lane's leader in mind for 5 s when SUMO's "
    "neighbour search loses it, and puts off a return to the inner lane that asks to brake "
    "more than 1 m/s^2 beyond staying (before: returns towards slow cars SUMO had lost sight "
    "of for 0.1-4 s, then braking at about -4 m/s^2 to fit in behind them).",
    "Gearbox grade logic and the human driver on climbs: an upshift is refused while the next "
    "gear at full load would leave less than 0.2 m/s^2 over the road load, and the driver "
    "accelerates, and presses the accelerator, no further than 0.7 of the car's pull on its "
    "grade (before: the gearbox hunted 5-4-3-4-5 on 7 % climbs and the driver floored the "
    "pedal, about 200 full-throttle events per hour of normal driving in the simulator set).",
    "Vehicle: stops without acceleration spikes (largest one-step jump 8.97 -> 5.98 m/s^2, the "
    "tyres' spring) and no roll-back after a stop; on a grade with the brake released it rolls "
    "as physics says.",
)
"""What changed in normal driving since the data sets of the first landing (driver and vehicle
models); the card lists it so that a reader of a set knows which normal driving it holds. The
normal-driving check of the revision (``python -m ua_sumo.normal_driving``) measures these
models behind scripted leads; the card's own normal-driving figures are computed from the set."""

HARSH_DECEL_MPS2 = (4.0, 6.0)
"""Decelerations counted on the card, magnitudes [m/s^2]."""


def normal_driving_figures(frame: pd.DataFrame, dt_s: float) -> dict[str, float]:
    """Normal-driving figures of one trace over its fault-free time (no UA, no brake fault, the
    driver not reacting to a UA nor within 3 s after):
    hours, entries into decelerations beyond each of ``HARSH_DECEL_MPS2`` (all, and while the
    leader did not itself slow that hard over the previous 5 s), full-throttle entries
    (accelerator >= 0.9), and the time gaps while following (speed > 5 m/s, gap < 100 m)."""
    from ua_sumo.normal_driving import _entries

    free = ~frame["ua_active"].to_numpy(bool)
    if "brake_fault_active" in frame:
        free &= ~frame["brake_fault_active"].to_numpy(bool)
    if "driver_reaction" in frame:
        # The driver's answer to a UA it noticed (its hard braking) is no normal driving either,
        # nor the 3 s after it, while the foot comes off a brake pressed to the ABS limit.
        reacting = (frame["driver_reaction"].to_numpy() != "normal").astype(float)
        tail = np.convolve(reacting, np.ones(max(round(3.0 / dt_s), 1) + 1), mode="full")
        free &= tail[: reacting.size] == 0.0
    a = frame["accel_mps2"].to_numpy(float)
    v = frame["speed_mps"].to_numpy(float)
    gap_col = "leader_gap_m" if "leader_gap_m" in frame else "gap_m"
    lead_col = "leader_speed_mps" if "leader_speed_mps" in frame else "lead_speed_mps"
    gap = frame[gap_col].to_numpy(float) if gap_col in frame else np.full(a.size, np.nan)
    lead_v = frame[lead_col].to_numpy(float) if lead_col in frame else np.full(a.size, np.nan)
    # The leader's change of speed since the point before (a change of leader counts too).
    lead_a = np.concatenate([[np.nan], np.diff(lead_v) / dt_s])[: a.size]
    window = max(round(5.0 / dt_s), 1)
    out: dict[str, float] = {"hours": float(free.sum()) * dt_s / 3600.0}
    for level in HARSH_DECEL_MPS2:
        harsh_lead = np.nan_to_num(lead_a, nan=0.0) < -level
        recent = np.convolve(harsh_lead.astype(float), np.ones(window), mode="full")[: a.size]
        hard = (a < -level) & free
        out[f"brake_{level:.0f}"] = float(_entries(hard))
        out[f"brake_{level:.0f}_lead_calm"] = float(_entries(hard & (recent == 0.0)))
    if "accel_pedal" in frame:
        out["full_throttle"] = float(_entries((frame["accel_pedal"].to_numpy(float) >= 0.9) & free))
    following = free & (v > 5.0) & np.isfinite(gap) & (gap < 100.0)
    out["gaps"] = gap[following] / v[following]
    return out


def _normal_driving(frames_figures: list[dict]) -> dict:
    hours = sum(f["hours"] for f in frames_figures)
    gaps = np.concatenate([f["gaps"] for f in frames_figures]) if frames_figures else np.empty(0)
    out: dict = {"fault_free_hours": round(hours, 6)}
    keys = [k for k in frames_figures[0] if k not in ("hours", "gaps")] if frames_figures else []
    for k in keys:
        total = sum(f[k] for f in frames_figures)
        out[f"{k}_per_h"] = round(total / hours, 3) if hours > 0 else None
    for q in (5, 50):
        out[f"time_gap_p{q}_s"] = round(float(np.percentile(gaps, q)), 3) if gaps.size else None
    return out


def compute_card(out_dir: Path) -> dict:
    """The card of the data set in ``out_dir`` as plain data."""
    out_dir = Path(out_dir)
    files = sorted((out_dir / "episodes").glob("ep[0-9][0-9][0-9][0-9].parquet"))
    if not files:
        raise FileNotFoundError(f"no episode files in {out_dir / 'episodes'}")
    run = json.loads((out_dir / "run.json").read_text()) if (out_dir / "run.json").is_file() else {}
    reg = _registry()
    points, intervals, durations, kinds = [], [], [], {}
    drivers, roads, leads = set(), {}, {}
    ua_events = ua_points = brake_points = collision_trials = 0
    columns: list[str] | None = None
    dtypes: dict[str, str] = {}
    oversampled = []
    normal = []
    for path in files:
        frame = pd.read_parquet(path)
        if columns is None:
            columns = list(frame.columns)
            dtypes = {c: str(frame[c].dtype) for c in columns}
        n = len(frame)
        points.append(n)
        t = frame["time_s"].to_numpy()
        if n > 1:
            intervals.append(float(np.median(np.diff(t))))
        if "driver_id" in frame:
            drivers.update(int(d) for d in frame["driver_id"].unique())
        if "road" in frame and n:
            roads[str(frame["road"].iloc[0])] = roads.get(str(frame["road"].iloc[0]), 0) + 1
        if "lead_source" in frame and n:
            src = str(frame["lead_source"].iloc[0])
            leads[src] = leads.get(src, 0) + 1
        ua = frame["ua_active"].to_numpy(bool)
        ua_points += int(ua.sum())
        brake_points += int(frame["brake_fault_active"].to_numpy(bool).sum())
        ids = frame.loc[ua, "fault_event_id"]
        ua_events += int(ids.nunique())
        for _, group in frame.loc[ua].groupby("fault_event_id"):
            kind = str(group["fault_kind"].iloc[0])
            kinds[kind] = kinds.get(kind, 0) + 1
        dt = intervals[-1] if intervals else 0.0
        durations += [length * dt for _, length in _runs(ua)]
        if dt > 0.0:
            normal.append(normal_driving_figures(frame, dt))
        if bool(frame["collision"].any()):
            collision_trials += 1
        os_path = path.with_name(path.stem + ".oversampled.parquet")
        if os_path.is_file():
            oversampled.append(os_path)
    assert columns is not None
    os_columns: list[str] = []
    if oversampled:
        os_columns = list(pd.read_parquet(oversampled[0]).columns)
    interval = float(np.median(intervals)) if intervals else float("nan")
    col_rows = []
    for c in columns:
        spec = reg.get(c)
        col_rows.append(
            {
                "name": c,
                "dtype": dtypes[c],
                "unit": spec.unit if spec else "?",
                "meaning": spec.doc if spec else "",
            }
        )
    os_rows = []
    for c in os_columns:
        if c == "time_s":
            os_rows.append({"name": c, "unit": "s", "meaning": "time of the point / step"})
        else:
            unit, meaning = _oversampled_unit(c, reg)
            os_rows.append({"name": c, "unit": unit, "meaning": meaning})
    split = [c for c in ("trial_id", "driver_id", "road") if c in columns]
    return {
        "name": run.get("experiment", out_dir.name),
        "seed": run.get("seed"),
        "fingerprint": run.get("fingerprint"),
        "trials": len(files),
        "drivers": len(drivers) if drivers else None,
        "roads": dict(sorted(roads.items())),
        "lead_sources": dict(sorted(leads.items())),
        "time_points": int(sum(points)),
        "time_points_per_trial": {"min": int(min(points)), "max": int(max(points))},
        "sampling_interval_s": round(interval, 9),
        "ua_events": ua_events,
        "ua_points": ua_points,
        "ua_event_kinds": dict(sorted(kinds.items())),
        "ua_run_duration_s": {
            "min": round(min(durations), 9) if durations else None,
            "max": round(max(durations), 9) if durations else None,
            "mean": round(float(np.mean(durations)), 9) if durations else None,
        },
        "brake_fault_points": brake_points,
        "trials_with_collision": collision_trials,
        "split_units": split,
        "driver_model": {
            "git_revision": run.get("git_revision"),
            "changes": list(DRIVER_MODEL_CHANGES),
            "normal_driving": _normal_driving(normal),
        },
        "files": {"traces": len(files), "oversampled": len(oversampled)},
        "columns": col_rows,
        "oversampled_columns": os_rows,
    }


def card_markdown(card: dict) -> str:
    """The card as Markdown."""
    lines = [
        f"# Data card: {card['name']}",
        "",
        "Computed from the files in `episodes/` by `ua_sumo.datasets.card` after the run.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| experiment seed | {card['seed']} |",
        f"| trials (files) | {card['trials']} |",
        f"| drivers | {card['drivers'] if card['drivers'] is not None else '-'} |",
        f"| time points | {card['time_points']} "
        f"({card['time_points_per_trial']['min']}-{card['time_points_per_trial']['max']} "
        "per trial) |",
        f"| sampling interval | {card['sampling_interval_s']} s |",
        f"| UA events | {card['ua_events']} |",
        f"| UA time points | {card['ua_points']} |",
        f"| UA run durations | {card['ua_run_duration_s']} s |",
        f"| UA event kinds | {card['ua_event_kinds']} |",
        f"| brake-fault time points | {card['brake_fault_points']} |",
        f"| trials with a collision | {card['trials_with_collision']} |",
        f"| split units | {', '.join(card['split_units']) or '-'} |",
    ]
    if card["roads"]:
        lines.append(f"| trials per road | {card['roads']} |")
    if card["lead_sources"]:
        lines.append(f"| cars per lead source | {card['lead_sources']} |")
    lines.append(f"| oversampled files | {card['files']['oversampled']} |")
    model = card["driver_model"]
    nd = model["normal_driving"]
    lines += [
        "",
        "## Driver model",
        "",
        f"Produced by revision `{model['git_revision']}` of the project (drivers and vehicle "
        "included); `python -m ua_sumo.normal_driving` at that revision checks its normal "
        "driving behind scripted leads. Changed in normal driving since the sets of the first "
        "landing:",
        "",
        *[f"- {c}" for c in model["changes"]],
        "",
        "Normal driving in this set (fault-free time only: no UA, no brake fault, no reaction "
        "to a UA nor 3 s after it; per hour of it; 'lead calm': the "
        "leader did not slow as hard over the 5 s before; time gap while following: speed "
        "> 5 m/s, gap < 100 m):",
        "",
        "| quantity | value |",
        "|---|---|",
        *[f"| {k} | {v} |" for k, v in nd.items()],
    ]
    lines += ["", "## Columns", "", "| column | dtype | unit | meaning |", "|---|---|---|---|"]
    lines += [f"| `{c['name']}` | {c['dtype']} | {c['unit']} | {c['meaning']} |"
              for c in card["columns"]]  # fmt: skip
    if card["oversampled_columns"]:
        os_cols = card["oversampled_columns"]
        lines += [
            "",
            "## Oversampled channels (`epNNNN.oversampled.parquet`, one row per time point)",
            "",
            f"{len(os_cols) - 1} columns `<channel>_os<k>` beside `time_s`, e.g. "
            f"`{os_cols[1]['name']}` [{os_cols[1]['unit']}]: {os_cols[1]['meaning']}.",
        ]
    return "\n".join(lines) + "\n"


def write_datacard(out_dir: Path) -> dict:
    """Compute the card of ``out_dir`` and write ``DATACARD.md`` and ``datacard.json`` there."""
    out_dir = Path(out_dir)
    card = compute_card(out_dir)
    (out_dir / "datacard.json").write_text(json.dumps(card, indent=2) + "\n")
    (out_dir / "DATACARD.md").write_text(card_markdown(card))
    return card
