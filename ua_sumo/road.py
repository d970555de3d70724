"""Road geometry: graded two-lane road designs and their sampled centre line.

The dissertation's test roads (section 2.3.1, Appendix D, Figures D-1 to D-4) have two lanes in
one direction, an inner lane and a passing lane, straight and curved sections, and a grade that
varies between steep and flat parts, with smoothed height curves ("there is no sharp corner").
It gives no numbers, so the designs here pick highway values: curve radii of 300 m or more,
grades of 6-8 %, vertical transitions of a few hundred metres, circuits of 5-12 km so a
10-minute episode at 30-35 m/s loops a few times.

A design is a plan-view sequence of straights and curves (circular arcs, optionally entered and
left through clothoids so the curvature has no jump) plus a grade profile over arc length. The
sampled result is a :class:`Road`.

Arc length convention: ``s`` is the **horizontal** (plan-view) arc length of the road centre
line. The grade is dz/ds, rise over horizontal run, so a 7 % grade raises z by 0.07 m per metre
of horizontal distance, and the slope angle of eq. 2.21 is atan(grade). SUMO measures lane
positions and lengths in 3-D (a 1000 m horizontal run at 7 % is a 1002.4 m lane); use
:meth:`Road.length_3d_m` / :meth:`Road.edge_pos_3d` where SUMO positions are needed.

The centre line is the SUMO edge shape (spreadType center): it lies on the boundary between the
two lanes. Lane 0 (inner, right) is centred at -lane_width/2, lane 1 (passing, left) at
+lane_width/2; lateral offsets are positive to the left.

No SUMO import here: ``sumo_nets/build.py`` turns these designs into SUMO networks.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from functools import cache, cached_property
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

SAMPLE_STEP_M = 1.0
"""Largest spacing of the sampled centre line [m]. Linear interpolation between samples puts
the position within ds^2 / (8 R) = 0.4 mm of the design arc on a 300 m radius."""

# Gauss-Legendre nodes and weights on [0, 1]: the position integral of cos/sin(heading) over one
# sample interval, exact to about ds^6 for the quadratic heading of a clothoid.
_GL_T = np.array([0.5 - math.sqrt(0.15), 0.5, 0.5 + math.sqrt(0.15)])
_GL_W = np.array([5.0, 8.0, 5.0]) / 18.0


# --------------------------------------------------------------------------- design


@dataclass(frozen=True, slots=True)
class Straight:
    """A straight section of the plan view."""

    length_m: float | None = None
    """Horizontal length [m]; None: solved so that the circuit closes (exactly two per
    closed design, not parallel)."""


@dataclass(frozen=True, slots=True)
class Curve:
    """A curve: a circular arc, optionally with a clothoid (linear curvature) on each side."""

    radius_m: float
    """Radius of the circular part [m] (> 0)."""
    angle_rad: float
    """Total heading change including both clothoids [rad]; positive turns left."""
    spiral_m: float = 0.0
    """Length of each clothoid, entry and exit, over which the curvature ramps between 0 and
    1/radius [m]. Each clothoid turns the heading by spiral_m / (2 radius)."""

    @property
    def curvature_1pm(self) -> float:
        """Signed curvature of the circular part [1/m] (left positive)."""
        return math.copysign(1.0 / self.radius_m, self.angle_rad)

    @property
    def arc_m(self) -> float:
        """Length of the circular part between the clothoids [m]."""
        return (abs(self.angle_rad) - self.spiral_m / self.radius_m) * self.radius_m

    @property
    def length_m(self) -> float:
        """Horizontal length of the whole curve [m]."""
        return self.arc_m + 2.0 * self.spiral_m


PlanSegment = Straight | Curve


@dataclass(frozen=True, slots=True)
class GradeSection:
    """A part of the grade profile at constant grade."""

    length_m: float | None
    """Horizontal length [m], the transitions included (half of each adjacent ramp);
    None: the rest of the road (at most one such section)."""
    grade: float
    """Grade, rise over horizontal run, positive uphill [-] (0.07 = 7 %)."""


@dataclass(frozen=True, slots=True)
class GradeProfile:
    """Grade over arc length: constant sections joined by linear ramps (vertical curves).

    The grade is continuous and piecewise linear, so the height is piecewise quadratic with
    no corner (Appendix D: "height curves of roads are smoothed"). Each ramp is centred on
    the boundary between two sections, so the climb of a section is exactly length x grade,
    whatever the ramp length. On a circuit the profile wraps: a ramp joins the last section
    to the first, and the sections must climb zero net.
    """

    sections: tuple[GradeSection, ...]
    transition_m: float = 300.0
    """Length of each grade ramp [m] (the vertical curve; the vertical curvature is the
    grade change over this length)."""


@dataclass(frozen=True, slots=True)
class RoadDesign:
    """A road described by a few parameters: plan view, grade profile, cross-section."""

    name: str
    description: str
    plan: tuple[PlanSegment, ...]
    profile: GradeProfile
    speed_limit_mps: float
    """Edge speed in SUMO [m/s]."""
    closed: bool = True
    """True: a circuit (end meets start, s wraps around); False: an open road."""
    lane_width_m: float = 3.6
    """Width of each lane [m] (a highway lane)."""
    lane_count: int = 2
    """Lanes in the one direction of travel: 0 inner (right), 1 passing (left)."""
    start_z_m: float = 0.0
    """Height of the centre line at s = 0 [m]."""
    edge_length_m: float = 200.0
    """Target length of the SUMO edges the road is cut into [m]."""
    edge_groups: tuple[tuple[str, float | None], ...] = (("e", None),)
    """Edge id prefixes and where each group ends along s [m] (None: the road end), so that a
    junction can sit on an edge boundary."""


@dataclass(frozen=True, slots=True)
class StopSignLayout:
    """The stop-sign intersection of the brake-assist scenario (section 2.5, Fig. 2.22-2.23).

    The ego road (design ``stop_sign``) runs east; it is cut at ``junction_s_m`` by a two-way
    crossing road running north-south whose traffic has the right of way.
    """

    junction_s_m: float = 1500.0
    """Position of the junction centre along the ego road [m]."""
    crossing_half_length_m: float = 600.0
    """Length of the crossing road on each side of the junction [m]."""
    crossing_speed_mps: float = 13.89
    """Speed limit on the crossing road [m/s] (50 km/h)."""
    crossing_lane_width_m: float = 3.5
    """Width of the one lane per direction of the crossing road [m]."""
    crossing_flow_vph: float = 360.0
    """Vehicles per hour in each direction of the crossing road in the route file [1/h]."""
    stop_line_setback_m: float = 7.5
    """Distance from the junction centre back to the stop line (the end of the approach
    lanes) in the network netconvert builds [m]; measured, and checked by tests/test_nets.py."""

    @property
    def stop_line_s_m(self) -> float:
        """Position of the stop line along the ego road [m]."""
        return self.junction_s_m - self.stop_line_setback_m


# --------------------------------------------------------------------------- sampled road


@dataclass(frozen=True, slots=True)
class RoadPoint:
    """The road centre line at one arc length."""

    x_m: float
    y_m: float
    z_m: float
    heading_rad: float
    """Direction of travel, counter-clockwise from +x (east), wrapped to [-pi, pi) [rad]."""
    grade: float
    """dz/ds, rise over horizontal run [-]."""
    curvature_1pm: float
    """Signed curvature, positive turning left [1/m]."""


@dataclass(frozen=True, slots=True)
class EdgeSpan:
    """One SUMO edge of a road: where it starts and ends along s."""

    edge_id: str
    start_s_m: float
    end_s_m: float
    length_3d_m: float
    """3-D length of the centre line over the edge [m] (what SUMO reports as lane length,
    before netconvert cuts about 0.15 m at each junction)."""

    @property
    def length_m(self) -> float:
        """Horizontal length [m]."""
        return self.end_s_m - self.start_s_m


def _frozen(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Road:
    """A sampled road: arrays over the horizontal arc length ``s_m`` of the centre line.

    Samples are at most :data:`SAMPLE_STEP_M` apart and include every plan segment boundary.
    On a circuit the last sample (s = length) repeats the first in position and height;
    ``heading_rad`` is unwrapped (continuous), so it ends 2 pi above where it starts.
    Queries interpolate linearly; on a circuit s may be any real number (it wraps), on an
    open road it must lie in [0, length].
    """

    name: str
    s_m: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    z_m: FloatArray
    heading_rad: FloatArray
    grade: FloatArray
    curvature_1pm: FloatArray
    lane_width_m: float
    lane_count: int
    speed_limit_mps: float
    closed: bool
    edges: tuple[EdgeSpan, ...]
    s3d_m: FloatArray = field(repr=False)
    """3-D arc length of the centre line at each sample [m]."""

    # ------------------------------------------------------------------ basics

    @property
    def length_m(self) -> float:
        """Horizontal length of the centre line [m]."""
        return float(self.s_m[-1])

    @property
    def length_3d_total_m(self) -> float:
        """3-D length of the centre line [m]."""
        return float(self.s3d_m[-1])

    @cached_property
    def edge_ids(self) -> tuple[str, ...]:
        """SUMO edge ids in road order (kept: the 50 Hz loop asks for them every step)."""
        return tuple(e.edge_id for e in self.edges)

    def lane_lateral_m(self, lane_index: int) -> float:
        """Lateral offset of a lane centre from the centre line [m] (lane 0: -w/2)."""
        if not 0 <= lane_index < self.lane_count:
            raise ValueError(f"lane_index {lane_index} not in 0..{self.lane_count - 1}")
        return (lane_index - (self.lane_count - 1) / 2.0) * self.lane_width_m

    def lane_of(self, lateral_m: float) -> int:
        """Index of the lane that contains a lateral offset (clipped to the outer lanes)."""
        _check_finite(lateral_m, "lateral_m")
        k = math.floor(lateral_m / self.lane_width_m + self.lane_count / 2.0)
        return min(max(k, 0), self.lane_count - 1)

    def wrap(self, s_m: ArrayLike) -> FloatArray:
        """Arc length mapped into [0, length] (circuit) or checked against it (open road)."""
        s = np.asarray(s_m, dtype=np.float64)
        if not np.all(np.isfinite(s)):
            raise ValueError(f"road {self.name!r}: s must be finite, got {s_m!r}")
        if self.closed:
            return np.mod(s, self.length_m)
        if np.any(s < -1e-9) or np.any(s > self.length_m + 1e-9):
            raise ValueError(
                f"road {self.name!r}: s outside the open road [0, {self.length_m:.1f}] m: {s_m!r}"
            )
        return np.clip(s, 0.0, self.length_m)

    # ------------------------------------------------------------------ queries

    def _interp(self, s_m: ArrayLike, values: FloatArray) -> FloatArray:
        return np.interp(self.wrap(s_m), self.s_m, values)

    def x_at(self, s_m: ArrayLike) -> FloatArray:
        return self._interp(s_m, self.x_m)

    def y_at(self, s_m: ArrayLike) -> FloatArray:
        return self._interp(s_m, self.y_m)

    def z_at(self, s_m: ArrayLike) -> FloatArray:
        return self._interp(s_m, self.z_m)

    def heading_at(self, s_m: ArrayLike) -> FloatArray:
        """Heading wrapped to [-pi, pi) [rad]."""
        return _wrap_angle(self._interp(s_m, self.heading_rad))

    def grade_at(self, s_m: ArrayLike) -> FloatArray:
        return self._interp(s_m, self.grade)

    def curvature_at(self, s_m: ArrayLike) -> FloatArray:
        return self._interp(s_m, self.curvature_1pm)

    def at(self, s_m: float) -> RoadPoint:
        """The centre line at arc length s (wrapping on a circuit)."""
        s = float(s_m)
        return RoadPoint(
            x_m=float(self.x_at(s)),
            y_m=float(self.y_at(s)),
            z_m=float(self.z_at(s)),
            heading_rad=float(self.heading_at(s)),
            grade=float(self.grade_at(s)),
            curvature_1pm=float(self.curvature_at(s)),
        )

    @cached_property
    def _columns(self) -> tuple[list[float], ...]:
        return tuple(
            a.tolist()
            for a in (
                self.s_m,
                self.x_m,
                self.y_m,
                self.z_m,
                self.heading_rad,
                self.grade,
                self.curvature_1pm,
            )
        )

    def frame_at(self, s_m: float, lateral_m: float = 0.0) -> tuple[float, ...]:
        """Scalar fast path for the 50 Hz loop: ``(x, y, z, heading_rad, grade,
        curvature_1pm)`` of the point ``lateral_m`` left of the centre line at arc length s.

        Same values as ``to_xyz`` and ``at`` (one bisection instead of six numpy calls).
        """
        # One-entry memo: a tick asks for the ego's frame several times (pose to SUMO,
        # contacts, trace row) at the same point.
        memo = self._frame_memo
        if memo[0] == s_m and memo[1] == lateral_m:
            return memo[2]
        if not (math.isfinite(s_m) and math.isfinite(lateral_m)):
            raise ValueError(
                f"road {self.name!r}: s and lateral must be finite, got {s_m!r}, {lateral_m!r}"
            )
        out = self._frame(s_m, lateral_m)
        memo[:] = (s_m, lateral_m, out)
        return out

    @cached_property
    def _frame_memo(self) -> list:
        return [math.nan, math.nan, None]  # NaN equals nothing: the first call computes

    def _frame(self, s_m: float, lateral_m: float) -> tuple[float, ...]:
        cs, cx, cy, cz, ch, cg, ck = self._columns
        s = self._wrap_scalar(s_m)
        i = min(max(bisect_right(cs, s) - 1, 0), len(cs) - 2)
        f = (s - cs[i]) / (cs[i + 1] - cs[i])
        h = ch[i] + f * (ch[i + 1] - ch[i])
        x = cx[i] + f * (cx[i + 1] - cx[i]) - lateral_m * math.sin(h)
        y = cy[i] + f * (cy[i + 1] - cy[i]) + lateral_m * math.cos(h)
        z = cz[i] + f * (cz[i + 1] - cz[i])
        heading = (h + math.pi) % (2.0 * math.pi) - math.pi
        return x, y, z, heading, cg[i] + f * (cg[i + 1] - cg[i]), ck[i] + f * (ck[i + 1] - ck[i])

    def to_xyz(self, s_m: ArrayLike, lateral_m: ArrayLike = 0.0) -> FloatArray:
        """World position of a point at arc length s, ``lateral_m`` left of the centre line.

        Broadcasts s and lateral; returns shape (..., 3). The road has no cross slope, so z
        is the centre-line height.
        """
        lat = np.asarray(lateral_m, dtype=np.float64)
        if not np.all(np.isfinite(lat)):
            raise ValueError(f"lateral_m must be finite, got {lateral_m!r}")
        h = self._interp(s_m, self.heading_rad)
        x = self.x_at(s_m) - lat * np.sin(h)
        y = self.y_at(s_m) + lat * np.cos(h)
        z = self.z_at(s_m) + 0.0 * lat
        return np.stack(np.broadcast_arrays(x, y, z), axis=-1)

    def lane_polyline_3d(self, lane_index: int, step_m: float = 5.0) -> FloatArray:
        """Centre of a lane as an (N, 3) polyline every ``step_m`` (closed: last = first)."""
        if not step_m > 0.0:
            raise ValueError(f"step_m must be positive, got {step_m!r}")
        n = max(2, math.ceil(self.length_m / step_m) + 1)
        s = np.linspace(0.0, self.length_m, n)
        return self.to_xyz(s, self.lane_lateral_m(lane_index))

    def project(
        self, x_m: float, y_m: float, s_guess_m: float, window_m: float = 100.0
    ) -> tuple[float, float]:
        """(s, lateral) of the centre-line point nearest to (x, y), searched near s_guess.

        The search covers ``s_guess +- window_m`` and widens while the nearest point lies
        on the window's edge. On a circuit the returned s is on the same lap as s_guess
        (it can exceed the length), so an ego's ever-growing s stays continuous.
        """
        for name, v in (("x_m", x_m), ("y_m", y_m), ("s_guess_m", s_guess_m)):
            _check_finite(v, name)
        if not window_m > 0.0:
            raise ValueError(f"window_m must be positive, got {window_m!r}")
        while True:
            s_lo, s_hi = s_guess_m - window_m, s_guess_m + window_m
            if not self.closed:
                s_lo, s_hi = max(s_lo, 0.0), min(s_hi, self.length_m)
            whole = self.closed and 2.0 * window_m >= self.length_m
            grid = self._window_grid(s_lo, s_hi)
            s, at_edge = self._project_polyline(x_m, y_m, grid)
            if not at_edge or whole or (not self.closed and s_lo <= 0 and s_hi >= self.length_m):
                return self._refine(x_m, y_m, s)
            window_m *= 2.0

    def _refine(self, x_m: float, y_m: float, s: float) -> tuple[float, float]:
        # Newton steps on (p - c(s)) . t(s) = 0 with the interpolated heading, so that project
        # inverts to_xyz exactly (the polyline foot is off by up to lateral x k ds / 2).
        for _ in range(3):
            h = float(self._interp(s, self.heading_rad))
            cx, cy = float(self.x_at(s)), float(self.y_at(s))
            along = (x_m - cx) * math.cos(h) + (y_m - cy) * math.sin(h)
            lat = -(x_m - cx) * math.sin(h) + (y_m - cy) * math.cos(h)
            k = float(self.curvature_at(s))
            s_new = s + along / max(1.0 - k * lat, 0.1)
            if not self.closed:
                s_new = min(max(s_new, 0.0), self.length_m)
            s = s_new
        h = float(self._interp(s, self.heading_rad))
        cx, cy = float(self.x_at(s)), float(self.y_at(s))
        return s, -(x_m - cx) * math.sin(h) + (y_m - cy) * math.cos(h)

    def _window_grid(self, s_lo: float, s_hi: float) -> FloatArray:
        # The sample nodes inside the window plus its ends (in unwrapped s): the polyline
        # through them is exactly the linearly interpolated road.
        nodes = []
        lap0 = math.floor(s_lo / self.length_m) if self.closed else 0
        for lap in range(lap0, lap0 + 3 if self.closed else 1):
            off = lap * self.length_m
            inside = (self.s_m + off > s_lo) & (self.s_m + off < s_hi)
            nodes.append(self.s_m[inside] + off)
        return np.unique(np.concatenate([np.array([s_lo, s_hi]), *nodes]))

    def _project_polyline(self, x_m: float, y_m: float, s_grid: FloatArray) -> tuple[float, bool]:
        """s of the nearest point on the polyline through s_grid, and whether it is an end."""
        px, py = self.x_at(s_grid), self.y_at(s_grid)
        ax, ay = px[:-1], py[:-1]
        dx, dy = np.diff(px), np.diff(py)
        seg2 = dx * dx + dy * dy
        t = np.clip(((x_m - ax) * dx + (y_m - ay) * dy) / np.maximum(seg2, 1e-300), 0.0, 1.0)
        d2 = (x_m - ax - t * dx) ** 2 + (y_m - ay - t * dy) ** 2
        k = int(np.argmin(d2))
        s = float(s_grid[k] + t[k] * (s_grid[k + 1] - s_grid[k]))
        at_edge = (k == 0 and t[k] == 0.0) or (k == len(t) - 1 and t[k] == 1.0)
        return s, at_edge

    def length_3d_m(self, s0_m: float, s1_m: float) -> float:
        """3-D length of the centre line from s0 to s1 (s1 >= s0; may span laps) [m]."""
        _check_finite(s0_m, "s0_m")
        _check_finite(s1_m, "s1_m")
        if s1_m < s0_m:
            raise ValueError(f"s1_m {s1_m} < s0_m {s0_m}")
        return self._s3d_unwrapped(s1_m) - self._s3d_unwrapped(s0_m)

    def _s3d_unwrapped(self, s_m: float) -> float:
        laps = math.floor(s_m / self.length_m) if self.closed else 0
        return laps * self.length_3d_total_m + float(self._interp(s_m, self.s3d_m))

    def edge_at(self, s_m: float) -> tuple[str, float]:
        """(edge id, horizontal offset from the edge start [m]) at arc length s."""
        s = self._wrap_scalar(float(s_m))
        k = min(max(bisect_right(self._edge_starts, s) - 1, 0), len(self.edges) - 1)
        return self.edges[k].edge_id, s - self.edges[k].start_s_m

    def _wrap_scalar(self, s: float) -> float:
        """``wrap`` for one float, without numpy (the 50 Hz loop calls it)."""
        if not math.isfinite(s):
            raise ValueError(f"road {self.name!r}: s must be finite, got {s!r}")
        length = self._columns[0][-1]
        if self.closed:
            return s % length
        if s < -1e-9 or s > length + 1e-9:
            raise ValueError(
                f"road {self.name!r}: s outside the open road [0, {length:.1f}] m: {s!r}"
            )
        return min(max(s, 0.0), length)

    @cached_property
    def _edge_starts(self) -> list[float]:
        return [e.start_s_m for e in self.edges]

    def edge_pos_3d(self, s_m: float) -> tuple[str, float]:
        """(edge id, 3-D distance from the edge start [m]): SUMO's lane position."""
        edge_id, _ = self.edge_at(s_m)
        edge = self.edges[self.edge_ids.index(edge_id)]
        s = float(self.wrap(s_m))
        return edge_id, self.length_3d_m(edge.start_s_m, s)


def _check_finite(v: float, name: str) -> None:
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")


def _wrap_angle(a: ArrayLike) -> FloatArray:
    return np.mod(np.asarray(a, dtype=np.float64) + math.pi, 2.0 * math.pi) - math.pi


# --------------------------------------------------------------------------- building


def _pieces(
    design: RoadDesign, free_lengths: tuple[float, ...]
) -> list[tuple[float, float, float, int]]:
    """Plan as (length, curvature at start, curvature at end, segment index) pieces."""
    out: list[tuple[float, float, float, int]] = []
    free = iter(free_lengths)
    for i, seg in enumerate(design.plan):
        if isinstance(seg, Straight):
            length = next(free) if seg.length_m is None else seg.length_m
            out.append((length, 0.0, 0.0, i))
        else:
            k = seg.curvature_1pm
            if seg.spiral_m > 0.0:
                out.append((seg.spiral_m, 0.0, k, i))
            out.append((seg.arc_m, k, k, i))
            if seg.spiral_m > 0.0:
                out.append((seg.spiral_m, k, 0.0, i))
    return [p for p in out if p[0] > 0.0]


def _integrate_plan(
    pieces: list[tuple[float, float, float, int]], step_m: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Sample s, x, y, heading, curvature along the pieces (start at the origin, heading 0).

    Curvature is linear within a piece, so the heading is integrated exactly and the position
    with three-point Gauss-Legendre per sample interval.
    """
    ds_l, k0_l, k1_l = [], [], []
    for length, ka, kb, _ in pieces:
        n = max(1, math.ceil(length / step_m - 1e-9))
        edges = np.linspace(0.0, length, n + 1)
        ka_i = ka + (kb - ka) * edges[:-1] / length
        kb_i = ka + (kb - ka) * edges[1:] / length
        ds_l.append(np.diff(edges))
        k0_l.append(ka_i)
        k1_l.append(kb_i)
    ds = np.concatenate(ds_l)
    k0, k1 = np.concatenate(k0_l), np.concatenate(k1_l)
    dh = 0.5 * (k0 + k1) * ds
    h = np.concatenate([[0.0], np.cumsum(dh)])
    tau = _GL_T[None, :] * ds[:, None]
    hq = h[:-1, None] + k0[:, None] * tau + 0.5 * (k1 - k0)[:, None] / ds[:, None] * tau**2
    dx = ds * np.sum(_GL_W * np.cos(hq), axis=1)
    dy = ds * np.sum(_GL_W * np.sin(hq), axis=1)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    x = np.concatenate([[0.0], np.cumsum(dx)])
    y = np.concatenate([[0.0], np.cumsum(dy)])
    # A sample on a piece boundary takes the curvature of the piece that starts there.
    kappa = np.concatenate([k0, k1[-1:]])
    return s, x, y, h, kappa


def _validate_plan(design: RoadDesign) -> None:
    n_free = 0
    for seg in design.plan:
        if isinstance(seg, Straight):
            if seg.length_m is None:
                n_free += 1
            elif not (math.isfinite(seg.length_m) and seg.length_m >= 0.0):
                raise ValueError(f"{design.name}: straight length {seg.length_m!r} invalid")
        elif isinstance(seg, Curve):
            if not (math.isfinite(seg.radius_m) and seg.radius_m > 0.0):
                raise ValueError(f"{design.name}: curve radius {seg.radius_m!r} invalid")
            if not (math.isfinite(seg.spiral_m) and seg.spiral_m >= 0.0):
                raise ValueError(f"{design.name}: spiral length {seg.spiral_m!r} invalid")
            if seg.arc_m < -1e-9:
                raise ValueError(
                    f"{design.name}: clothoids of {seg.spiral_m} m turn more than the curve's "
                    f"{math.degrees(seg.angle_rad):.1f} deg at radius {seg.radius_m} m"
                )
        else:
            raise TypeError(f"{design.name}: unknown plan segment {seg!r}")
    if design.closed:
        if n_free not in (0, 2):
            raise ValueError(f"{design.name}: a circuit needs 0 or 2 free straights, has {n_free}")
        total = sum(seg.angle_rad for seg in design.plan if isinstance(seg, Curve))
        if abs(total - 2.0 * math.pi) > 1e-9:
            raise ValueError(
                f"{design.name}: curves turn {math.degrees(total):.3f} deg in total; a "
                "counter-clockwise circuit needs 360"
            )
    elif n_free:
        raise ValueError(f"{design.name}: an open road has no free straights")


def _solve_closure(design: RoadDesign, step_m: float) -> tuple[float, ...]:
    """Lengths of the two free straights that bring the circuit back to its start."""
    n_free = sum(1 for seg in design.plan if isinstance(seg, Straight) and seg.length_m is None)
    if not design.closed or n_free == 0:
        return ()
    # Free straights run at constant heading, so the end point is linear in their lengths:
    # integrate with both at zero length, then solve for the two lengths.
    s, x, y, h, _ = _integrate_plan(_pieces(design, (0.0, 0.0)), step_m)
    headings, pos = [], 0.0
    for seg in design.plan:
        if isinstance(seg, Straight) and seg.length_m is None:
            headings.append(float(np.interp(pos, s, h)))
        else:
            pos += seg.length_m  # type: ignore[operator]
    a = np.array([[math.cos(headings[0]), math.cos(headings[1])],
                  [math.sin(headings[0]), math.sin(headings[1])]])  # fmt: skip
    if abs(np.linalg.det(a)) < 1e-6:
        raise ValueError(f"{design.name}: the two free straights are parallel; no unique closure")
    lengths = np.linalg.solve(a, -np.array([x[-1], y[-1]]))
    if np.any(lengths < 0.0):
        raise ValueError(
            f"{design.name}: closure needs negative straight lengths {lengths.round(1).tolist()} m"
        )
    return tuple(float(v) for v in lengths)


def _grade_knots(profile: GradeProfile, length_m: float, closed: bool, name: str):
    """Knots (s, grade) of the piecewise-linear grade over [0, length] (beyond on a circuit)."""
    secs = profile.sections
    if not secs:
        raise ValueError(f"{name}: grade profile has no sections")
    t = profile.transition_m
    if not (math.isfinite(t) and t > 0.0):
        raise ValueError(f"{name}: transition_m {t!r} must be positive")
    fixed = [sec.length_m for sec in secs if sec.length_m is not None]
    n_rest = len(secs) - len(fixed)
    if n_rest > 1:
        raise ValueError(f"{name}: at most one grade section may have length None")
    rest = length_m - sum(fixed)
    lengths = [rest if sec.length_m is None else sec.length_m for sec in secs]
    if n_rest == 0 and abs(rest) > 1e-6:
        raise ValueError(
            f"{name}: grade sections sum to {sum(fixed):.3f} m, road is {length_m:.3f} m"
        )
    grades = [sec.grade for sec in secs]
    for i, (ln, g) in enumerate(zip(lengths, grades, strict=True)):
        if not (math.isfinite(g) and abs(g) <= 0.15):
            raise ValueError(f"{name}: grade {g!r} of section {i} not within +-15 %")
        ends = (i == 0) + (i == len(secs) - 1)
        need = t if closed else t * (2 - ends) / 2.0
        if not ln >= need - 1e-9:
            raise ValueError(
                f"{name}: grade section {i} is {ln:.1f} m, shorter than its ramps ({need:.1f} m)"
            )
    bounds = np.concatenate([[0.0], np.cumsum(lengths)])
    climb = float(np.dot(lengths, grades))
    if closed and abs(climb) > 1e-6:
        raise ValueError(f"{name}: grade profile climbs {climb:.3f} m net over the circuit")
    ks: list[float] = []
    gs: list[float] = []
    if closed:
        ks += [-0.5 * t]
        gs += [grades[-1]]
    else:
        ks += [0.0]
        gs += [grades[0]]
    for i in range(1, len(secs)):
        ks += [bounds[i] - 0.5 * t, bounds[i] + 0.5 * t]
        gs += [grades[i - 1], grades[i]]
    if closed:
        ks += [bounds[-1] - 0.5 * t, bounds[-1] + 0.5 * t]
        gs += [grades[-1], grades[0]]
        ks.insert(1, 0.5 * t)
        gs.insert(1, grades[0])
    else:
        ks += [bounds[-1]]
        gs += [grades[-1]]
    return np.array(ks), np.array(gs)


def _grade_and_height(
    s: FloatArray, knots_s: FloatArray, knots_g: FloatArray, z0: float
) -> tuple[FloatArray, FloatArray]:
    """Grade (piecewise linear) and its exact integral, the height (piecewise quadratic)."""
    seg_dz = 0.5 * (knots_g[:-1] + knots_g[1:]) * np.diff(knots_s)
    z_knots = np.concatenate([[0.0], np.cumsum(seg_dz)])
    k = np.clip(np.searchsorted(knots_s, s, side="right") - 1, 0, len(knots_s) - 2)
    u = s - knots_s[k]
    span = knots_s[k + 1] - knots_s[k]
    slope = np.where(span > 0.0, (knots_g[k + 1] - knots_g[k]) / np.where(span > 0, span, 1), 0)
    g = knots_g[k] + slope * u
    z = z_knots[k] + knots_g[k] * u + 0.5 * slope * u * u
    return g, z - z[0] + z0


def _edge_spans(design: RoadDesign, s: FloatArray, s3d: FloatArray) -> tuple[EdgeSpan, ...]:
    length = float(s[-1])
    spans: list[EdgeSpan] = []
    start = 0.0
    for prefix, end in design.edge_groups:
        stop = length if end is None else float(end)
        if not 0.0 < stop - start:
            raise ValueError(f"{design.name}: edge group {prefix!r} ends at {stop} <= {start}")
        n = max(1, round((stop - start) / design.edge_length_m))
        cuts = np.linspace(start, stop, n + 1)
        for j in range(n):
            a, b = float(cuts[j]), float(cuts[j + 1])
            l3d = float(np.interp(b, s, s3d) - np.interp(a, s, s3d))
            spans.append(EdgeSpan(f"{prefix}{j}", a, b, l3d))
        start = stop
    if abs(start - length) > 1e-6:
        raise ValueError(f"{design.name}: edge groups end at {start} m, road is {length} m")
    return tuple(spans)


def resolved_plan(design: RoadDesign) -> tuple[tuple[PlanSegment, float, float], ...]:
    """The plan with its free straights solved: (segment, start s, end s) per segment."""
    _validate_plan(design)
    free = iter(_solve_closure(design, SAMPLE_STEP_M))
    out = []
    s = 0.0
    for seg in design.plan:
        if isinstance(seg, Straight) and seg.length_m is None:
            seg = Straight(next(free))
        length = seg.length_m
        assert length is not None
        out.append((seg, s, s + length))
        s += length
    return tuple(out)


def build_road(design: RoadDesign, step_m: float = SAMPLE_STEP_M) -> Road:
    """Sample a design into a :class:`Road` (closing a circuit by its two free straights)."""
    _validate_plan(design)
    if not (design.speed_limit_mps > 0.0 and design.lane_width_m > 0 and design.lane_count >= 1):
        raise ValueError(f"{design.name}: speed limit, lane width and lane count must be positive")
    free = _solve_closure(design, step_m)
    s, x, y, h, kappa = _integrate_plan(_pieces(design, free), step_m)
    if design.closed:
        gap = math.hypot(x[-1] - x[0], y[-1] - y[0])
        if gap > 1e-6:
            raise ValueError(f"{design.name}: the circuit does not close, end is {gap:.3f} m off")
        # Remove the floating-point residue of the closure so the last sample is the first.
        x[-1], y[-1] = x[0], y[0]
    ks, kg = _grade_knots(design.profile, float(s[-1]), design.closed, design.name)
    g, z = _grade_and_height(s, ks, kg, design.start_z_m)
    ds = np.diff(s)
    s3d = np.concatenate([[0.0], np.cumsum(np.hypot(ds, np.diff(z)))])
    return Road(
        name=design.name,
        s_m=_frozen(s),
        x_m=_frozen(x),
        y_m=_frozen(y),
        z_m=_frozen(z),
        heading_rad=_frozen(h),
        grade=_frozen(g),
        curvature_1pm=_frozen(kappa),
        lane_width_m=design.lane_width_m,
        lane_count=design.lane_count,
        speed_limit_mps=design.speed_limit_mps,
        closed=design.closed,
        edges=_edge_spans(design, s, s3d),
        s3d_m=_frozen(s3d),
    )


# --------------------------------------------------------------------------- designs


def _deg(a: float) -> float:
    return math.radians(a)


def oval_climb() -> RoadDesign:
    """A long oval with one long 7 % climb and the matching 7 % descent.

    Our reading of Appendix D's "steep and flat parts": two 2.2 km straights joined by
    180-degree curves of 600 m radius with 150 m clothoids (the symmetry closes it); the climb
    fills most of the first straight and the descent most of the second, the curves are flat
    at top and bottom.
    """
    curve = Curve(600.0, _deg(180.0), spiral_m=150.0)
    straight = Straight(2200.0)
    return RoadDesign(
        name="oval_climb",
        description="Oval, 2 x 2.2 km straights, R 600 m curves; 7 % climb and descent",
        plan=(straight, curve, straight, curve),
        profile=GradeProfile(
            sections=(
                GradeSection(500.0, 0.0),
                GradeSection(1400.0, 0.07),
                GradeSection(2450.0, 0.0),
                GradeSection(1400.0, -0.07),
                GradeSection(None, 0.0),
            ),
            transition_m=400.0,
        ),
        speed_limit_mps=33.0,
        start_z_m=20.0,
    )


def twisty_rolling() -> RoadDesign:
    """A twisty circuit with curves of 350-800 m radius and rolling 6 % grades.

    Left and right curves (Figure D-2 and D-3 show winding roads) with 120 m clothoids, and
    two hills and a dip of 6 % up and down; the speed limit is lower (29 m/s) because the tightest
    curve (350 m) gives 2.4 m/s^2 of lateral acceleration at that speed.
    """
    sp = 120.0
    return RoadDesign(
        name="twisty_rolling",
        description="Winding circuit, R 350-800 m left and right curves; rolling 6 % hills",
        plan=(
            Straight(None),
            Curve(600.0, _deg(90.0), sp),
            Straight(300.0),
            Curve(400.0, _deg(-45.0), sp),
            Straight(400.0),
            Curve(350.0, _deg(90.0), sp),
            Straight(500.0),
            Curve(800.0, _deg(45.0), sp),
            Straight(400.0),
            Curve(500.0, _deg(60.0), sp),
            Straight(None),
            Curve(450.0, _deg(-40.0), sp),
            Straight(300.0),
            Curve(450.0, _deg(160.0), sp),
        ),
        profile=GradeProfile(
            sections=(
                GradeSection(400.0, 0.0),
                GradeSection(700.0, 0.06),
                GradeSection(400.0, 0.0),
                GradeSection(700.0, -0.06),
                GradeSection(900.0, 0.0),
                GradeSection(500.0, -0.06),
                GradeSection(400.0, 0.0),
                GradeSection(500.0, 0.06),
                GradeSection(2000.0, 0.0),
                GradeSection(600.0, 0.06),
                GradeSection(300.0, 0.0),
                GradeSection(600.0, -0.06),
                GradeSection(None, 0.0),
            ),
            transition_m=300.0,
        ),
        speed_limit_mps=29.0,
        start_z_m=30.0,
    )


def flat_hill() -> RoadDesign:
    """A mostly flat rounded rectangle with one short, steep 8 % hill.

    Four left curves of 400 m radius with 100 m clothoids; the hill (8 % up, 8 % down, 250 m
    ramps) sits on the first long straight, the rest is flat.
    """
    curve = Curve(400.0, _deg(90.0), spiral_m=100.0)
    return RoadDesign(
        name="flat_hill",
        description="Rounded rectangle, R 400 m corners; flat but for one 8 % hill",
        plan=(
            Straight(None),
            curve,
            Straight(None),
            curve,
            Straight(2600.0),
            curve,
            Straight(900.0),
            curve,
        ),
        profile=GradeProfile(
            sections=(
                GradeSection(800.0, 0.0),
                GradeSection(450.0, 0.08),
                GradeSection(250.0, 0.0),
                GradeSection(450.0, -0.08),
                GradeSection(None, 0.0),
            ),
            transition_m=250.0,
        ),
        speed_limit_mps=31.0,
        start_z_m=10.0,
    )


STOP_SIGN_LAYOUT = StopSignLayout()
"""The stop-sign intersection used by ``stop_sign`` and ``sumo_nets/build.py``."""


def stop_sign() -> RoadDesign:
    """The ego road of the stop-sign scenario: a straight east-bound approach and exit.

    1.5 km of approach with a 4 % descent in its middle (a downhill approach makes braking
    with weak brakes harder, the case brake assist is for), flat for the last 650 m before
    the junction and on the 300 m exit past it.
    """
    lay = STOP_SIGN_LAYOUT
    return RoadDesign(
        name="stop_sign",
        description="East-bound approach to a stop sign at 1.5 km, 4 % descent, 300 m exit",
        plan=(Straight(lay.junction_s_m + 300.0),),
        profile=GradeProfile(
            sections=(
                GradeSection(350.0, 0.0),
                GradeSection(500.0, -0.04),
                GradeSection(None, 0.0),
            ),
            transition_m=200.0,
        ),
        speed_limit_mps=22.0,
        closed=False,
        start_z_m=30.0,
        edge_groups=(("approach", lay.junction_s_m), ("exit", None)),
    )


_DESIGNS = {
    "oval_climb": oval_climb,
    "twisty_rolling": twisty_rolling,
    "flat_hill": flat_hill,
    "stop_sign": stop_sign,
}

ROAD_NAMES: tuple[str, ...] = tuple(_DESIGNS)
"""Names of every road design (and of its SUMO network in ``sumo_nets/``)."""

CIRCUIT_NAMES: tuple[str, ...] = ("oval_climb", "twisty_rolling", "flat_hill")
"""The closed designs, for episodes on an endless road."""


def road_design(name: str) -> RoadDesign:
    """The design of a named road."""
    try:
        return _DESIGNS[name]()
    except KeyError:
        raise ValueError(f"unknown road {name!r}; known: {', '.join(ROAD_NAMES)}") from None


@cache
def load_road(name: str) -> Road:
    """The sampled road of a named design (built once per process)."""
    return build_road(road_design(name))


def nets_dir() -> Path:
    """The built SUMO networks: package data ``ua_sumo/nets`` (in the source tree a link to
    ``sumo_nets/``, in an installed wheel a folder of its own)."""
    return Path(__file__).resolve().parent / "nets"


def net_path(name: str) -> Path:
    """Path of the built SUMO network ``<name>.net.xml`` of a named road."""
    if name not in _DESIGNS:
        raise ValueError(f"unknown road {name!r}; known: {', '.join(ROAD_NAMES)}")
    path = nets_dir() / f"{name}.net.xml"
    if not path.is_file():
        raise FileNotFoundError(
            f"SUMO network for road {name!r} not found at {path}; "
            "run `python sumo_nets/build.py` in the project tree, or reinstall ua-sumo"
        )
    return path
