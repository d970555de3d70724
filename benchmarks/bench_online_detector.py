"""The online detector's cost per 50 Hz step against the issue's 20-us target, not a test.

    python benchmarks/bench_online_detector.py [--model DIR] [--reference DIR] [--rounds 7]

Drives the full vehicle over a scripted 60-s drive (``detect.synthetic``, 50 Hz, sensors with
oversampling) and times, in interleaved rounds, with the process's CPU time
(``time.process_time``; on a shared machine wall time measures waiting):

* the feature step alone, ``OnlineFeatures.push`` per 0.1-s point, for the vector of 2.24 (the
  dissertation's) and for ours (the expected-acceleration network's extra inputs);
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

    cases = {
        "features 2.24, per point": (features, plain),
        "features ours, per point": (features, ours),
    }
    cases.update({f"detector step, {k} ({folders[k]})": (detector, m) for k, m in models.items()})
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.rounds):
        for name, (fn, arg) in cases.items():
            times[name].append(fn(arg))
    print(f"{len(readings)} steps of 20 ms, {len(inputs)} points; CPU time, median of "
          f"{args.rounds} interleaved rounds; target {TARGET_US:g} us per 50 Hz step")  # fmt: skip
    names = list(cases)
    groups = (names[:2], names[2:])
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
