"""The compiled (numba) kernels, warmed before any episode runs."""

from __future__ import annotations


def warm_all() -> None:
    """Run the numba kernels (vehicle plant, lane-change game) once so that their on-disk cache
    exists before worker processes start."""
    from ua_sumo.drivers.game import CarState, GameSituation, solve_game
    from ua_sumo.vehicle import Vehicle

    Vehicle().reset(20.0, 0.0)  # the steady start steps the plant
    ego, lead = CarState(0.0, 25.0), CarState(40.0, 20.0)
    solve_game(
        GameSituation(ego, CarState(-20.0, 27.0), CarState(120.0, 28.0), lead, 4.0), 0.0, 0.0
    )
