"""Surround sensing of the ego: the cars around it and its own place on the road (section 3.4).

The dissertation's subject car "is equipped with sensors such as LIDAR sensors and cameras so
that it is able to detect surrounding cars", and its detector compares predicted with "real
positions measured by sensors". Neither sensor is specified; this module models both at the
level the model-based detector needs, so that detectors never read SUMO's truth:

* ``NeighbourSensor``: the ego's leader and follower in its own lane and the leader and follower
  in the adjacent lane, each as range (bumper-to-bumper gap), range rate, the tracker's
  acceleration estimate, the car's length and its lane. A car is seen only within the front or
  rear range and inside the sensor's horizontal field of view (the adjacent lane is offset by a
  lane width, so a car right beside the ego is outside a forward cone); each measured quantity
  carries white Gaussian noise; each target drops out (not detected this step) with a fixed
  probability. An undetected target is reported invalid with NaN values, never as a number.
* ``Localiser``: the ego's own position along the road and lateral offset (GNSS with map
  matching and a lane camera), its heading relative to the road and its lane, with white noise.

The road's grade and curvature are map data (static geometry), not measurements of any car.
Every noise draw has a fixed shape per step, so the random stream does not depend on what was
seen. Defaults are typical automotive figures (documented per field), not the dissertation's.

The sensor owns the generator it is given: it draws ``DRAW_BLOCK`` steps' noise ahead in one
compiled call (``draw_block``), the same floats in the same order as a step's own
``standard_normal(15)`` and ``random(4)`` one step after the other (numba's ``Generator`` runs
numpy's algorithms on the same bit generator; tested against numpy across block boundaries).
Two numpy calls per step cost about 13 us, a block about 0.2 us a step.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ua_sumo.signals import Neighbour, WorldSnapshot
from ua_sumo.vehicle._jit import njit

SLOTS = ("leader", "follower", "adjacent_leader", "adjacent_follower")
"""The four neighbour slots in the order of ``NeighbourReading`` and its trace columns."""

N_NORMAL = 15
"""Standard normals a step draws: 4 targets x (range, range rate, acceleration), then the
localiser's (s, lateral, heading)."""
N_UNIFORM = 4
"""Uniforms a step draws: one dropout draw per target."""
DRAW_BLOCK = 250
"""Steps of noise drawn ahead in one call (5 s at 50 Hz)."""

_SLOT_FIELDS = ("track", "range_m", "range_rate_mps", "accel_mps2", "length_m", "lane", "valid")
"""A slot's trace fields: ``SensedCar``'s fields in order."""


@dataclass(frozen=True, slots=True)
class NeighbourSensorParams:
    """Range, field of view, noise and dropouts of the surround sensor."""

    front_range_m: float = 150.0
    """Largest range of the forward LIDAR/radar (long-range radars see 150-250 m) [m]."""
    rear_range_m: float = 80.0
    """Largest range of the rear sensors [m]."""
    half_fov_rad: float = math.radians(60.0)
    """Half of the horizontal field of view of the front and of the rear sensor [rad]. The
    side of the car is covered only within this cone (no blind-spot sensor)."""
    range_noise_std_m: float = 0.1
    """White noise on the range (LIDAR: a few cm to 0.1 m) [m]."""
    range_rate_noise_std_mps: float = 0.1
    """White noise on the range rate (radar Doppler: about 0.1 m/s) [m/s]."""
    accel_noise_std_mps2: float = 0.3
    """White noise on the tracker's acceleration estimate of a target [m/s^2]."""
    dropout_probability: float = 0.01
    """Chance that a target in view is not detected in a step [-]."""
    noisy: bool = True
    """False: all noise standard deviations and the dropouts are zero (exact sensing, tests)."""

    def __post_init__(self) -> None:
        for name in ("front_range_m", "rear_range_m", "half_fov_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"NeighbourSensorParams.{name} must be finite and > 0, got {v}")
        if self.half_fov_rad > math.pi / 2:
            raise ValueError(
                f"NeighbourSensorParams.half_fov_rad must be <= pi/2 (one cone ahead, one "
                f"behind), got {self.half_fov_rad}"
            )
        for name in ("range_noise_std_m", "range_rate_noise_std_mps", "accel_noise_std_mps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"NeighbourSensorParams.{name} must be finite and >= 0, got {v}")
        if not 0.0 <= self.dropout_probability < 1.0:
            raise ValueError(
                f"NeighbourSensorParams.dropout_probability must be in [0, 1), got "
                f"{self.dropout_probability}"
            )

    @staticmethod
    def exact() -> NeighbourSensorParams:
        """Noise-free sensing without dropouts (ranges and field of view kept)."""
        return NeighbourSensorParams(noisy=False)


@dataclass(frozen=True, slots=True)
class LocaliserParams:
    """Noise of the ego's own localisation."""

    s_noise_std_m: float = 0.05
    """Position along the road: RTK-grade GNSS matched to the map [m]."""
    lateral_noise_std_m: float = 0.05
    """Offset from the road centre line from the lane camera [m]."""
    heading_noise_std_rad: float = 0.005
    """Heading relative to the lane markings from the lane camera [rad]."""

    def __post_init__(self) -> None:
        for name in ("s_noise_std_m", "lateral_noise_std_m", "heading_noise_std_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"LocaliserParams.{name} must be finite and >= 0, got {v}")

    @staticmethod
    def exact() -> LocaliserParams:
        return LocaliserParams(0.0, 0.0, 0.0)


class SensedCar(NamedTuple):
    """One target as the sensor reports it; NaN values when ``valid`` is False.

    An immutable named tuple rather than a frozen dataclass: four are built every 50 Hz step,
    and a tuple is built in a third of the time (its values also unpack straight into the
    trace row, in the order of ``_SLOT_FIELDS``).
    """

    track: int
    """The tracker's number of the target: targets are numbered in the order they are first
    seen, the same car keeps its number (-1 when not detected)."""
    range_m: float
    """Bumper-to-bumper gap along the road (ahead: ego front to its rear) [m]."""
    range_rate_mps: float
    """Rate of change of the range: the target's speed minus the ego's for a car ahead, the
    ego's minus the target's for a car behind [m/s]."""
    accel_mps2: float
    """The tracker's estimate of the target's acceleration [m/s^2]."""
    length_m: float
    lane: int
    """0 inner, 1 passing (-1 when not detected)."""
    valid: bool


MISSING = SensedCar(-1, math.nan, math.nan, math.nan, math.nan, -1, False)

_new_tuple = tuple.__new__
"""Builds a named tuple from a tuple of its fields without its own ``__new__`` (one Python
call less for each of the five tuples of a step)."""


class NeighbourReading(NamedTuple):
    """The surround sensing of one step: localisation and the four neighbour slots (an
    immutable named tuple, like ``SensedCar``: one is built every step)."""

    time_s: float
    s_m: float
    """Ego centre along the road (localiser) [m]."""
    lateral_m: float
    """Ego centre offset left of the road centre line (lane camera) [m]."""
    heading_rad: float
    """Ego heading relative to the road (lane camera) [rad]."""
    lane: int
    """Lane of the measured ego centre: 0 inner, 1 passing."""
    leader: SensedCar
    follower: SensedCar
    adjacent_leader: SensedCar
    adjacent_follower: SensedCar

    def cars(self) -> tuple[SensedCar, SensedCar, SensedCar, SensedCar]:
        return (self.leader, self.follower, self.adjacent_leader, self.adjacent_follower)

    def row_values(self) -> tuple:
        """The values of ``as_row`` in the order of its keys (``reading_columns``)."""
        return (self.s_m, self.lateral_m, self.heading_rad, self.lane, *self.leader,
                *self.follower, *self.adjacent_leader, *self.adjacent_follower)  # fmt: skip

    def as_row(self, prefix: str) -> dict[str, float | bool | int]:
        """Flat columns ``<prefix>_ego_s_m`` ... ``<prefix>_<slot>_<field>`` (trace schema)."""
        return dict(zip(row_keys(prefix), self.row_values(), strict=True))

    @staticmethod
    def from_row(row: dict, prefix: str, time_s: float) -> NeighbourReading:
        """Inverse of ``as_row``."""
        cars = []
        for slot in SLOTS:
            v = [row[f"{prefix}_{slot}_{f}"] for f in _SLOT_FIELDS]
            args = (int(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4]), int(v[5]))
            cars.append(SensedCar(*args, bool(v[6])))
        return NeighbourReading(
            time_s,
            float(row[f"{prefix}_ego_s_m"]),
            float(row[f"{prefix}_ego_lateral_m"]),
            float(row[f"{prefix}_ego_heading_rad"]),
            int(row[f"{prefix}_ego_lane"]),
            *cars,
        )


@functools.cache
def row_keys(prefix: str) -> tuple[str, ...]:
    """The keys of ``as_row`` in order, built once per prefix (it runs at 50 Hz)."""
    keys = [f"{prefix}_ego_{f}" for f in ("s_m", "lateral_m", "heading_rad", "lane")]
    keys += [f"{prefix}_{slot}_{f}" for slot in SLOTS for f in _SLOT_FIELDS]
    return tuple(keys)


def reading_columns(prefix: str) -> tuple[tuple[str, str, str, str], ...]:
    """(name, dtype, unit, description) of the columns ``NeighbourReading.as_row`` fills."""
    cols = [
        (f"{prefix}_ego_s_m", "f8", "m", "sensed ego centre along the road"),
        (f"{prefix}_ego_lateral_m", "f8", "m", "sensed ego offset left of the centre line"),
        (f"{prefix}_ego_heading_rad", "f8", "rad", "sensed ego heading relative to the road"),
        (f"{prefix}_ego_lane", "i1", "-", "lane of the sensed ego centre"),
    ]
    for slot in SLOTS:
        cols += [
            (f"{prefix}_{slot}_track", "i4", "-", f"sensed {slot}: tracker's number"),
            (f"{prefix}_{slot}_range_m", "f8", "m", f"sensed {slot}: bumper gap"),
            (f"{prefix}_{slot}_range_rate_mps", "f8", "m/s", f"sensed {slot}: range rate"),
            (f"{prefix}_{slot}_accel_mps2", "f8", "m/s^2", f"sensed {slot}: acceleration"),
            (f"{prefix}_{slot}_length_m", "f8", "m", f"sensed {slot}: length"),
            (f"{prefix}_{slot}_lane", "i1", "-", f"sensed {slot}: lane"),
            (f"{prefix}_{slot}_valid", "bool", "-", f"{slot} detected this step"),
        ]
    return tuple(cols)


def in_view(gap_m: float, lateral_offset_m: float, ahead: bool, p: NeighbourSensorParams) -> bool:
    """Whether a car ``gap_m`` ahead (or behind) and ``lateral_offset_m`` to the side is seen:
    within the range of the front (rear) sensor, and the nearest end of the car inside the
    cone of half-angle ``half_fov_rad`` from the ego's bumper."""
    if not math.isfinite(gap_m) or gap_m > (p.front_range_m if ahead else p.rear_range_m):
        return False
    longitudinal = max(gap_m, 0.0)
    if lateral_offset_m == 0.0:
        return True
    return math.atan2(abs(lateral_offset_m), longitudinal) <= p.half_fov_rad


@njit
def draw_block(rng, normals, uniforms):  # pragma: no cover - compiled
    """Fill row i of ``normals`` (steps x N_NORMAL) and of ``uniforms`` (steps x N_UNIFORM)
    with step i's draws: its normals, then its uniforms, step after step (the order of a
    ``standard_normal(N_NORMAL)`` and a ``random(N_UNIFORM)`` call per step)."""
    for i in range(normals.shape[0]):
        for j in range(normals.shape[1]):
            normals[i, j] = rng.standard_normal()
        for j in range(uniforms.shape[1]):
            uniforms[i, j] = rng.random()


def warm() -> None:
    """Call ``draw_block`` with the types the sensor gives it (``ua_sumo.kernels.warm_all``)."""
    rng = np.random.default_rng(0)
    draw_block(rng, np.empty((1, N_NORMAL)), np.empty((1, N_UNIFORM)))


class NeighbourSensor:
    """LIDAR/radar targets and localisation of one ego, from the world snapshot. It owns the
    generator ``reset`` gives it and draws ``DRAW_BLOCK`` steps ahead (module notes): nothing
    else may draw from that generator."""

    def __init__(
        self,
        params: NeighbourSensorParams | None = None,
        localiser: LocaliserParams | None = None,
    ) -> None:
        self.params = params or NeighbourSensorParams()
        self.localiser = localiser or LocaliserParams()
        p, q = self.params, self.localiser
        on = 1.0 if p.noisy else 0.0
        stds = (p.range_noise_std_m, p.range_rate_noise_std_mps, p.accel_noise_std_mps2)
        self._std = tuple(on * x for x in stds)
        self._loc_std = (q.s_noise_std_m, q.lateral_noise_std_m, q.heading_noise_std_rad)
        self._dropout = p.dropout_probability if p.noisy else 0.0
        self._rng: np.random.Generator | None = None
        self._tracks: dict[str, int] = {}
        self._normals = np.empty((DRAW_BLOCK, N_NORMAL))
        self._uniforms = np.empty((DRAW_BLOCK, N_UNIFORM))
        self._rows: list = []
        """The drawn steps not yet used, as (normals, uniforms) lists, the next one last."""

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._tracks = {}
        self._rows = []

    def _draws(self, rng: np.random.Generator) -> tuple[list[float], list[float]]:
        """This step's normals and uniforms (the next block drawn when the last is used)."""
        rows = self._rows
        if not rows:
            draw_block(rng, self._normals, self._uniforms)
            rows = list(zip(self._normals.tolist(), self._uniforms.tolist(), strict=True))
            rows.reverse()
            self._rows = rows
        return rows.pop()

    def step(self, snapshot: WorldSnapshot) -> NeighbourReading:
        rng = self._rng
        if rng is None:
            raise RuntimeError("NeighbourSensor needs reset(rng) before step")
        pose = snapshot.pose
        if not (math.isfinite(pose.s_m) and math.isfinite(pose.lateral_m)):
            raise ValueError(f"snapshot pose must be finite, got {pose}")
        # Fixed draw shapes each step: 4 targets x 3 quantities, 3 for the pose, 4 dropouts.
        noise, drop = self._draws(rng)
        ls = self._loc_std
        s_m = pose.s_m + ls[0] * noise[12]
        lat_m = pose.lateral_m + ls[1] * noise[13]
        head = pose.heading_rad + ls[2] * noise[14]
        lane = 1 if lat_m > 0.0 else 0
        v = pose.speed_mps
        own, adj = snapshot.lane_index, snapshot.adjacent_lane_index
        adj_off = snapshot.lane_width_m if adj != own else 0.0
        sense = self._sense
        lead, fol = snapshot.leader, snapshot.follower
        adj_lead, adj_fol = snapshot.adjacent_leader, snapshot.adjacent_follower
        # An empty slot is MISSING without the call (``_sense`` returns it first thing).
        return _new_tuple(NeighbourReading, (
            snapshot.time_s, s_m, lat_m, head, lane,
            MISSING if lead is None else sense(lead, True, 0.0, own, v, noise, 0, drop[0]),
            MISSING if fol is None else sense(fol, False, 0.0, own, v, noise, 3, drop[1]),
            MISSING if adj_lead is None
            else sense(adj_lead, True, adj_off, adj, v, noise, 6, drop[2]),
            MISSING if adj_fol is None
            else sense(adj_fol, False, adj_off, adj, v, noise, 9, drop[3]),
        ))  # fmt: skip

    def _sense(
        self, n: Neighbour | None, ahead: bool, offset_m: float, lane: int, ego_speed: float,
        noise: list[float], k: int, drop: float,
    ) -> SensedCar:  # fmt: skip
        """One target from its noise ``noise[k : k + 3]`` and dropout draw ``drop``."""
        if n is None or drop < self._dropout:
            return MISSING
        gap = n.gap_m
        if not in_view(gap, offset_m, ahead, self.params):
            return MISSING
        rate = (n.speed_mps - ego_speed) if ahead else (ego_speed - n.speed_mps)
        sd = self._std
        tracks = self._tracks
        track = tracks.get(n.vehicle_id)
        if track is None:
            track = tracks[n.vehicle_id] = len(tracks)
        n_lane = n.lane_index
        return _new_tuple(SensedCar, (
            track,
            gap + sd[0] * noise[k],
            rate + sd[1] * noise[k + 1],
            n.accel_mps2 + sd[2] * noise[k + 2],
            n.length_m,
            n_lane if n_lane == 0 or n_lane == 1 else lane,
            True,
        ))  # fmt: skip


__all__ = [
    "MISSING",
    "SLOTS",
    "LocaliserParams",
    "NeighbourReading",
    "NeighbourSensor",
    "NeighbourSensorParams",
    "SensedCar",
    "draw_block",
    "in_view",
    "reading_columns",
    "row_keys",
]
