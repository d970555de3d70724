"""Every numba kernel is compiled (or loaded) by ``ua_sumo.kernels.warm_all`` with every
signature the episode loop uses: a run of the components afterwards compiles nothing new.

Each check runs in a fresh interpreter, so that no kernel compiled by another test in this
process can stand in for one that ``warm_all`` missed.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ua_sumo import kernels
from ua_sumo.vehicle._jit import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="without numba nothing is compiled")

ROOT = Path(__file__).resolve().parents[1]

# Components driven directly, no SUMO: the full vehicle through a launch, hard braking to a
# stop, standing, stop-and-go and the faults' inputs; the Appendix C encounters (the lateral
# driver's game, C's answers, the estimate of eq. 3.29); the SUMO competitor's controller on a
# fake world; and the game called with ints where floats are meant (a config may give ints).
_COMPONENTS = """
from types import SimpleNamespace
import numpy as np
from ua_sumo.drivers.encounter import appendix_c_setups, run_encounter
from ua_sumo.drivers.game import CarState, GameParams, GameSituation, build_matrices
from ua_sumo.drivers.game import competitor_answer, competitor_payoff_terms, solve_game
from ua_sumo.drivers.lane_change import LateralDecision
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, WorldSnapshot
from ua_sumo.sim.competitor import CompetitorController
from ua_sumo.sim.sumo_world import EgoBody
from ua_sumo.vehicle import make_plant

plant = make_plant("vehicle")
plant.reset(0, 0)
for k in range(1500):
    t = k * 0.02
    gas, brake = (1.0, 0.0) if t < 6 else (0.0, 1.0) if t < 12 else (0.0, 0.4)
    if 18 <= t < 24:
        gas, brake = (0.5, 0.0) if int(t) % 2 == 0 else (0.0, 0.6)
    inp = PlantInput(gas, brake, 0.3 if t < 3 else 0.0, 0.05, 40.0 if 20 < t < 22 else 0.0,
                     0.1 if 22 < t < 24 else 0.0, 0.5 if t > 27 else 1.0, 0.3 if t > 28 else 0.0,
                     0.5 if t > 29 else 1.0)
    plant.step(inp, 0.02)
plant.reset(13, 0.06)
for name in ("aggressive_vs_timid", "timid_vs_aggressive"):
    setup = appendix_c_setups()[name]
    run_encounter(type(setup)(**{**{f: getattr(setup, f) for f in setup.__dataclass_fields__},
                                 "duration_s": 8.0}))

world = SimpleNamespace(egos={"ego": SimpleNamespace(body=EgoBody())},
                        params=SimpleNamespace(step_s=0.02),
                        command_speed=lambda vid, v: None, release=lambda vid: None)
driver = SimpleNamespace(last_decision=LateralDecision(0.0, 1, True, None, False))
ctl = CompetitorController(np.random.default_rng(1))
for k in range(40):
    snap = WorldSnapshot(
        time_s=k * 0.02, ego_id="ego", pose=EgoPose(100.0, -1.8 + 0.05 * k, 0.0, 25.0),
        accel_mps2=0.1, lane_index=0, grade=0.0, curvature_1pm=0.0, speed_limit_mps=30.0,
        lane_width_m=3.6, leader=Neighbour("b", 30.0, 20.0, 0.0, 0, 4.7), follower=None,
        adjacent_lane_index=1, adjacent_leader=Neighbour("a", 80.0, 28.0, 0.0, 1, 4.7),
        adjacent_follower=Neighbour("c", 6.0 - 0.1 * k, 27.0, 0.2, 1, 4.7),
        sumo_speed_mps=25.0, sumo_lane_index=0)
    ctl.step(world, snap, driver)

ints = GameParams(headway_rule_s=3, min_breakpoint_s=1, min_gap_m=1, jerk_penalty_m2ps2=400,
                  space_scale_s=3, min_safety_payoff=-1, best_response_tol=0)
sit = GameSituation(CarState(0, 25, 0, 5), CarState(-20, 27, 0, 5), CarState(90, 28, 0, 5),
                    CarState(40, 20, 0, 5), 4)
m = build_matrices(sit, ints)
solve_game(m, 1, 0, ints)
solve_game(sit, 0, 1, ints, assume_constant_velocity=True)
competitor_answer(sit, 1, True, 0, ints, 0)
competitor_answer(m, 1, 1, 0, ints, 0)
competitor_payoff_terms(m, 0, True, 1, ints)
competitor_payoff_terms(sit, 0, 1, 1, ints)

# The shipped sequential detector online over a scripted drive with UA (its forward passes).
from ua_sumo.detect.default import default_sequential_detector
from ua_sumo.detect.synthetic import ScriptedDrive, scripted_drive
readings = []
scripted_drive(ScriptedDrive(duration_s=8.0, block_probability=1.0), seed=3, readings=readings)
det = default_sequential_detector()
det.reset(np.random.default_rng(0))
for r in readings:
    det.step(r, None, {"engine_cut": False})

# The sensors with other channels oversampled, a 10 Hz GPS, int pedals and no command.
from ua_sumo.sensors import GpsParams, SensorParams, SensorSuite
from ua_sumo.signals import DriverCommand
suite = SensorSuite(SensorParams(oversample_factor=4, oversampled_channels=("engine_rpm",),
                                 gps=GpsParams(rate_hz=10.0)))
suite.reset(np.random.default_rng(2))
out = plant.step(PlantInput(1, 0, 0, 0), 0.02)
for k in range(60):
    suite.step(0.02 * k, out, DriverCommand(1, 0) if k % 2 else None)
"""

_EPISODE = """
import numpy as np
from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds, run_episode
from ua_sumo.sim.sumo_world import SumoParams
from ua_sumo.sim.traffic import TrafficParams

run_episode(EpisodeParams(duration_s=4.0, stop_on_collision=False),
            TrafficParams(density_veh_per_km_lane=12.0), SumoParams(),
            EpisodeSeeds.spawn(np.random.SeedSequence(5)))
"""


def _new_signatures(body: str, warm: bool | str = True) -> dict:
    """In a fresh interpreter: warm (or not, or by the statement ``warm``), then run ``body``;
    the signatures it added."""
    script = (
        "import json\n"
        "from ua_sumo import kernels\n"
        + (warm if isinstance(warm, str) else "kernels.warm_all()\n" if warm else "")
        + "before = kernels.signatures()\n"
        + body
        + "\nafter = kernels.signatures()\n"
        "print(json.dumps({k: [s for s in v if s not in before.get(k, ())]\n"
        "                  for k, v in after.items() if set(v) - set(before.get(k, ()))}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_components_compile_nothing_after_warm_all():
    assert _new_signatures(_COMPONENTS) == {}


def test_without_warm_all_the_components_do_compile():
    # The check above can fail: the same run without warming adds the loop's signatures
    # (loaded from the disk cache or compiled, either counts).
    new = _new_signatures(_COMPONENTS, warm=False)
    for name in ("_kernel.advance", "_game_kernel.solve", "_game_kernel.competitor_answer",
                 "_game_kernel.competitor_best", "_game_kernel.follower_cell",
                 "_mlp_kernel.mlp_residual", "_mlp_kernel.mlp_logit",
                 "sensors._kernel.bus_step"):  # fmt: skip
        assert any(k.endswith(name) for k in new), name


@pytest.mark.sumo
@pytest.mark.slow  # about 10 s of CPU, most of it the human driver learning its car at start
def test_sumo_episode_compiles_nothing_after_warm_all():
    assert _new_signatures(_EPISODE) == {}


@pytest.mark.sumo
@pytest.mark.slow  # as the test above
def test_the_default_configs_groups_cover_its_episode():
    # prepare() warms only the groups a config's episodes call (kernel_groups), two at once.
    warm = (
        "from ua_sumo.experiment import resolve_config\n"
        "from ua_sumo.experiment.executors import kernel_groups\n"
        "kernels.warm_all(kernel_groups(resolve_config(None)), workers=2)\n"
    )
    assert _new_signatures(_EPISODE, warm) == {}


def test_kernel_groups_of_configs():
    from ua_sumo.experiment import resolve_config
    from ua_sumo.experiment.executors import kernel_groups

    every = tuple(kernels.WARMERS)
    assert "model_based" in every
    assert kernel_groups(resolve_config(None)) == tuple(g for g in every if g != "model_based")
    for kinds in ('["model_based"]', '["sequential", "fused"]'):
        assert kernel_groups(resolve_config(None, [f"detector.kinds={kinds}"])) == every
    with pytest.raises(ValueError, match="unknown kernel groups"):
        kernels.warm_all(("vehicle", "tyres"))


def test_forked_warming_compiles_a_share_that_the_caller_then_loads(tmp_path):
    # On a cold cache, warm_all(workers=2) gives the lighter group to a forked process: the
    # caller's own pass then finds that group's kernel on disk (a cache hit, no compile).
    (tmp_path / "tiny_kernel.py").write_text(
        "from ua_sumo.vehicle._jit import njit\n\n@njit\ndef tiny(x):\n    return 2.0 * x\n"
    )
    script = (
        "import sys, json\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "from ua_sumo import kernels\n"
        "import tiny_kernel\n"
        "kernels.WARMERS['tiny'] = lambda: tiny_kernel.tiny(1.0)\n"
        "kernels.warm_all(('detector_and_surround', 'tiny'), workers=WORKERS)\n"
        "st = tiny_kernel.tiny.stats\n"
        "print(json.dumps([sum(st.cache_hits.values()), sum(st.cache_misses.values())]))\n"
    )

    def hits_misses(workers: int, cache: str) -> list[int]:
        out = subprocess.run(
            [sys.executable, "-c", script.replace("WORKERS", str(workers))],
            cwd=ROOT, capture_output=True, text=True, timeout=600, check=False,
            env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / cache)},
        )  # fmt: skip
        assert out.returncode == 0, out.stderr[-3000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    assert hits_misses(2, "cold2") == [1, 0]
    assert hits_misses(1, "cold1") == [0, 1]  # one process: the caller compiles it itself


def test_every_kernel_module_is_listed():
    # A kernel defined anywhere else would be missed by warm_all and its test.
    uses = set()
    for path in (ROOT / "ua_sumo").rglob("*.py"):
        if path.name == "_jit.py":
            continue
        if re.search(r"^\s*@(njit|numba\.|jit\b)", path.read_text(), re.MULTILINE):
            rel = path.relative_to(ROOT).with_suffix("")
            uses.add(".".join(rel.parts))
    assert uses == set(kernels.KERNEL_MODULES)
    assert all(d.signatures is not None for d in kernels.dispatchers().values())
    assert len(kernels.dispatchers()) >= 25


# A kernel that calls a kernel of another module, both cached: numba re-checks a cache against
# the kernel's own source file only.
_CALLEE = "from numba import njit\n\n\n@njit(cache=True)\ndef g(x):\n    return x + {inc}\n"
_CALLER = (
    "from numba import njit\n\nfrom depmod import g\n\n\n"
    "@njit(cache=True)\ndef f(x):\n    return g(x) * 2.0\n"
)
_RUN_CALLER = """
import json, sys
sys.path.insert(0, sys.argv[1])
from ua_sumo import kernels
kernels.KERNEL_MODULES, kernels._COMPILED_IN = ("depmod", "callmod"), ()
flushed = kernels.drop_stale_caches() if sys.argv[2] == "1" else None
import callmod
print(json.dumps([flushed, callmod.f(1.0)]))
"""


@pytest.mark.skipif(not HAVE_NUMBA, reason="nothing is cached without numba")
def test_a_callee_changed_in_another_module_flushes_its_callers_cache(tmp_path):
    def run(drop: bool):
        out = subprocess.run([sys.executable, "-c", _RUN_CALLER, str(tmp_path), str(int(drop))],
                             capture_output=True, text=True, check=True)  # fmt: skip
        return json.loads(out.stdout.strip().splitlines()[-1])

    (tmp_path / "depmod.py").write_text(_CALLEE.format(inc="1.0"))
    (tmp_path / "callmod.py").write_text(_CALLER)
    cache_dir = str(tmp_path / "__pycache__")
    assert run(drop=True) == [[cache_dir], 4.0]  # no stamp yet: flushed, then compiled
    assert (tmp_path / "__pycache__" / kernels.SOURCES_STAMP).is_file()
    assert run(drop=True) == [[], 4.0]  # the same sources: the caches are kept
    (tmp_path / "depmod.py").write_text(_CALLEE.format(inc="10.0"))
    # numba alone: the caller's cache is fresh by its own file, so it keeps the old callee.
    assert run(drop=False) == [None, 4.0]
    assert run(drop=True) == [[cache_dir], 22.0]
    assert run(drop=True) == [[], 22.0]
