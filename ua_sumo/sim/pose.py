"""Ego pose on the road in Frenet coordinates, and the ego's footprint.

The plant integrates body velocities (v_x forward, v_y left, yaw rate r); the road frame follows
from the standard curvilinear kinematics of a body relative to a reference line of curvature
kappa(s):

    ds/dt   = (v_x cos(psi) - v_y sin(psi)) / (1 - kappa d)
    dd/dt   =  v_x sin(psi) + v_y cos(psi)
    dpsi/dt =  r - kappa ds/dt

with d the lateral offset to the left of the centre line and psi the heading relative to the
road. Keeping our own arc length avoids SUMO's 2-D projection, which drifts about a metre over a
long grade (NOTES.md).
"""

from __future__ import annotations

import math

from ua_sumo.signals import EgoPose

_INNER, _PASSING, _BOTH = (0,), (1,), (0, 1)


def advance_pose(
    pose: EgoPose,
    vx_mps: float,
    vy_mps: float,
    yaw_rate_radps: float,
    curvature_1pm: float,
    dt_s: float,
) -> EgoPose:
    """Move ``pose`` over one step with the plant's end-of-step body velocities."""
    c, s = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    s_dot = (vx_mps * c - vy_mps * s) / (1.0 - curvature_1pm * pose.lateral_m)
    d_dot = vx_mps * s + vy_mps * c
    psi_dot = yaw_rate_radps - curvature_1pm * s_dot
    return EgoPose(  # s, lateral, heading, speed (positional: cheaper at 50 Hz)
        pose.s_m + s_dot * dt_s,
        pose.lateral_m + d_dot * dt_s,
        pose.heading_rad + psi_dot * dt_s,
        math.hypot(vx_mps, vy_mps),
    )


def rectangle_corners(
    x_m: float, y_m: float, heading_rad: float, length_m: float, width_m: float
) -> tuple[tuple[float, float], ...]:
    """The four corners of a box centred at (x, y) pointing along ``heading_rad``, in order."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    hl, hw = length_m / 2.0, width_m / 2.0
    return tuple(
        (x_m + a * c - b * s, y_m + a * s + b * c)
        for a, b in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))
    )


def boxes_overlap(a: tuple[tuple[float, float], ...], b: tuple[tuple[float, float], ...]) -> bool:
    """Whether two convex quadrilaterals overlap (separating-axis test, plain floats: it runs
    for every nearby vehicle at 50 Hz)."""
    for poly in (a, b):
        for i in range(4):
            (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % 4]
            nx, ny = y0 - y1, x1 - x0
            pa = [nx * x + ny * y for x, y in a]
            pb = [nx * x + ny * y for x, y in b]
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True


def lanes_covered(
    lateral_m: float, heading_rad: float, length_m: float, width_m: float, lane_width_m: float
) -> tuple[int, ...]:
    """Lanes (0 inner, 1 passing) that the ego's body overlaps, from its lateral extent."""
    half = 0.5 * (abs(length_m * math.sin(heading_rad)) + abs(width_m * math.cos(heading_rad)))
    lo, hi = lateral_m - half, lateral_m + half
    # Lane 0 spans [-w, 0], lane 1 spans [0, w] (centre line between them). Straight-line
    # tests: the pose write asks this every tick.
    inner = hi > -lane_width_m and lo < 0.0
    if hi > 0.0 and lo < lane_width_m:
        return _BOTH if inner else _PASSING
    return _INNER if inner else ()
