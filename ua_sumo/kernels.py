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

import importlib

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


def warm_all() -> None:
    """Compile, or load from numba's disk cache, every kernel with every signature that the
    episode loop uses, by making the loop's own calls on small inputs:

    * the full vehicle (``make_plant("vehicle")``): construction settles it, then one step;
    * the sensors' bus kernel (``sensors._kernel``): a step with the driver's pedals and one
      without;
    * the single-track model's axle stiffness from the tyre (``SingleTrackParams.from_vehicle``)
      and the brake pedal's force characteristic (``pedal_force_n``);
    * the lane-change game: the matrices of a situation with and without a competitor, the
      solve (with C choosing, and under constant velocity), C's answer from a situation (one
      call) and from matrices, and C's payoff terms from both (eq. 3.29);
    * the lateral driver's steering step (``steering.steering_step_compiled``);
    * the human driver's numeric step (``drivers._human_kernel.warm``);
    * the model-based detector's copy of the car (``detect.rational``): one step;
    * the model-based detector's compiled core (``detect._rational_kernel.warm``): one step;
    * the sequential detector's forward passes (``detect._mlp_kernel.warm``);
    * the surround sensor's noise block (``sensors.neighbours.warm``).

    Idempotent and cheap once the cache exists (loading, about 0.1-0.5 s per process).
    """
    if not HAVE_NUMBA:  # pragma: no cover - plain Python: nothing is compiled
        return
    import numpy as np

    from ua_sumo.detect._mlp_kernel import warm as warm_mlp
    from ua_sumo.detect._rational_kernel import warm as warm_model_based
    from ua_sumo.detect.rational import _copy_kernel, kernel_params
    from ua_sumo.drivers._human_kernel import warm as warm_human
    from ua_sumo.drivers.game import (
        CarState,
        GameSituation,
        build_matrices,
        competitor_answer,
        competitor_payoff_terms,
        solve_game,
    )
    from ua_sumo.drivers.steering import (
        SteeringParams,
        steering_kernel_params,
        steering_step_compiled,
    )
    from ua_sumo.sensors.neighbours import warm as warm_neighbours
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
    single_track = SingleTrackParams.from_vehicle(plant.params)
    pedal_force_n(0.5, plant.params.brakes)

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

    steer = steering_kernel_params(SteeringParams())
    steering_step_compiled((0.0, 0.0, 0.0, 0.0), steer, 1.75, 0.0, 0.0, 25.0, 0.0, 3.5, 0.02, 0.0)
    warm_human()

    k = kernel_params(single_track)
    _copy_kernel(25.0, 0.0, 0.0, 500.0, 0.01, 0.02, k, 0.02, 100.0, 0.0, 0.0, 0.001)
    warm_model_based()
    warm_mlp()
    warm_neighbours()


__all__ = ["KERNEL_MODULES", "dispatchers", "signatures", "warm_all"]
