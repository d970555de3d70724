"""Training the multilayer sequential detector (section 2.4.4) in torch, and its command.

    python -m ua_sumo.detect.train DATA_DIR --out DIR [--seed N] [--train-trials N]

reads a labelled data set (``ua_sumo.experiment``), splits its trials at random into training and
test trials, trains the three classifiers on the training trials, and writes ``DIR/model.pt``
(state dicts and the settings; ``load_model`` reads it as ``torch.load(weights_only=True)`` would,
without importing torch) and a card, ``DIR/card.json`` and ``DIR/CARD.md``: which data, which
trials, the seed, the thresholds and the test metrics of section 2.5.

Reproducible: the weights are initialised from a ``torch.Generator`` seeded from ``--seed``, full-
batch Adam (no shuffling), ``torch.use_deterministic_algorithms(True)`` and one thread while
training (both restored afterwards); the same data and seed give the same weights bit for bit.

Thresholds (the "adjustable" last transfer functions), set on held-out training trials
(``validation_fraction``; the networks are fitted on the others): the rise classifier's is the
highest that keeps ``rise_target_dr`` of the UA points ("a high detection rate regardless of its
accuracy"); the shift classifier's maximises point-wise F1. The peak classifier's ("a balance
between the detection rate and accuracy") is chosen by ``TrainParams.peak_threshold_choice``:

* ``"event"`` (the commands' default): the measures the reports give. The exact online chain
  (``ChainState``, stages 1-5, the hold-off included) runs over the validation trials, and at
  every peak threshold at which its warnings change the validation errors detected (2.18) and
  false alarms (2.19) are counted; the threshold with the highest event F-beta
  (``metrics.event_f_beta``) of the two is taken, with beta^2 = ``event_beta``^2 = 0.5. Why 0.5:
  near the corner one more false alarm costs as much as 1 / beta^2 more missed errors, and the
  issue's targets (detection rate >= 99 %, precision >= 99.5 %) allow twice as many misses
  (1 % of the errors) as false alarms (0.5 % of the warnings). Decided before any test fold
  was scored. (False alarms per hour, the third target, are this count over the normal hours,
  which no threshold changes; a budget on them alone would be decided by one or two alarms in
  the 0.3-0.4 h of normal driving a validation set holds.)
* ``"point"``: the earlier choice, F-beta (``peak_beta``) of the held-out peak points, each
  scored alone (``f1_threshold``); blind to the hold-off and to a repeat warning about an error
  already warned about.

Either way ``Trained.selection`` holds both choices' validation counts (the same networks: a
paired comparison), and the card shows them.

The second warning path (``sequential``; ``TrainParams.cusum_choice="event"``, ``--cusum event``;
off by default, here and in the commands): after the peak threshold, every gas gate, drift k and
threshold h of the grids is run over the same validation trials with the exact chain (its alarms
join the peaks in the replay, ``with_alarms``; the hold-off sees both), and the setting with the
highest event F-beta is kept only if it beats the chain without the path (``cusum_selection``;
``Trained.cusum``, the card). Fixed before any test fold was scored: the grids (no gate or GP_d >
0.02; k 0.05-0.3 m/s^2; h 0.01-1 m/s) and the rule. Decided later, after the real-time SUMO sets of
2.5.2 had been scored with the path on (so those sets no longer test these two decisions): the path
is held at 0 while the driver brakes (``SequentialParams.cusum_brake_max``, fixed at BP_d > 0.02,
not chosen: the simulator set has no weak brake to choose it by), and the peak threshold is not
chosen again with the path on (see ``cusum_selection``).

Why off by default, and the shipped detector without it: the rule, stated before the rerun, was
to ship the path only if on the four real-time sets of 2.5.2 it added no false alarm in total
against the detector without it (16 false alarms, 126 of 135 errors) while detecting as many,
and raised the split's test event F-beta. With the brake gate and no second threshold choice,
the card's command with ``--cusum event`` detected 132 of 135 with 36 false alarms there (no
pedal 39/39 at 8 against 37/39 at 3; weak brake 14/14 at 9 against 13/14 at 4; gas ramp 79/82
at 16 against 76/82 at 7; frequent inputs 3 against 2), so the rule kept the path off. With a
fresh weak-brake set (other seeds) both found 16 of 16, at 6 false alarms with the path and 2
without. The added false alarms are spread over steady gas (+7), no pedal (+7), rising gas (+5)
and braking (+4), a third of them below 3 m/s; on a scripted full-vehicle drive the path also
alarms at launches from standstill, where the expected-acceleration network under-predicts the
car. It stays as an option the reports measure (paired, the same networks without it).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ua_sumo.detect.cusum import alarm_flags
from ua_sumo.detect.data import load_trials, point_table, row_interval_s, split_trials
from ua_sumo.detect.features import FeatureParams, PointSeries, feature_matrix
from ua_sumo.detect.metrics import (
    confusion,
    event_f_beta,
    event_runs,
    event_score,
    false_alarms_per_hour,
    reaction_times,
    settled_normal,
)
from ua_sumo.detect.sequential import (
    HoldOff,
    Mlp,
    SequentialModel,
    SequentialParams,
    chain_residuals,
    classifier_width,
    detect_series,
    expected_inputs,
    residual_columns,
    stage_sets,
)
from ua_sumo.detect.smoothing import SmoothingParams

MODEL_FORMAT = 1

PEAK_THRESHOLD_CHOICES = ("event", "point")
"""``TrainParams.peak_threshold_choice``: event-level on the online chain, or point-wise."""

CUSUM_CHOICES = ("event", "off")
"""``TrainParams.cusum_choice``: the second warning path chosen on events, or none."""

EVENT_BETA = math.sqrt(0.5)
"""beta of the event F-beta that sets the peak threshold (see the module docstring) [-]."""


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
    """With ``peak_threshold_choice="point"``: the peak threshold maximises F-beta on the
    held-out points (1: F1, "a balance between the detection rate and accuracy"; below 1
    favours precision) [-]."""
    peak_threshold_choice: str = "point"
    """How the peak threshold is set on the validation trials: "event" (the online chain's
    event F-beta of 2.18-2.19, ``choose_peak_threshold``) or "point" (``f1_threshold``); see
    the module docstring. "point" here, so that a caller that trains on a few drives (tests,
    the model-based report, the car-following protocol, whose 1-s points are scored point-wise
    by 2.27) keeps what it had; the commands (this module's and ``sim_protocol``'s) default
    to "event"."""
    event_beta: float = EVENT_BETA
    """beta of the event F-beta of ``peak_threshold_choice="event"`` [-]."""
    cusum_choice: str = "off"
    """The second warning path (``cusum.ExcessCusum``, ``SequentialParams.cusum_drift_mps2``):
    "off", or "event": its gate, drift and threshold from the grids below, chosen on the
    validation trials by the same event F-beta as the peak threshold (``cusum_selection``;
    off unless some setting raises it). "off" by default here and in the commands (``--cusum
    event`` turns it on): see the module docstring."""
    cusum_drifts_mps2: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.3)
    """Drifts k of the second path tried [m/s^2]."""
    cusum_h_grid_mps: tuple[float, ...] = tuple(np.geomspace(0.01, 1.0, 31).round(5).tolist())
    """Its thresholds h tried [m/s]."""
    cusum_gates: tuple[float | None, ...] = (None, 0.02)
    """Its gas gates tried (``SequentialParams.cusum_gas_min``; None: no gate) [-]."""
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
        if self.peak_threshold_choice not in PEAK_THRESHOLD_CHOICES:
            raise ValueError(
                f"TrainParams.peak_threshold_choice must be one of {PEAK_THRESHOLD_CHOICES}, "
                f"not {self.peak_threshold_choice!r}"
            )
        if not self.event_beta > 0:
            raise ValueError("TrainParams.event_beta must be > 0")
        if self.cusum_choice not in CUSUM_CHOICES:
            raise ValueError(
                f"TrainParams.cusum_choice must be one of {CUSUM_CHOICES}, "
                f"not {self.cusum_choice!r}"
            )
        if not (
            self.cusum_drifts_mps2
            and min(self.cusum_drifts_mps2) >= 0
            and self.cusum_h_grid_mps
            and min(self.cusum_h_grid_mps) > 0
            and self.cusum_gates
        ):
            raise ValueError(
                "TrainParams: the second path's grids need drifts >= 0, thresholds > 0 and "
                "at least one gate"
            )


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


def _numpy(t) -> np.ndarray:
    """A torch tensor's array, or the array itself (``read_checkpoint`` gives numpy arrays)."""
    return t if isinstance(t, np.ndarray) else t.numpy()


def mlp_from_state(state: dict, mean: np.ndarray, scale: np.ndarray, threshold: float) -> Mlp:
    """The numpy classifier from a ``torch.nn.Sequential`` state dict of Linear/Tanh layers."""
    idx = sorted({int(k.split(".")[0]) for k in state})
    weights = tuple(_numpy(state[f"{i}.weight"]).astype(float) for i in idx)
    biases = tuple(_numpy(state[f"{i}.bias"]).astype(float) for i in idx)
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
class PeakCandidates:
    """The peaks of one validation series that passed stages 1-3 of the chain, in time order,
    and what stages 4-5 and the counts of 2.18-2.19 need of them. A peak's score is the peak
    classifier's output, and no peak threshold changes which peaks get one (stages 1-3 read the
    rise and shift thresholds only), so the chain at any peak threshold t warns about exactly
    those with score >= t that pass stage 4 and the hold-off (``replay_warnings``)."""

    point: np.ndarray
    """j, the peak points [-]."""
    score: np.ndarray
    """The peak classifier's output at j [0, 1]."""
    ma: np.ndarray
    """MA(j), what the hold-off's re-arm compares [m/s^2]."""
    confirmed: np.ndarray
    """Whether j passes stage 4 (the residual confirmation; all when it is off)."""
    error: np.ndarray
    """Index of the error (``event_runs``) j lies in; -1: a normal point."""
    n_error: int
    """Errors of the series [-]."""
    normal_points: int
    """Normal points of the series [-]."""


def peak_candidates(series: PointSeries, model: SequentialModel) -> PeakCandidates:
    """Run the chain (``detect_series``: ``ChainState``, the online code) over ``series`` with
    the peak threshold at 0, so that every scored peak reaches stages 4-5, and keep them."""
    probe = replace(model, peak=model.peak.with_threshold(0.0))
    d = detect_series(series, probe)
    pts = np.nonzero(d.score > 0.0)[0]
    runs = event_runs(series.ua)
    err = np.full(len(series), -1, dtype=np.int64)
    for i, (a, b) in enumerate(runs):
        err[a:b] = i
    suppressed = d.suppressed if d.suppressed is not None else np.full(len(series), "")
    return PeakCandidates(
        pts, d.score[pts], np.asarray(series.ma, float)[pts], suppressed[pts] != "residual",
        err[pts], len(runs), int(np.sum(~np.asarray(series.ua, bool))),
    )  # fmt: skip


def replay_warnings(
    c: PeakCandidates, threshold: float, hold_points: int, rearm_mps2: float | None
) -> np.ndarray:
    """Which candidates the chain warns about at peak threshold ``threshold``: score >= it
    (and > 0, as in ``ChainState.push``), stage 4 passed, and admitted by a fresh
    ``sequential.HoldOff``, the stage-5 object of the chain itself."""
    hold = HoldOff(hold_points, rearm_mps2)
    out = np.zeros(len(c.point), dtype=bool)
    for i in np.nonzero((c.score >= threshold) & (c.score > 0.0) & c.confirmed)[0]:
        out[i] = hold.admit(int(c.point[i]), float(c.ma[i]))
    return out


@dataclass(frozen=True, slots=True)
class ThresholdPoint:
    """The validation counts of the chain at one peak threshold."""

    threshold: float
    errors: int
    detected: int
    """Errors with at least one warning (2.18) [-]."""
    false_alarms: int
    """Normal points with a warning (2.19) [-]."""
    normal_hours: float
    f_beta: float
    """``metrics.event_f_beta`` of the counts [-]."""

    @property
    def false_alarms_per_hour(self) -> float:
        return self.false_alarms / self.normal_hours if self.normal_hours > 0 else math.nan


def threshold_point(
    cands: Sequence[PeakCandidates], threshold: float, hold_points: int,
    rearm_mps2: float | None, beta: float, point_interval_s: float,
) -> ThresholdPoint:  # fmt: skip
    """Errors detected and false alarms of the chain at ``threshold`` over all ``cands``."""
    errors = detected = false_alarms = normal = 0
    for c in cands:
        w = replay_warnings(c, threshold, hold_points, rearm_mps2)
        hit = c.error[w]
        detected += len(np.unique(hit[hit >= 0]))
        false_alarms += int(np.sum(hit < 0))
        errors += c.n_error
        normal += c.normal_points
    f = event_f_beta(detected, errors, false_alarms, beta) if errors else math.nan
    hours = normal * point_interval_s / 3600.0
    return ThresholdPoint(float(threshold), errors, detected, false_alarms, hours, f)


def choose_peak_threshold(
    cands: Sequence[PeakCandidates], hold_points: int, rearm_mps2: float | None, beta: float,
    point_interval_s: float,
) -> tuple[ThresholdPoint, list[ThresholdPoint]] | None:  # fmt: skip
    """The event-level peak threshold: the chain's counts at every distinct candidate score s
    (the thresholds at which its warnings change), the highest ``f_beta`` taken, the highest
    threshold among equals (fewer warnings for the same score). The threshold returned lies
    halfway between that s and the next lower candidate score (the same warnings on these
    trials; no candidate sits on it, so the last bits of a forward pass cannot flip one),
    rounded to 10 decimals where that keeps it strictly inside. None without candidates or
    errors. Also the whole sweep, highest threshold first."""
    # Peak scores only (a second-path alarm's ``ALARM_SCORE`` warns at every threshold).
    parts = [c.score[(c.score > 0.0) & (c.score <= 1.0)] for c in cands]
    scores = np.unique(np.concatenate(parts or [np.empty(0)]))
    if not len(scores) or not sum(c.n_error for c in cands):
        return None
    sweep = [
        threshold_point(cands, float(t), hold_points, rearm_mps2, beta, point_interval_s)
        for t in scores[::-1]
    ]
    best = 0
    for i, pt in enumerate(sweep):
        if pt.f_beta > sweep[best].f_beta:
            best = i
    hi = sweep[best].threshold
    k = len(scores) - 1 - best  # index of hi in the ascending scores
    thr = hi
    if k > 0:
        lo = float(scores[k - 1])
        thr = 0.5 * (lo + hi)
        rounded = round(thr, 10)
        if lo < rounded <= hi:
            thr = rounded
    return replace(sweep[best], threshold=thr), sweep


ALARM_SCORE = 2.0
"""The score a second-path alarm carries among the candidates (``with_alarms``): above every
peak threshold (a probability), so that it warns at each, as the chain ORs the two paths."""


def with_alarms(c: PeakCandidates, alarm: np.ndarray, ma: np.ndarray,
                error: np.ndarray) -> PeakCandidates:  # fmt: skip
    """The candidates of the chain with the second path on: its alarms (``alarm``, a flag per
    point of the series) join the peaks with ``ALARM_SCORE`` and stage 4 passed (stage 4
    confirms peaks only); ``ma`` and ``error`` per point of the series as in
    ``PeakCandidates``. The hold-off then sees both paths' warnings in time order, as in
    ``ChainState.push``."""
    pts = np.nonzero(alarm)[0]
    if not len(pts):
        return c
    allp = np.union1d(c.point, pts)
    score = np.zeros(len(allp))
    confirmed = np.zeros(len(allp), dtype=bool)
    at = np.searchsorted(allp, c.point)
    score[at], confirmed[at] = c.score, c.confirmed
    at = np.searchsorted(allp, pts)
    score[at], confirmed[at] = ALARM_SCORE, True
    return replace(c, point=allp, score=score, ma=np.asarray(ma, float)[allp],
                   confirmed=confirmed, error=np.asarray(error)[allp])  # fmt: skip


@dataclass(frozen=True, slots=True)
class AlarmTrial:
    """What the second path's choice needs of one validation series besides its peaks."""

    peaks: PeakCandidates
    residual: np.ndarray
    """r at every point, as the chain computes it (``sequential.chain_residuals``) [m/s^2]."""
    gas: np.ndarray
    """GP_d at every point [-]."""
    ma: np.ndarray
    error: np.ndarray
    """Index of the error each point lies in (-1: normal) [-]."""
    brake: np.ndarray
    """BP_d at every point [-]."""


def alarm_trial(series: PointSeries, model: SequentialModel, peaks: PeakCandidates) -> AlarmTrial:
    r, gas, brake = chain_residuals(series, model)
    err = np.full(len(series), -1, dtype=np.int64)
    for i, (a, b) in enumerate(event_runs(series.ua)):
        err[a:b] = i
    return AlarmTrial(peaks, r, gas, np.asarray(series.ma, float), err, brake)


def cusum_selection(
    trials: Sequence[AlarmTrial], model: SequentialModel, tp: TrainParams
) -> tuple[SequentialModel, dict]:  # fmt: skip
    """The second path on the validation trials: every (gate, drift, threshold) of the grids
    at the model's peak threshold, the one with the highest event F-beta kept only if it beats
    the chain without the path (ties: the earlier gate, the lower drift, the higher
    threshold); the brake gate is the chain's (``SequentialParams.cusum_brake_max``), not
    chosen. The model with that setting (unchanged when nothing beat it) and the counts.

    The peak threshold stays the one chosen without the path. Choosing it again with the path
    on (as the first version did) lets the path take over the peak path's work on the
    validation trials: for the shipped detector it moved 0.9982 -> 0.99996, the peak path
    nearly off, and its real-time false alarms and reaction times grew on sets unlike the
    validation trials (gas ramps, a weak brake), while in none of the 5 x 100/20 folds did it
    move the threshold at all. The path is an addition to the chain; it is kept only when it
    adds, and the chain it adds to stays as chosen."""
    c = model.chain
    tau = model.features.point_interval_s
    hold, rearm, beta = c.hold_points(tau), c.hold_rearm_mps2, tp.event_beta
    peaks = [t.peaks for t in trials]
    base = threshold_point(peaks, model.peak.threshold, hold, rearm, beta, tau)
    h_grid = np.sort(np.asarray(tp.cusum_h_grid_mps, dtype=float))[::-1]
    brake_max = c.cusum_brake_max
    best, best_key = base, None
    for gate in tp.cusum_gates:
        for drift in tp.cusum_drifts_mps2:
            flags = [
                alarm_flags(t.residual, t.gas, drift, h_grid, gate, tau, t.brake, brake_max)
                for t in trials
            ]
            for i, h in enumerate(h_grid):
                cands = [with_alarms(t.peaks, f[:, i], t.ma, t.error)
                         for t, f in zip(trials, flags, strict=True)]  # fmt: skip
                pt = threshold_point(cands, model.peak.threshold, hold, rearm, beta, tau)
                if pt.f_beta > best.f_beta:
                    best, best_key = pt, (gate, float(drift), float(h))
    out = {"without": _point_dict(base), "grid_points": len(tp.cusum_gates)
           * len(tp.cusum_drifts_mps2) * len(h_grid)}  # fmt: skip
    if best_key is None:
        out["chosen"] = None
        return model, out
    gate, drift, h = best_key
    model = replace(model, chain=replace(c, cusum_drift_mps2=drift, cusum_h_mps=h,
                                         cusum_gas_min=gate))  # fmt: skip
    out["chosen"] = {"gas_min": gate, "drift_mps2": drift, "h_mps": h, "brake_max": brake_max}
    out["with"] = _point_dict(best)
    return model, out


@dataclass(frozen=True, slots=True)
class Trained:
    model: SequentialModel
    states: dict
    """Per stage: state dict, mean, scale (what ``save_model`` writes)."""
    counts: dict
    """Per stage: training points and UA points among them."""
    notes: tuple[str, ...]
    selection: dict = field(default_factory=dict)
    """The peak threshold on the validation trials by each choice (``peak_threshold_choice``)
    with the chain's counts there: {"chosen", "criterion", "event": {...}, "point": {...}}
    (empty without validation trials)."""
    cusum: dict = field(default_factory=dict)
    """The second path's choice on the validation trials (``cusum_selection``; empty when
    ``cusum_choice`` is "off" or nothing could be chosen)."""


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
    validation = [s for i, s in enumerate(series) if i in val_idx]
    selection = peak_selection(validation, model, tp)
    if selection and tp.peak_threshold_choice == "event":
        thr = selection["event"]["threshold"]
        model = replace(model, peak=model.peak.with_threshold(thr))
        states["peak"] = {**states["peak"], "threshold": thr}
    elif not selection and tp.peak_threshold_choice == "event":
        notes.append("peak threshold point-wise: no validation errors or peaks to choose by events")
    cusum: dict = {}
    if tp.cusum_choice == "event" and validation and model.expected is not None:
        trials = [alarm_trial(s, model, peak_candidates(s, model)) for s in validation]
        if sum(t.peaks.n_error for t in trials):
            model, cusum = cusum_selection(trials, model, tp)
            states["peak"] = {**states["peak"], "threshold": model.peak.threshold}
    return Trained(model, states, counts, tuple(notes), selection, cusum)


def peak_selection(validation: Sequence[PointSeries], model: SequentialModel,
                   tp: TrainParams) -> dict:  # fmt: skip
    """Both peak-threshold choices on the validation series with the chain's counts there
    (``model`` carries the point-wise one); empty when the event choice has nothing to go on."""
    if not validation:
        return {}
    tau = model.features.point_interval_s
    hold, rearm = model.chain.hold_points(tau), model.chain.hold_rearm_mps2
    cands = [peak_candidates(s, model) for s in validation]
    chosen = choose_peak_threshold(cands, hold, rearm, tp.event_beta, tau)
    if chosen is None:
        return {}
    event, sweep = chosen
    point = threshold_point(cands, model.peak.threshold, hold, rearm, tp.event_beta, tau)
    return {
        "chosen": tp.peak_threshold_choice,
        "criterion": f"event F-beta of (2.18, 2.19), beta^2 = {tp.event_beta**2:.3g}",
        "beta": tp.event_beta,
        "validation_trials": len(validation),
        "event": _point_dict(event),
        "point": _point_dict(point),
        "sweep_thresholds": len(sweep),
    }


def _point_dict(pt: ThresholdPoint) -> dict:
    return {**asdict(pt), "false_alarms_per_hour": pt.false_alarms_per_hour}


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
            "chain": chain_dict(m.chain),
            "stages": stages,
        },
        Path(path),
    )


def chain_dict(chain: SequentialParams) -> dict:
    """The chain's settings as written to ``model.pt`` and the card. Without the second path
    its settings mean nothing and are left out (``load_model`` gives them their defaults): a
    chain without it writes the same bytes as before the path existed, so the card's command
    reproduces those weights, and the card holds no infinite h (not JSON)."""
    out = _plain(asdict(chain))
    if chain.cusum_drift_mps2 is None:
        for key in SECOND_PATH_FIELDS:
            del out[key]
    return out


SECOND_PATH_FIELDS = ("cusum_drift_mps2", "cusum_h_mps", "cusum_gas_min", "cusum_brake_max")
"""The ``SequentialParams`` fields of the second warning path (``save_model``)."""


def _plain(d: dict) -> dict:
    return {k: (_plain(v) if isinstance(v, dict) else v) for k, v in d.items()}


def load_model(path: str | Path) -> SequentialModel:
    """Read ``model.pt``: tensors and plain values only, as ``torch.load(weights_only=True)``
    reads it, but without importing torch (``checkpoint.read_checkpoint``)."""
    from ua_sumo.detect.checkpoint import read_checkpoint

    blob = read_checkpoint(path)
    if blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: unknown model format {blob.get('format')!r}")
    fd = dict(blob["features"])
    fd["smoothing"] = SmoothingParams(**fd["smoothing"])
    features = FeatureParams(**fd)
    chain = SequentialParams(**blob["chain"])
    mlps: dict[str, Mlp | None] = {"shift": None, "expected": None}
    for name, st in blob["stages"].items():
        mlps[name] = mlp_from_state(
            st["state"], _numpy(st["mean"]), _numpy(st["scale"]), float(st["threshold"])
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
    ap.add_argument(
        "--peak-beta",
        type=float,
        default=1.0,
        help="point-wise F-beta of the peak threshold (--peak-threshold point)",
    )
    ap.add_argument(
        "--peak-threshold",
        choices=PEAK_THRESHOLD_CHOICES,
        default="event",
        help="peak threshold by the online chain's event F-beta on the validation "
        "trials (event) or by point-wise F-beta (point)",
    )
    ap.add_argument(
        "--event-beta",
        type=float,
        default=EVENT_BETA,
        help="beta of the event F-beta (default: sqrt(0.5))",
    )
    ap.add_argument(
        "--cusum",
        choices=CUSUM_CHOICES,
        default="off",
        help="second warning path, a CUSUM of the residual, chosen on the validation trials "
        "by the event F-beta (event; off unless it raises it) or none (off, the default)",
    )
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
        seed=args.seed, epochs=args.epochs, peak_beta=args.peak_beta, ua_window_s=args.ua_window,
        peak_threshold_choice=args.peak_threshold, event_beta=args.event_beta,
        cusum_choice=args.cusum,
    )  # fmt: skip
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
        "chain_params": chain_dict(trained.model.chain),
        "train_params": asdict(tp),
        "stage_points": trained.counts,
        "thresholds": {k: v["threshold"] for k, v in trained.states.items() if k != "expected"},
        "peak_threshold_selection": trained.selection,
        "cusum_selection": trained.cusum,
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
    lines += _selection_lines(card.get("peak_threshold_selection") or {})
    lines += _cusum_lines(card.get("cusum_selection") or {})
    lines += [f"- note: {n}" for n in card["notes"]]
    lines += ["", "| metric | train | test |", "|---|---|---|"]
    for key in ("points", "errors", "detected", "false_alarms", "detection_rate", "precision",
                "dr_ua", "dr_normal", "dr_overall", "false_alarms_per_hour",
                "reaction_time_mean_s", "reaction_time_median_s"):  # fmt: skip
        a, b = card["metrics_train"][key], card["metrics_test"][key]
        lines.append(f"| {key} | {_fmt(a)} | {_fmt(b)} |")
    return "\n".join(lines) + "\n"


def _selection_lines(sel: dict) -> list[str]:
    """The card's lines on the peak threshold: both choices on the validation trials."""
    if not sel:
        return []
    out = [
        f"- peak threshold: the {sel['chosen']} choice; on the {sel['validation_trials']} "
        f"validation trials (held out from fitting), the online chain with its hold-off:"
    ]
    for key, label in (("event", f"event ({sel['criterion']})"), ("point", "point-wise F-beta")):
        v = sel[key]
        out.append(
            f"  - {label}: threshold {v['threshold']:.6g}, {v['detected']}/{v['errors']} errors, "
            f"{v['false_alarms']} false alarms ({v['false_alarms_per_hour']:.2f} per hour of "
            f"{v['normal_hours']:.2f} h), event F-beta {v['f_beta']:.4f}"
        )
    return out


def _cusum_lines(sel: dict) -> list[str]:
    """The card's lines on the second warning path's choice on the validation trials."""
    if not sel:
        return []

    def counts(v: dict) -> str:
        return (
            f"{v['detected']}/{v['errors']} errors, {v['false_alarms']} false alarms, "
            f"event F-beta {v['f_beta']:.4f}"
        )

    out = [f"- second path (CUSUM of the residual), {sel['grid_points']} settings tried on the "
           f"validation trials; without it: {counts(sel['without'])}"]  # fmt: skip
    ch = sel.get("chosen")
    if ch is None:
        out.append("  - none raised the event F-beta: the path is off")
        return out
    out.append(
        f"  - chosen: gas gate {ch['gas_min']}, brake gate {ch.get('brake_max')}, drift "
        f"{ch['drift_mps2']} m/s^2, threshold {ch['h_mps']} m/s: {counts(sel['with'])}"
    )
    if "with_peak_again" in sel:
        v = sel["with_peak_again"]
        out.append(f"  - peak threshold chosen again with it: {v['threshold']:.6g}, {counts(v)}")
    return out


def _fmt(v: float | int) -> str:
    return str(v) if isinstance(v, int) else f"{v:.4g}"


if __name__ == "__main__":
    raise SystemExit(main())
