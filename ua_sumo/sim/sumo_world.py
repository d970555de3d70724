"""The libsumo boundary: the one module of ua-sumo that talks to SUMO.

SUMO moves the background traffic on the graded two-lane circuit; egos are SUMO vehicles whose
motion SUMO does not compute. Each step the runner writes every ego's pose (arc length, lateral
offset, heading, speed: ``EgoPose``) into SUMO, steps SUMO, and reads back a ``WorldSnapshot``
per ego with SI, snake_case fields. Nothing here hard-wires a single ego id.

Takeover (measured in NOTES.md): sublane model on, the ego with speed mode 0 and lane-change mode
0, and each step ``moveToXY(keepRoute=1)`` at the front bumper followed by ``setSpeed``.

Blind spot during lane changes: while the ego's body overlaps the neighbour lane but its centre
has not crossed the lane boundary, SUMO does not register it in that lane and the neighbour-lane
follower would drive through it. While the body straddles, the centre reported to SUMO is
therefore moved to 2 cm past the boundary, into the lane the body reaches into, so SUMO counts
the ego in both lanes. SUMO's copy of the ego then deviates sideways from the true pose by at
most ``lane_width/2 - width/2`` (0.9 m for a 1.8 m wide car on 3.6 m lanes), only during that
phase; longitudinal position, heading and speed stay exact. Physical contact is checked against
the true pose (``footprint_collisions``), not SUMO's copy.

Open roads (the stop-sign road, ``ua_sumo.road.stop_sign``): the ego's route runs from its
edge to the road's end, over the junction; there is no background traffic on the ego road (a
non-zero density is refused) and the junction's crossing traffic comes as planned vehicles
(``crossing``, built by ``ua_sumo.sim.stop_sign``), with the right of way (netconvert's
``priority_stop``). ``crossing_traffic`` reports those vehicles relative to the junction for a
driver's gap acceptance; SUMO runs with ``--collision.check-junctions`` so that a contact inside
the junction is listed, and ``collisions`` adds our own true-footprint check.

Reading, at 50 Hz: what a snapshot asks of the ego (speed, lane, edge, lane position, leader,
follower) and of its neighbours (speed, acceleration, lane) comes from libsumo variable
subscriptions, which SUMO fills at the end of each step with the getters' own functions; they
are read only while nothing was sent to SUMO since that step (any command makes the snapshot
ask the getters), so the values are the getters' bit for bit. The hot calls go to libsumo's
compiled functions directly (``_Calls``).

Which vehicles exist (``command_speed``, ``release``, ``speed_of``, ``add_vehicle``,
``leader_of``): the ids ``vehicle.getIDList`` answers, kept as a set while they are asked
for (``getIDList`` costs about 60 us with 140 vehicles, each tick of a competitor encounter).
The set starts as ``getIDList``'s answer and follows it exactly: after each step it takes in
what SUMO reports departed and back from a teleport and drops what arrived or started a
teleport; an ego is in it from ``add_ego`` on (libsumo lists a moved vehicle at once, and not
as departed). Like the subscriptions it assumes that SUMO is commanded only through this class
(a ``vehicle.remove`` elsewhere is not reported as arrived). It is dropped after
``_LIVE_KEEP_MS`` unused, so that traffic without such questions pays nothing.

libsumo holds one simulation per process: a second ``SumoWorld`` in the same process is refused.
"""

from __future__ import annotations

import functools
import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ua_sumo.road import Road
from ua_sumo.signals import EgoPose, Neighbour, WorldSnapshot
from ua_sumo.sim.pose import boxes_overlap, lanes_covered, rectangle_corners
from ua_sumo.sim.traffic import (
    CAR,
    TRUCK,
    EgoSlot,
    PlannedVehicle,
    TrafficParams,
    VehicleClassParams,
    drift_speed_factors,
    plan_vehicles,
    vtype_imperfection_xml,
)
from ua_sumo.sim.world import Collision, EgoBody, VehicleBox

_STRADDLE_OFFSET_M = 0.02
_ROUTE_SLACK_M = 10.0
"""How far the ego's route reaches beyond the leader searches' range [m]: SUMO's lanes are
3-D lengths (longer than the road's horizontal ones) less up to 0.3 m cut at each junction."""
# Neighbour-search modes of libsumo's ``vehicle.getNeighbors`` (what getLeftFollowers,
# getLeftLeaders, getRightFollowers and getRightLeaders pass it without blockingOnly).
_LEFT_FOLLOWERS, _RIGHT_FOLLOWERS, _LEFT_LEADERS, _RIGHT_LEADERS = 0, 1, 2, 3
# TraCI variable ids (libsumo.constants) of the ego's variable subscription.
_VAR_SPEED, _VAR_ROAD_ID, _VAR_LANE_INDEX, _VAR_LANEPOSITION = 0x40, 0x50, 0x52, 0x56
_VAR_LEADER, _VAR_FOLLOWER = 0x68, 0x78
_VAR_POSITION, _VAR_ANGLE, _VAR_ACCELERATION = 0x42, 0x43, 0x72
_NEIGHBOUR_VARIABLES = (_VAR_SPEED, _VAR_ACCELERATION, _VAR_LANE_INDEX)
_NEIGHBOUR_KEEP_MS = 2000
"""A neighbour's subscription ends once it has not been a neighbour for this long [ms]."""
_LIVE_KEEP_MS = 2000
"""The set of existing vehicles is dropped once it has not been asked for this long [ms]."""
_EGO_VARIABLES = (
    _VAR_SPEED,
    _VAR_LANE_INDEX,
    _VAR_ROAD_ID,
    _VAR_LANEPOSITION,
    _VAR_LEADER,
    _VAR_FOLLOWER,
)
_CLASSES = {"car": CAR, "truck": TRUCK}
_active_world: SumoWorld | None = None


def sumo_binary(name: str = "sumo") -> str:
    """Path of a SUMO binary shipped in the eclipse-sumo wheel."""
    import sumo  # the eclipse-sumo package: binaries and data, no simulation state

    path = Path(sumo.SUMO_HOME) / "bin" / name
    if not path.exists():
        raise FileNotFoundError(f"eclipse-sumo has no {name} binary at its SUMO_HOME")
    return str(path)


def lane_lengths_m(net_file: Path) -> dict[str, float]:
    """Length of lane 0 of every normal edge of a SUMO network [m] (lanes of an edge share it).
    Parsed once per file as it stands (its path, size and modification time): every episode
    asks, and the parse costs 10 ms."""
    st = Path(net_file).stat()
    return dict(_lane_lengths(str(net_file), st.st_size, st.st_mtime_ns))


@functools.lru_cache(maxsize=8)
def _lane_lengths(net_file: str, size: int, mtime_ns: int) -> tuple[tuple[str, float], ...]:
    from xml.etree import ElementTree

    out = []
    for edge in ElementTree.parse(net_file).getroot().iter("edge"):
        if edge.get("function") is None:
            out.append((edge.get("id"), float(edge.find("lane").get("length"))))
    return tuple(out)


def sumo_version() -> str:
    """Version of the SUMO binaries (the eclipse-sumo wheel)."""
    from importlib.metadata import version

    return version("eclipse-sumo")


@dataclass(frozen=True, slots=True)
class SumoParams:
    """How SUMO is run."""

    step_s: float = 0.02
    """Simulation step; whole milliseconds only [s]."""
    lateral_resolution_m: float = 1.8
    """Sublane resolution (the sublane model is needed for straddling egos) [m]. Half a lane:
    the straddle tests pass at 0.8, 1.8 and 3.6 m, and a step costs 30 % less than at 0.8."""
    background_action_step_s: float = 0.2
    """Decision interval of the background drivers, a human-like reaction cadence [s]. Against
    0.1 s it halves SUMO's cost per step on a 136-vehicle circuit (measured 525 -> 275 us)."""
    look_ahead_m: float = 250.0
    """Range of leader/follower queries [m]."""
    warnings: bool = False
    """Whether SUMO's warnings are printed."""

    def __post_init__(self) -> None:
        if round(self.step_s * 1000) != self.step_s * 1000 or self.step_s <= 0:
            raise ValueError(
                f"sumo.step_s must be a positive whole number of ms, got {self.step_s}"
            )


@dataclass(frozen=True, slots=True)
class CrossingVehicle:
    """A vehicle of an open road's crossing traffic, planned before SUMO starts."""

    vehicle_id: str
    edges: tuple[str, ...]
    """Its route: the crossing road's edges through the junction."""
    depart_s: float
    """Departure time [s] (0: on the road at the start)."""
    depart_pos_m: float
    """Lane position of its front at departure [m]."""
    speed_mps: float
    """Departure speed [m/s]."""
    speed_factor: float
    """Desired speed over the crossing road's limit [-]."""
    length_m: float = 4.5


@dataclass(frozen=True, slots=True)
class CrossingCar:
    """A crossing-traffic vehicle seen from the junction (``SumoWorld.crossing_traffic``)."""

    vehicle_id: str
    to_junction_m: float
    """Distance of its front to the junction's edge while it approaches (> 0); 0 inside the
    junction; minus the distance its front has gone past the junction once it has left [m]."""
    speed_mps: float
    length_m: float


@dataclass(slots=True)
class _Ego:
    body: EgoBody
    pose: EgoPose
    accel_mps2: float = 0.0
    route_edges: list[str] = field(default_factory=list)
    extend_at_m: float = math.inf
    """Offset of the front on the route's first edge past which the route is renewed."""
    subscribed: bool = False
    """Whether SUMO keeps the ego's variable subscription (``SumoWorld._ego_values``)."""


class _Calls:
    """The libsumo functions the 50 Hz loop calls, bound once.

    libsumo's Python API wraps each C++ function in a static method (getLeftFollowers in two
    more frames that end in getNeighbors); inside the loop every extra Python frame costs
    about a microsecond, so the hot calls go to the compiled module's functions directly.
    They are the same functions, so the values are the same bit for bit (tested).
    """

    __slots__ = (
        "speed", "accel", "lane_index", "road_id", "lane_pos", "lateral_lane_pos", "leader",
        "follower", "neighbors", "lane_vehicles", "subscription", "context", "collisions",
        "move_to_xy", "set_speed", "set_speed_factor", "set_route", "subscribe", "unsubscribe",
        "departed", "arrived", "teleport_starts", "teleport_ends", "id_list", "position3d",
        "angle",
    )  # fmt: skip

    def __init__(self, lib) -> None:
        c = lib._libsumo  # libsumo 1.28 (pinned) keeps its compiled module here
        self.speed, self.accel = c.vehicle_getSpeed, c.vehicle_getAcceleration
        self.lane_index, self.road_id = c.vehicle_getLaneIndex, c.vehicle_getRoadID
        self.lane_pos = c.vehicle_getLanePosition
        self.lateral_lane_pos = c.vehicle_getLateralLanePosition
        # Unlike the public getLeader, it returns ("", -1) for "no leader" instead of None.
        self.leader, self.follower = c.vehicle_getLeader, c.vehicle_getFollower
        self.neighbors = c.vehicle_getNeighbors
        self.subscription = c.vehicle_getSubscriptionResults
        self.context = c.vehicle_getContextSubscriptionResults
        self.lane_vehicles = c.lane_getLastStepVehicleIDs
        self.collisions = c.simulation_getCollisions
        self.departed, self.arrived = c.simulation_getDepartedIDList, c.simulation_getArrivedIDList
        self.teleport_starts = c.simulation_getStartingTeleportIDList
        self.teleport_ends = c.simulation_getEndingTeleportIDList
        self.move_to_xy, self.set_speed = c.vehicle_moveToXY, c.vehicle_setSpeed
        self.set_speed_factor, self.set_route = c.vehicle_setSpeedFactor, c.vehicle_setRoute
        self.subscribe, self.unsubscribe = lib.vehicle.subscribe, c.vehicle_unsubscribe
        self.id_list, self.position3d = c.vehicle_getIDList, c.vehicle_getPosition3D
        self.angle = c.vehicle_getAngle


class SumoWorld:
    """One SUMO simulation with background traffic and externally driven egos (implements
    ``ua_sumo.sim.world.World``)."""

    def __init__(
        self,
        road: Road,
        net_file: Path,
        traffic: TrafficParams,
        seed: int,
        rng: np.random.Generator,
        sumo: SumoParams | None = None,
        workdir: Path | None = None,
        crossing: tuple[CrossingVehicle, ...] = (),
    ) -> None:
        if not Path(net_file).is_file():
            raise FileNotFoundError(f"SUMO network not found: {net_file}")
        if crossing and road.closed:
            raise ValueError(
                f"road {road.name!r} is a circuit; crossing traffic needs an open road"
            )
        self.crossing = tuple(crossing)
        self.road = road
        self.net_file = Path(net_file)
        self.traffic = traffic
        self.seed = int(seed)
        self.rng = rng
        self.params = sumo or SumoParams()
        self._tmp = tempfile.TemporaryDirectory(prefix="ua_sumo_") if workdir is None else None
        self.workdir = Path(self._tmp.name) if self._tmp else Path(workdir)
        self.egos: dict[str, _Ego] = {}
        self._bg_ids: list[str] = []
        self._bg_base = np.zeros(0)
        self._bg_factor = np.zeros(0)
        self._next_speed_update_s = 0.0
        self._edge_index = {e: i for i, e in enumerate(road.edge_ids)}
        self._types: dict[str, tuple[float, float, float]] = {}
        self._incoming_lanes: dict[tuple[str, int], tuple] = {}
        self._started = False
        self.time_s = 0.0
        self._time_ms = 0
        self._step_ms = round(self.params.step_s * 1000)
        # Whether SUMO was sent nothing since its last step, so that the ego subscriptions
        # hold what the getters would answer now (see _ego_values).
        self._fresh = False
        # Vehicles subscribed as neighbours: id -> SUMO time it was last one [ms].
        self._nb_subs: dict[str, int] = {}
        # The ids getIDList answers, while asked for (see the module docstring), and the SUMO
        # time they were last asked [ms].
        self._live: set[str] | None = None
        self._live_asked_ms = 0

    # ------------------------------------------------------------------ lifecycle

    def start(
        self, ego_s_m: float = 0.0, duration_s: float = 3600.0, ego_span_m: float = 0.0
    ) -> list[PlannedVehicle]:
        """Start SUMO with background traffic planned clear of the egos, with routes long
        enough for ``duration_s`` of driving. The egos' centres lie from ``ego_s_m`` to
        ``ego_s_m + ego_span_m`` (several egos, one after another)."""
        global _active_world
        import libsumo

        if _active_world is not None:
            raise RuntimeError("libsumo runs one simulation per process; close the other first")
        if not self.road.closed and self.traffic.density_veh_per_km_lane > 0:
            raise ValueError(
                f"road {self.road.name!r} is an open road: background traffic on it is not "
                "planned (set traffic.density_veh_per_km_lane = 0; its junction's crossing "
                "traffic comes from ua_sumo.sim.stop_sign)"
            )
        body = EgoBody()
        plan = []
        if self.road.closed:
            plan = plan_vehicles(
                self.traffic,
                self.road.length_m,
                ego_s_m + 0.5 * ego_span_m,
                self.rng,
                speed_limit_mps=self.road.speed_limit_mps,
                ego=EgoSlot(body.length_m + ego_span_m, body.min_gap_m, body.max_decel_mps2),
            )
        self._lane_lengths = lane_lengths_m(self.net_file)
        self._crossing_lengths = {
            e: n for e, n in self._lane_lengths.items() if e not in self._edge_index
        }
        routes = self.workdir / "traffic.rou.xml"
        # SUMO expands a route's repeats when it loads it: repeat only as often as needed.
        loops = math.ceil(duration_s * max(CAR.max_speed_mps, 60.0) / self.road.length_m) + 2
        routes.write_text(self._route_xml(plan, loops))
        p = self.params
        cmd = [
            sumo_binary("sumo"),
            "-n",
            str(self.net_file),
            "-r",
            str(routes),
            "--step-length",
            f"{p.step_s:.3f}",
            "--seed",
            str(self.seed),
            "--lateral-resolution",
            str(p.lateral_resolution_m),
            "--default.action-step-length",
            str(p.background_action_step_s),
            "--collision.action",
            "warn",
            "--collision.check-junctions",
            "true",
            "--collision.mingap-factor",
            "0",
            "--time-to-teleport",
            "-1",
            "--eager-insert",
            "true",
            "--no-step-log",
            "true",
            "--duration-log.disable",
            "true",
            "--no-warnings",
            "false" if p.warnings else "true",
        ]
        libsumo.start(cmd)
        _active_world = self
        self._started = True
        self._lib = libsumo
        self._c = _Calls(libsumo)
        self._step_fn = libsumo._libsumo.simulation_step
        libsumo.simulationStep()  # insert the background vehicles
        self.time_s = libsumo.simulation.getTime()
        # SUMO counts time in whole ms and reports ms / 1000 (STEPS2TIME): so does step().
        self._time_ms = round(self.time_s * 1000)
        if self._time_ms / 1000.0 != self.time_s:
            raise RuntimeError(f"SUMO's time {self.time_s!r} s is not a whole number of ms")
        self._fresh = True
        self._live = None
        inserted = set(libsumo.vehicle.getIDList())
        at_start = [v.vehicle_id for v in self.crossing if v.depart_s <= 0.0]
        missing = [v.vehicle_id for v in plan if v.vehicle_id not in inserted]
        missing += [vid for vid in at_start if vid not in inserted]
        if missing:
            raise RuntimeError(f"SUMO could not insert {len(missing)} background vehicles")
        self._bg_ids = [v.vehicle_id for v in plan]
        self._bg_base = np.array([v.speed_factor for v in plan])
        self._bg_factor = self._bg_base.copy()
        self._next_speed_update_s = self.time_s + self.traffic.speed_update_s
        return plan

    def close(self) -> None:
        global _active_world
        if self._started:
            self._lib.close()
            self._started = False
            _active_world = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> SumoWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ traffic file

    def _vtype_xml(self, type_id: str, c: VehicleClassParams) -> str:
        return (
            f'  <vType id="{type_id}" vClass="{c.vclass}" length="{c.length_m}" '
            f'width="{c.width_m}" accel="{c.max_accel_mps2}" decel="{c.comfort_decel_mps2}" '
            f'emergencyDecel="{c.emergency_decel_mps2}" maxSpeed="{c.max_speed_mps}" '
            f'minGap="{c.min_gap_m}" tau="{c.reaction_time_s}" speedFactor="1" speedDev="0" '
            f'carFollowModel="{self.traffic.car_follow_model}" lcKeepRight="{c.keep_right}" '
            f"{vtype_imperfection_xml(self.traffic)}/>\n"
        )

    def _route_xml(self, plan: list[PlannedVehicle], loops: int) -> str:
        parts = ["<routes>\n", self._vtype_xml("car", CAR), self._vtype_xml("truck", TRUCK)]
        edges = list(self.road.edge_ids)
        used: set[int] = set()
        rows = []
        lane_lengths = self._lane_lengths
        for v in sorted(plan, key=lambda v: v.s_m):
            edge, pos = self.road.edge_pos_3d(v.s_m)
            k = self._edge_index[edge]
            used.add(k)
            # SUMO lane positions are 3-D lengths, but netconvert trims up to 0.3 m off an edge's
            # end for the junction: scale into the lane, so gaps within an edge shrink by at
            # most 0.2 % and gaps across a junction grow by its length (a jam needs all of it).
            lane_m = lane_lengths[edge]
            pos = min(max(pos * lane_m / self.road.edges[k].length_3d_m, 0.01), lane_m - 0.01)
            rows.append(
                f'  <vehicle id={quoteattr(v.vehicle_id)} type="{v.vclass}" route="loop{k}" '
                f'depart="0" departLane="{v.lane_index}" departPos="{pos:.2f}" '
                f'departSpeed="{math.floor(v.speed_mps * 100) / 100:.2f}" '
                f'speedFactor="{v.speed_factor:.4f}"/>\n'
            )
        for k in sorted(used):
            loop = " ".join(edges[k:] + edges[:k])
            parts.append(f'  <route id="loop{k}" edges="{loop}" repeat="{loops}"/>\n')
        # Crossing traffic (open roads), sorted by departure as SUMO wants its route file.
        for c in sorted(self.crossing, key=lambda c: (c.depart_s, c.vehicle_id)):
            rows.append(
                f'  <vehicle id={quoteattr(c.vehicle_id)} type="crossing" '
                f'depart="{c.depart_s:.2f}" departPos="{c.depart_pos_m:.2f}" '
                f'departSpeed="{c.speed_mps:.2f}" speedFactor="{c.speed_factor:.4f}">'
                f'<route edges="{" ".join(c.edges)}"/></vehicle>\n'
            )
        rows.sort(key=lambda r: float(r.split('depart="')[1].split('"')[0]))
        parts.append(
            f'  <vType id="crossing" vClass="passenger" length="{CAR.length_m}" '
            f'width="{CAR.width_m}" accel="{CAR.max_accel_mps2}" '
            f'decel="{CAR.comfort_decel_mps2}" emergencyDecel="{CAR.emergency_decel_mps2}" '
            f'minGap="{CAR.min_gap_m}" tau="{CAR.reaction_time_s}" speedDev="0" '
            f'carFollowModel="{self.traffic.car_follow_model}"/>\n'
        )
        # Speed factor 1: SUMO sizes every driver's follower search by the largest speed
        # factor that ever departed (braking distance at limit x factor, up to 1000 m), so an
        # ego of factor 3 made all of them search up to 1000 m back, a third of a step's cost.
        # The ego's speed is imposed (speed mode 0), so the factor does not cap it.
        parts.append(
            '  <vType id="ego" vClass="passenger" speedFactor="1" speedDev="0" maxSpeed="90" '
            'accel="5" carFollowModel="KraussPS"/>\n'
        )
        parts.extend(rows)
        parts.append("</routes>\n")
        return "".join(parts)

    # ------------------------------------------------------------------ scripted vehicles

    def add_vehicle(
        self,
        vehicle_id: str,
        s_m: float,
        lane_index: int,
        speed_mps: float,
        vclass: str = "car",
        speed_factor: float = 1.0,
        lane_changes: bool = True,
    ) -> None:
        """Insert one background vehicle now, its front at ``s_m`` (scripted scenarios)."""
        lib = self._lib
        if vclass not in ("car", "truck"):
            raise ValueError(f"unknown vehicle class {vclass!r}; known: car, truck")
        if self._exists(vehicle_id) or vehicle_id in self.egos:
            raise ValueError(f"vehicle {vehicle_id!r} already exists")
        self._types.pop(vehicle_id, None)  # an id may come back with another type
        self._nb_subs.pop(vehicle_id, None)
        self._fresh = False
        edge, pos = self.road.edge_pos_3d(s_m)
        route_id = f"route_{vehicle_id}"
        edges = self.road.edge_ids
        k = self._edge_index[edge]
        lib.route.add(route_id, [edges[(k + i) % len(edges)] for i in range(4 * len(edges))])
        lib.vehicle.add(
            vehicle_id,
            route_id,
            typeID=vclass,
            depart="now",
            departLane=str(lane_index),
            departPos=f"{pos:.2f}",
            departSpeed=f"{speed_mps:.3f}",
        )
        lib.vehicle.setSpeedFactor(vehicle_id, speed_factor)
        if not lane_changes:
            lib.vehicle.setLaneChangeMode(vehicle_id, 0)

    def leader_of(self, vehicle_id: str, range_m: float = 250.0) -> tuple[str, float] | None:
        """The vehicle SUMO sees ahead of ``vehicle_id`` and the gap to it [m] (SUMO's minGap
        added back), or None."""
        lib = self._lib
        if not self._exists(vehicle_id):
            raise KeyError(f"unknown vehicle id {vehicle_id!r}")
        found = lib.vehicle.getLeader(vehicle_id, range_m)
        if not found or not found[0]:
            return None
        return found[0], found[1] + lib.vehicle.getMinGap(vehicle_id)

    def command_speed(self, vehicle_id: str, speed_mps: float) -> None:
        """Make a background vehicle drive at ``speed_mps`` from the next step on (SUMO still
        keeps it safe behind its own leader); ``release`` hands it back to SUMO's driver."""
        if not self._exists(vehicle_id) or vehicle_id in self.egos:
            raise KeyError(f"unknown background vehicle id {vehicle_id!r}")
        if not math.isfinite(speed_mps):
            raise ValueError(f"commanded speed for {vehicle_id!r} is not finite")
        self._fresh = False
        self._c.set_speed(vehicle_id, max(0.0, speed_mps))

    def release(self, vehicle_id: str) -> None:
        """Give a commanded background vehicle back to SUMO's car-following model."""
        if self._exists(vehicle_id):
            self._fresh = False
            self._c.set_speed(vehicle_id, -1.0)

    def speed_of(self, vehicle_id: str) -> float:
        if not self._exists(vehicle_id):
            raise KeyError(f"unknown vehicle id {vehicle_id!r}")
        return self._c.speed(vehicle_id)

    def _exists(self, vehicle_id: str) -> bool:
        """Whether ``vehicle.getIDList()`` holds ``vehicle_id`` now (from the kept set)."""
        live = self._live
        if live is None:
            live = self._live = set(self._lib.vehicle.getIDList())
        self._live_asked_ms = self._time_ms
        return vehicle_id in live

    def _follow_live(self) -> None:
        """The kept set after a step: what SUMO reports inserted, arrived and teleported."""
        live, c = self._live, self._c
        assert live is not None
        if self._time_ms - self._live_asked_ms > _LIVE_KEEP_MS:
            self._live = None
            return
        # Order: a teleport that starts and ends in one step leaves the car on the road; a
        # car that departs, or comes back, and arrives in one step is gone.
        live.difference_update(c.teleport_starts())
        live.update(c.departed())
        live.update(c.teleport_ends())
        live.difference_update(c.arrived())

    def background_positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length of the front [m], lane index and speed [m/s] of every background vehicle
        on a normal edge, as arrays (the few inside a junction's 0.1-0.3 m internal lane are
        left out). The lane position is scaled back from SUMO's trimmed lane to the edge."""
        v = self._lib.vehicle
        s, lanes, speeds = [], [], []
        for vid in v.getIDList():
            if vid in self.egos:
                continue
            edge = v.getRoadID(vid)
            k = self._edge_index.get(edge)
            if k is None:
                continue
            span = self.road.edges[k]
            s.append(
                span.start_s_m + v.getLanePosition(vid) * span.length_m / self._lane_lengths[edge]
            )
            lanes.append(v.getLaneIndex(vid))
            speeds.append(v.getSpeed(vid))
        return np.array(s), np.array(lanes, dtype=int), np.array(speeds)

    def background_states(self) -> dict[str, tuple[int, float, float]]:
        """Lane index, speed [m/s] and desired-speed factor of every background vehicle."""
        v = self._lib.vehicle
        return {
            vid: (v.getLaneIndex(vid), v.getSpeed(vid), v.getSpeedFactor(vid))
            for vid in v.getIDList()
            if vid not in self.egos
        }

    def crossing_traffic(self) -> list[CrossingCar]:
        """Every vehicle of the crossing traffic now, placed relative to the junction: on an
        edge into it by the distance left to its end, inside it at 0, on an edge out of it
        by minus the distance gone (an open road's crossing vehicles only)."""
        v = self._lib.vehicle
        out = []
        for vid in v.getIDList():
            if vid in self.egos:
                continue
            edge = v.getRoadID(vid)
            if edge in self._edge_index:
                continue  # on the ego road
            if edge.startswith(":"):
                d = 0.0
            else:
                route = v.getRoute(vid)
                pos = v.getLanePosition(vid)
                if route.index(edge) == 0:  # approaching the junction
                    d = max(self._crossing_lengths[edge] - pos, 1e-3)
                else:
                    d = -pos
            out.append(CrossingCar(vid, d, v.getSpeed(vid), v.getLength(vid)))
        return out

    # ------------------------------------------------------------------ egos

    def add_ego(self, ego_id: str, pose: EgoPose, body: EgoBody | None = None) -> None:
        """Insert an externally driven ego at ``pose``."""
        lib = self._lib
        body = body or EgoBody()
        if ego_id in self.egos:
            raise ValueError(f"ego {ego_id!r} already exists")
        type_id = f"egotype_{ego_id}"
        lib.vehicletype.copy("ego", type_id)
        lib.vehicletype.setLength(type_id, body.length_m)
        lib.vehicletype.setWidth(type_id, body.width_m)
        lib.vehicletype.setDecel(type_id, body.max_decel_mps2)
        lib.vehicletype.setEmergencyDecel(type_id, body.max_decel_mps2)
        lib.vehicletype.setMinGap(type_id, body.min_gap_m)
        if pose.speed_mps > self.road.speed_limit_mps:
            # SUMO refuses a departure faster than limit x speed factor: raise this ego's
            # factor just enough (it then sizes SUMO's searches, see _route_xml).
            factor = 1.01 * pose.speed_mps / self.road.speed_limit_mps
            lib.vehicletype.setSpeedFactor(type_id, factor)
        ego = _Ego(body=body, pose=pose)
        ego.route_edges, ego.extend_at_m = self._route_from(
            *self.road.edge_at(pose.s_m + body.length_m / 2)
        )
        route_id = f"route_{ego_id}"
        lib.route.add(route_id, ego.route_edges)
        edge, pos = self.road.edge_pos_3d(pose.s_m + body.length_m / 2)
        lane = self.road.lane_of(pose.lateral_m)
        lib.vehicle.add(
            ego_id,
            route_id,
            typeID=type_id,
            depart="now",
            departLane=str(lane),
            departPos=f"{max(pos, body.length_m):.2f}",
            departSpeed=f"{pose.speed_mps:.3f}",
        )
        lib.vehicle.setSpeedMode(ego_id, 0)
        lib.vehicle.setLaneChangeMode(ego_id, 0)
        self.egos[ego_id] = ego
        self._fresh = False
        self._write_pose(ego_id, ego)
        if self._live is not None:
            self._live.add(ego_id)  # listed once moved, and never reported as departed
        tc = lib.constants
        lib.vehicle.subscribeContext(
            ego_id,
            tc.CMD_GET_VEHICLE_VARIABLE,
            body.length_m + 20.0,
            [tc.VAR_POSITION, tc.VAR_ANGLE],  # sizes: _type_of, asked of SUMO once
        )

    def _route_from(self, edge: str, offset_m: float) -> tuple[list[str], float]:
        """The ego's rolling route, its front on ``edge`` at ``offset_m`` from the edge's start:
        ``edge`` and the edges after it up to ``look_ahead_m`` plus ``_ROUTE_SLACK_M`` beyond
        the front (at least one), over the junction on an open road; and the front's offset
        on ``edge`` past which the route reaches less far than that.

        ``moveToXY(keepRoute=1)`` matches the pose against every lane of the route, so its cost
        grows with the route (measured here: 44, 69 and 82 us for 1, 2 and 3 edges). SUMO's
        leader searches along the route look at lanes starting within ``look_ahead_m`` of the
        front, so the route need reach no further: with 200-m edges it holds two edges for
        most of each edge and three near its end, instead of three always (12 before that),
        with traces identical. ``_write_pose`` starts a new one whenever the front leaves
        ``edge`` or passes that offset.
        """
        edges, n = self.road.edge_ids, len(self.road.edge_ids)
        k = self._edge_index[edge]
        need_m = self.params.look_ahead_m + _ROUTE_SLACK_M
        route, ahead_m = [edge], self.road.edges[k].length_m - offset_m
        for i in range(1, n):
            if (ahead_m >= need_m and i > 1) or (not self.road.closed and k + i >= n):
                break
            route.append(edges[(k + i) % n])
            ahead_m += self.road.edges[(k + i) % n].length_m
        if not self.road.closed and k + len(route) >= n:
            return route, math.inf  # it reaches the road's end
        return route, offset_m + ahead_m - need_m

    @property
    def step_s(self) -> float:
        """Length of one SUMO step [s]."""
        return self.params.step_s

    def set_poses(self, poses: Mapping[str, tuple[EgoPose, float]]) -> None:
        """Write every ego's new pose and acceleration (effective with the next ``step``)."""
        for ego_id, (pose, accel_mps2) in poses.items():
            self.set_ego_pose(ego_id, pose, accel_mps2)

    def set_ego_pose(self, ego_id: str, pose: EgoPose, accel_mps2: float) -> None:
        """Write the plant's new pose into SUMO (takes effect with the next ``step``)."""
        ego = self._ego(ego_id)
        isfinite = math.isfinite
        if not (
            isfinite(pose.s_m)
            and isfinite(pose.lateral_m)
            and isfinite(pose.heading_rad)
            and isfinite(pose.speed_mps)
        ):
            for name in ("s_m", "lateral_m", "heading_rad", "speed_mps"):
                if not isfinite(getattr(pose, name)):
                    raise ValueError(f"ego {ego_id!r} pose.{name} is not finite")
        if not self.road.closed and pose.s_m + 0.5 * ego.body.length_m > self.road.length_m:
            raise ValueError(
                f"ego {ego_id!r} reached the end of the open road {self.road.name!r} "
                f"({self.road.length_m:.0f} m); end the run before (run_stop_sign does)"
            )
        if abs(pose.lateral_m) > 2.5 * self.road.lane_width_m:
            raise ValueError(
                f"ego {ego_id!r} left the road (lateral offset {pose.lateral_m:.1f} m)"
            )
        ego.pose = pose
        ego.accel_mps2 = accel_mps2
        self._fresh = False
        self._write_pose(ego_id, ego)

    def reported_lateral_m(self, ego_id: str) -> float:
        """The lateral offset written into SUMO (differs from the true one only while the body
        straddles the lane boundary; see the module docstring)."""
        return self._reported_lateral(self._ego(ego_id))

    def _reported_lateral(self, ego: _Ego) -> float:
        p, b = ego.pose, ego.body
        covered = lanes_covered(
            p.lateral_m, p.heading_rad, b.length_m, b.width_m, self.road.lane_width_m
        )
        if len(covered) == 2:
            centre_lane = self.road.lane_of(p.lateral_m)
            return _STRADDLE_OFFSET_M if centre_lane == 0 else -_STRADDLE_OFFSET_M
        return p.lateral_m

    def _write_pose(self, ego_id: str, ego: _Ego) -> None:
        c = self._c
        p, b = ego.pose, ego.body
        lateral = self._reported_lateral(ego)
        x, y, _, road_heading, _, _ = self.road.frame_at(p.s_m, lateral)
        heading = road_heading + p.heading_rad
        xf = x + 0.5 * b.length_m * math.cos(heading)
        yf = y + 0.5 * b.length_m * math.sin(heading)
        front_edge, front_m = self.road.edge_at(p.s_m + 0.5 * b.length_m)
        if front_edge != ego.route_edges[0] or front_m > ego.extend_at_m:
            ego.route_edges, ego.extend_at_m = self._route_from(front_edge, front_m)
            c.set_route(ego_id, ego.route_edges)
        angle_deg = (90.0 - math.degrees(heading)) % 360.0
        c.move_to_xy(ego_id, "", -1, xf, yf, angle_deg, 1)
        c.set_speed(ego_id, max(p.speed_mps, 0.0))

    def _ego(self, ego_id: str) -> _Ego:
        try:
            return self.egos[ego_id]
        except KeyError:
            raise KeyError(f"unknown ego vehicle id {ego_id!r}") from None

    # ------------------------------------------------------------------ stepping

    def step(self) -> None:
        """Advance SUMO by one step; drift the background desired speeds when due."""
        if self._nb_subs and self._time_ms % 1000 == 0:
            self._drop_old_neighbours()
        self._step_fn(0.0)
        # SUMO's own clock (simulation.getTime) is whole ms over 1000: the same float.
        self._time_ms += self._step_ms
        self.time_s = self._time_ms / 1000.0
        self._fresh = True
        if self._live is not None:
            self._follow_live()
        if self.time_s + 1e-9 >= self._next_speed_update_s and self._bg_ids:
            self._bg_factor = drift_speed_factors(
                self._bg_factor, self._bg_base, self.traffic, self.traffic.speed_update_s, self.rng
            )
            # No query of the snapshot reads the speed factors (SUMO's search ranges use the
            # largest factor that departed), so the subscriptions stay what getters answer.
            set_factor = self._c.set_speed_factor
            for vid, f in zip(self._bg_ids, self._bg_factor.tolist(), strict=True):
                set_factor(vid, f)
            self._next_speed_update_s += self.traffic.speed_update_s

    # ------------------------------------------------------------------ reading

    def _ego_values(self, ego_id: str) -> tuple:
        """(speed, lane index, edge, lane position, leader, follower) of the ego as SUMO has
        them now: its variable subscription's, when nothing was sent to SUMO since the last
        step, else asked one by one (the same functions, so the same values)."""
        c, look = self._c, self.params.look_ahead_m
        if self._fresh:
            if self.egos[ego_id].subscribed:
                r = c.subscription(ego_id)
                if r:
                    return (
                        r[_VAR_SPEED], r[_VAR_LANE_INDEX], r[_VAR_ROAD_ID],
                        r[_VAR_LANEPOSITION], r[_VAR_LEADER], r[_VAR_FOLLOWER],
                    )  # fmt: skip
            else:
                # Subscribed once SUMO has inserted the ego (after a step): asking a pending
                # vehicle moved by moveToXY for its edge crashes libsumo 1.28.
                self._lib.vehicle.subscribe(
                    ego_id, _EGO_VARIABLES, parameters={_VAR_LEADER: look, _VAR_FOLLOWER: look}
                )
                self.egos[ego_id].subscribed = True
        return (
            c.speed(ego_id), c.lane_index(ego_id), c.road_id(ego_id), c.lane_pos(ego_id),
            c.leader(ego_id, look), c.follower(ego_id, look),
        )  # fmt: skip

    def _neighbour(self, vid: str, gap: float) -> Neighbour:
        """A neighbour's speed, acceleration and lane: from its variable subscription when it
        was a neighbour before (and SUMO was sent nothing since its step), else asked one by
        one and subscribed; a leader stays one for many steps."""
        c, subs = self._c, self._nb_subs
        if vid in subs:
            subs[vid] = self._time_ms
            if self._fresh:
                r = c.subscription(vid)
                if r:
                    size = self._types.get(vid) or self._type_of(vid)
                    return Neighbour(
                        vid, gap, r[_VAR_SPEED], r[_VAR_ACCELERATION], r[_VAR_LANE_INDEX], size[0]
                    )
        elif vid not in self.egos:  # an ego's own subscription holds other variables
            c.subscribe(vid, _NEIGHBOUR_VARIABLES)
            subs[vid] = self._time_ms
        return Neighbour(
            vid, gap, c.speed(vid), c.accel(vid), c.lane_index(vid), self._type_of(vid)[0]
        )

    def _drop_old_neighbours(self) -> None:
        """End the subscriptions of vehicles that have not been neighbours for a while."""
        old = [v for v, t in self._nb_subs.items() if self._time_ms - t > _NEIGHBOUR_KEEP_MS]
        for vid in old:
            del self._nb_subs[vid]
            try:
                self._c.unsubscribe(vid)
            except self._lib.TraCIException:  # it has left: SUMO ended its subscription
                pass

    def _type_of(self, vid: str) -> tuple[float, float, float]:
        """Length, minGap and width of a vehicle [m]: fixed by its type, asked of SUMO once."""
        known = self._types.get(vid)
        if known is None:
            v = self._lib.vehicle
            known = self._types[vid] = (v.getLength(vid), v.getMinGap(vid), v.getWidth(vid))
        return known

    def _leader_follower(self, ego_id: str, values: tuple, lane: int, lanes: tuple):
        """Leader and follower of the ego in ``lane``, given ``_ego_values``; ``lanes`` keeps
        the lanes' vehicles read in this snapshot."""
        c = self._c
        rng = self.params.look_ahead_m
        sumo_lane = values[1]
        if lane == sumo_lane:
            lead, fol = values[4], values[5]
            lead = (lead,) if lead[0] else ()
            fol = (fol,) if fol[0] else ()
        elif lane > sumo_lane:
            lead = c.neighbors(ego_id, _LEFT_LEADERS)
            fol = [t for t in c.neighbors(ego_id, _LEFT_FOLLOWERS) if t[0]]
        else:
            lead = c.neighbors(ego_id, _RIGHT_LEADERS)
            fol = [t for t in c.neighbors(ego_id, _RIGHT_FOLLOWERS) if t[0]]
        if not fol:
            fol = self._far_follower(ego_id, values, lane, rng, lanes)
        leader = follower = None
        types = self._types  # every id here was sized before (_type_of), but ask if not
        if lead:
            vid, gap = lead[0] if len(lead) == 1 else _nearest(lead)
            if gap < rng:  # SUMO subtracts the ego's minGap
                size = types.get(ego_id) or self._type_of(ego_id)
                leader = self._neighbour(vid, gap + size[1])
        if fol:
            vid, gap = fol[0] if len(fol) == 1 else _nearest(fol)
            if gap < rng:
                size = types.get(vid) or self._type_of(vid)
                follower = self._neighbour(vid, gap + size[1])
        return leader, follower

    def _far_follower(
        self, ego_id: str, values: tuple, lane: int, range_m: float, lanes: tuple
    ) -> list[tuple[str, float]]:
        """The nearest vehicle behind the ego in ``lane``, on the lanes before the ego's edge,
        within about ``range_m`` of its back, as (id, gap less the follower's minGap), or [].

        SUMO's adjacent-lane follower search takes no range: past the ego's own edge it looks
        at the lanes behind that start within the fleet's braking distance (speed limit x the
        largest speed factor that departed, squared, over twice the least deceleration; about
        120 m with no traffic, 200 m at the default), which can be less than ``range_m``; its
        own-lane search with a range loses, for a few steps, a follower that crosses the
        junction to the ego's edge. Called only when SUMO's search found nobody. The gap is
        SUMO's sum in SUMO's order (the lengths of the lanes in between, junction lanes
        included, less the follower's lane position, plus the ego's back position, less the
        follower's minGap), so a follower found here is what SUMO finds with a longer search
        (the default episodes' traces are identical to those with the ego's old factor of 3).
        """
        k = self._edge_index.get(values[2])
        if k is None:  # the ego's front is inside a junction for this step
            return []
        back = values[3] - self._type_of(ego_id)[0]
        edges, n = self.road.edge_ids, len(self.road.edge_ids)
        half_lane = 0.5 * self.road.lane_width_m
        side = 1.0 if lane == 1 else -1.0  # the lane is left (1) or right (0)
        accum = 0.0  # lane lengths from the start of the ego's lane back to the lane looked at
        best: tuple[float, str] | None
        for i in range(1, n):
            if (not self.road.closed and k - i < 0) or accum + back > range_m:
                break
            junction, lane_id, length_m, other = self._incoming(edges[(k - i + 1) % n], lane)
            if junction is not None:  # a vehicle crossing the junction lane comes first
                accum += junction[1]
                best = self._frontmost(junction[0], ego_id, lanes)
                if best is not None:
                    return [(best[1], accum - best[0] + back - self._type_of(best[1])[1])]
            accum += length_m
            best = self._frontmost(lane_id, ego_id, lanes)
            # SUMO counts a lane changer of the other lane (two lanes) whose body reaches in.
            # (Its lateral position is asked only of those further along than the best yet.)
            for vid, pos in self._on_lane(other, lanes):
                if vid != ego_id and (best is None or pos > best[0]):
                    reach = side * self._lateral(vid, lanes) + 0.5 * self._type_of(vid)[2]
                    if reach > half_lane:
                        best = (pos, vid)
            if best is not None:  # the nearest follower is on the nearest lane that holds one
                pos, vid = best
                return [(vid, accum - pos + back - self._type_of(vid)[1])]
        return []

    def _on_lane(self, lane_id: str, lanes: tuple) -> list[tuple[str, float]]:
        """(id, lane position) of the vehicles SUMO has on ``lane_id``, in SUMO's order, read
        once per snapshot (``lanes[0]``)."""
        known = lanes[0].get(lane_id)
        if known is None:
            pos = self._c.lane_pos
            known = lanes[0][lane_id] = [(vid, pos(vid)) for vid in self._c.lane_vehicles(lane_id)]
        return known

    def _lateral(self, vid: str, lanes: tuple) -> float:
        """SUMO's lateral lane position of ``vid``, read once per snapshot (``lanes[1]``)."""
        known = lanes[1].get(vid)
        if known is None:
            known = lanes[1][vid] = self._c.lateral_lane_pos(vid)
        return known

    def _frontmost(self, lane_id: str, ego_id: str, lanes: tuple) -> tuple[float, str] | None:
        """(lane position, id) of the vehicle furthest along ``lane_id`` other than the ego."""
        best = None
        for vid, pos in self._on_lane(lane_id, lanes):
            if vid != ego_id and (best is None or pos > best[0]):
                best = (pos, vid)
        return best

    def _incoming(self, edge: str, lane: int) -> tuple:
        """Of the lane ``lane`` of ``edge``: the id and length of the junction lane that leads
        into it (None without one), the id of the lane before it on the road, its length,
        and the id of the lane beside that one."""
        key = (edge, lane)
        known = self._incoming_lanes.get(key)
        if known is None:
            lib = self._lib
            k = self._edge_index[edge]
            prev = f"{self.road.edge_ids[k - 1]}_{lane}"
            junction = None
            for link in lib.lane.getLinks(prev):
                if link[0] == f"{edge}_{lane}" and link[4]:
                    junction = (link[4], lib.lane.getLength(link[4]))
            other = f"{prev[: prev.rindex('_')]}_{1 - lane}"
            known = (junction, prev, lib.lane.getLength(prev), other)
            self._incoming_lanes[key] = known
        return known

    def snapshot(self, ego_id: str) -> WorldSnapshot:
        """What the ego's driver can know at the start of the step."""
        ego = self._ego(ego_id)
        p = ego.pose
        road = self.road
        lane = road.lane_of(p.lateral_m)
        other = 1 - lane
        values = self._ego_values(ego_id)
        lanes: tuple[dict, dict] = ({}, {})
        leader, follower = self._leader_follower(ego_id, values, lane, lanes)
        adj_leader, adj_follower = self._leader_follower(ego_id, values, other, lanes)
        # Grade and curvature do not depend on the lateral offset; asking at the ego's own
        # point finds the frame the last tick computed (road.frame_at keeps one).
        _, _, _, _, grade, curvature = road.frame_at(p.s_m, p.lateral_m)
        return WorldSnapshot(
            self.time_s, ego_id, p, ego.accel_mps2, lane, grade, curvature,
            road.speed_limit_mps, road.lane_width_m, leader, follower, other, adj_leader,
            adj_follower, values[0], values[1],
        )  # fmt: skip

    def begin(self) -> None:
        """SUMO inserts the added egos with one step."""
        self.step()

    def snapshots(self) -> dict[str, WorldSnapshot]:
        """Every ego's snapshot, all read before anything moves."""
        return {ego_id: self.snapshot(ego_id) for ego_id in self.egos}

    def vehicle_boxes(self) -> dict[str, VehicleBox]:
        """Centre (x, y, z), heading [rad, ccw from east], length and width of every vehicle.

        Length and width are fixed by the vehicle's type: asked of SUMO once (``_type_of``), so
        a Rerun recording's box table costs two calls a vehicle, not four."""
        c, sizes = self._c, self._types
        position, angle = c.position3d, c.angle
        cos, sin, radians = math.cos, math.sin, math.radians
        out = {}
        for vid in c.id_list():
            x, y, z = position(vid)
            heading = radians(90.0 - angle(vid))
            length, _, width = sizes.get(vid) or self._type_of(vid)
            out[vid] = (
                x - 0.5 * length * cos(heading),
                y - 0.5 * length * sin(heading),
                z,
                heading,
                length,
                width,
            )
        return out

    def collisions(self, ego_id: str) -> list[Collision]:
        """Contacts of the ego this step: SUMO's list and our true-footprint check."""
        calls = self._c
        found = []
        for c in calls.collisions():
            if ego_id in (c.collider, c.victim):
                other = c.victim if c.collider == ego_id else c.collider
                found.append(Collision(self.time_s, ego_id, other, "sumo"))
        ego = self._ego(ego_id)
        near = calls.context(ego_id)  # the vehicles within reach of the ego, itself included
        if len(near) < 2 and (not near or ego_id in near):
            return found
        p, b = ego.pose, ego.body
        x, y, _, road_heading, _, _ = self.road.frame_at(p.s_m, p.lateral_m)
        heading = road_heading + p.heading_rad
        mine = None
        reach = 0.5 * math.hypot(b.length_m, b.width_m)
        for vid, var in near.items():
            if vid == ego_id:
                continue
            xf, yf = var[_VAR_POSITION]
            length, _, width = self._type_of(vid)
            apart = reach + 0.5 * math.hypot(length, width) + 1e-6
            # Its centre lies within half its length of its front: a front further than that
            # plus a millimetre from the circle test below fails it, without the trigonometry.
            if math.hypot(xf - x, yf - y) > apart + 0.5 * length + 1e-3:
                continue
            h = math.radians(90.0 - var[_VAR_ANGLE])
            xc, yc = xf - 0.5 * length * math.cos(h), yf - 0.5 * length * math.sin(h)
            # Boxes whose circumscribed circles are apart cannot touch: skip the exact test.
            if math.hypot(xc - x, yc - y) > apart:
                continue
            if mine is None:
                mine = rectangle_corners(x, y, heading, b.length_m, b.width_m)
            theirs = rectangle_corners(xc, yc, h, length, width)
            if boxes_overlap(mine, theirs):
                found.append(Collision(self.time_s, ego_id, vid, "footprint"))
        return found


def _nearest(found) -> tuple[str, float]:
    """The (id, gap) of least gap, the first of equals (as ``min`` with a key)."""
    best = found[0]
    for t in found:
        if t[1] < best[1]:
            best = t
    return best
