"""The loop pauses the cyclic garbage collector for its ticks only, which is safe because a
tick makes no reference cycles: the whole default pipeline (human driver, competitor, faults,
sensors, both detectors, brake assist, trace) runs a SUMO episode and leaves none behind."""

from __future__ import annotations

import gc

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


def _episode_with(probe: CycleProbe, monkeypatch) -> None:
    config = resolve_config(
        None,
        ["episode.duration_s=6.0", 'detector.kinds=["sequential", "model_based"]',
         'mitigation.kind="brake_assist"', "episode.stop_on_collision=false"],
    )  # fmt: skip
    prepare(config)  # as every run does: no kernel is loaded inside the ticks
    plain = episode.run_loop
    monkeypatch.setattr(
        episode, "run_loop", lambda w, s, n, obs, *a: plain(w, s, n, [*obs, probe], *a)
    )
    params, _ = episode_for(config, 0)
    episode.run_episode(
        params, config.traffic, config.sumo, seeds_of(config, 0), faults=config.faults,
        sensors=config.sensors, detectors=config.detector, mitigation=config.mitigation,
    )  # fmt: skip


@pytest.mark.sumo
@pytest.mark.parametrize("leak", [False, True], ids=["pipeline", "a_leaking_observer"])
def test_the_ticks_make_no_reference_cycles(monkeypatch, leak):
    probe = CycleProbe(first=20, last=299, leak=leak)
    try:
        _episode_with(probe, monkeypatch)
    finally:
        gc.set_debug(0)
    assert probe.garbage is not None
    if leak:  # the probe sees cycles when there are some: one list a tick
        assert sum(isinstance(g, list) for g in probe.garbage) >= 279
    else:
        assert probe.garbage == []
    # The collector was paused at every tick, and runs again after the loop.
    assert probe.enabled == [False] * 300
    assert gc.isenabled()


def _scripted(n: int, observers=()):
    """``n`` ticks of a point mass behind a lead at 20 m/s, SUMO-free."""
    t = np.arange(n + 6) * 0.02
    world = LeadTraceWorld(144.5 + 20.0 * t, np.full(t.size, 20.0), 4.5, 0.02)
    start = EgoPose(97.6, world.road.lane_lateral_m(0), 0.0, 20.0)
    stack = EgoStack("ego", make_plant("point_mass"), SimpleFollower(), start)
    start_egos(world, [stack])
    return run_loop(world, [stack], n, observers)


def test_the_collector_is_restored_as_it_was(monkeypatch):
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
