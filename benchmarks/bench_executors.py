"""Per-episode overhead of each executor and the parallel efficiency on this machine.

The same SUMO episodes (default config, shortened or not) run through the serial executor, the
local pool with 1 and 2 workers (forked, as the CLI starts them; ``--spawn`` adds spawned
pools), and a local Ray instance with 1 and 2 actors. As in the CLI, the main process has run
``prepare`` (kernels, car model) before any case. Per case:

* ``start s``: building the executor (for Ray: starting the local instance; its actors are
  created there and warm up while the episodes are handed out);
* ``wall s``: start to the last result, plus closing it (end to end, what a user waits);
* ``episodes/s`` over the end-to-end wall, and over the ``run`` phase alone (handing out the
  first episode to the last result: the throughput with the executor already up, as on a
  running Ray cluster);
* overhead per episode: worker-seconds of the run phase less the episodes' own compute (each
  result's ``wall_s``), over the episodes.

Parallel efficiency: episodes per second with 2 workers over twice those with 1, per round,
median over rounds, end to end and for the run phase. Cases are interleaved over rounds (the
machine is shared: the load average at the start of each case is printed too). What the
machine itself allows is measured in the same rounds: one and then two processes forked to
spin a pure-Python loop for about an episode's compute each (``cpu x1``/``cpu x2``); their
efficiency is the ceiling of any executor's on this machine at that moment. That loop lives in
the core's own caches. The controls (``--no-sumo-control`` leaves them out) run the same
episodes on one forked process and then two, once as bare SUMO (their worlds with no ego) and
once complete, and report the CPU time per episode alone and side by side: its growth is what
two episodes cost each other through the shared caches and memory, for SUMO alone and for the
whole pipeline, and a busy machine's other jobs inflate it far less than wall time.

    python benchmarks/bench_executors.py [--episodes 8] [--duration 10] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from ua_sumo.experiment import resolve_config
from ua_sumo.experiment.executors import (
    PoolExecutor,
    RayExecutor,
    SerialExecutor,
    prepare,
)
from ua_sumo.experiment.worker import EpisodeFiles


def run_case(make, config, n: int) -> dict[str, float]:
    """Times of one executor over ``n`` episodes [s]."""
    t0 = time.perf_counter()
    executor = make()
    t_built = time.perf_counter()
    compute = 0.0
    t_last = t_built
    for result in executor.run(config, range(n)):
        if not isinstance(result, EpisodeFiles):
            raise RuntimeError(f"episode {result.index} failed: {result.cause}")
        compute += result.wall_s
        t_last = time.perf_counter()
    executor.close()
    t_end = time.perf_counter()
    return {
        "start": t_built - t0,
        "wall": t_end - t0,
        "run": t_last - t_built,
        "overhead": (executor.workers * (t_last - t_built) - compute) / n,
        "compute": compute / n,
    }


def _spin(seconds: float, conn) -> None:
    """Pure-Python work of about ``seconds`` on an idle core; reports its own wall time."""
    t0 = time.perf_counter()
    x = 0
    for i in range(int(seconds * 2.5e7)):
        x += i
    conn.send(time.perf_counter() - t0)


def spin_case(workers: int, seconds: float) -> float:
    """Wall time of ``workers`` forked processes spinning ``seconds`` of work each [s]."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    t0 = time.perf_counter()
    pipes = [ctx.Pipe() for _ in range(workers)]
    procs = [ctx.Process(target=_spin, args=(seconds, child)) for _, child in pipes]
    for p in procs:
        p.start()
    for (parent, _), p in zip(pipes, procs, strict=True):
        parent.recv()
        p.join()
    return time.perf_counter() - t0


def _control(config, indices, conn, complete: bool) -> None:
    """Episodes ``indices`` in this process, each a fresh SUMO: with ``complete`` the default
    episode as a worker runs it (no files written), else bare SUMO (the same world, seeds and
    planned traffic, stepped for the episode's duration with no ego). Reports (wall, this
    process's CPU time) [s]."""
    import numpy as np

    from ua_sumo.experiment.plan import episode_for, seeds_of
    from ua_sumo.road import load_road, net_path
    from ua_sumo.sim.episode import run_episode
    from ua_sumo.sim.sumo_world import SumoWorld

    t0, c0 = time.perf_counter(), time.process_time()
    for i in indices:
        params, _ = episode_for(config, i)
        seeds = seeds_of(config, i)
        if complete:
            run_episode(
                params, config.traffic, config.sumo, seeds, faults=config.faults,
                sensors=config.sensors, detectors=config.detector, mitigation=config.mitigation,
            )  # fmt: skip
            continue
        world = SumoWorld(
            load_road(params.road), net_path(params.road), config.traffic, seeds.sumo,
            np.random.default_rng(seeds.traffic), config.sumo,
        )  # fmt: skip
        with world:
            world.start(ego_s_m=params.ego_start_s_m, duration_s=params.duration_s)
            for _ in range(round(params.duration_s / world.params.step_s)):
                world.step()
    conn.send((time.perf_counter() - t0, time.process_time() - c0))


def control_case(config, workers: int, n: int, complete: bool) -> tuple[float, float]:
    """Wall time of ``n`` episodes (``_control``) shared out over ``workers`` processes forked
    from this prepared one, and the CPU time per episode they took [s]. The CPU time is what a
    busy machine's other jobs inflate least: its growth from one process to two is what two
    episodes side by side cost each other (caches, memory), whatever the load."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    t0 = time.perf_counter()
    pipes = [ctx.Pipe() for _ in range(workers)]
    shares = [range(w, n, workers) for w in range(workers)]
    procs = [
        ctx.Process(target=_control, args=(config, share, child, complete))
        for (_, child), share in zip(pipes, shares, strict=True)
    ]
    for p in procs:
        p.start()
    cpu = 0.0
    for (parent, _), p in zip(pipes, procs, strict=True):
        cpu += parent.recv()[1]
        p.join()
    return time.perf_counter() - t0, cpu / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per episode")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--no-serial", action="store_true")
    ap.add_argument("--spawn", action="store_true", help="also pools of spawned workers")
    ap.add_argument("--no-sumo-control", action="store_true",
                    help="leave out the controls on 1 and 2 forked processes")  # fmt: skip
    args = ap.parse_args()
    n = args.episodes
    config = resolve_config(
        None, [f"experiment.episodes={n}", f"episode.duration_s={args.duration}",
               "experiment.record=[]"]
    )  # fmt: skip
    prepare(config)  # as the CLI does before it hands out episodes
    cases = {} if args.no_serial else {"serial": lambda: SerialExecutor()}
    cases["pool x1"] = lambda: PoolExecutor(1)
    cases["pool x2"] = lambda: PoolExecutor(2)
    if args.spawn:
        cases["spawn x1"] = lambda: PoolExecutor(1, start_method="spawn")
        cases["spawn x2"] = lambda: PoolExecutor(2, start_method="spawn")
    if not args.no_ray:
        cases["ray x1"] = lambda: RayExecutor("local", 1, config=config, episodes=n)
        cases["ray x2"] = lambda: RayExecutor("local", 2, config=config, episodes=n)
    times: dict[str, list[dict[str, float]]] = {k: [] for k in cases}
    loads: dict[str, list[float]] = {k: [] for k in cases}
    ceiling: list[float] = []
    controls: dict[str, list[tuple[float, float, float, float]]] = {
        "bare SUMO": [],
        "complete episode": [],
    }
    spin_s = 0.05 * args.duration  # seconds of spinning per episode, on a fast core
    for _ in range(args.rounds):
        for name, make in cases.items():
            loads[name].append(os.getloadavg()[0])
            times[name].append(run_case(make, config, n))
        one, two = spin_case(1, spin_s * n), spin_case(2, spin_s * n / 2)
        ceiling.append(one / (2 * two))  # the same total work on one process and on two
        if not args.no_sumo_control:
            # The same episodes' SUMO alone: what two SUMO processes side by side allow (caches
            # and memory shared), with none of our work; and the complete episodes the same way.
            for name, rows in controls.items():
                complete = name != "bare SUMO"
                (w1, c1) = control_case(config, 1, n, complete)
                (w2, c2) = control_case(config, 2, n, complete)
                rows.append((w1, w2, c1, c2))

    def med(name: str, key: str) -> float:
        return statistics.median(t[key] for t in times[name])

    print(
        f"\n{n} default episodes of {args.duration:g} s, median of {args.rounds} interleaved "
        f"rounds; compute per episode {med(next(iter(cases)), 'compute'):.2f} s"
    )
    print(
        f"{'executor':10s} {'start s':>8s} {'wall s':>8s} {'episodes/s':>11s} "
        f"{'run ep/s':>9s} {'compute s/ep':>13s} {'overhead s/ep':>14s} {'load':>5s}"
    )
    for name in cases:
        print(
            f"{name:10s} {med(name, 'start'):8.2f} {med(name, 'wall'):8.1f} "
            f"{n / med(name, 'wall'):11.3f} {n / med(name, 'run'):9.3f} "
            f"{med(name, 'compute'):13.2f} {med(name, 'overhead'):14.2f} "
            f"{statistics.median(loads[name]):5.1f}"
        )
    print(
        f"machine ceiling (same work on 2 spinning processes against 1): "
        f"{statistics.median(ceiling):.2f}"
    )
    for name, rows in controls.items():
        if not rows:
            continue
        w1, w2, c1, c2 = (statistics.median(r[i] for r in rows) for i in range(4))
        eff = statistics.median(r[0] / (2 * r[1]) for r in rows)
        grow = statistics.median(r[3] / r[2] for r in rows)
        print(
            f"control, {name} on forked processes: parallel efficiency {eff:.2f} ({w1:.1f} s "
            f"on 1, {w2:.1f} s on 2); CPU per episode {c1:.2f} s alone, {c2:.2f} s side by "
            f"side ({grow:.2f}x)"
        )
    for kind in ("pool", "spawn", "ray"):
        one, two = times.get(f"{kind} x1"), times.get(f"{kind} x2")
        if not one:
            continue
        eff = {
            key: statistics.median(a[key] / (2 * b[key]) for a, b in zip(one, two, strict=True))
            for key in ("wall", "run")
        }
        print(
            f"parallel efficiency {kind}: {eff['wall']:.2f} end to end, {eff['run']:.2f} with "
            "the executor up (2 workers against twice 1)"
        )


if __name__ == "__main__":
    main()
