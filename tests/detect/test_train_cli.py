"""The training command on a data-set folder, and what importing the package pulls in."""

import json
import math
import subprocess
import sys

import numpy as np

from ua_sumo.detect.data import load_trials
from ua_sumo.detect.online import detect_trace
from ua_sumo.detect.train import load_model, main


def _write_set(folder, drives):
    ep = folder / "episodes"
    ep.mkdir(parents=True)
    for i, tr in enumerate(drives[:4]):
        tr.frame.to_parquet(ep / f"ep{i:04d}.parquet")
        tr.oversampled.to_parquet(ep / f"ep{i:04d}.oversampled.parquet")


def test_train_command_writes_weights_and_card(tmp_path, drives, steps_per_point):
    data = tmp_path / "scripted"
    _write_set(data, drives)
    out = tmp_path / "model"
    args = [str(data), "--out", str(out), "--rows-per-point", str(steps_per_point),
            "--epochs", "60", "--train-trials", "3", "--seed", "4"]  # fmt: skip
    assert main(args) == 0
    card = json.loads((out / "card.json").read_text())
    assert card["data"] == "scripted" and card["seed"] == 4 and card["episodes"] == 4
    assert len(card["train_trials"]) == 3 and len(card["test_trials"]) == 1
    assert card["point_interval_s"] == 0.1
    assert set(card["thresholds"]) >= {"rise", "peak"}
    m = card["metrics_test"]
    assert m["points"] == 600 and 0 <= m["detection_rate"] <= 1
    assert "Multilayer sequential" in (out / "CARD.md").read_text()
    model = load_model(out / "model.pt")
    assert model.rise.threshold == card["thresholds"]["rise"]
    # The command's default: the peak threshold by the chain's event F-beta on validation.
    sel = card["peak_threshold_selection"]
    assert sel["chosen"] == "event" and model.peak.threshold == sel["event"]["threshold"]
    assert "- peak threshold: the event choice" in (out / "CARD.md").read_text()
    # The same command again: the same weights (seeded, deterministic).
    first = (out / "model.pt").read_bytes()
    assert main(args) == 0
    again = load_model(out / "model.pt")
    for a, b in zip(model.peak.weights, again.peak.weights, strict=True):
        assert np.array_equal(a, b)
    assert len(first) > 0
    # A trial of the set through the offline detector with the loaded weights.
    tr = load_trials(data)[card["test_trials"][0]]
    res = detect_trace(tr.frame, tr.oversampled, model, steps_per_point=steps_per_point)
    assert len(res) == len(tr.frame)


def test_importing_the_detector_pulls_in_neither_torch_nor_sklearn():
    code = (
        "import sys\n"
        "import ua_sumo.detect, ua_sumo.detect.online, ua_sumo.detect.train\n"
        "import ua_sumo.detect.baselines, ua_sumo.detect.rules, ua_sumo.detect.cusum\n"
        "import ua_sumo.detect.limit\n"
        "import ua_sumo.detect.fnn, ua_sumo.detect.metrics\n"
        "bad = [m for m in ('torch', 'sklearn', 'libsumo', 'rerun', 'matplotlib')"
        " if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_thresholds_are_set_with_the_numpy_pass(trained, table, monkeypatch):
    # The chain's compiled pass differs from numpy's in the last bits; thresholds are set from
    # the numpy pass, so a change of the compiled one must not move them.
    from ua_sumo.detect.sequential import Mlp
    from ua_sumo.detect.train import _probs

    mlp = trained.model.peak
    x = np.nan_to_num(table.features[:200, : len(mlp.mean)])
    before = _probs(mlp, x)
    expect = [1.0 / (1.0 + math.exp(-mlp.logit_numpy(r))) for r in x]
    np.testing.assert_array_equal(before, expect)
    monkeypatch.setattr(Mlp, "logit", lambda self, v: self.logit_numpy(v) + 1e-9)
    monkeypatch.setattr(Mlp, "prob", lambda self, v: 0.5)
    np.testing.assert_array_equal(_probs(mlp, x), before)
