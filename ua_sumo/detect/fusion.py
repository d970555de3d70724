"""The data-driven cascade and the model-based detector fused (chapter 4: the two were integrated
"to increase the detection accuracy", without saying how).

Two combiners were built and measured (``python -m ua_sumo.detect.model_report``, held-out roads):

* ``logistic``: a calibrated combiner, P(UA) = sigmoid(b0 + b1 s_c + b2 w_c + b3 s_m + b4 q), with
  s_c the cascade's score of its last decided point, w_c its warning of that point, s_m the
  model-based score (eq. 3.35 while the car is ahead of the copy) and q the aggressiveness
  estimate; warning when P >= ``threshold``. Coefficients are fitted by weighted logistic
  regression on the rows of the training roads.
* ``gate``: the cascade's warning confirmed by the model: a cascade warning counts only while the
  model-based score has reached ``gate_m`` within the last ``hold_s``; and the model-based
  detector alone warns when its score reaches ``solo_m`` (a UA the cascade misses, e.g. while
  the gas pedal rises, still shows as the car running away from the copy).

Which one the default uses, and why, is written in ``FusionParams`` (chosen by the report's
measurement). Both run online in ``FusedDetector`` (name ``fused``), which owns one cascade and
one model-based detector and steps both on every tick; ``fuse_columns`` is the offline path over
the two detectors' trace columns, with identical decisions (tested).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import pandas as pd

from ua_sumo.components import Detection
from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams
from ua_sumo.trace import Column

if TYPE_CHECKING:
    from ua_sumo.detect.online import SequentialUADetector
    from ua_sumo.sensors.suite import SensorReading
    from ua_sumo.signals import WorldSnapshot


@dataclass(frozen=True, slots=True)
class FusionParams:
    """How the two detectors' outputs are combined."""

    kind: Literal["logistic", "gate"] = "gate"
    """The combiner. The gate, by measurement (``model_report --episodes-per-case 2``, the
    shipped cascade, 48 episodes, 72 UA events, 0.84 h of normal rows; each circuit held out
    in turn, the combiner and its settings chosen on the other two): the gate won on all three
    folds' training roads, as it did on 24 episodes before. On the held-out roads against the
    cascade alone it kept 61 of its 71 detected events (DR 0.99 -> 0.85, paired bootstrap gain
    -0.14 [-0.26, -0.04]) and cut false alarms from 38.1 to 28.5 per hour (gain -9.5 [-19.5,
    -1.2]; precision 0.69 -> 0.72); the logistic combiner cut them to 7.1 per hour but lost 36
    % of the events (DR 0.62). With the cascade's hold-off (48 episodes, rerun): the gate 63/72
    at 20.2 per hour against the cascade's 71/72 at 26.2; and the cascade alone with its peak
    threshold raised until its false alarms on each fold's training roads match the gate's
    (0.96-0.99) keeps 71/72 at 19.0 per hour: against it the gate's gain is -0.11 [-0.17,
    -0.05] in detection and +1.2 [-7.2, +9.4] false alarms per hour. The gate stays the
    default of the two combiners, but neither gains over the cascade at equal false alarms."""
    coef: tuple[float, float, float, float, float] = (-0.28, 1.15, 1.71, 0.23, -0.10)
    """logistic: (b0, b1 on s_c, b2 on w_c, b3 on s_m [1/m], b4 on q): the mean of the three
    held-out fits of the report."""
    threshold: float = 0.5
    """logistic: warning when P(UA) >= this [-]."""
    gate_m: float = 0.5
    """gate: a cascade warning counts while the model-based score reached this within
    ``hold_s`` [m] (chosen on the training circuits: 0.5 m in all three fits, the lowest of
    the grid 0.5, 1, 2, 4 m, on 24 and on 48 episodes)."""
    hold_s: float = 1.0
    """gate: memory of the model-based score for the confirmation [s] (1 s in two fits of
    three, 3 s in one, on 24 and on 48 episodes)."""
    solo_m: float = 14.5
    """gate: the model-based score alone warns from this value on [m]: the median of the three
    fits on 48 episodes (14.5, 8 and 16 m against the model's thresholds of 7.25-8 m; 18-20 m,
    twice the model's threshold then, on 24 episodes)."""
    step_s: float = 0.02
    """The loop's step [s]."""

    def __post_init__(self) -> None:
        if self.kind not in ("logistic", "gate"):
            raise ValueError(f"FusionParams.kind must be 'logistic' or 'gate', got {self.kind!r}")
        object.__setattr__(self, "coef", tuple(float(c) for c in self.coef))
        if len(self.coef) != 5 or not all(math.isfinite(c) for c in self.coef):
            raise ValueError(f"FusionParams.coef needs 5 finite numbers, got {self.coef}")
        for name in ("gate_m", "hold_s", "solo_m", "step_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"FusionParams.{name} must be finite and >= 0, got {v}")
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"FusionParams.threshold must be in (0, 1), got {self.threshold}")

    @property
    def hold_steps(self) -> int:
        return max(1, round(self.hold_s / self.step_s))


class FusionState:
    """The combiner's memory: the cascade's last decided point and the model's recent peak."""

    def __init__(self, params: FusionParams) -> None:
        self.params = params
        self.seq_score = 0.0
        self.seq_warning = False
        self.recent = np.zeros(params.hold_steps)
        self.k = 0

    def step(self, seq_decided: bool, seq_warning: bool, seq_score: float, mb_score: float,
             q: float) -> tuple[bool, float]:  # fmt: skip
        """(warning, fused score) of one step."""
        p = self.params
        if seq_decided:
            self.seq_score = seq_score if math.isfinite(seq_score) else 0.0
            self.seq_warning = bool(seq_warning)
        mb = mb_score if math.isfinite(mb_score) else 0.0
        if p.kind == "logistic":
            b = p.coef
            z = b[0] + b[1] * self.seq_score + b[2] * self.seq_warning + b[3] * mb + b[4] * q
            prob = 1.0 / (1.0 + math.exp(-min(max(z, -50.0), 50.0)))
            return prob >= p.threshold, prob
        self.recent[self.k % len(self.recent)] = mb
        self.k += 1
        peak = float(self.recent.max())
        # On decided steps only: the cascade's warning is about its newest point.
        confirmed = seq_decided and seq_warning and peak >= p.gate_m
        solo = mb >= p.solo_m
        score = max(mb / p.solo_m if p.solo_m > 0 else 0.0, 1.0 if confirmed else 0.0)
        return confirmed or solo, score


FUSED_FIELDS = (
    ("warning", "bool", "-", "fused UA warning"),
    ("score", "f8", "-", "fused score (logistic: P(UA); gate: max(mbdet/solo, confirmed))"),
)


class FusedDetector:
    """The fused detector in the loop's detector slot: it steps the cascade and the model-based
    detector it owns and combines their outputs (their columns are recorded with its own)."""

    def __init__(
        self,
        cascade: SequentialUADetector,
        model_based: ModelBasedDetector,
        params: FusionParams | None = None,
        name: str = "fused",
    ) -> None:
        if cascade.name == model_based.name:
            raise ValueError("the cascade and the model-based detector need distinct names")
        self.cascade = cascade
        self.model_based = model_based
        self.params = params or FusionParams()
        self.name = name
        own = tuple(Column(f"{name}_{f}", t, u, d) for f, t, u, d in FUSED_FIELDS)
        self.columns = own + tuple(cascade.columns) + tuple(model_based.columns)
        self._state = FusionState(self.params)
        self._keys = (f"{name}_warning", f"{name}_score")
        c = cascade.name
        self._c_keys = (f"{c}_decided", f"{c}_warning", f"{c}_score")
        self._q_key = f"{model_based.name}_q"

    @classmethod
    def default(cls) -> FusedDetector:
        """The shipped cascade (``ua_sumo.detect.default``) with the default model-based
        detector and the default combiner. Its inner detectors are named ``fused_seq`` and
        ``fused_mb``, so that their columns do not clash with a ``seqdet`` or ``mbdet`` run
        beside it (``fuse_columns(frame, seq="fused_seq", mb="fused_mb")`` offline)."""
        from ua_sumo.detect.default import default_sequential_detector

        return cls(default_sequential_detector(name="fused_seq"),
                   ModelBasedDetector(ModelBasedParams(), name="fused_mb"))  # fmt: skip

    def reset(self, rng: np.random.Generator) -> None:
        a, b = rng.spawn(2)
        self.cascade.reset(a)
        self.model_based.reset(b)
        self._state = FusionState(self.params)

    def step(
        self, reading: SensorReading, snapshot: WorldSnapshot, context: Mapping[str, object]
    ) -> Detection:
        c = self.cascade.step(reading, snapshot, context)
        m = self.model_based.step(reading, snapshot, context)
        cv = c.values
        warning, score = self._state.step(
            bool(cv[self._c_keys[0]]), bool(cv[self._c_keys[1]]), float(cv[self._c_keys[2]]),
            m.score, float(m.values[self._q_key]),
        )  # fmt: skip
        values = dict(zip(self._keys, (warning, score), strict=True))
        values.update(cv)
        values.update(m.values)
        return Detection(warning, score, values)


def fuse_columns(
    frame: pd.DataFrame,
    params: FusionParams | None = None,
    seq: str = "seqdet",
    mb: str = "mbdet",
    name: str = "fused",
) -> pd.DataFrame:
    """The fused columns over a trace that carries the cascade's and the model-based
    detector's columns (online or from their offline twins); same decisions as online."""
    p = params or FusionParams()
    need = [f"{seq}_decided", f"{seq}_warning", f"{seq}_score", f"{mb}_score", f"{mb}_q"]
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"fuse_columns: the trace lacks {missing}")
    st = FusionState(p)
    cols = [frame[c].to_numpy() for c in need]
    out = [st.step(bool(a), bool(b), float(c), float(d), float(e)) for a, b, c, d, e in
           zip(*cols, strict=True)]  # fmt: skip
    return pd.DataFrame(
        {f"{name}_warning": [o[0] for o in out], f"{name}_score": [o[1] for o in out]},
        index=frame.index,
    )


def fit_logistic(
    features: np.ndarray, ua: np.ndarray, l2: float = 1e-3
) -> tuple[float, float, float, float, float]:
    """Weighted (balanced classes) L2-regularised logistic regression of ``ua`` on the four
    columns of ``features`` (s_c, w_c, s_m, q); returns (b0, b1, b2, b3, b4)."""
    from scipy.optimize import minimize

    x = np.column_stack([np.ones(len(features)), np.asarray(features, float)])
    y = np.asarray(ua, float)
    n_pos = max(y.sum(), 1.0)
    n_neg = max(len(y) - y.sum(), 1.0)
    w = np.where(y > 0, 0.5 / n_pos, 0.5 / n_neg)

    def loss(b):
        z = x @ b
        ll = np.logaddexp(0.0, z) - y * z
        grad = x.T @ (w * (1.0 / (1.0 + np.exp(-z)) - y)) + l2 * np.r_[0.0, b[1:]]
        return float(w @ ll) + 0.5 * l2 * float(b[1:] @ b[1:]), grad

    res = minimize(loss, np.zeros(x.shape[1]), jac=True, method="L-BFGS-B")
    return tuple(float(v) for v in res.x)  # type: ignore[return-value]


__all__ = [
    "FUSED_FIELDS",
    "FusedDetector",
    "FusionParams",
    "FusionState",
    "fit_logistic",
    "fuse_columns",
]
