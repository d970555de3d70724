"""The multilayer sequential detector of section 2.4.4 (Fig. 2.15-2.16), numpy side.

"UA usually starts with an obvious increase of acceleration. [...] the acceleration of the
vehicle will reach a peak value in a short period of time." Three MLP classifiers on the feature
vector of 2.24 (``features.py``), each with an adjustable output threshold, chained as the text
describes:

1. *rise*: at every point whose MA rose by more than ``rise_min_mps2`` over the last
   ``rise_span_points`` points ("time points where acceleration increases obviously"; one point
   at the car-following set's 1-s points, a few at 0.1-s points, where a rise of a few tenths
   of a second is the symptom and one interval holds mostly noise); its threshold is set for a
   high detection rate ("regardless of its accuracy"). When it fires, the detector watches for
   an acceleration peak for ``peak_window_points`` points.
2. *peak*: at an MA peak (MA(j) >= MA(j-1) and MA(j) > MA(j+1)) inside that window ("If an
   acceleration peak is found in a short period of time, the features of this peak are sent to
   the second classifier"); threshold balanced between detection rate and precision.
3. *shift*: when a gear shift is seen within ``shift_window_s`` before the peak or at the
   point after it, the third classifier, trained on such peaks, decides whether the peak is the
   shift shock (no warning) or UA ("If the possibility of the shift shock is ruled out, the
   system gives a warning"). A shift is a relative change of the gear ratio GR = RPM / V (2.23)
   above ``shift_rel_change`` over ``shift_span_s`` (the plant moves the ratio smoothly over a
   shift), with speed and engine speed above their floors at both ends (at idle the converter's
   slip moves GR too). GR also moves when the converter slips on a tip-in; those peaks go to
   the third classifier as well, which is trained on what such points look like.

Beyond the text (``SequentialParams.residual_taps`` > 0): a fourth network, trained on normal
points only, regresses MA on the pedal, speed and gear-ratio features (the acceleration the
driver's pedals imply in normal driving, learnt from data, no plant model); its residual
r = MA - MA_hat at the last ``residual_taps`` taps is appended to every classifier's vector. UA
is exactly acceleration the pedals do not explain, and a residual makes that one number instead
of a relation the classifiers must learn from few UA points. That network also reads the inputs
of ``features.EXPECTED_ONLY_PREFIXES`` (the pedals through their lags, RPM, GR at every point),
which come last in the vector; the classifiers read the columns before them
(``classifier_width``) and the residual taps.

Two optional stages after the third classifier, ours (the text stops at "the system gives a
warning"), applied in this order to a peak that passed it:

4. *residual confirmation* (``confirm_min_residual_mps2``, needs ``residual_taps`` > 0): the
   residual at the decision point k = j + 1 must reach the given value. Its one-sided form is
   the sign of the optimal test (``cusum``, ``limit``): UA only adds acceleration the pedals do
   not explain. Off by default: on the validation trials of the five 100/20 training folds
   every threshold tried (r_k >= 0 to 0.15 m/s^2, a windowed GLR and CUSUMs of the residual)
   cost detected errors (r_k >= 0: 173 of 175 kept, false alarms 30 -> 23 with a 3-s
   hold).
5. *alarm hold-off* (``hold_s``): after a warning no new warning is given for ``hold_s``,
   unless its peak's MA is higher than the warned peak's by more than ``hold_rearm_mps2`` (UA
   adds acceleration the pedals do not explain, so a higher peak is new evidence, a repeat at
   the same level is not); a suppressed warning does not extend the hold. A warning is a
   request to act (the brake assist cuts the engine), and half of the false alarms of the
   cascade without it were repeats in the 3 s after an error it had already warned about, the
   car still answering the fault and the driver reacting (``sim_protocol``, "where the false
   alarms come from"). Section 2.4 counts "one false alarm when one normal time point is
   considered abnormal" (2.19), and its system "could detect multiple points of an error"; the
   hold keeps the first of them. Without the re-arm a false alarm just before an error held
   off its warnings: on the real-time gas-ramp set (Fig. 2.19) a 3-s hold lost 4 of its 80
   detected errors, each after a warning 0.1-1.1 s before the error's first point.
   ``train.HOLD_S`` and ``train.HOLD_REARM_MPS2`` give the values at 0.1-s points, chosen on
   training folds only.

A second warning path beside stages 1-3, ours (``SequentialParams.cusum_drift_mps2``, needs
``residual_taps`` > 0): a one-sided CUSUM with a drift on the same residual, S_j = max(0, S_{j-1} +
(r_j - k) tau), alarms at S_j >= h (``cusum.ExcessCusum``; held at 0 while the driver brakes,
optionally also while the gas is released). Its alarm about j is OR-ed with the peak path's warning
and goes through stage 5 like it (stage 4 confirms peaks only). Why: of the test errors the cascade
missed on the 5 x 100/20 split, most start while the driver presses the gas and are modest (GP_err
below 0.2, or little pedal headroom left): a sustained excess acceleration of a few tenths of m/s^2
with no clear rise and peak, which the rise and peak classifiers look for. Summing the residual is
how the optimal test for a mean change of a known size works (``cusum``, ``limit``); h and k are
chosen on the validation trials by the event F-beta that set the peak threshold, which stays as
chosen without the path (``train.cusum_selection``).

The warning belongs to the peak point j; it is decided when point j + 1 is known (its peak test
needs MA(j + 1)), so ``decision_time_s`` is the time of point j + 1.

``Mlp.prob`` is the forward pass from the trained weights (torch only trains them, in
``train.py``), compiled (``_mlp_kernel``; ``Mlp.logits``, for whole training sets, is numpy);
the offline ``detect_series`` and the online detector (``online.py``) both run
``ChainState.push`` point by point, so their decisions are the same on the same trace.
"""

from __future__ import annotations

import math
import operator
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ua_sumo.detect._mlp_kernel import mlp_logit, mlp_residual, pack
from ua_sumo.detect.cusum import ExcessCusum
from ua_sumo.detect.features import (
    EXPECTED_ONLY_PREFIXES,
    FeatureParams,
    PointSeries,
    feature_matrix,
)
from ua_sumo.vehicle._jit import HAVE_NUMBA


@dataclass(frozen=True, slots=True)
class SequentialParams:
    """The chain of Fig. 2.16."""

    rise_min_mps2: float = 0.3
    """MA increase over ``rise_span_points`` that makes a point a rise candidate [m/s^2]."""
    rise_span_points: int = 1
    """Points over which the MA increase of a rise candidate is measured [-]."""
    peak_window_points: int = 3
    """Points, from a rise warning on, in which a peak is sent to the second classifier [-]."""
    shift_window_s: float = 0.4
    """A shift seen this long before a peak (or at the point after it) is 'near' [s]."""
    shift_span_s: float = 0.3
    """GR is compared over this span: a shift moves the ratio over a few tenths of a second [s]."""
    shift_rel_change: float = 0.15
    """Relative change of GR over the span that marks a gear shift [-]."""
    shift_min_speed_mps: float = 3.0
    """Below this speed GR is not used [m/s]."""
    shift_min_rpm: float = 900.0
    """Below this engine speed GR is not used: at idle the converter slips and RPM / V grows
    as the car slows, with no shift [rpm]."""
    residual_taps: int = 0
    """Taps of the expected-acceleration residual appended to the features (0: none) [-]."""
    confirm_min_residual_mps2: float | None = None
    """Stage 4: a warning needs the residual r = MA - MA_hat at its decision point to be at
    least this (None: no confirmation; needs ``residual_taps`` > 0) [m/s^2]."""
    hold_s: float = 0.0
    """Stage 5: after a warning, none for this long (0: every warning stands; the text's chain);
    measured from the warned point [s]."""
    hold_rearm_mps2: float | None = None
    """Stage 5: a warning inside the hold still stands when its peak's MA exceeds the MA of the
    peak that started the hold by more than this (None: the hold is absolute) [m/s^2]."""
    cusum_drift_mps2: float | None = None
    """The second warning path (``ExcessCusum``): the drift k of a one-sided CUSUM on the
    residual, S_j = max(0, S_{j-1} + (r_j - k) tau) (None: no second path; needs
    ``residual_taps`` > 0) [m/s^2]."""
    cusum_h_mps: float = math.inf
    """Its alarm threshold on S: the speed the pedals do not explain, gained beyond the drift
    [m/s]."""
    cusum_gas_min: float | None = None
    """S grows only while the delayed gas pedal GP_d (``gp_d_lag0``) is above this and is 0
    elsewhere (None: at every point) [-]."""
    cusum_brake_max: float | None = 0.02
    """S is 0 while the delayed brake pedal BP_d (``bp_d_lag0``) is above this (None: no brake
    gate): a brake weaker than MA_hat expects leaves a positive residual all through a stop,
    which the sum would take for UA (``cusum.ExcessCusum``); UA while braking is the peak
    path's. 0.02 of pedal travel: above the pedal's rest, below any braking the plant feels
    [-]."""

    def __post_init__(self) -> None:
        if self.peak_window_points < 1 or self.rise_span_points < 1:
            raise ValueError("peak_window_points and rise_span_points must be >= 1")
        if not (self.shift_window_s >= 0 and self.shift_span_s > 0):
            raise ValueError("shift_window_s >= 0 and shift_span_s > 0 required")
        if not (self.shift_rel_change > 0 and self.shift_min_speed_mps >= 0):
            raise ValueError("shift_rel_change must be > 0, shift_min_speed_mps >= 0")
        if self.residual_taps < 0:
            raise ValueError("residual_taps must be >= 0")
        if self.confirm_min_residual_mps2 is not None and self.residual_taps == 0:
            raise ValueError("confirm_min_residual_mps2 needs residual_taps > 0")
        if not self.hold_s >= 0:
            raise ValueError("hold_s must be >= 0")
        if self.hold_rearm_mps2 is not None and not self.hold_rearm_mps2 >= 0:
            raise ValueError("hold_rearm_mps2 must be >= 0 (or None)")
        if self.cusum_drift_mps2 is not None:
            if self.residual_taps == 0:
                raise ValueError("cusum_drift_mps2 needs residual_taps > 0 (the residual)")
            if not (self.cusum_drift_mps2 >= 0 and self.cusum_h_mps > 0):
                raise ValueError("cusum_drift_mps2 must be >= 0 and cusum_h_mps > 0")
        if self.cusum_brake_max is not None and not self.cusum_brake_max >= 0:
            raise ValueError("cusum_brake_max must be >= 0 (or None)")

    def hold_points(self, point_interval_s: float) -> int:
        """The hold-off in points [-]."""
        return round(self.hold_s / point_interval_s)

    def span_points(self, point_interval_s: float) -> int:
        """The GR span in points (at least one) [-]."""
        return max(1, round(self.shift_span_s / point_interval_s))

    def window_points(self, point_interval_s: float) -> int:
        """The shift window in points [-]."""
        return round(self.shift_window_s / point_interval_s)


@dataclass(frozen=True, slots=True)
class Mlp:
    """A trained classifier: standardisation, tanh hidden layers, logistic output, threshold."""

    weights: tuple[np.ndarray, ...]
    """Weight matrices (out, in) of each layer."""
    biases: tuple[np.ndarray, ...]
    mean: np.ndarray
    """Feature means of its training set."""
    scale: np.ndarray
    """Feature standard deviations of its training set (ones where constant)."""
    threshold: float
    """Adjustable output threshold: UA-like when prob >= threshold [0, 1]."""
    _layers: tuple = field(init=False, repr=False, compare=False)
    """(weights, biases, tanh after?) per layer with the standardisation folded into the first
    layer (W (x - m) / s + b = (W / s) x + (b - W m / s)): two array operations fewer per
    point online."""
    _params: np.ndarray = field(init=False, repr=False, compare=False)
    """``_layers`` packed for the compiled pass (``_mlp_kernel.pack``)."""
    _layout: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w0 = self.weights[0] / self.scale
        b0 = self.biases[0] - w0 @ self.mean
        ws = (w0, *self.weights[1:])
        bs = (b0, *self.biases[1:])
        last = len(ws) - 1
        layers = tuple((w, b, k < last) for k, (w, b) in enumerate(zip(ws, bs, strict=True)))
        object.__setattr__(self, "_layers", layers)
        params, layout = pack(layers)
        object.__setattr__(self, "_params", params)
        object.__setattr__(self, "_layout", layout)

    def logit(self, x: np.ndarray) -> float:
        """Forward pass of one feature vector (1-D float array), before the logistic output:
        the compiled pass (``_mlp_kernel``; the numpy pass ``logit_numpy`` without numba).
        The two differ in the last bits only (a few 1e-15)."""
        if not HAVE_NUMBA:  # pragma: no cover - the plain-Python kernel would be far slower
            return self.logit_numpy(x)
        return mlp_logit(x, self._params, self._layout)

    def residual(self, features: np.ndarray, idx: np.ndarray, target: float) -> float:
        """``target - logit(features[idx])``, NaN when an input or the target is not finite:
        the chain's residual r = MA - MA_hat (one compiled call, ``_mlp_kernel.mlp_residual``;
        ``idx`` int64)."""
        if not HAVE_NUMBA:  # pragma: no cover - the numpy pass
            x = features[idx]
            ok = math.isfinite(float(x.sum())) and math.isfinite(target)
            return target - self.logit_numpy(x) if ok else math.nan
        return mlp_residual(features, idx, target, self._params, self._layout)

    def logit_numpy(self, x: np.ndarray) -> float:
        """``logit`` in numpy (the reference of the compiled pass)."""
        h = x
        for w, b, squash in self._layers:
            h = w @ h + b
            if squash:
                h = np.tanh(h)
        return float(h[0])

    def logits(self, x: np.ndarray) -> np.ndarray:
        """Forward pass of rows of ``x`` (2-D) at once (for training sets; the chain uses
        ``logit`` point by point)."""
        h = (np.asarray(x, dtype=float) - self.mean) / self.scale
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w.T + b
            if k < last:
                h = np.tanh(h)
        return h[:, 0]

    def prob(self, x: np.ndarray) -> float:
        z = self.logit(x)
        return 1.0 / (1.0 + math.exp(-z)) if z > -700 else 0.0

    def with_threshold(self, threshold: float) -> Mlp:
        return Mlp(self.weights, self.biases, self.mean, self.scale, float(threshold))


@dataclass(frozen=True, slots=True)
class SequentialModel:
    """The three classifiers and the settings they were trained with."""

    features: FeatureParams
    chain: SequentialParams
    rise: Mlp
    peak: Mlp
    shift: Mlp | None
    """None when the training data held no usable shift peaks (then no veto at shifts)."""
    expected: Mlp | None = None
    """The regression of MA on ``expected_inputs`` (linear output, its ``logit``) when
    ``chain.residual_taps`` > 0."""

    def __post_init__(self) -> None:
        if (self.chain.residual_taps > 0) != (self.expected is not None):
            raise ValueError("an expected-acceleration model goes with residual_taps > 0")


def expected_inputs(names: tuple[str, ...]) -> np.ndarray:
    """Columns of the feature vector the expected-acceleration model reads: the delayed pedals,
    V^2 and GR, and the inputs only it reads (``EXPECTED_ONLY_PREFIXES``); not MA itself."""
    return np.array([i for i, n in enumerate(names) if not n.startswith("ma_lag")])


def classifier_width(names: tuple[str, ...]) -> int:
    """The classifiers read the first this many columns of the feature vector (2.24 and GR):
    the expected-acceleration network's own inputs come after them."""
    own = [n.startswith(EXPECTED_ONLY_PREFIXES) for n in names]
    width = own.index(True) if any(own) else len(names)
    if any(own[:width]) or not all(own[width:]):
        raise ValueError("the expected-only features must come last in the vector")
    return width


def residual_columns(
    feats: np.ndarray, ma: np.ndarray, model_expected: Mlp, taps: int, spacing: int,
    names: tuple[str, ...],
) -> np.ndarray:  # fmt: skip
    """Residual taps r(t - j s tau), j < ``taps``, of a whole series (NaN where unknown)."""
    idx = expected_inputs(names)
    valid = np.all(np.isfinite(feats[:, idx]), axis=1) & np.isfinite(ma)
    r = np.full(len(ma), np.nan)
    if valid.any():
        r[valid] = ma[valid] - model_expected.logits(feats[valid][:, idx])
    cols = []
    for j in range(taps):
        c = np.full(len(r), np.nan)
        c[j * spacing :] = r[: len(r) - j * spacing] if j else r
        cols.append(c)
    return np.column_stack(cols)


def is_shift(
    a: tuple[float, float, float], b: tuple[float, float, float], p: SequentialParams
) -> bool:
    """A gear shift between two points a (earlier) and b, each (GR, speed, RPM)."""
    (gr_a, v_a, rpm_a), (gr_b, v_b, rpm_b) = a, b
    # Python's min(x, y) and max(x, y) written out (y if y < x else x; y if y > x else x, NaN
    # included): the chain calls this at every point, and the builtins cost more.
    if (v_b if v_b < v_a else v_a) <= p.shift_min_speed_mps or (
        rpm_b if rpm_b < rpm_a else rpm_a
    ) <= p.shift_min_rpm:
        return False
    hi = gr_b if gr_b > gr_a else gr_a
    return bool(hi > 0 and abs(gr_b - gr_a) / hi > p.shift_rel_change)


class ChainOutput(NamedTuple):
    """What one pushed point k decides: about the peak candidate j = k - 1. (A named tuple:
    one is made per point, and a frozen dataclass costs several times more to build.)"""

    point: int
    """j, the point the decision is about (-1: none yet)."""
    warning: bool
    score: float
    """Peak-classifier output where j reached it and passed the shift stage, else 0."""
    rise_prob: float
    """Rise-classifier output at k (NaN when k is not a rise candidate)."""
    shift_prob: float = math.nan
    """Shift-classifier output at j (NaN when j was not sent to the third stage)."""
    suppressed: str = ""
    """Why a peak over the threshold gave no warning after the third stage: 'residual'
    (stage 4), 'hold' (stage 5), '' (none); about the peak path (a peak that failed stage 4
    stays 'residual' when a second-path alarm at the same point is held off)."""
    cusum: float = math.nan
    """The second path's statistic S_j after point j (NaN: no second path) [m/s]."""
    cusum_alarm: bool = False
    """Whether S_j reached its threshold (before the hold-off)."""


_output = tuple.__new__
"""``_output(ChainOutput, values)`` builds the named tuple without its Python-level ``__new__``
(all eight fields given): the chain makes one per point."""


class HoldOff:
    """Stage 5, the alarm hold-off, with its state: ``ChainState.push`` asks it about every
    peak that passed stages 1-4, and ``train.peak_threshold_sweep`` replays the same object
    over such peaks at other peak thresholds (the stage reads only j and MA(j), so the replay
    is the chain's decision)."""

    __slots__ = ("hold_points", "rearm_mps2", "last_point", "last_ma")

    def __init__(self, hold_points: int, rearm_mps2: float | None) -> None:
        # No new warning within hold_points [-] of the last one, unless its peak's MA exceeds
        # the held one's by more than rearm_mps2 [m/s^2] (None: never).
        self.hold_points = hold_points
        self.rearm_mps2 = rearm_mps2
        self.last_point = -(10**9)
        self.last_ma = math.inf

    def admit(self, j: int, ma_j: float) -> bool:
        """Whether a warning about peak j (MA(j) = ``ma_j``) stands; a standing one restarts
        the hold, a suppressed one does not."""
        rearm = self.rearm_mps2
        if j - self.last_point <= self.hold_points and not (
            rearm is not None and ma_j > self.last_ma + rearm
        ):
            return False
        self.last_point, self.last_ma = j, ma_j
        return True


class ChainState:
    """Explicit state of the chain; ``push`` takes one point's values in time order.

    A point's classifier vector (its features up to ``classifier_width`` and the residual
    taps) is built only when a classifier reads it (a rise candidate, an armed peak: a few
    points in ten), and once; the expected network's residual is computed at every point by
    one compiled call (``_mlp_kernel.mlp_residual``), since later points' taps read it."""

    def __init__(self, model: SequentialModel) -> None:
        self.model = model
        self.reset()

    def reset(self) -> None:
        m = self.model
        c = m.chain
        self.k = -1
        self._ma: deque[float] = deque(maxlen=max(3, c.rise_span_points + 1))
        # Per point [features, residual taps (None: no residual stage), vector or None,
        # vector finite]: the last two filled by ``_vector`` when first needed.
        self._feat: deque[list] = deque(maxlen=2)
        tau = m.features.point_interval_s
        self._span = c.span_points(tau)
        self._window = c.window_points(tau)
        self._gr: deque[tuple[float, float, float]] = deque(maxlen=self._span + 1)
        self._fires: deque[int] = deque()
        self._shifts: deque[int] = deque()
        self._spacing = m.features.tap_spacing_points
        taps = c.residual_taps
        self._res: deque[float] = deque(maxlen=max(1, (taps - 1) * self._spacing + 1))
        # Tap j is the residual j * spacing points back: self._res[-back] when stored.
        self._tap_back = tuple(1 + j * self._spacing for j in range(taps))
        # All of them at once (a tuple) once the deque is full: its maxlen is the farthest.
        backs = tuple(-b for b in self._tap_back)
        self._get_taps = (
            operator.itemgetter(*backs) if len(backs) > 1 else lambda d: tuple(d[i] for i in backs)
        )
        self._res_idx = np.ascontiguousarray(expected_inputs(m.features.names), dtype=np.int64)
        self._width = classifier_width(m.features.names)
        self._holdoff = HoldOff(c.hold_points(tau), c.hold_rearm_mps2)
        # The settings push reads at every point, as plain attributes.
        self._rise_span = c.rise_span_points
        self._rise_min = c.rise_min_mps2
        self._peak_window = c.peak_window_points
        self._shift_drop = self._window + 2
        # The second path (``ExcessCusum``), fed point j at push k = j + 1 (its warning, like
        # the peak's, is about j): the pending (residual, GP_d, BP_d) of the newest point.
        self._cusum = (
            None
            if c.cusum_drift_mps2 is None
            else ExcessCusum(
                c.cusum_drift_mps2, c.cusum_h_mps, c.cusum_gas_min, tau, c.cusum_brake_max
            )
        )
        on = self._cusum is not None
        self._i_gas = m.features.names.index("gp_d_lag0") if on else -1
        self._i_brake = m.features.names.index("bp_d_lag0") if on else -1
        self._pending = (math.nan, math.nan, math.nan)

    def push(
        self,
        features: np.ndarray,
        ma: float,
        gear_ratio: float,
        speed_mps: float,
        engine_rpm: float,
    ) -> ChainOutput:
        """Point k's feature vector, MA, GR, speed and RPM; the decision about point k - 1."""
        m = self.model
        p = m.chain
        self.k += 1
        k = self.k
        taps = None
        cus_s, cus_alarm = math.nan, False
        expected = m.expected
        if expected is not None:
            res = self._res
            r = expected.residual(features, self._res_idx, ma)
            res.append(r)
            cus = self._cusum
            if cus is not None:
                r_j, gas_j, brake_j = self._pending
                self._pending = (r, float(features[self._i_gas]), float(features[self._i_brake]))
                if k:  # point j = k - 1 exists
                    cus_alarm = cus.push(r_j, gas_j, brake_j)
                    cus_s = cus.s
            if len(res) == res.maxlen:  # every tap stored (after the first few points)
                taps = self._get_taps(res)
            else:
                n = len(res)
                taps = tuple(res[-b] if n >= b else math.nan for b in self._tap_back)
        entry = [features, taps, None, False]
        self._feat.append(entry)
        ma_hist = self._ma
        ma_hist.append(ma)
        gr = self._gr
        gr.append((gear_ratio, speed_mps, engine_rpm))
        if len(gr) == self._span + 1 and is_shift(gr[0], gr[-1], p):
            self._shifts.append(k)
        shifts = self._shifts
        while shifts and shifts[0] < k - self._shift_drop:
            shifts.popleft()
        # Stage 1 at k (the vector's finiteness asked only of a rise candidate).
        rise_prob = math.nan
        span = self._rise_span
        if len(ma_hist) > span and ma_hist[-1] - ma_hist[-1 - span] > self._rise_min:
            vec, valid_k = self._vector(entry)
            if valid_k:
                rise_prob = m.rise.prob(vec)
                if rise_prob >= m.rise.threshold:
                    self._fires.append(k)
        fires = self._fires
        window = self._peak_window
        while fires and fires[0] < k - window:
            fires.popleft()
        # Stages 2 and 3 at j = k - 1.
        j = k - 1
        score = 0.0
        shift_prob = math.nan
        if len(ma_hist) < 3:
            if not (cus_alarm and self._holdoff.admit(j, ma_hist[-2])):
                return _output(
                    ChainOutput, (j, False, 0.0, rise_prob, math.nan, "", cus_s, cus_alarm)
                )
            return _output(ChainOutput, (j, True, 0.0, rise_prob, math.nan, "", cus_s, True))
        ma_prev, ma_j, ma_next = ma_hist[-3], ma_hist[-2], ma_hist[-1]
        if ma_j >= ma_prev and ma_j > ma_next and any(j - window + 1 <= i <= j for i in fires):
            f_j, valid_j = self._vector(self._feat[0])
            if valid_j:
                p2 = m.peak.prob(f_j)
                near = any(j - self._window <= s <= k for s in shifts)
                passed = True
                if near and m.shift is not None:
                    shift_prob = m.shift.prob(f_j)
                    passed = shift_prob >= m.shift.threshold
                if passed:
                    score = p2
        peak = score >= m.peak.threshold and score > 0.0
        if not (peak or cus_alarm):
            return _output(ChainOutput, (j, False, score, rise_prob, shift_prob, "", cus_s, False))
        suppressed = ""
        if peak and p.confirm_min_residual_mps2 is not None:
            r_k = self._res[-1]  # NaN (unknown) fails the comparison: no confirmation
            if not r_k >= p.confirm_min_residual_mps2:
                peak, suppressed = False, "residual"
        # Stage 5 for either path's warning (stage 4 confirms peaks only: the second path's
        # alarm is itself a residual test).
        warning = peak or cus_alarm
        if warning and not self._holdoff.admit(j, ma_j):
            warning, suppressed = False, suppressed or "hold"
        return _output(
            ChainOutput, (j, warning, score, rise_prob, shift_prob, suppressed, cus_s, cus_alarm)
        )

    def _vector(self, entry: list) -> tuple[np.ndarray, bool]:
        """A point's classifier vector and whether it is finite (built once per point)."""
        if entry[2] is None:
            features, taps = entry[0], entry[1]
            if taps is not None:
                vec = np.concatenate([features[: self._width], taps])
            elif self._width < len(features):
                vec = features[: self._width]
            else:
                vec = features
            entry[2] = vec
            entry[3] = math.isfinite(float(vec.sum()))
        return entry[2], entry[3]


@dataclass(frozen=True, slots=True)
class SeriesDetection:
    """Per point of one series: the decision about it and when it was made."""

    warning: np.ndarray
    score: np.ndarray
    decision_time_s: np.ndarray
    """Time of the point at which the decision about this point was made (NaN: never)."""
    rise_prob: np.ndarray
    """Rise-classifier output at each point (NaN where it is no rise candidate)."""
    shift_prob: np.ndarray
    """Shift-classifier output about each point (NaN where it was not consulted)."""
    suppressed: np.ndarray | None = None
    """Per point, ``ChainOutput.suppressed``: why a peak over the threshold gave no warning
    ('residual', 'hold', '': none)."""
    cusum: np.ndarray | None = None
    """Per point, the second path's statistic S (``ChainOutput.cusum``; NaN: none) [m/s]."""
    cusum_alarm: np.ndarray | None = None
    """Per point, whether the second path alarmed about it (before the hold-off)."""


def detect_series(series: PointSeries, model: SequentialModel) -> SeriesDetection:
    """Offline: features of the whole series at once, then the chain point by point."""
    feats = feature_matrix(series, model.features)
    names = model.features.names
    gr = feats[:, names.index("gr_lag0")]
    ma = series.ma
    n = len(series)
    warn = np.zeros(n, dtype=bool)
    score = np.zeros(n)
    dec = np.full(n, np.nan)
    rise = np.full(n, np.nan)
    shift = np.full(n, np.nan)
    suppressed = np.full(n, "", dtype="<U8")
    cusum = np.full(n, np.nan)
    cusum_alarm = np.zeros(n, dtype=bool)
    chain = ChainState(model)
    for k in range(n):
        out = chain.push(
            feats[k], float(ma[k]), float(gr[k]), float(series.speed_mps[k]),
            float(series.engine_rpm[k]),
        )  # fmt: skip
        rise[k] = out.rise_prob
        if out.point >= 0:
            warn[out.point] = out.warning
            score[out.point] = out.score
            dec[out.point] = series.time_s[k]
            shift[out.point] = out.shift_prob
            suppressed[out.point] = out.suppressed
            cusum[out.point] = out.cusum
            cusum_alarm[out.point] = out.cusum_alarm
    return SeriesDetection(warn, score, dec, rise, shift, suppressed, cusum, cusum_alarm)


def chain_residuals(
    series: PointSeries, model: SequentialModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The residual r = MA - MA_hat and the delayed pedals GP_d and BP_d at every point of a
    series, each exactly as ``ChainState.push`` computes it (``Mlp.residual`` per point; the
    batch pass of ``residual_columns`` differs in the last bits): what the second path's
    threshold choice replays (``train.cusum_selection``)."""
    expected = model.expected
    if expected is None:
        raise ValueError("the second path needs the expected-acceleration network (residual_taps)")
    feats = feature_matrix(series, model.features)
    names = model.features.names
    idx = np.ascontiguousarray(expected_inputs(names), dtype=np.int64)
    ma = series.ma
    r = np.full(len(ma), np.nan)
    for k in range(len(ma)):
        r[k] = expected.residual(feats[k], idx, float(ma[k]))
    gas = feats[:, names.index("gp_d_lag0")].astype(float)
    return r, gas, feats[:, names.index("bp_d_lag0")].astype(float)


# --------------------------------------------------------------- training-set selection


def _rise(ma: np.ndarray, p: SequentialParams) -> np.ndarray:
    m = p.rise_span_points
    d = np.full(len(ma), -np.inf)
    d[m:] = ma[m:] - ma[:-m]
    return d > p.rise_min_mps2


def _peaks(ma: np.ndarray) -> np.ndarray:
    out = np.zeros(len(ma), dtype=bool)
    out[1:-1] = (ma[1:-1] >= ma[:-2]) & (ma[1:-1] > ma[2:])
    return out


def shift_flags(
    series: PointSeries, gr: np.ndarray, p: SequentialParams, tau_s: float
) -> np.ndarray:
    """``is_shift`` at every point, as the chain sees it (point k against k - span)."""
    m = p.span_points(tau_s)
    pts = list(zip(gr, series.speed_mps, series.engine_rpm, strict=True))
    out = np.zeros(len(gr), dtype=bool)
    for k in range(m, len(gr)):
        out[k] = is_shift(pts[k - m], pts[k], p)
    return out


@dataclass(frozen=True, slots=True)
class StageSets:
    """Which points of a series each classifier is trained on (a permissive chain: every
    rise candidate arms the peak window)."""

    rise: np.ndarray
    peak: np.ndarray
    shift: np.ndarray


def stage_sets(series: PointSeries, feats: np.ndarray, names: tuple[str, ...],
               p: SequentialParams, tau_s: float) -> StageSets:  # fmt: skip
    ma = series.ma
    valid = np.all(np.isfinite(feats), axis=1) & np.isfinite(ma)
    rise = _rise(ma, p) & valid
    armed = np.zeros(len(ma), dtype=bool)
    for i in np.nonzero(rise)[0]:
        armed[i : i + p.peak_window_points] = True
    peak = _peaks(ma) & armed & valid
    sh = shift_flags(series, feats[:, names.index("gr_lag0")], p, tau_s)
    window = p.window_points(tau_s)
    near = np.zeros(len(ma), dtype=bool)
    for s in np.nonzero(sh)[0]:
        near[max(s - 1, 0) : s + window + 1] = True
    return StageSets(rise, peak, peak & near)
