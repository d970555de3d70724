"""The committed SUMO networks: up to date with their designs, and SUMO sees the design grade.

Tolerances come from the files: netconvert writes coordinates to 0.01 m, so the height of a
shape point is off by up to 0.005 m and the slope SUMO takes over a 5 m vehicle by up to
atan(0.01 / 5) = 0.11 deg (measured: 0.008 m and 0.12 deg at most).
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import libsumo
import numpy as np
import pytest
import sumolib

from ua_sumo.road import CIRCUIT_NAMES, ROAD_NAMES, STOP_SIGN_LAYOUT, load_road, net_path

pytestmark = pytest.mark.sumo

Z_TOL_M = 0.02
SLOPE_TOL_DEG = 0.2
VEHICLE_LENGTH_M = 5.0


def _build_module():
    path = Path(__file__).resolve().parent.parent / "sumo_nets" / "build.py"
    spec = importlib.util.spec_from_file_location("sumo_nets_build", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_networks_match_their_sources():
    assert _build_module().check() == []


def test_check_reports_a_stale_file(tmp_path):
    build = _build_module()
    build.build("stop_sign", tmp_path)
    assert build.check(tmp_path, ["stop_sign"]) == []
    nod = tmp_path / "stop_sign.nod.xml"
    nod.write_text(nod.read_text().replace('z="10.00"', 'z="10.50"', 1))
    assert build.check(tmp_path, ["stop_sign"]) == ["stop_sign.nod.xml (differs)"]
    assert build.main(["--check", "--out", str(tmp_path), "stop_sign"]) == 1
    (tmp_path / "stop_sign.rou.xml").unlink()
    assert "stop_sign.rou.xml (missing)" in build.check(tmp_path, ["stop_sign"])


def _start(net: Path, routes: str, tmp_path: Path, extra: list[str] | None = None) -> None:
    rou = tmp_path / "test.rou.xml"
    rou.write_text(routes)
    cmd = ["sumo", "-n", str(net), "-r", str(rou), "--step-length", "0.1"]
    cmd += ["--no-step-log", "true", "--seed", "1", *(extra or [])]
    libsumo.start(cmd)


@pytest.mark.parametrize("name", CIRCUIT_NAMES)
def test_sumo_grade_and_height_match_the_design_around_the_circuit(name, tmp_path):
    road = load_road(name)
    v = road.speed_limit_mps
    routes = (
        f'<routes><vType id="t" length="{VEHICLE_LENGTH_M}" speedFactor="1" speedDev="0" '
        f'accel="5" maxSpeed="60"/><route id="loop" edges="{" ".join(road.edge_ids)}" '
        'repeat="3"/><vehicle id="v" type="t" route="loop" depart="0" departSpeed="max" '
        'departLane="0"/></routes>'
    )
    _start(net_path(name), routes, tmp_path)
    s_guess, rows = 0.0, []
    try:
        # A little more than one lap: the last edge must lead into the first.
        for _ in range(int((road.length_m + 500.0) / v / 0.1)):
            libsumo.simulationStep()
            x, y, z = libsumo.vehicle.getPosition3D("v")  # front bumper
            s_guess, lat = road.project(x, y, s_guess)
            rows.append((s_guess, lat, z, libsumo.vehicle.getSlope("v")))
    finally:
        libsumo.close()
    s, lat, z, slope_deg = np.array(rows).T
    assert s[-1] > road.length_m + 300.0
    np.testing.assert_allclose(z, road.z_at(s), atol=Z_TOL_M)
    # getSlope is in degrees, over the vehicle from front to back: compare at its middle.
    design_deg = np.degrees(np.arctan(road.grade_at(s - 0.5 * VEHICLE_LENGTH_M)))
    np.testing.assert_allclose(slope_deg, design_deg, atol=SLOPE_TOL_DEG)
    assert slope_deg.max() == pytest.approx(math.degrees(math.atan(road.grade.max())), abs=0.15)
    assert slope_deg.min() == pytest.approx(math.degrees(math.atan(road.grade.min())), abs=0.15)
    # departLane 0 is the inner (right) lane, half a lane right of the centre line.
    np.testing.assert_allclose(lat, road.lane_lateral_m(0), atol=0.05)


@pytest.mark.parametrize("name", ROAD_NAMES)
def test_sumo_lanes_follow_the_design(name):
    road = load_road(name)
    net = sumolib.net.readNet(str(net_path(name)))
    for span in road.edges:
        edge = net.getEdge(span.edge_id)
        assert edge.getSpeed() == pytest.approx(road.speed_limit_mps)
        lanes = edge.getLanes()
        assert len(lanes) == 2
        # SUMO lane length is the 3-D centre-line length, up to the 0.01 m rounding of the
        # shape; netconvert cuts a few cm at the circuit's junctions and the stop-sign
        # junction's half width on the edges next to it.
        cut = 0.5 if name != "stop_sign" else 8.0
        assert -0.02 <= span.length_3d_m - lanes[0].getLength() <= cut
        for k, lane in enumerate(lanes):
            x, y, zl = lane.getShape3D()[len(lane.getShape3D()) // 2]
            s, lat = road.project(x, y, 0.5 * (span.start_s_m + span.end_s_m))
            assert lat == pytest.approx(road.lane_lateral_m(k), abs=0.02)
            assert zl == pytest.approx(float(road.z_at(s)), abs=0.01)


def test_stop_sign_junction_and_its_traffic(tmp_path):
    lay = STOP_SIGN_LAYOUT
    road = load_road("stop_sign")
    path = net_path("stop_sign")
    net = sumolib.net.readNet(str(path))
    junction = net.getNode("stop")
    assert junction.getType() == "priority_stop"
    approach = net.getEdge(road.edge_at(lay.junction_s_m - 1.0)[0])
    assert approach.getToNode().getID() == "stop"
    assert net.getEdge("cross_s_in").getPriority() > approach.getPriority()
    for lane in approach.getLanes():
        x_end = lane.getShape()[-1][0]
        assert road.project(x_end, 0.0, lay.junction_s_m)[0] == pytest.approx(
            lay.stop_line_s_m, abs=0.05
        )
    # A SUMO car on the ego route stops at the line, then goes on; the crossing flows run.
    ego_route = (path.parent / "stop_sign.rou.xml").read_text()
    routes = ego_route.replace(
        "</routes>",
        '<vehicle id="v" route="ego_route" depart="20" departSpeed="max" departLane="0"/></routes>',
    )
    _start(path, routes, tmp_path)
    stops, crossing_seen, done = [], 0, False
    try:
        for _ in range(2000):
            libsumo.simulationStep()
            ids = libsumo.vehicle.getIDList()
            crossing_seen = max(crossing_seen, sum(i != "v" for i in ids))
            if "v" in ids:
                x = libsumo.vehicle.getPosition("v")[0]
                if libsumo.vehicle.getSpeed("v") < 0.1:
                    stops.append(x)
                if libsumo.vehicle.getRoadID("v").startswith("exit"):
                    done = True
                    break
    finally:
        libsumo.close()
    assert done, "the SUMO car never passed the junction"
    assert stops, "the SUMO car did not stop at the stop sign"
    assert lay.stop_line_s_m - 1.0 < max(stops) <= lay.stop_line_s_m + 1e-6
    assert crossing_seen >= 1
