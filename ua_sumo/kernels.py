"""The compiled (numba) kernels of ua-sumo, all compiled or loaded before an episode runs.

numba compiles a kernel once per distinct tuple of argument types (a "signature") at its first
call with those types; with ``cache=True`` (``ua_sumo.vehicle._jit``) the machine code is then
kept on disk beside the module and later processes only load it. Either costs time, a compile
seconds per kernel, so it must not happen inside an episode: :func:`warm_all` makes every call
into a kernel that the episode loop makes, with the argument types the loop gives it, so that
each signature the loop uses exists (and is on disk) before the loop starts. The callers cast
their arguments (floats, ints, read-only grids) so that these are the only signatures.

Kernels live in :data:`KERNEL_MODULES` only; :func:`signatures` lists what each dispatcher has
compiled so far (a test checks that a run of the components after ``warm_all`` adds none).
Without numba the kernels are plain Python and there is nothing to warm.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import multiprocessing
from collections.abc import Sequence
from pathlib import Path

from ua_sumo.vehicle._jit import HAVE_NUMBA

KERNEL_MODULES = (
    "ua_sumo.vehicle.pedal",
    "ua_sumo.vehicle.tyre",
    "ua_sumo.vehicle._kernel",
    "ua_sumo.sensors._kernel",
    "ua_sumo.sensors.neighbours",
    "ua_sumo.drivers._game_kernel",
    "ua_sumo.drivers._human_kernel",
    "ua_sumo.drivers.steering",
    "ua_sumo.detect.rational",
    "ua_sumo.detect._rational_kernel",
    "ua_sumo.detect._mlp_kernel",
    "ua_sumo.detect._features_kernel",
)
"""Every module that defines numba kernels (``njit`` from ``ua_sumo.vehicle._jit``)."""


def dispatchers() -> dict[str, object]:
    """Every kernel of :data:`KERNEL_MODULES` (a numba dispatcher), by ``module.name``."""
    out: dict[str, object] = {}
    for mod_name in KERNEL_MODULES:
        mod = importlib.import_module(mod_name)
        for name, obj in vars(mod).items():
            if hasattr(obj, "signatures") and getattr(obj, "__module__", None) == mod_name:
                out[f"{mod_name}.{name}"] = obj
    return out


def signatures() -> dict[str, tuple[str, ...]]:
    """The signatures each kernel has compiled or loaded in this process, as text."""
    return {name: tuple(map(str, d.signatures)) for name, d in dispatchers().items()}


def _warm_vehicle() -> None:
    """The full vehicle (construction settles it, then one step), the sensors' bus kernel (a
    step with the driver's pedals and one without), the single-track model's axle stiffness
    from the tyre and the brake pedal's force characteristic."""
    import numpy as np

    from ua_sumo.sensors.suite import SensorSuite
    from ua_sumo.signals import DriverCommand, PlantInput
    from ua_sumo.vehicle import make_plant
    from ua_sumo.vehicle.pedal import pedal_force_n
    from ua_sumo.vehicle.single_track import SingleTrackParams

    plant = make_plant("vehicle")
    out = plant.step(PlantInput(0.2, 0.0, 0.0, 0.0), 0.02)
    suite = SensorSuite()
    suite.reset(np.random.default_rng(0))
    suite.step(0.02, out, DriverCommand(0.2, 0.0))
    suite.step(0.04, out)
    SingleTrackParams.from_vehicle(plant.params)
    pedal_force_n(0.5, plant.params.brakes)


def _warm_game() -> None:
    """The lane-change game: the matrices of a situation with and without a competitor, the
    solve (with C choosing, and under constant velocity), C's answer from a situation (one
    call) and from matrices, and C's payoff terms from both (eq. 3.29)."""
    from ua_sumo.drivers.game import (
        CarState,
        GameSituation,
        build_matrices,
        competitor_answer,
        competitor_payoff_terms,
        solve_game,
    )

    ego, comp = CarState(0.0, 25.0, 0.1), CarState(-20.0, 27.0, -0.2)
    a_car, b_car = CarState(120.0, 28.0), CarState(40.0, 20.0)
    for sit in (
        GameSituation(ego, comp, a_car, b_car, 3.0),
        GameSituation(ego, None, a_car, b_car, 3.0),
    ):
        m = build_matrices(sit)
        solve_game(m, 0.0, 0.0, prefer_change=True)
        solve_game(sit, 0.0, 0.0, assume_constant_velocity=True)
        if sit.competitor is None:
            continue
        for src in (sit, m):
            competitor_answer(src, 0.3, True, 0.0, competitor_accel_mps2=-0.2)
            competitor_payoff_terms(src, 0.3, True, -0.2)


def _warm_drivers() -> None:
    """The lateral driver's steering step and the human driver's numeric step."""
    from ua_sumo.drivers._human_kernel import warm as warm_human
    from ua_sumo.drivers.steering import (
        SteeringParams,
        steering_kernel_params,
        steering_step_compiled,
    )

    steer = steering_kernel_params(SteeringParams())
    steering_step_compiled((0.0, 0.0, 0.0, 0.0), steer, 1.75, 0.0, 0.0, 25.0, 0.0, 3.5, 0.02, 0.0)
    warm_human()


def _warm_model_based() -> None:
    """The model-based detector: its copy of the car (one step) and its compiled core."""
    from ua_sumo.detect._rational_kernel import warm as warm_model_based
    from ua_sumo.detect.rational import _copy_kernel, kernel_params
    from ua_sumo.vehicle.params import midsize_sedan
    from ua_sumo.vehicle.single_track import SingleTrackParams

    k = kernel_params(SingleTrackParams.from_vehicle(midsize_sedan()))
    _copy_kernel(25.0, 0.0, 0.0, 500.0, 0.01, 0.02, k, 0.02, 100.0, 0.0, 0.0, 0.001)
    warm_model_based()


def _warm_detector_and_surround() -> None:
    """The sequential detector's forward passes and online feature step, and the surround
    sensor's noise block."""
    from ua_sumo.detect._features_kernel import warm as warm_features
    from ua_sumo.detect._mlp_kernel import warm as warm_mlp
    from ua_sumo.sensors.neighbours import warm as warm_neighbours

    warm_mlp()
    warm_features()
    warm_neighbours()


WARMERS = {
    "vehicle": _warm_vehicle,
    "drivers": _warm_drivers,
    "game": _warm_game,
    "model_based": _warm_model_based,
    "detector_and_surround": _warm_detector_and_surround,
}
"""The groups of ``warm_all``'s calls, by name; each compiles or loads its kernels on its own.
``model_based`` is the costliest to compile (its core is one large kernel) and only a
model-based or fused detector calls it (``ua_sumo.experiment.executors.kernel_groups``)."""


SOURCES_STAMP = "ua_sumo_kernel_sources.sha256"
"""The file, in each directory of numba's caches, naming the kernel sources they were built
from (``drop_stale_caches``)."""


_COMPILED_IN = ("ua_sumo.constants",)
"""Modules outside :data:`KERNEL_MODULES` whose values kernels compile in (numba freezes a
global at compile time)."""


def _sources_digest() -> str:
    """SHA-256 over the source files of :data:`KERNEL_MODULES` and ``_COMPILED_IN``, in order."""
    h = hashlib.sha256()
    for name in (*KERNEL_MODULES, *_COMPILED_IN):
        origin = importlib.util.find_spec(name).origin
        h.update(name.encode() + b"\0" + Path(origin).read_bytes() + b"\0")
    return h.hexdigest()


def drop_stale_caches() -> list[str]:
    """Flush numba's on-disk caches of every kernel where they were built from other sources
    of :data:`KERNEL_MODULES` than the present ones; the directories flushed.

    numba checks a cached kernel against its own source file only, and a kernel compiles the
    kernels it calls into itself: the plant's ``advance`` holds the tyre's, the model-based
    core the game's ``solve``. After a change of a callee's module its callers' caches would
    keep the old callee, silently (and ``benchmarks/compare_traces.py`` would compare the old
    maths). So each cache directory keeps a stamp of the sources (:data:`SOURCES_STAMP`);
    where it differs (or ``ua_sumo.constants``, whose values kernels compile in, changed),
    every kernel cached there is flushed and compiles anew. Flushing does not
    unload what this process has already loaded: call it first (``warm_all`` does)."""
    if not HAVE_NUMBA:  # pragma: no cover - plain Python: nothing is cached
        return []
    digest = _sources_digest()
    by_dir: dict[Path, list] = {}
    for d in dispatchers().values():
        cache = getattr(d, "_cache", None)
        path = getattr(cache, "cache_path", None)
        if path:  # a kernel without cache=True has none
            by_dir.setdefault(Path(path), []).append(cache)
    flushed = []
    for path, caches in by_dir.items():
        stamp = path / SOURCES_STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:  # none yet: a fresh cache, or one from before the stamps
            pass
        for cache in caches:
            cache.flush()
        try:
            path.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
        except OSError:  # numba chose a place it can write; if not, it caches nothing there
            pass
        flushed.append(str(path))
    return flushed


def warm_all(groups: Sequence[str] | None = None, workers: int = 1) -> None:
    """Compile, or load from numba's disk cache, every kernel with every signature that the
    episode loop uses, by making the loop's own calls on small inputs (the groups of
    :data:`WARMERS`, each documented there; ``groups``: only those, default all).

    Idempotent and cheap once the cache exists (loading, about 0.1-0.5 s per process); caches
    built from other kernel sources are flushed first (``drop_stale_caches``). With
    ``workers`` > 1 the groups are first shared out over this process and ``workers`` - 1
    forked ones, which run at once (the caller makes sure a fork is safe: no SUMO open): on a
    cold cache their compiles then share the cores and land on disk, and this process's own
    pass afterwards only loads them; on a warm cache that costs about what one pass costs. A
    process that fails leaves its groups to this process's pass, which compiles whatever is not
    on disk.
    """
    names = tuple(WARMERS) if groups is None else tuple(groups)
    unknown = [g for g in names if g not in WARMERS]
    if unknown:
        raise ValueError(f"unknown kernel groups {unknown}; expected some of {tuple(WARMERS)}")
    if not HAVE_NUMBA:  # pragma: no cover - plain Python: nothing is compiled
        return
    drop_stale_caches()
    if workers > 1 and len(names) > 1:
        _warm_forked(names, min(workers, len(names)))
    for name in names:
        WARMERS[name]()


# Cold-compile seconds of each group, relative (measured on one core; the model-based core's
# one large kernel is most of its group's): the shares are balanced on these.
_COMPILE_WEIGHT = {"vehicle": 33, "drivers": 28, "game": 68, "model_based": 130,
                   "detector_and_surround": 6}  # fmt: skip


def _warm_forked(names: Sequence[str], workers: int) -> None:
    # Longest first onto the lightest share (LPT); the first share here, the others forked.
    shares: list[list[str]] = [[] for _ in range(workers)]
    load = [0.0] * workers
    for name in sorted(names, key=lambda n: -_COMPILE_WEIGHT.get(n, 1)):
        i = load.index(min(load))
        shares[i].append(name)
        load[i] += _COMPILE_WEIGHT.get(name, 1)
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_run_share, args=(share,), daemon=True) for share in shares[1:]]
    for p in procs:
        p.start()
    try:
        _run_share(shares[0])
    finally:
        for p in procs:
            p.join()


def _run_share(share: Sequence[str]) -> None:
    for name in share:
        WARMERS[name]()


__all__ = ["KERNEL_MODULES", "WARMERS", "dispatchers", "signatures", "warm_all"]
