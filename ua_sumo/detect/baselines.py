"""The initial test of section 2.4.3 (Table 2.2): common classifiers applied point by point.

KNN, LDA, Naive Bayes, Random Forest and an MLP (scikit-learn) on the feature vectors of 2.24,
trained on the points of some trials and tested on the points of the others ("one hundred trials
were used to train the model and the remaining twenty trials were sent to test the model"),
normalised where the algorithm needs it (KNN, MLP). Each is scored by the event detection rate
(2.18) and precision (2.19) of its point-wise decisions.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ua_sumo.detect.data import PointTable
from ua_sumo.detect.metrics import event_score

BASELINES = ("KNN", "LDA", "Naive Bayes", "Random Forest", "MLP")


def make_baseline(name: str, seed: int):
    """A scikit-learn classifier of Table 2.2 by name (imported here: sklearn is heavy)."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.naive_bayes import GaussianNB
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.neural_network import MLPClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if name == "KNN":
        return make_pipeline(StandardScaler(), KNeighborsClassifier(n_neighbors=5))
    if name == "LDA":
        return LinearDiscriminantAnalysis()
    if name == "Naive Bayes":
        return GaussianNB()
    if name == "Random Forest":
        return RandomForestClassifier(n_estimators=100, random_state=seed, n_jobs=1)
    if name == "MLP":
        return make_pipeline(
            StandardScaler(),
            MLPClassifier(hidden_layer_sizes=(16, 8), max_iter=400, random_state=seed),
        )
    raise ValueError(f"unknown baseline {name!r}; known: {', '.join(BASELINES)}")


@dataclass(frozen=True, slots=True)
class BaselineResult:
    name: str
    detection_rate: float
    precision: float
    n_error: int
    n_detected: int
    n_false_alarm: int


def _usable(table: PointTable) -> np.ndarray:
    return np.all(np.isfinite(table.features), axis=1)


def run_baselines(
    train: PointTable,
    test: PointTable,
    seed: int,
    names: tuple[str, ...] = BASELINES,
    balance: bool = True,
) -> list[BaselineResult]:
    """Fit each classifier on ``train`` and score it on ``test``.

    UA points are about 1 % of the points; with ``balance`` the UA points of the training set
    are repeated to the count of the normal ones (otherwise most of these models never say UA,
    while the text reports high detection rates)."""
    ok_tr, ok_te = _usable(train), _usable(test)
    x, y = train.features[ok_tr], train.ua[ok_tr]
    if balance and 0 < y.sum() < len(y):
        rng = np.random.default_rng(seed)
        pos = np.nonzero(y)[0]
        extra = rng.choice(pos, size=int((~y).sum() - y.sum()), replace=True)
        x, y = np.concatenate([x, x[extra]]), np.concatenate([y, y[extra]])
    out = []
    for name in names:
        model = make_baseline(name, seed)
        with warnings.catch_warnings():
            # sklearn's MLP warns when it stops at max_iter; the result is still scored.
            from sklearn.exceptions import ConvergenceWarning

            warnings.simplefilter("ignore", ConvergenceWarning)
            model.fit(x, y)
        warn = np.zeros(len(test.ua), dtype=bool)
        warn[ok_te] = model.predict(test.features[ok_te]).astype(bool)
        s = event_score(test.ua, warn, test.trial)
        out.append(
            BaselineResult(
                name, s.detection_rate, s.precision, s.n_error, s.n_detected, s.n_false_alarm
            )
        )
    return out
