"""Paired rounds of a benchmark script against an earlier checkout (the ``--against TREE`` of
``bench_plant``, ``bench_model_based`` and ``bench_online_detector``).

Each round runs the script once on TREE's package ("before") and once on this checkout's
("after"), one process each through ``PYTHONPATH``, the order alternating round by round, so
that a drift of the shared machine falls on both alike; each run prints its result as JSON on
its last line. The figure that compares the code is the ratio after / before within a round,
median over rounds, with its range.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path


def paired_runs(
    script: str, tree: Path, rounds: int, argv: Callable[[str], Sequence[str]]
) -> dict[str, list[dict]]:
    """The JSON results of ``script`` by label ("before": ``tree``, "after": this checkout),
    ``rounds`` each; ``argv(label)`` gives the script's arguments for that side."""
    here = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict]] = {"before": [], "after": []}
    for r in range(rounds):
        order = (("before", tree), ("after", here))
        for label, root in order if r % 2 == 0 else order[::-1]:
            cmd = [sys.executable, str(Path(script).resolve()), *argv(label)]
            env = {**os.environ, "PYTHONPATH": str(root)}
            out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
            if out.returncode != 0:
                raise SystemExit(f"{label} ({root}) failed:\n{out.stderr[-3000:]}")
            runs[label].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"before: {runs['before'][0]['package']}\nafter:  {runs['after'][0]['package']}")
    return runs


def print_ratios(
    runs: dict[str, list[dict]],
    value: Callable[[dict, str], float],
    width: int,
    digits: int = 1,
    suffix: Callable[[str, float], str] = lambda name, after: "",
) -> None:
    """One line per time the runs report (``value(run, name)`` [us]): the medians before and
    after, and the median and range of the rounds' after / before."""
    for name in runs["after"][0]["times"]:
        b = [value(run, name) for run in runs["before"]]
        a = [value(run, name) for run in runs["after"]]
        ratios = [x / y for x, y in zip(a, b, strict=True)]
        mb, ma = statistics.median(b), statistics.median(a)
        spread = f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})"
        print(f"  {name:{width}s} {mb:7.{digits}f} -> {ma:7.{digits}f} us{suffix(name, ma)}, "
              f"ratio {spread}")  # fmt: skip
