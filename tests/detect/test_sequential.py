"""The multilayer sequential detector (2.4.4): the chain, training, weights, online = offline."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ua_sumo.detect.features import FeatureParams, PointSeries, feature_matrix, point_rows
from ua_sumo.detect.metrics import event_score
from ua_sumo.detect.sequential import (
    ChainState,
    Mlp,
    SequentialModel,
    SequentialParams,
    detect_series,
    expected_inputs,
    shift_flags,
)
from ua_sumo.detect.train import (
    SECOND_PATH_FIELDS,
    TrainParams,
    early_or_normal,
    load_model,
    mlp_from_state,
    save_model,
    train_sequential,
    training_sets,
)

FP = FeatureParams(point_interval_s=1.0, engine_lag_s=0.0, brake_lag_s=0.0)
N_F = len(FP.names)
MA0 = FP.names.index("ma_lag0")
N_F_DRIVES = len(FeatureParams(point_interval_s=0.1).names)


def _const(p: float) -> Mlp:
    z = math.log(p / (1 - p))
    return Mlp((np.zeros((1, N_F)),), (np.array([z]),), np.zeros(N_F), np.ones(N_F), 0.5)


def _hand_model(shift: Mlp | None) -> SequentialModel:
    w = np.zeros((1, N_F))
    w[0, MA0] = 4.0
    peak = Mlp((w,), (np.array([-4.0]),), np.zeros(N_F), np.ones(N_F), 0.5)  # MA > 1 m/s^2
    return SequentialModel(FP, SequentialParams(), _const(0.99), peak, shift)


def _series(ma: list[float], rpm: list[float] | None = None) -> PointSeries:
    n = len(ma)
    return PointSeries(
        np.arange(n, dtype=float), np.full(n, 0.2), np.zeros(n),
        np.asarray(rpm if rpm is not None else np.full(n, 2000.0), float), np.full(n, 15.0),
        np.asarray(ma, float), np.zeros(n), np.zeros(n, bool), np.zeros(n),
    )  # fmt: skip


BASE = [0.0] * 5 + [0.1, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]
# Rise at 6 (+1.9), peak at 7 (3.0 >= 2.0 and > 1.0): the warning is about 7, decided at 8.


def test_chain_warns_at_the_peak_after_a_rise():
    d = detect_series(_series(BASE), _hand_model(None))
    assert np.nonzero(d.warning)[0].tolist() == [7]
    assert d.decision_time_s[7] == 8.0
    assert d.score[7] == pytest.approx(1 / (1 + math.exp(-8.0)))


def test_chain_needs_the_rise_first():
    slow = [0.0] * 4 + [0.25 * k for k in range(1, 7)] + [1.0, 0.5]  # MA up by 0.25 per point
    assert not detect_series(_series(slow), _hand_model(None)).warning.any()
    # The peak classifier alone would have said UA at the top (MA 1.5 > 1).
    assert _hand_model(None).peak.prob(np.r_[np.zeros(MA0), 1.5, np.zeros(N_F - MA0 - 1)]) > 0.5


def test_shift_classifier_vetoes_a_peak_at_a_gear_shift():
    rpm = [2000.0] * 7 + [1500.0] * 5  # upshift between points 6 and 7: GR falls by 25 %
    assert not detect_series(_series(BASE, rpm), _hand_model(_const(0.01))).warning.any()
    assert detect_series(_series(BASE, rpm), _hand_model(_const(0.99))).warning[7]
    # Without a shift near the peak the third classifier is not asked.
    assert detect_series(_series(BASE), _hand_model(_const(0.01))).warning[7]


def test_gear_ratio_changes_mark_the_vehicles_shifts(drives, table, steps_per_point):
    """GR = RPM / V (2.23) finds the plant's gear changes without reading the gear.

    The converter's slip on a tip-in moves GR too, so not every flag is a shift; but nearly
    every shift is flagged and flags sit near shifts far more often than chance."""
    p = SequentialParams()
    tau = 0.02 * steps_per_point
    m = p.span_points(tau)
    flagged_near = n_flag = found = n_shift = n_near_points = n_points = 0
    for tr, s in zip(drives, table.series, strict=True):
        gear = tr.frame["gear"].to_numpy()[point_rows(len(tr.frame), steps_per_point)]
        flags = shift_flags(s, s.engine_rpm / np.maximum(s.speed_mps, 1.0), p, tau)
        changes = np.nonzero(np.r_[False, gear[1:] != gear[:-1]])[0]
        near = np.zeros(len(s), dtype=bool)
        for c in changes:
            near[max(c - 1, 0) : c + m + 2] = True
        moving = [c for c in changes if s.speed_mps[c] > 5.0 and s.engine_rpm[c] > 1000.0]
        n_shift += len(moving)
        found += sum(bool(flags[max(c - 1, 0) : c + m + 2].any()) for c in moving)
        n_flag += int(flags.sum())
        flagged_near += int((flags & near).sum())
        n_near_points += int(near.sum())
        n_points += len(s)
    assert n_shift >= 30
    assert found / n_shift > 0.8
    assert flagged_near / n_flag > 2.0 * n_near_points / n_points


def test_training_is_reproducible_and_the_seed_matters(table, feature_params, trained):
    train = table.select(np.arange(4))
    again = train_sequential(
        train.series, feature_params, SequentialParams(), TrainParams(epochs=150)
    )
    for name, st in trained.states.items():
        for key, v in st["state"].items():
            assert np.array_equal(v.numpy(), again.states[name]["state"][key].numpy())
        assert st["threshold"] == again.states[name]["threshold"]
    other = train_sequential(train.series, feature_params, SequentialParams(),
                             TrainParams(epochs=150, seed=1))  # fmt: skip
    w0 = trained.states["rise"]["state"]["0.weight"].numpy()
    assert not np.array_equal(w0, other.states["rise"]["state"]["0.weight"].numpy())


def test_numpy_forward_equals_torch_and_the_file_round_trips(tmp_path, table, trained):
    import torch

    st = trained.states["peak"]
    net = torch.nn.Sequential(
        torch.nn.Linear(N_F, 16, dtype=torch.float64), torch.nn.Tanh(),
        torch.nn.Linear(16, 8, dtype=torch.float64), torch.nn.Tanh(),
        torch.nn.Linear(8, 1, dtype=torch.float64),
    )  # fmt: skip
    net.load_state_dict(st["state"])
    mlp = mlp_from_state(st["state"], st["mean"], st["scale"], st["threshold"])
    x = table.features[np.all(np.isfinite(table.features), axis=1)][:50]
    with torch.no_grad():
        ref = net(torch.tensor((x - st["mean"]) / st["scale"])).numpy()[:, 0]
    np.testing.assert_allclose([mlp.logit(r) for r in x], ref, rtol=1e-12, atol=1e-12)
    save_model(trained, tmp_path / "model.pt")
    loaded = load_model(tmp_path / "model.pt")
    assert loaded.features == trained.model.features and loaded.chain == trained.model.chain
    for s in table.series:
        a, b = detect_series(s, trained.model), detect_series(s, loaded)
        assert np.array_equal(a.warning, b.warning) and np.array_equal(a.score, b.score)
    # Without the second path its settings are not written (the file a chain without it wrote
    # before the path existed); it loads back to the same chain (asserted above).
    assert trained.model.chain.cusum_drift_mps2 is None
    blob = torch.load(tmp_path / "model.pt", weights_only=True)
    assert not set(SECOND_PATH_FIELDS) & set(blob["chain"])


def test_trained_chain_finds_ua_on_its_drives_and_labels_matter(table, feature_params, trained):
    train = table.select(np.arange(4))
    warn = np.concatenate([detect_series(s, trained.model).warning for s in train.series])
    sc = event_score(train.ua, warn, train.trial)
    assert sc.n_error >= 10
    assert sc.detection_rate >= 0.5 and sc.precision >= 0.8
    # Shuffled labels (the same points, UA put elsewhere): what the chain then flags is mostly
    # normal driving (precision collapses).
    rng = np.random.default_rng(0)
    shuffled = [
        PointSeries(**{**{f: getattr(s, f) for f in s.__slots__}, "ua": rng.permutation(s.ua)})
        for s in train.series
    ]
    bad = train_sequential(shuffled, feature_params, SequentialParams(), TrainParams(epochs=150))
    warn = np.concatenate([detect_series(s, bad.model).warning for s in train.series])
    assert event_score(train.ua, warn, train.trial).precision < 0.5


def test_feature_matrix_of_the_model_covers_its_names(table, trained):
    f = feature_matrix(table.series[0], trained.model.features)
    assert f.shape[1] == len(trained.model.features.names) == trained.model.rise.mean.shape[0]


def test_ua_window_keeps_normal_points_and_the_first_points_of_each_error(table, feature_params):
    ua = np.array([0, 1, 1, 1, 1, 0, 0, 1, 1, 0], dtype=bool)
    keep = early_or_normal(ua, 2)
    np.testing.assert_array_equal(keep, [1, 1, 1, 0, 0, 1, 1, 1, 1, 1])
    assert early_or_normal(ua, None).all()
    # On the drives: the window leaves the normal training points as they were and drops UA
    # points (10 points = 1 s of every 3-s error).
    series = table.select(np.arange(4)).series
    full = training_sets(series, feature_params, SequentialParams())
    early = training_sets(series, feature_params, SequentialParams(), ua_window_s=1.0)
    for name in ("rise", "peak"):
        a, b = full.stacked(name, N_F_DRIVES), early.stacked(name, N_F_DRIVES)
        assert (~b.y).sum() == (~a.y).sum()
        assert 0 < b.y.sum() < a.y.sum()
    with pytest.raises(ValueError, match="ua_window_s"):
        TrainParams(ua_window_s=0.0)


def _with_chain(model: SequentialModel, **chain) -> SequentialModel:
    return replace(model, chain=replace(model.chain, **chain))


def test_hold_off_suppresses_warnings_for_its_time_after_a_warning():
    twice = BASE + BASE[5:] + [0.0] * 3  # peaks at 7 and 14 (points of 1 s)
    model = _hand_model(None)
    assert np.nonzero(detect_series(_series(twice), model).warning)[0].tolist() == [7, 14]
    held = detect_series(_series(twice), _with_chain(model, hold_s=7.0))
    assert np.nonzero(held.warning)[0].tolist() == [7]  # 14 - 7 <= 7 points
    assert held.score[14] == pytest.approx(
        model.peak.prob(np.r_[np.zeros(MA0), 3.0, np.zeros(N_F - MA0 - 1)])
    )
    assert np.nonzero(detect_series(_series(twice), _with_chain(model, hold_s=6.0)).warning)[
        0
    ].tolist() == [7, 14]
    # A suppressed warning does not extend the hold: peaks at 7, 14, 21 with a 10-s hold.
    thrice = twice[:-3] + BASE[5:] + [0.0] * 3
    out = detect_series(_series(thrice), _with_chain(model, hold_s=10.0)).warning
    assert np.nonzero(out)[0].tolist() == [7, 21]
    chain = ChainState(_with_chain(model, hold_s=7.0))
    reasons = [chain.push(np.r_[np.zeros(MA0), m, np.zeros(N_F - MA0 - 1)], m, 150.0, 15.0,
                          2000.0).suppressed for m in twice]  # fmt: skip
    assert reasons[15] == "hold" and reasons.count("hold") == 1 and reasons[8] == ""
    with pytest.raises(ValueError, match="hold_s"):
        SequentialParams(hold_s=-1.0)


def _residual_model(confirm: float | None) -> SequentialModel:
    """The hand chain with one residual tap; MA_hat = 0.5 m/s^2 everywhere, so r = MA - 0.5."""
    idx = expected_inputs(FP.names)
    expected = Mlp((np.zeros((1, len(idx))),), (np.array([0.5]),), np.zeros(len(idx)),
                   np.ones(len(idx)), math.nan)  # fmt: skip
    w = np.zeros((1, N_F + 1))
    w[0, MA0] = 4.0
    peak = Mlp((w,), (np.array([-4.0]),), np.zeros(N_F + 1), np.ones(N_F + 1), 0.5)
    rise = Mlp((np.zeros((1, N_F + 1)),), (np.array([4.6]),), np.zeros(N_F + 1),
               np.ones(N_F + 1), 0.5)  # fmt: skip
    chain = SequentialParams(residual_taps=1, confirm_min_residual_mps2=confirm)
    return SequentialModel(FP, chain, rise, peak, None, expected)


def test_residual_confirmation_needs_the_residual_at_the_decision_point():
    # The peak at 7 is decided at 8, where MA = 1.0: r = 0.5 m/s^2.
    assert detect_series(_series(BASE), _residual_model(None)).warning[7]
    assert detect_series(_series(BASE), _residual_model(0.5)).warning[7]
    assert not detect_series(_series(BASE), _residual_model(0.51)).warning.any()
    with pytest.raises(ValueError, match="residual_taps"):
        SequentialParams(confirm_min_residual_mps2=0.1)


def test_hold_re_arms_at_a_peak_higher_than_the_warned_one():
    # Peaks at 7 (MA 3.0) and 14 (MA 3.5 or 3.2) inside a 10-s hold.
    higher = BASE + [0.1, 2.0, 3.5, 1.0, 0.0] + [0.0] * 3
    lower = BASE + [0.1, 2.0, 3.2, 1.0, 0.0] + [0.0] * 3
    model = _hand_model(None)
    absolute = _with_chain(model, hold_s=10.0)
    rearm = _with_chain(model, hold_s=10.0, hold_rearm_mps2=0.3)
    assert np.nonzero(detect_series(_series(higher), absolute).warning)[0].tolist() == [7]
    assert np.nonzero(detect_series(_series(higher), rearm).warning)[0].tolist() == [7, 14]
    # 3.2 is not 0.3 above 3.0: still held.
    assert np.nonzero(detect_series(_series(lower), rearm).warning)[0].tolist() == [7]
    with pytest.raises(ValueError, match="hold_rearm_mps2"):
        SequentialParams(hold_rearm_mps2=-0.1)


def _cusum_model(**chain) -> SequentialModel:
    """The residual hand chain (r = MA - 0.5) with the second path on."""
    m = _residual_model(None)
    return _with_chain(m, cusum_drift_mps2=0.1, cusum_h_mps=0.5 - 1e-9, **chain)


# MA 0.8 for 10 points: r = 0.3 m/s^2, no peak above the peak path's MA > 1 m/s^2.
SUSTAINED = [0.0] * 5 + [0.8] * 10 + [0.0] * 5


def test_second_path_warns_on_a_sustained_excess_the_peak_path_misses():
    s = _series(SUSTAINED)
    assert not detect_series(s, _residual_model(None)).warning.any()
    d = detect_series(s, _cusum_model())
    # S grows by (0.3 - 0.1) * 1 s a point from point 5: 0.2, 0.4, 0.6 -> alarm at 7 (decided
    # at 8), restarts, alarms again at 10 and 13.
    assert np.nonzero(d.warning)[0].tolist() == [7, 10, 13]
    assert np.nonzero(d.cusum_alarm)[0].tolist() == [7, 10, 13]
    assert d.decision_time_s[7] == 8.0
    assert d.cusum[6] == pytest.approx(0.4) and d.cusum[7] == 0.0
    assert np.all(d.score[d.warning] < 0.5)  # the peak path did not warn
    # The hold-off acts on the second path too; the gas gate (GP_d = 0.2 here) stops it.
    held = detect_series(s, _cusum_model(hold_s=10.0))
    assert np.nonzero(held.warning)[0].tolist() == [7]
    assert held.cusum_alarm[[7, 10, 13]].all() and held.suppressed[10] == "hold"
    assert detect_series(s, _cusum_model(cusum_gas_min=0.1)).warning[7]
    gated = detect_series(s, _cusum_model(cusum_gas_min=0.2))
    assert not gated.warning.any() and np.all(gated.cusum[np.isfinite(gated.cusum)] == 0.0)
    with pytest.raises(ValueError, match="residual_taps"):
        SequentialParams(cusum_drift_mps2=0.1, cusum_h_mps=1.0)
    with pytest.raises(ValueError, match="cusum_h_mps"):
        SequentialParams(residual_taps=1, cusum_drift_mps2=0.1, cusum_h_mps=0.0)


def test_second_path_is_held_at_zero_while_the_driver_brakes():
    # The same sustained excess with the brake pressed (BP 0.3, as a weak brake leaves it):
    # the brake gate keeps S at 0; flipped off, the path alarms as with the gas.
    s = _series(SUSTAINED)
    braking = replace(s, gp=np.zeros(len(s)), bp=np.full(len(s), 0.3))
    gated = detect_series(braking, _cusum_model())
    assert _cusum_model().chain.cusum_brake_max == 0.02
    assert not gated.warning.any() and np.all(gated.cusum[np.isfinite(gated.cusum)] == 0.0)
    flipped = detect_series(braking, _cusum_model(cusum_brake_max=None))
    assert np.nonzero(flipped.warning)[0].tolist() == [7, 10, 13]
    # A brake at the gate's level does not close it.
    light = replace(braking, bp=np.full(len(s), 0.02))
    assert np.nonzero(detect_series(light, _cusum_model()).warning)[0].tolist() == [7, 10, 13]
    with pytest.raises(ValueError, match="cusum_brake_max"):
        SequentialParams(cusum_brake_max=-0.1)


def test_second_path_or_peak_path_each_warn_alone():
    # A peak the peak path warns about (BASE) stays; the path off gives the peak path alone.
    both = _series(BASE + SUSTAINED)
    on = detect_series(both, _cusum_model()).warning
    off = detect_series(both, _residual_model(None)).warning
    assert off.tolist().count(True) >= 1 and not (off & ~on).any()
    assert on.sum() > off.sum()
