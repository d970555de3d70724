"""Do two trees give the same episodes? Runs the same experiments with this tree's code and with
another tree's (a git worktree of an older commit, say) and compares every trace column of every
episode, value for value.

A speed change that leaves the maths alone must leave every trace identical for the same config
and seed (issue 13); this is the command that says so, or says which columns moved and by how
much. Each case is one ``python -m ua_sumo.experiment run`` per tree, serial, in a fresh process
with that tree first on the import path; the Parquet files it writes are compared with NaN equal
to NaN and every other value exactly.

    python benchmarks/compare_traces.py --against OLD_TREE [--duration 30] [--case NAME ...]
        [--set SECTION.KEY=VALUE ...]

Exit status 0 when every compared column is identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parents[1]

CASES: dict[str, list[str]] = {
    # The default run itself: UA blocks on the climbing oval, the shipped detector online.
    "default": ["--episodes", "4"],
    # Curves, lane changes and the competitor's answers.
    "twisty": ["--episodes", "2", "--road", "twisty_rolling"],
    # Both detectors, brake assist acting on the cascade, a weak brake with the UA.
    "assist": [
        "--episodes", "2", "--road", "flat_hill",
        "--set", 'detector.kinds=["sequential", "model_based"]',
        "--set", 'mitigation.kind="brake_assist"',
        "--set", "faults.with_weak_brake=true",
    ],
    # Dense traffic: the neighbour queries and SUMO's reactions to the ego.
    "dense": ["--episodes", "2", "--set", "traffic.density_veh_per_km_lane=24"],
}  # fmt: skip


def run_tree(tree: Path, args: list[str], out: Path) -> None:
    """One experiment run with ``tree``'s code, serial, into ``out``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "ua_sumo.experiment", "run", "--out", str(out),
           "--executor", "serial", "--no-progress", *args]  # fmt: skip
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: {' '.join(cmd)} failed:\n{done.stderr[-2000:]}")


def compare_frames(new: pd.DataFrame, old: pd.DataFrame) -> dict[str, object]:
    """Columns in only one frame, and for each shared column the count of differing values and
    the largest absolute difference (numbers) or None (other types)."""
    out: dict[str, object] = {
        "only_new": sorted(set(new.columns) - set(old.columns)),
        "only_old": sorted(set(old.columns) - set(new.columns)),
        "rows": (len(new), len(old)),
        "differ": {},
    }
    if len(new) != len(old):
        return out
    for col in new.columns.intersection(old.columns):
        a, b = new[col].to_numpy(), old[col].to_numpy()
        if a.dtype.kind in "fiub" and b.dtype.kind in "fiub":
            a, b = a.astype(float), b.astype(float)
            same = (a == b) | (np.isnan(a) & np.isnan(b))
            if not same.all():
                gap = np.abs(a - b)[~same]
                finite = gap[np.isfinite(gap)]
                worst = float(finite.max()) if finite.size else float("nan")
                out["differ"][col] = (int((~same).sum()), worst)
        else:
            same = np.array([x == y or (x != x and y != y) for x, y in zip(a, b, strict=True)])
            if not same.all():
                out["differ"][col] = (int((~same).sum()), None)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=Path, required=True, help="the other tree's root")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds per episode")
    ap.add_argument("--case", action="append", choices=sorted(CASES),
                    help="cases to run (default: all)")  # fmt: skip
    ap.add_argument("--keep", type=Path, default=None, help="keep the runs in this folder")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="a config override added to every case, in both trees")  # fmt: skip
    args = ap.parse_args(argv)
    old_tree = args.against.resolve()
    if not (old_tree / "ua_sumo" / "__init__.py").is_file():
        ap.error(f"--against {old_tree}: no ua_sumo package there")
    cases = args.case or sorted(CASES)
    all_same = True
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        for name in cases:
            run_args = [*CASES[name], "--duration", str(args.duration)]
            run_args += [a for s in args.set for a in ("--set", s)]
            new_out, old_out = root / name / "new", root / name / "old"
            run_tree(HERE, run_args, new_out)
            run_tree(old_tree, run_args, old_out)
            files = sorted((new_out / "episodes").glob("*.parquet"))
            if not files:
                raise RuntimeError(f"case {name}: no episodes written")
            for f in files:
                g = old_out / "episodes" / f.name
                if not g.is_file():
                    print(f"{name}/{f.name}: missing in the other tree")
                    all_same = False
                    continue
                r = compare_frames(pd.read_parquet(f), pd.read_parquet(g))
                n_rows, _ = r["rows"]
                head = f"{name}/{f.name}: {n_rows} rows"
                if r["rows"][0] != r["rows"][1]:
                    print(f"{head}: row counts differ {r['rows']}")
                    all_same = False
                    continue
                if r["only_new"] or r["only_old"]:
                    print(f"{head}: columns only here {r['only_new']}, only there {r['only_old']}")
                if r["differ"]:
                    all_same = False
                    print(f"{head}: {len(r['differ'])} columns differ")
                    for col, (n, worst) in sorted(r["differ"].items()):
                        print(f"    {col}: {n} values, max |diff| {worst}")
                else:
                    print(f"{head}: every shared column identical")
    print("IDENTICAL" if all_same else "DIFFERENT")
    return 0 if all_same else 1


if __name__ == "__main__":
    raise SystemExit(main())
