"""The online detector's cost per 50 Hz step against the issue's 20-us target, not a test.

    python benchmarks/bench_online_detector.py [--model DIR] [--reference DIR] [--rounds 7]
    python benchmarks/bench_online_detector.py --against TREE [--model DIR] [--rounds 7]
        [--against-model DIR]

Drives the full vehicle over a scripted 60-s drive (``detect.synthetic``, 50 Hz, sensors with
oversampling) and times, after one untimed round (compiled kernels loaded, caches warm), in
interleaved rounds, with the process's CPU time (``time.process_time``; on a shared machine wall
time measures waiting):

* the feature step alone, ``OnlineFeatures.push`` per 0.1-s point, for the vector of 2.24 (the
  dissertation's) and for ours (the expected-acceleration network's extra inputs);
* the chain alone, ``ChainState.push`` per point (stages 1-5 with the residual taps, over the
  drive's offline feature vectors), the expected-acceleration network's forward pass alone
  (``Mlp.logit``, once per point inside the chain), the peak network's (``Mlp.prob`` per call;
  the rise and peak networks run at their candidates, a few points in ten) and the two
  smoothed channels' ``OnlineSmoother.push`` per point, for ``--model``: where the step's time
  goes;
* the whole ``SequentialUADetector.step`` per 50 Hz step (sections of 5 steps: smoothing,
  features, the chain with its four networks, the trace row) for ``--model`` (default: the
  shipped detector) and ``--reference`` (another trained folder, e.g. the previous weights).

Prints the median per step (the per-point cases also per 50 Hz step, a point being 5 steps) and
each case's ratio to the first case of its group in the same rounds, which is what a loaded
machine can compare; the target is 20 us per 50 Hz step on one core.

``--against TREE`` (an earlier checkout of the project, e.g. ``git worktree add``) compares code
instead of weights: each round runs this script once on TREE's package and once on this one's
(``PYTHONPATH``, one process each, the order alternating), both with the same ``--model`` (or
TREE with ``--against-model``: weights whose settings TREE's code does not know, e.g. a second
warning path, need TREE's own; then code and weights are compared together), and prints each
case before -> after with the median and range over rounds of after / before.

Measured with ``--against`` the session's starting commit bec7e11, 9 rounds, load 5.5-6.6 on
2 cores, both with the shipped weights of bece52f (compiled forward passes, ``_mlp_kernel``; the
chain computing the expected network's residual in one kernel call and a point's classifier
vector only when a classifier reads it; both smoothed channels from one check of the block):

    case                                       before -> after        ratio (range)
    whole detector step, per 50 Hz step        33.1 -> 12.8 us        0.57 (0.34-0.62)
    chain push, per point                      73.5 -> 14.5 us        0.25 (0.15-0.34)
    expected network forward, per point        22.4 ->  4.0 us        0.25 (0.14-0.30)
    peak network forward, per call             22.9 ->  3.2 us        0.16 (0.11-0.25)
    smoothing, 2 channels, per point           10.9 ->  5.9 us        0.54 (0.30-0.87)
    features (unchanged code), per point       21.9 -> 13.8 us        0.88 (0.50-1.13)

The unchanged feature step's ratio shows how far one process's load differs from the next one's.
The same comparison inside one process (the starting commit's sequential, smoothing and online
modules beside the current ones, the same features module, 25 interleaved rounds) gave 0.62
(5-95 %: 0.29-0.67) for the whole step, with identical warnings and values within 8e-15. At the
previous session's conditions (31.3 us, load about 5) that is about 19-20 us; in the quietest
rounds 19.7 -> 11.9 us. What remains, per 50 Hz step in context: the feature step and the chain
about 4-5 us each (the chain's own Python, the expected network's kernel call about 1.2-1.7 us
of dispatch and 2.7 us of arithmetic, 48 tanh of it), smoothing and joining the section about
2.5 us, the trace row and the four steps that decide nothing about 1 us.

Later, ``--against`` 093581d, 9 rounds, load 4-5 on 2 cores, the same weights: the feature step
in one compiled call (``_features_kernel.push_point``) 0.19 (0.18-0.30) per point for ours
(7.7 -> 1.45 us), 0.28 for the vector of 2.24; the whole detector step 0.67 (0.40-0.80),
5.5 -> 3.7 us per 50 Hz step; chain, networks and smoothing cases unchanged code, ratio 1.0.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

STEPS_PER_POINT = 5
TARGET_US = 20.0


def measure(model_dir: Path, reference_dir: Path | None, rounds: int) -> dict[str, list[float]]:
    """CPU microseconds per call of every case, one value per interleaved round."""
    from ua_sumo.detect.features import OnlineFeatures, feature_matrix, point_series
    from ua_sumo.detect.online import SequentialUADetector
    from ua_sumo.detect.sequential import ChainState, classifier_width, expected_inputs
    from ua_sumo.detect.smoothing import OnlineSmoother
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
    folders = {"model": model_dir}
    if reference_dir is not None:
        folders["reference"] = reference_dir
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
    shipped = point_series(frame, over, STEPS_PER_POINT, first.features.smoothing)
    feats = feature_matrix(shipped, first.features)
    gr = feats[:, first.features.names.index("gr_lag0")]
    pushes = [(feats[k], float(shipped.ma[k]), float(gr[k]), float(shipped.speed_mps[k]),
               float(shipped.engine_rpm[k])) for k in range(len(shipped))]  # fmt: skip

    def chain(model) -> float:
        c = ChainState(model)
        return cpu_us_per_call(lambda x: c.push(*x), pushes)

    idx = expected_inputs(first.features.names)
    finite = [f for f in feats if np.isfinite(f).all()]
    rows = [f[idx] for f in finite]
    width = classifier_width(first.features.names)
    taps = [0.1, 0.0, -0.1][: first.chain.residual_taps]
    vectors = [np.concatenate([f[:width], taps]) for f in finite]

    def expected_net(model) -> float:
        return cpu_us_per_call(model.expected.logit, rows)

    def peak_net(model) -> float:
        return cpu_us_per_call(model.peak.prob, vectors)

    # The sections of the two smoothed channels, as the detector joins them per point.
    i_v, i_a = 0, 2  # speed, longitudinal acceleration (detect.online.DEFAULT_OVERSAMPLED)
    blocks = [np.concatenate([r.oversampled for r in readings[k : k + STEPS_PER_POINT]], axis=1)
              for k in range(0, len(readings) - STEPS_PER_POINT + 1, STEPS_PER_POINT)]  # fmt: skip

    def smoothing(_) -> float:
        sm = OnlineSmoother(blocks[0].shape[1], first.features.smoothing)
        return cpu_us_per_call(lambda b: (sm.push(b[i_v]), sm.push(b[i_a])), blocks)

    cases = {
        "features 2.24, per point": (features, plain),
        "features ours, per point": (features, ours),
        "chain push (stages 1-5, model), per point": (chain, first),
        "expected network forward (model), per point": (expected_net, first),
        "peak network forward (model), per call": (peak_net, first),
        "smoothing, 2 channels, per point": (smoothing, None),
    }
    cases.update({f"detector step, {k}": (detector, m) for k, m in models.items()})
    for fn, arg in cases.values():  # an untimed round: compiled kernels loaded, caches warm
        fn(arg)
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for name, (fn, arg) in cases.items():
            times[name].append(fn(arg))
    return times


def _per_step(name: str, us: float) -> str:
    return f" ({us / STEPS_PER_POINT:6.2f} us per 50 Hz step)" if "per point" in name else ""


def _report(times: dict[str, list[float]], rounds: int) -> None:
    print(f"CPU time, median of {rounds} interleaved rounds; target {TARGET_US:g} us per 50 Hz "
          "step")  # fmt: skip
    names = list(times)
    detector = [n for n in names if n.startswith("detector step")]
    for group in ([n for n in names if n not in detector], detector):
        first = times[group[0]]
        for name in group:
            med = statistics.median(times[name])
            ratio = statistics.median(a / b for a, b in zip(times[name], first, strict=True))
            print(f"  {name:48s} {med:7.2f} us{_per_step(name, med)}, "
                  f"ratio to {group[0]!r}: {ratio:.2f}")  # fmt: skip


def _against(tree: Path, model_dir: Path, rounds: int, tree_model: Path | None = None) -> None:
    """Each round one process of this script on ``tree``'s package and one on this one's,
    in alternating order; the same weights (``model_dir``) for both, unless ``tree_model``
    gives the earlier checkout its own (weights whose settings its code does not know, such
    as a second warning path: then the pair compares code and weights together)."""
    from paired import paired_runs, print_ratios

    def argv(label: str) -> list[str]:
        weights = tree_model if label == "before" and tree_model is not None else model_dir
        return ["--model", str(weights), "--rounds", "1", "--json"]

    runs = paired_runs(__file__, tree, rounds, argv)
    print(f"CPU time, median of {rounds} rounds, one process per tree and round, alternating; "
          "ratio = median over rounds of after / before")  # fmt: skip
    print_ratios(runs, lambda run, name: run["times"][name][0], 48, 2, _per_step)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=None, help="detector folder (default: shipped)")
    ap.add_argument("--reference", type=Path, default=None, help="a second detector folder")
    ap.add_argument("--against", type=Path, default=None,
                    help="an earlier checkout: before/after in paired rounds")  # fmt: skip
    ap.add_argument("--against-model", type=Path, default=None,
                    help="with --against: the earlier tree's weights")  # fmt: skip
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--json", action="store_true", help="print the round times as JSON")
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit("--rounds must be >= 1")
    from ua_sumo.detect.default import default_weights_dir

    model_dir = args.model or default_weights_dir()
    if args.against is not None:
        if not (args.against / "ua_sumo" / "detect" / "online.py").is_file():
            raise SystemExit(f"--against {args.against}: no ua_sumo package there")
        tree_model = args.against_model.resolve() if args.against_model is not None else None
        _against(args.against.resolve(), Path(model_dir).resolve(), args.rounds, tree_model)
        return 0
    times = measure(Path(model_dir), args.reference, args.rounds)
    if args.json:
        import ua_sumo

        print(json.dumps({"package": str(Path(ua_sumo.__file__).parent), "times": times}))
        return 0
    _report(times, args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
