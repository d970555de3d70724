"""The online detector's cost per 50 Hz step against the issue's 20-us target, not a test.

    python benchmarks/bench_online_detector.py [--model DIR] [--reference DIR] [--rounds 7]

Drives the full vehicle over a scripted 60-s drive (``detect.synthetic``, 50 Hz, sensors with
oversampling) and times, in interleaved rounds, with the process's CPU time
(``time.process_time``; on a shared machine wall time measures waiting):

* the feature step alone, ``OnlineFeatures.push`` per 0.1-s point, for the vector of 2.24 (the
  dissertation's) and for ours (the expected-acceleration network's extra inputs);
* the chain alone, ``ChainState.push`` per point (stages 1-5 with the residual taps, over the
  drive's offline feature vectors), and the expected-acceleration network's forward pass alone
  (``Mlp.logit``, once per point inside the chain), for ``--model``: where the step's time goes;
* the whole ``SequentialUADetector.step`` per 50 Hz step (sections of 5 steps: smoothing,
  features, the chain with its four networks) for ``--model`` (default: the shipped detector)
  and ``--reference`` (another trained folder, e.g. the previous weights; optional).

Prints the median per step (the feature step per point and per 50 Hz step, a point being 5 steps)
and each case's ratio to the first case of its group in the same rounds, which is what a loaded
machine can compare; the target is 20 us per 50 Hz step on one core.

Measured (5 rounds, load about 3 on 2 cores; shipped = retrained 1d17161, reference = 68bfec4's
weights): the feature step 19.6 us per point (3.9 us per 50 Hz step) for 2.24 and 23.5 us
(4.7 us, ratio 1.20) for ours; the whole detector step 36.6 us per 50 Hz step with the shipped
weights against 33.8 us (ratio 0.94) with the earlier ones: the feature step meets the target,
the whole step (smoothing, features, four networks, the trace row) does not.

The breakdown (3 rounds, load about 5 on 2 cores, the shipped weights with the 3-s hold-off):
whole step 31.3 us per 50 Hz step = 156 us per point, of which the chain 72 us (the expected
network's forward pass 20 us of it, the rise and peak networks at their candidates, about 0.3
calls per point, the rest Python and small-array numpy calls), the feature step 24 us, the rest
(the two smoothers, joining the section, the trace row) about 60 us. ``ChainOutput`` as a named
tuple instead of a frozen dataclass cut the chain by 8 % (ratio 0.92 in 7 interleaved rounds
against the previous module, same decisions and scores). Each numpy call on these 16-32-element
arrays costs about 1-3 us here, so the 20-us target needs the forward passes compiled (numba:
a 3-layer forward pass of the expected network measured 22 -> 8 us per call with the arrays
passed separately) rather than fewer Python lines.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

STEPS_PER_POINT = 5
TARGET_US = 20.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=None, help="detector folder (default: shipped)")
    ap.add_argument("--reference", type=Path, default=None, help="a second detector folder")
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit("--rounds must be >= 1")

    from ua_sumo.detect.default import default_weights_dir
    from ua_sumo.detect.features import OnlineFeatures, point_series
    from ua_sumo.detect.online import SequentialUADetector
    from ua_sumo.detect.synthetic import ScriptedDrive, scripted_drive
    from ua_sumo.detect.train import load_model, params_for_interval

    readings: list = []
    frame, over = scripted_drive(ScriptedDrive(duration_s=60.0, block_probability=0.25),
                                 seed=100, readings=readings)  # fmt: skip
    series = point_series(frame, over, STEPS_PER_POINT)
    inputs = list(zip(series.gp.tolist(), series.bp.tolist(), series.engine_rpm.tolist(),
                      series.speed_mps.tolist(), series.long_accel_mps2.tolist(),
                      series.grade_rad.tolist(), strict=True))  # fmt: skip
    ours, _ = params_for_interval(0.02 * STEPS_PER_POINT)
    plain = ours.__class__(point_interval_s=ours.point_interval_s,
                           tap_spacing_points=ours.tap_spacing_points)  # fmt: skip
    folders = {"model": args.model or default_weights_dir()}
    if args.reference is not None:
        folders["reference"] = args.reference
    models = {k: load_model(Path(v) / "model.pt") for k, v in folders.items()}

    def cpu_us_per_call(call, items: list) -> float:
        t0 = time.process_time()
        for x in items:
            call(x)
        return (time.process_time() - t0) / len(items) * 1e6

    def features(params) -> float:
        f = OnlineFeatures(params)
        return cpu_us_per_call(lambda x: f.push(*x), inputs)

    def detector(model) -> float:
        det = SequentialUADetector(model, steps_per_point=STEPS_PER_POINT)
        det.reset(np.random.default_rng(0))
        ctx: dict = {}
        return cpu_us_per_call(lambda r: det.step(r, None, ctx), readings)

    first = models["model"]
    from ua_sumo.detect.features import feature_matrix
    from ua_sumo.detect.sequential import ChainState, expected_inputs

    shipped = point_series(frame, over, STEPS_PER_POINT, first.features.smoothing)
    feats = feature_matrix(shipped, first.features)
    gr = feats[:, first.features.names.index("gr_lag0")]
    pushes = [(feats[k], float(shipped.ma[k]), float(gr[k]), float(shipped.speed_mps[k]),
               float(shipped.engine_rpm[k])) for k in range(len(shipped))]  # fmt: skip

    def chain(model) -> float:
        c = ChainState(model)
        return cpu_us_per_call(lambda x: c.push(*x), pushes)

    idx = expected_inputs(first.features.names)
    rows = [f[idx] for f in feats if np.isfinite(f).all()]

    def expected_net(model) -> float:
        return cpu_us_per_call(model.expected.logit, rows)

    cases = {
        "features 2.24, per point": (features, plain),
        "features ours, per point": (features, ours),
        "chain push (stages 1-5, model), per point": (chain, first),
        "expected network forward (model), per point": (expected_net, first),
    }
    cases.update({f"detector step, {k} ({folders[k]})": (detector, m) for k, m in models.items()})
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.rounds):
        for name, (fn, arg) in cases.items():
            times[name].append(fn(arg))
    print(f"{len(readings)} steps of 20 ms, {len(inputs)} points; CPU time, median of "
          f"{args.rounds} interleaved rounds; target {TARGET_US:g} us per 50 Hz step")  # fmt: skip
    names = list(cases)
    groups = (names[:4], names[4:])
    for group in groups:
        first = times[group[0]]
        for name in group:
            med = statistics.median(times[name])
            ratio = statistics.median(a / b for a, b in zip(times[name], first, strict=True))
            per_step = med / STEPS_PER_POINT if "per point" in name else med
            print(f"  {name:60s} {med:7.2f} us ({per_step:6.2f} us per 50 Hz step), "
                  f"ratio to {group[0]!r}: {ratio:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
