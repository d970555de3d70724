"""The loop pauses the cyclic garbage collector for its ticks only, which is safe because a
tick makes no reference cycles: the whole default pipeline (human driver, competitor, faults,
sensors, both detectors, brake assist, trace) runs a SUMO episode and leaves none behind.

The episode runs in a fresh interpreter: in a test worker, cycles left by earlier tests (a
closed matplotlib figure, seen in CI) can fall into the probed ticks and be counted as theirs."""

from __future__ import annotations

import gc
import json
import subprocess
import sys

import numpy as np
import pytest

import ua_sumo.sim.episode as episode
from ua_sumo.drivers.simple_follower import SimpleFollower
from ua_sumo.experiment import resolve_config
from ua_sumo.experiment.executors import prepare
from ua_sumo.experiment.plan import episode_for, seeds_of
from ua_sumo.signals import EgoPose
from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
from ua_sumo.sim.scripted import LeadTraceWorld
from ua_sumo.vehicle import make_plant


class CycleProbe:
    """An observer: from tick ``first`` on, any cyclic garbage the ticks make is kept (not
    freed) and counted at the last tick; with ``leak`` it makes a cycle every tick."""

    def __init__(self, first: int, last: int, leak: bool = False) -> None:
        self.first, self.last, self.leak = first, last, leak
        self.enabled: list[bool] = []
        self.garbage: list | None = None

    def start(self, world, stacks) -> None:
        pass

    def step(self, steps) -> None:
        k = next(iter(steps.values())).step
        self.enabled.append(gc.isenabled())
        if self.leak:
            a: list = []
            a.append(a)
        if k == self.first:
            gc.collect()  # what came before is gone; from here on cycles are kept
            gc.set_debug(gc.DEBUG_SAVEALL)
        if k == self.last:
            gc.collect()
            self.garbage = list(gc.garbage)
            gc.set_debug(0)
            gc.garbage.clear()


def _episode_with(probe: CycleProbe) -> None:
    config = resolve_config(
        None,
        ["episode.duration_s=6.0", 'detector.kinds=["sequential", "model_based"]',
         'mitigation.kind="brake_assist"', "episode.stop_on_collision=false"],
    )  # fmt: skip
    prepare(config)  # as every run does: no kernel is loaded inside the ticks
    plain = episode.run_loop
    episode.run_loop = lambda w, s, n, obs, *a: plain(w, s, n, [*obs, probe], *a)
    params, _ = episode_for(config, 0)
    episode.run_episode(
        params, config.traffic, config.sumo, seeds_of(config, 0), faults=config.faults,
        sensors=config.sensors, detectors=config.detector, mitigation=config.mitigation,
    )  # fmt: skip


def probe_fresh_episode(leak: bool) -> dict:
    """Run in a fresh interpreter (see ``_in_fresh_interpreter``): what the probe saw."""
    probe = CycleProbe(first=20, last=299, leak=leak)
    _episode_with(probe)
    assert probe.garbage is not None, "the probe never reached its last tick"
    return {
        "garbage": [f"{type(g).__qualname__}: {repr(g)[:80]}" for g in probe.garbage],
        "lists": sum(isinstance(g, list) for g in probe.garbage),
        "enabled": probe.enabled,
        "enabled_after": gc.isenabled(),
    }


def _in_fresh_interpreter(leak: bool) -> dict:
    script = (
        "import importlib.util, json, sys\n"
        "spec = importlib.util.spec_from_file_location('loop_gc_probe', sys.argv[1])\n"
        "module = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(module)\n"
        "print(json.dumps(module.probe_fresh_episode(sys.argv[2] == 'leak')))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, __file__, "leak" if leak else "clean"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.sumo
@pytest.mark.parametrize("leak", [False, True], ids=["pipeline", "a_leaking_observer"])
def test_the_ticks_make_no_reference_cycles(leak):
    seen = _in_fresh_interpreter(leak)
    if leak:  # the probe sees cycles when there are some: one list a tick
        assert seen["lists"] >= 279
    else:
        assert seen["garbage"] == []
    # The collector was paused at every tick, and runs again after the loop.
    assert seen["enabled"] == [False] * 300
    assert seen["enabled_after"]


def _scripted(n: int, observers=()):
    """``n`` ticks of a point mass behind a lead at 20 m/s, SUMO-free."""
    t = np.arange(n + 6) * 0.02
    world = LeadTraceWorld(144.5 + 20.0 * t, np.full(t.size, 20.0), 4.5, 0.02)
    start = EgoPose(97.6, world.road.lane_lateral_m(0), 0.0, 20.0)
    stack = EgoStack("ego", make_plant("point_mass"), SimpleFollower(), start)
    start_egos(world, [stack])
    return run_loop(world, [stack], n, observers)


def test_the_collector_is_restored_as_it_was():
    gc.disable()
    try:
        _scripted(5)
        assert not gc.isenabled()  # it was off: the loop leaves it off
    finally:
        gc.enable()

    class Boom(CycleProbe):
        def step(self, steps) -> None:
            raise RuntimeError("observer failed")

    with pytest.raises(RuntimeError, match="observer failed"):
        _scripted(5, [Boom(0, 0)])
    assert gc.isenabled()
