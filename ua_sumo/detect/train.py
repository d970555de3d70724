"""Training the multilayer sequential detector (section 2.4.4) in torch, and its command.

    python -m ua_sumo.detect.train DATA_DIR --out DIR [--seed N] [--train-trials N]

reads a labelled data set (``ua_sumo.experiment``), splits its trials at random into training and
test trials, trains the three classifiers on the training trials, and writes ``DIR/model.pt``
(state dicts and the settings; ``load_model`` reads it with ``weights_only=True``) and a card,
``DIR/card.json`` and ``DIR/CARD.md``: which data, which trials, the seed, the thresholds and the
test metrics of section 2.5.

Reproducible: the weights are initialised from a ``torch.Generator`` seeded from ``--seed``, full-
batch Adam (no shuffling), ``torch.use_deterministic_algorithms(True)`` and one thread while
training (both restored afterwards); the same data and seed give the same weights bit for bit.

Thresholds (the "adjustable" last transfer functions), set on the points of held-out training
trials (``validation_fraction``; the networks are fitted on the others): the rise classifier's is
the highest that keeps ``rise_target_dr`` of the UA points ("a high detection rate regardless of
its accuracy"); the peak and shift classifiers' maximise F1 ("a balance between the detection
rate and accuracy").
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ua_sumo.detect.data import load_trials, point_table, row_interval_s, split_trials
from ua_sumo.detect.features import FeatureParams, PointSeries, feature_matrix
from ua_sumo.detect.metrics import (
    confusion,
    event_runs,
    event_score,
    false_alarms_per_hour,
    reaction_times,
    settled_normal,
)
from ua_sumo.detect.sequential import (
    Mlp,
    SequentialModel,
    SequentialParams,
    classifier_width,
    detect_series,
    expected_inputs,
    residual_columns,
    stage_sets,
)
from ua_sumo.detect.smoothing import SmoothingParams

MODEL_FORMAT = 1


@dataclass(frozen=True, slots=True)
class TrainParams:
    """How the classifiers are trained."""

    seed: int = 0
    hidden: tuple[int, ...] = (16, 8)
    """Hidden layer widths (tanh) [-]."""
    epochs: int = 400
    """Full-batch Adam steps [-]."""
    learning_rate: float = 0.01
    weight_decay: float = 1e-4
    rise_target_dr: float = 0.95
    """Share of the rise classifier's training UA points its threshold keeps [-]."""
    min_class_points: int = 3
    """Fewest points of each class a classifier needs (else stage 3 is left out) [-]."""
    validation_fraction: float = 0.25
    """Share of the training trials held out to set the thresholds (0: set them on the fitting
    points, which the networks have learnt and so gives thresholds that are too high) [-]."""
    regression_hidden: tuple[int, ...] = (32, 16)
    """Hidden widths of the expected-acceleration model (when ``residual_taps`` > 0) [-]."""
    regression_epochs: int = 120
    """Passes over its points (one Adam step per pass with full batches) [-]."""
    regression_points: int = 60000
    """Normal points it learns from, at most (drawn at random) [-]."""
    regression_batch_points: int | None = 256
    """Mini-batch size of its Adam steps, in a seeded order per pass, with a cosine decay of
    the step size to zero over the training (None: full batches at a constant step). The
    earlier training, 400 full-batch steps of a (24, 12) network on 20,000 points, left it
    underfitted: residual sigma 0.21 m/s^2 on training and held-out trials alike; these
    defaults give 0.136 on the same 2.24 inputs and 0.097 with ours
    (``python -m ua_sumo.detect.residual``, the simulator set's 20 held-out trials) [-]."""
    regression_learning_rate: float = 0.003
    """Initial Adam step size of its mini-batch training (full batches use
    ``learning_rate``) [-]."""
    settle_s: float = 1.0
    """Points this soon after UA are left out of its training set [s]."""
    peak_beta: float = 1.0
    """The peak threshold maximises F-beta on the held-out points (1: F1, "a balance between
    the detection rate and accuracy"; below 1 favours precision) [-]."""
    ua_window_s: float | None = None
    """UA points later than this after their error's first point are left out of the
    classifiers' training and threshold points (None: every UA point counts). A 3-s error's
    later points follow the driver's reaction (gas released, brakes on) and look like normal
    driving; the warning that counts (2.18, 2.30) comes from the first ones."""

    def __post_init__(self) -> None:
        if self.regression_batch_points is not None and self.regression_batch_points < 1:
            raise ValueError("TrainParams.regression_batch_points must be >= 1 (or None)")
        if self.ua_window_s is not None and not self.ua_window_s > 0:
            raise ValueError("TrainParams.ua_window_s must be > 0 (or None)")


@dataclass(frozen=True, slots=True)
class StageData:
    x: np.ndarray
    y: np.ndarray


@dataclass
class TrainingSets:
    rise: list[StageData] = field(default_factory=list)
    peak: list[StageData] = field(default_factory=list)
    shift: list[StageData] = field(default_factory=list)

    def stacked(self, name: str, n_features: int) -> StageData:
        parts = getattr(self, name)
        if not parts:
            return StageData(np.empty((0, n_features)), np.empty(0, dtype=bool))
        return StageData(np.concatenate([p.x for p in parts]), np.concatenate([p.y for p in parts]))


def early_or_normal(ua: np.ndarray, window_points: int | None) -> np.ndarray:
    """Normal points and the first ``window_points`` points of every error (all: None)."""
    keep = np.ones(len(ua), dtype=bool)
    if window_points is None:
        return keep
    for a, b in event_runs(ua):
        keep[a + window_points : b] = False
    return keep


def training_sets(
    series: Sequence[PointSeries], fp: FeatureParams, sp: SequentialParams,
    expected: Mlp | None = None, ua_window_s: float | None = None,
) -> TrainingSets:  # fmt: skip
    sets = TrainingSets()
    window = None if ua_window_s is None else max(1, round(ua_window_s / fp.point_interval_s))
    for s in series:
        feats = augmented_matrix(s, fp, sp, expected)
        sel = stage_sets(s, feats, fp.names, sp, fp.point_interval_s)
        keep = early_or_normal(s.ua, window)
        for name in ("rise", "peak", "shift"):
            mask = getattr(sel, name) & keep
            getattr(sets, name).append(StageData(feats[mask], s.ua[mask]))
    return sets


def augmented_matrix(
    s: PointSeries, fp: FeatureParams, sp: SequentialParams, expected: Mlp | None
) -> np.ndarray:
    """The classifiers' vectors of a series: 2.24 (with GR) plus the residual taps (when used);
    the expected-acceleration network's own inputs are left out."""
    feats = feature_matrix(s, fp)
    width = classifier_width(fp.names)
    if expected is None or sp.residual_taps == 0:
        return feats[:, :width]
    res = residual_columns(feats, s.ma, expected, sp.residual_taps, fp.tap_spacing_points,
                           fp.names)  # fmt: skip
    return np.concatenate([feats[:, :width], res], axis=1)


def normal_points(
    series: Sequence[PointSeries], fp: FeatureParams, settle_s: float, max_points: int,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(inputs, MA) of the normal points the expected-acceleration model learns from: no UA
    in the point nor in the ``settle_s`` before it (the car still answers a UA that just
    ended), at most ``max_points`` of them drawn at random."""
    xs, ys = [], []
    idx = expected_inputs(fp.names)
    for s in series:
        feats = feature_matrix(s, fp)[:, idx]
        ma = s.ma
        back = max(1, round(settle_s / fp.point_interval_s))
        ok = settled_normal(s.ua, back) & np.all(np.isfinite(feats), axis=1) & np.isfinite(ma)
        xs.append(feats[ok])
        ys.append(ma[ok])
    x, y = np.concatenate(xs), np.concatenate(ys)
    if len(y) > max_points:
        keep = np.sort(np.random.default_rng(seed).choice(len(y), max_points, replace=False))
        x, y = x[keep], y[keep]
    return x, y


def _fit_regression(
    x: np.ndarray, y: np.ndarray, tp: TrainParams, seed: int
) -> tuple[dict, np.ndarray, np.ndarray]:
    """Train the expected-acceleration MLP (mean squared error); the target's standardisation
    is folded into the last layer, so its linear output is MA itself."""
    import torch

    mean = x.mean(axis=0)
    scale = np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    y_mean, y_scale = float(y.mean()), float(y.std()) or 1.0
    xt = torch.tensor((x - mean) / scale, dtype=torch.float64)
    yt = torch.tensor((y - y_mean) / y_scale, dtype=torch.float64)
    net = _network(x.shape[1], tp.regression_hidden, seed)
    batch = tp.regression_batch_points
    lr = tp.learning_rate if batch is None else tp.regression_learning_rate
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    if batch is None:
        for _ in range(tp.regression_epochs):
            opt.zero_grad()
            loss = torch.mean((net(xt).squeeze(1) - yt) ** 2)
            loss.backward()
            opt.step()
    else:
        gen = torch.Generator().manual_seed(seed)
        steps = tp.regression_epochs * math.ceil(len(y) / batch)
        decay = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
        for _ in range(tp.regression_epochs):
            order = torch.randperm(len(y), generator=gen)
            for i in range(0, len(y), batch):
                b = order[i : i + batch]
                opt.zero_grad()
                loss = torch.mean((net(xt[b]).squeeze(1) - yt[b]) ** 2)
                loss.backward()
                opt.step()
                decay.step()
    state = {k: v.detach().clone() for k, v in net.state_dict().items()}
    last = max(int(k.split(".")[0]) for k in state)
    state[f"{last}.weight"] = state[f"{last}.weight"] * y_scale
    state[f"{last}.bias"] = state[f"{last}.bias"] * y_scale + y_mean
    return state, mean, scale


def _network(width: int, hidden: tuple[int, ...], seed: int):
    """Linear/Tanh layers with weights drawn from a generator seeded with ``seed``."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    layers: list[torch.nn.Module] = []
    for h in hidden:
        layers += [torch.nn.Linear(width, h, dtype=torch.float64), torch.nn.Tanh()]
        width = h
    layers.append(torch.nn.Linear(width, 1, dtype=torch.float64))
    net = torch.nn.Sequential(*layers)
    with torch.no_grad():
        for mod in net:
            if isinstance(mod, torch.nn.Linear):
                bound = 1.0 / math.sqrt(mod.in_features)
                mod.weight.uniform_(-bound, bound, generator=gen)
                mod.bias.uniform_(-bound, bound, generator=gen)
    return net


def _fit(data: StageData, tp: TrainParams, seed: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """Train one MLP; its state dict (torch tensors) and the standardisation."""
    import torch

    mean = data.x.mean(axis=0)
    scale = data.x.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    x = torch.tensor((data.x - mean) / scale, dtype=torch.float64)
    y = torch.tensor(data.y.astype(float), dtype=torch.float64)
    net = _network(x.shape[1], tp.hidden, seed)
    n_pos = float(data.y.sum())
    pos_weight = torch.tensor((len(data.y) - n_pos) / max(n_pos, 1.0), dtype=torch.float64)
    loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=pos_weight)
    opt = torch.optim.Adam(net.parameters(), lr=tp.learning_rate, weight_decay=tp.weight_decay)
    for _ in range(tp.epochs):
        opt.zero_grad()
        loss = loss_fn(net(x).squeeze(1), y)
        loss.backward()
        opt.step()
    return {k: v.detach().clone() for k, v in net.state_dict().items()}, mean, scale


def mlp_from_state(state: dict, mean: np.ndarray, scale: np.ndarray, threshold: float) -> Mlp:
    """The numpy classifier from a ``torch.nn.Sequential`` state dict of Linear/Tanh layers."""
    idx = sorted({int(k.split(".")[0]) for k in state})
    weights = tuple(state[f"{i}.weight"].numpy().astype(float) for i in idx)
    biases = tuple(state[f"{i}.bias"].numpy().astype(float) for i in idx)
    return Mlp(weights, biases, np.asarray(mean, float), np.asarray(scale, float), threshold)


def _probs(mlp: Mlp, x: np.ndarray) -> np.ndarray:
    """Outputs of the rows of ``x`` by the numpy pass (``Mlp.logit_numpy``, the pass the
    thresholds of the shipped card were set with): the chain's compiled pass differs from it in
    the last bits, and a threshold is one of these outputs, so with it the same data and seed
    would give thresholds that depend on whether numba is there."""
    z = [mlp.logit_numpy(row) for row in x]
    return np.array([1.0 / (1.0 + math.exp(-v)) if v > -700 else 0.0 for v in z])


def recall_threshold(prob: np.ndarray, y: np.ndarray, target: float) -> float:
    """Highest threshold keeping at least ``target`` of the positives (prob >= threshold)."""
    pos = np.sort(prob[y])[::-1]
    if not len(pos):
        return 0.5
    keep = max(1, math.ceil(target * len(pos)))
    return float(pos[keep - 1])


def f1_threshold(prob: np.ndarray, y: np.ndarray, beta: float = 1.0) -> float:
    """Threshold (one of the scores) with the highest F-beta of the positive class (beta = 1:
    F1; beta < 1 weighs precision more)."""
    best, best_t = -1.0, 0.5
    b2 = beta * beta
    for t in np.unique(prob):
        w = prob >= t
        tp = np.sum(w & y)
        den = b2 * np.sum(y) + np.sum(w)
        f = (1 + b2) * tp / den if den else 0.0
        if f > best:
            best, best_t = f, float(t)
    return best_t


@dataclass(frozen=True, slots=True)
class Trained:
    model: SequentialModel
    states: dict
    """Per stage: state dict, mean, scale (what ``save_model`` writes)."""
    counts: dict
    """Per stage: training points and UA points among them."""
    notes: tuple[str, ...]


def train_sequential(
    series: Sequence[PointSeries],
    features: FeatureParams,
    chain: SequentialParams,
    tp: TrainParams,
) -> Trained:
    """Train the three classifiers on the points of ``series`` (seeded, deterministic)."""
    import torch

    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    try:
        n_feat = len(features.names)
        stage_seeds = np.random.SeedSequence(tp.seed).generate_state(4)
        order = np.random.default_rng(int(stage_seeds[3])).permutation(len(series))
        n_val = round(tp.validation_fraction * len(series)) if len(series) > 1 else 0
        val_idx = set(order[:n_val].tolist())
        fitting = [s for i, s in enumerate(series) if i not in val_idx]
        states: dict = {}
        mlps: dict[str, Mlp | None] = {"expected": None}
        if chain.residual_taps > 0:
            seed_r = int(np.random.SeedSequence([tp.seed, 5]).generate_state(1)[0])
            x, y = normal_points(fitting, features, tp.settle_s, tp.regression_points, seed_r)
            state, mean, scale = _fit_regression(x, y, tp, seed_r)
            mlps["expected"] = mlp_from_state(state, mean, scale, math.nan)
            states["expected"] = {"state": state, "mean": mean, "scale": scale,
                                  "threshold": math.nan}  # fmt: skip
        expected = mlps["expected"]
        sets = training_sets(fitting, features, chain, expected, tp.ua_window_s)
        val_sets = training_sets(
            [s for i, s in enumerate(series) if i in val_idx], features, chain, expected,
            tp.ua_window_s,
        )  # fmt: skip
        n_feat = classifier_width(features.names) + chain.residual_taps
        counts: dict = {}
        notes: list[str] = []
        for k, name in enumerate(("rise", "peak", "shift")):
            data = sets.stacked(name, n_feat)
            n_pos = int(data.y.sum())
            counts[name] = {"points": len(data.y), "ua_points": n_pos}
            if min(n_pos, len(data.y) - n_pos) < tp.min_class_points:
                if name != "shift":
                    raise ValueError(
                        f"the {name} classifier has {n_pos} UA and {len(data.y) - n_pos} normal "
                        f"training points; more data needed"
                    )
                notes.append(
                    f"shift stage left out: {n_pos} UA and {len(data.y) - n_pos} normal peaks "
                    f"near gear shifts in the training data"
                )
                mlps[name] = None
                continue
            state, mean, scale = _fit(data, tp, int(stage_seeds[k]))
            mlp = mlp_from_state(state, mean, scale, 0.5)
            val = val_sets.stacked(name, n_feat)
            if min(int(val.y.sum()), int((~val.y).sum())) < tp.min_class_points:
                if n_val:
                    notes.append(f"{name} threshold set on the fitting points (too few held out)")
                val = data
            counts[name]["threshold_points"] = len(val.y)
            prob = _probs(mlp, val.x)
            if name == "rise":
                thr = recall_threshold(prob, val.y, tp.rise_target_dr)
            elif name == "peak":
                thr = f1_threshold(prob, val.y, tp.peak_beta)
            else:
                thr = f1_threshold(prob, val.y)
            mlps[name] = mlp.with_threshold(thr)
            states[name] = {"state": state, "mean": mean, "scale": scale, "threshold": thr}
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
    model = SequentialModel(
        features, chain, mlps["rise"], mlps["peak"], mlps["shift"], mlps["expected"]
    )  # type: ignore[arg-type]
    return Trained(model, states, counts, tuple(notes))


# ------------------------------------------------------------------------------ settings


FAST_POINTS_S = 0.5
"""Point intervals below this get the taps and chain of :func:`params_for_interval` [s]."""


def params_for_interval(
    tau_s: float,
    tap_spacing_points: int | None = None,
    rise_span_points: int | None = None,
    rise_min_mps2: float | None = None,
    peak_window_points: int | None = None,
    residual_taps: int | None = None,
    hold_s: float | None = None,
    hold_rearm_mps2: float | None = None,
) -> tuple[FeatureParams, SequentialParams]:
    """Feature and chain settings for points every ``tau_s``; any argument given overrides.

    At the car-following set's 1-s points: the dissertation's vector (2.24) and chain. At points
    faster than :data:`FAST_POINTS_S` (0.1 s from 50 Hz data): taps 0.3 s apart (so the three
    pedal values reach back about 0.8 s with the lag, the time the powertrain takes to answer),
    a rise measured over 0.3 s of at least 0.15 m/s^2 (over one 0.1-s interval the smoothed MA
    moves by its noise, about 0.05 m/s^2), a peak looked for over 0.8 s after a rise, and three
    taps of the expected-acceleration residual (``sequential``), whose network also reads the
    pedals through their lags, the engine speed and GR at every point of the last 0.6 s
    (``features``; none of these reach the classifiers), and an alarm hold-off of
    :data:`HOLD_S` after each warning with a re-arm at a peak :data:`HOLD_REARM_MPS2` higher
    (``SequentialParams.hold_s``, ``hold_rearm_mps2``).
    These are our choices, made on simulator data sets other than any test split."""
    if tau_s >= FAST_POINTS_S:
        spacing, span, rise_min, window, res = 1, 1, SequentialParams().rise_min_mps2, 3, 0
    else:
        spacing = max(1, round(0.3 / tau_s))
        span, rise_min, window, res = spacing, 0.15, max(1, round(0.8 / tau_s)), 3
    fast = tau_s < FAST_POINTS_S and (residual_taps is None or residual_taps > 0)
    fp = FeatureParams(
        point_interval_s=tau_s,
        tap_spacing_points=spacing if tap_spacing_points is None else tap_spacing_points,
        lagged_pedal_taps=3 if fast else 0,
        rpm_taps=1 if fast else 0,
        dense_gear_ratio_taps=max(1, round(0.6 / tau_s)) if fast else 0,
    )
    sp = SequentialParams(
        rise_min_mps2=rise_min if rise_min_mps2 is None else rise_min_mps2,
        rise_span_points=span if rise_span_points is None else rise_span_points,
        peak_window_points=window if peak_window_points is None else peak_window_points,
        residual_taps=res if residual_taps is None else residual_taps,
        hold_s=(HOLD_S if tau_s < FAST_POINTS_S else 0.0) if hold_s is None else hold_s,
        hold_rearm_mps2=(HOLD_REARM_MPS2 if tau_s < FAST_POINTS_S else None)
        if hold_rearm_mps2 is None
        else hold_rearm_mps2,
    )
    return fp, sp


HOLD_S = 4.0
"""The alarm hold-off at fast points [s], with :data:`HOLD_REARM_MPS2`. Chosen on the
validation trials (held out from fitting, inside the training trials) of the five 100/20 folds
of ``sim_protocol split``, never on their test trials: of the holds 2, 3, 4, 5 s and re-arm
margins none, 0, 0.1, 0.2, 0.3, 0.5 m/s^2, the pair with the fewest false alarms among those
that kept every error the chain without a hold detected (175 of 212): 4 s and 0.2 m/s^2 (tied
with 0.5), false alarms 51 -> 28 (27.2 -> 14.9 per hour). Without the re-arm 3 s was the longest
that kept them all (30 false alarms; 173 errors at 4 s). At the car-following set's 1-s points
none (DR_UA counts every warned point)."""

HOLD_REARM_MPS2 = 0.2
"""The re-arm margin of the hold at fast points [m/s^2] (see :data:`HOLD_S`): about twice the
residual's sigma on held-out normal driving (0.088-0.097 m/s^2, ``detect.residual``), so a
peak that much higher than the warned one is not the noise of a repeat."""


# ------------------------------------------------------------------------------ files


def save_model(trained: Trained, path: str | Path) -> None:
    import torch

    stages = {}
    for name, st in trained.states.items():
        stages[name] = {
            "state": st["state"],
            "mean": torch.tensor(st["mean"]),
            "scale": torch.tensor(st["scale"]),
            "threshold": float(st["threshold"]),
        }
    m = trained.model
    torch.save(
        {
            "format": MODEL_FORMAT,
            "features": _plain(asdict(m.features)),
            "chain": _plain(asdict(m.chain)),
            "stages": stages,
        },
        Path(path),
    )


def _plain(d: dict) -> dict:
    return {k: (_plain(v) if isinstance(v, dict) else v) for k, v in d.items()}


def load_model(path: str | Path) -> SequentialModel:
    """Read ``model.pt`` (``weights_only=True``: tensors and plain values only)."""
    import torch

    blob = torch.load(Path(path), weights_only=True)
    if blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: unknown model format {blob.get('format')!r}")
    fd = dict(blob["features"])
    fd["smoothing"] = SmoothingParams(**fd["smoothing"])
    features = FeatureParams(**fd)
    chain = SequentialParams(**blob["chain"])
    mlps: dict[str, Mlp | None] = {"shift": None, "expected": None}
    for name, st in blob["stages"].items():
        mlps[name] = mlp_from_state(
            st["state"], st["mean"].numpy(), st["scale"].numpy(), float(st["threshold"])
        )
    return SequentialModel(
        features, chain, mlps["rise"], mlps["peak"], mlps["shift"], mlps["expected"]
    )  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- evaluation


def evaluate(series: Sequence[PointSeries], model: SequentialModel, trial_ids: Sequence[int],
             point_interval_s: float) -> dict:  # fmt: skip
    """Section 2.5 metrics of the detector on the given series."""
    dets = [detect_series(s, model) for s in series]
    ua = np.concatenate([s.ua for s in series])
    warn = np.concatenate([d.warning for d in dets])
    trial = np.concatenate([np.full(len(s), t) for s, t in zip(series, trial_ids, strict=True)])
    t = np.concatenate([s.time_s for s in series])
    dec = np.concatenate([d.decision_time_s for d in dets])
    ev = event_score(ua, warn, trial)
    conf = confusion(ua, warn)
    rt = reaction_times(ua, warn, t, dec, trial, onset_offset_s=point_interval_s)
    return {
        "points": int(len(ua)),
        "errors": ev.n_error,
        "detected": ev.n_detected,
        "false_alarms": ev.n_false_alarm,
        "detection_rate": ev.detection_rate,
        "precision": ev.precision,
        "confusion": asdict(conf),
        "dr_ua": conf.dr_ua,
        "dr_normal": conf.dr_normal,
        "dr_overall": conf.dr_overall,
        "false_alarms_per_hour": false_alarms_per_hour(ua, warn, point_interval_s),
        "reaction_time_mean_s": float(np.mean(rt)) if len(rt) else math.nan,
        "reaction_time_median_s": float(np.median(rt)) if len(rt) else math.nan,
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ua_sumo.detect.train", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("data_dir", type=Path, help="data set folder (ua_sumo.experiment output)")
    ap.add_argument("--out", type=Path, required=True, help="folder for model.pt and the card")
    ap.add_argument("--seed", type=int, default=0, help="split and training seed")
    ap.add_argument(
        "--train-trials", type=int, default=None, help="training trials (default: 70 %%)"
    )
    ap.add_argument("--rows-per-point", type=int, default=1, help="trace rows per time point")
    ap.add_argument("--epochs", type=int, default=400, help="full-batch Adam steps")
    ap.add_argument("--tap-spacing", type=int, default=None, help="points between feature taps")
    ap.add_argument("--rise-span", type=int, default=None, help="points of a rise candidate")
    ap.add_argument("--rise-min", type=float, default=None, help="MA rise of a candidate [m/s^2]")
    ap.add_argument("--peak-window", type=int, default=None, help="points to find a peak in")
    ap.add_argument("--residual-taps", type=int, default=None, help="expected-MA residual taps")
    ap.add_argument("--hold", type=float, default=None, help="alarm hold-off after a warning [s]")
    ap.add_argument("--peak-beta", type=float, default=1.0, help="F-beta of the peak threshold")
    ap.add_argument("--ua-window", type=float, default=None,
                    help="train on the first S s of each error only [s]")  # fmt: skip
    ap.add_argument("--note", action="append", default=[], help="a line for the card")
    args = ap.parse_args(argv)

    trials = load_trials(args.data_dir)
    tau = round(row_interval_s(trials[0].frame) * args.rows_per_point, 9)
    fp, sp = params_for_interval(
        tau, args.tap_spacing, args.rise_span, args.rise_min, args.peak_window, args.residual_taps,
        args.hold,
    )  # fmt: skip
    tp = TrainParams(
        seed=args.seed, epochs=args.epochs, peak_beta=args.peak_beta, ua_window_s=args.ua_window
    )
    table = point_table(trials, fp, args.rows_per_point)
    n_train = args.train_trials or max(1, round(0.7 * len(trials)))
    split_seed, _ = np.random.SeedSequence(args.seed).spawn(2)
    train_ids, test_ids = split_trials(table.trial, n_train, np.random.default_rng(split_seed))
    train = table.select(train_ids)
    test = table.select(test_ids)
    trained = train_sequential(train.series, fp, sp, tp)
    args.out.mkdir(parents=True, exist_ok=True)
    save_model(trained, args.out / "model.pt")
    metrics_train = evaluate(train.series, trained.model, train_ids.tolist(), tau)
    metrics_test = evaluate(test.series, trained.model, test_ids.tolist(), tau)
    card = {
        "data": args.data_dir.name,
        "data_run": _data_run(args.data_dir),
        "episodes": len(trials),
        "seed": args.seed,
        "commit": _git_revision(),
        "command": "python -m ua_sumo.detect.train "
        + shlex.join(list(argv) if argv is not None else sys.argv[1:]),
        "train_trials": train_ids.tolist(),
        "test_trials": test_ids.tolist(),
        "point_interval_s": tau,
        "rows_per_point": args.rows_per_point,
        "row_interval_s": row_interval_s(trials[0].frame),
        "features": list(fp.names),
        "feature_params": _plain(asdict(fp)),
        "chain_params": asdict(sp),
        "train_params": asdict(tp),
        "stage_points": trained.counts,
        "thresholds": {k: v["threshold"] for k, v in trained.states.items() if k != "expected"},
        "notes": list(trained.notes) + list(args.note),
        "metrics_train": metrics_train,
        "metrics_test": metrics_test,
    }
    (args.out / "card.json").write_text(json.dumps(card, indent=2, default=float) + "\n")
    (args.out / "CARD.md").write_text(card_markdown(card))
    print(card_markdown(card))
    return 0


def _data_run(folder: Path) -> dict:
    """What made the data set: experiment name, seed, episodes and revision from its run.json."""
    path = folder / "run.json"
    if not path.is_file():
        return {}
    run = json.loads(path.read_text())
    keys = ("experiment", "seed", "episodes", "git_revision", "fingerprint", "sumo_version")
    return {k: run[k] for k in keys if k in run}


def _git_revision() -> str | None:
    """The commit of the source tree this runs from (None outside a git checkout)."""
    import subprocess

    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
            text=True, check=True, timeout=10,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def card_markdown(card: dict) -> str:
    lines = [
        "# Multilayer sequential UA detector (section 2.4.4)",
        "",
        f"- data: `{card['data']}`, {card['episodes']} trials; seed {card['seed']}",
        f"- data set made by: {card.get('data_run') or 'unknown (no run.json)'}",
        f"- source commit: {card.get('commit') or 'unknown'}",
        f"- rebuild: `{card.get('command', '')}`",
        f"- training trials: {len(card['train_trials'])}, test trials: {len(card['test_trials'])}",
        f"- point interval tau = {card['point_interval_s']} s; features: "
        + ", ".join(card["features"]),
        "- stage training points: "
        + "; ".join(
            f"{k} {v['points']} ({v['ua_points']} UA)" for k, v in card["stage_points"].items()
        ),
        "- chain: " + ", ".join(f"{k} {v}" for k, v in card["chain_params"].items()),
        "- thresholds: " + ", ".join(f"{k} {v:.3f}" for k, v in card["thresholds"].items()),
    ]
    lines += [f"- note: {n}" for n in card["notes"]]
    lines += ["", "| metric | train | test |", "|---|---|---|"]
    for key in ("points", "errors", "detected", "false_alarms", "detection_rate", "precision",
                "dr_ua", "dr_normal", "dr_overall", "false_alarms_per_hour",
                "reaction_time_mean_s", "reaction_time_median_s"):  # fmt: skip
        a, b = card["metrics_train"][key], card["metrics_test"][key]
        lines.append(f"| {key} | {_fmt(a)} | {_fmt(b)} |")
    return "\n".join(lines) + "\n"


def _fmt(v: float | int) -> str:
    return str(v) if isinstance(v, int) else f"{v:.4g}"


if __name__ == "__main__":
    raise SystemExit(main())
