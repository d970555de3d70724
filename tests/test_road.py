"""Road geometry (ua_sumo.road): closure, design radii and grades, queries, lane sides."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ua_sumo.road import (
    CIRCUIT_NAMES,
    ROAD_NAMES,
    STOP_SIGN_LAYOUT,
    Curve,
    GradeProfile,
    GradeSection,
    RoadDesign,
    Straight,
    build_road,
    load_road,
    net_path,
    resolved_plan,
    road_design,
)

circuits = pytest.mark.parametrize("name", CIRCUIT_NAMES)


def _circumradius(p: np.ndarray) -> float:
    a, b, c = (np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (1, 2), (0, 2)))
    cross = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0])
    return a * b * c / (2.0 * abs(cross))


@circuits
def test_circuit_closes_in_position_heading_and_height(name):
    road = load_road(name)
    assert road.closed
    assert math.hypot(road.x_m[-1] - road.x_m[0], road.y_m[-1] - road.y_m[0]) < 1e-9
    assert road.heading_rad[-1] - road.heading_rad[0] == pytest.approx(2.0 * math.pi, abs=1e-9)
    assert road.z_m[-1] == pytest.approx(road.z_m[0], abs=1e-9)
    assert road.grade[-1] == pytest.approx(road.grade[0], abs=1e-12)
    # The closing sample is continuous with its neighbours: no jump at the seam.
    step = np.hypot(road.x_m[1] - road.x_m[0], road.y_m[1] - road.y_m[0])
    seam = np.hypot(road.x_m[-1] - road.x_m[-2], road.y_m[-1] - road.y_m[-2])
    assert seam == pytest.approx(road.s_m[-1] - road.s_m[-2], rel=1e-6)
    assert step == pytest.approx(road.s_m[1] - road.s_m[0], rel=1e-6)


@pytest.mark.parametrize("name", ROAD_NAMES)
def test_heading_is_the_direction_of_the_centre_line(name):
    road = load_road(name)
    mid = 0.5 * (road.heading_rad[:-1] + road.heading_rad[1:])
    chord = np.arctan2(np.diff(road.y_m), np.diff(road.x_m))
    err = np.angle(np.exp(1j * (chord - mid)))
    assert np.max(np.abs(err)) < 1e-5
    # Horizontal arc length: chords of at most 1 m lose ds^3 k^2 / 24, nothing measurable.
    chord_len = np.hypot(np.diff(road.x_m), np.diff(road.y_m))
    np.testing.assert_allclose(chord_len, np.diff(road.s_m), rtol=1e-6)


@circuits
def test_curvature_matches_design_radii(name):
    design = road_design(name)
    road = load_road(name)
    curves = [(seg, a, b) for seg, a, b in resolved_plan(design) if isinstance(seg, Curve)]
    assert curves
    for seg, a, b in curves:
        assert seg.radius_m >= 300.0
        # Three points on the circular part (away from the clothoids) lie on the design circle.
        lo, hi = a + seg.spiral_m, b - seg.spiral_m
        mid = 0.5 * (lo + hi)
        pts = road.to_xyz(np.array([lo + 1.0, mid, hi - 1.0]))[:, :2]
        assert _circumradius(pts) == pytest.approx(seg.radius_m, rel=1e-4)
        assert road.curvature_at(mid) == pytest.approx(seg.curvature_1pm, rel=1e-12)
        # The clothoid ramps curvature linearly: half of it halfway along.
        if seg.spiral_m > 0.0:
            assert road.curvature_at(a + 0.5 * seg.spiral_m) == pytest.approx(
                0.5 * seg.curvature_1pm, rel=1e-9
            )
        # The curve turns the heading by its design angle.
        turn = np.interp(b, road.s_m, road.heading_rad) - np.interp(a, road.s_m, road.heading_rad)
        assert turn == pytest.approx(seg.angle_rad, abs=1e-9)


@pytest.mark.parametrize("name", ROAD_NAMES)
def test_grade_is_continuous_and_reaches_the_design_maximum(name):
    design = road_design(name)
    road = load_road(name)
    grades = [sec.grade for sec in design.profile.sections]
    assert road.grade.max() == pytest.approx(max(grades), abs=1e-12)
    assert road.grade.min() == pytest.approx(min(grades), abs=1e-12)
    # Continuous: between 1 m samples the grade moves at most (largest step) / ramp length.
    steps = np.abs(np.diff(grades + ([grades[0]] if road.closed else [])))
    bound = steps.max() / design.profile.transition_m * np.diff(road.s_m).max()
    assert np.max(np.abs(np.diff(road.grade))) <= bound * (1 + 1e-9)
    # The grade is the derivative of the height: dz = mean grade x horizontal ds, exact where
    # the height is quadratic; a sample interval holding a ramp end is off by at most
    # (vertical curvature) ds^2 / 8. So the height has no corner anywhere.
    dz = np.diff(road.z_m)
    ds = np.diff(road.s_m)
    approx = 0.5 * (road.grade[:-1] + road.grade[1:]) * ds
    tol = steps.max() / design.profile.transition_m * ds.max() ** 2 / 8.0
    np.testing.assert_allclose(dz, approx, rtol=0, atol=tol * (1 + 1e-6) + 1e-12)


def test_oval_climbs_seven_percent_per_horizontal_metre():
    road = load_road("oval_climb")
    # Middle of the 1400 m climb at 7 % (500 m .. 1900 m, 400 m ramps centred on the ends).
    s0, s1 = 900.0, 1500.0
    assert road.z_at(s1) - road.z_at(s0) == pytest.approx(0.07 * (s1 - s0), abs=1e-9)
    assert road.length_3d_m(s0, s1) == pytest.approx((s1 - s0) * math.hypot(1.0, 0.07), rel=1e-9)
    # Ramps centred on the section ends: the whole climb is 1400 m x 7 % = 98 m.
    assert road.z_m.max() - road.z_m.min() == pytest.approx(98.0, abs=1e-9)


@circuits
def test_circuits_fit_a_ten_minute_highway_episode(name):
    design = road_design(name)
    road = load_road(name)
    assert 5_000.0 <= road.length_m <= 12_000.0
    assert 29.0 <= road.speed_limit_mps <= 33.0
    laps = 600.0 * 35.0 / road.length_m
    assert 1.0 < laps <= 4.5
    grades = np.abs(road.grade)
    # Steep parts (6-8 %) and flat parts, each a real share of the road.
    assert 0.06 <= grades.max() <= 0.08
    assert np.mean(grades < 1e-9) > 0.3
    assert np.mean(grades > 0.059) > 0.05
    # A lateral acceleration a highway driver accepts at the speed limit.
    assert np.max(np.abs(road.curvature_1pm)) * road.speed_limit_mps**2 < 3.7
    assert design.lane_count == 2 and design.lane_width_m == pytest.approx(3.6)


@pytest.mark.parametrize("name", ROAD_NAMES)
def test_edges_tile_the_road(name):
    road = load_road(name)
    starts = np.array([e.start_s_m for e in road.edges])
    ends = np.array([e.end_s_m for e in road.edges])
    assert starts[0] == 0.0 and ends[-1] == pytest.approx(road.length_m, abs=1e-9)
    np.testing.assert_allclose(starts[1:], ends[:-1], atol=1e-9)
    assert np.all((ends - starts >= 100.0) & (ends - starts <= 300.0))
    assert len(set(road.edge_ids)) == len(road.edges)
    e = road.edges[2]
    assert road.edge_at(e.start_s_m + 10.0) == (e.edge_id, pytest.approx(10.0, abs=1e-9))
    assert road.edge_pos_3d(e.end_s_m - 1e-9)[1] == pytest.approx(e.length_3d_m, abs=1e-6)
    assert sum(e.length_3d_m for e in road.edges) == pytest.approx(road.length_3d_total_m)


def test_circuit_wraps_around():
    road = load_road("twisty_rolling")
    s = 1234.5
    a, b = road.at(s), road.at(s + 3.0 * road.length_m)
    assert b.x_m == pytest.approx(a.x_m, abs=1e-6) and b.z_m == pytest.approx(a.z_m, abs=1e-9)
    assert b.heading_rad == pytest.approx(a.heading_rad, abs=1e-9)
    assert road.edge_at(s + road.length_m)[0] == road.edge_at(s)[0]
    assert road.edge_at(road.length_m - 1e-6)[0] == road.edge_ids[-1]
    assert road.edge_at(road.length_m)[0] == road.edge_ids[0]
    # 3-D length over two laps: two full 3-D laps.
    assert road.length_3d_m(s, s + 2 * road.length_m) == pytest.approx(
        2 * road.length_3d_total_m, rel=1e-12
    )


@pytest.mark.parametrize("name", ROAD_NAMES)
def test_to_xyz_and_project_round_trip(name):
    road = load_road(name)
    rng = np.random.default_rng(7)
    hi = 3.0 * road.length_m if road.closed else road.length_m
    s_true = rng.uniform(0.0, hi, 200)
    lat_true = rng.uniform(-5.0, 5.0, 200)
    xyz = road.to_xyz(s_true, lat_true)
    assert xyz.shape == (200, 3)
    np.testing.assert_allclose(xyz[:, 2], road.z_at(s_true), atol=1e-12)
    for k in range(200):
        guess = float(np.clip(s_true[k] + rng.uniform(-40.0, 40.0), 0.0, hi))
        s, lat = road.project(xyz[k, 0], xyz[k, 1], guess)
        # Same lap as the guess, so an ego's growing s stays continuous.
        assert s == pytest.approx(s_true[k], abs=1e-6)
        assert lat == pytest.approx(lat_true[k], abs=1e-6)


def test_project_widens_its_window_from_a_poor_guess():
    road = load_road("flat_hill")
    x, y, _ = road.to_xyz(5000.0, 1.8)
    s, lat = road.project(x, y, 4000.0, window_m=50.0)
    assert s == pytest.approx(5000.0, abs=2e-3) and lat == pytest.approx(1.8, abs=2e-3)


def test_lane_offsets_have_the_right_sign():
    road = load_road("oval_climb")
    assert road.lane_lateral_m(0) == pytest.approx(-1.8)
    assert road.lane_lateral_m(1) == pytest.approx(+1.8)
    # The first straight runs east (+x): the inner lane (0) lies south (right), the passing
    # lane (1) north (left).
    assert road.at(100.0).heading_rad == pytest.approx(0.0, abs=1e-12)
    lane0, lane1 = road.lane_polyline_3d(0), road.lane_polyline_3d(1)
    assert lane0[10, 1] == pytest.approx(-1.8) and lane1[10, 1] == pytest.approx(1.8)
    # The circuit runs counter-clockwise: the inner lane is the outer side of the left curves.
    inner_len = np.sum(np.linalg.norm(np.diff(lane0[:, :2], axis=0), axis=1))
    outer_len = np.sum(np.linalg.norm(np.diff(lane1[:, :2], axis=0), axis=1))
    assert inner_len - outer_len == pytest.approx(2.0 * math.pi * 3.6, rel=1e-3)
    assert road.lane_of(-1.0) == 0 and road.lane_of(0.5) == 1 and road.lane_of(-9.0) == 0
    with pytest.raises(ValueError, match="lane_index"):
        road.lane_lateral_m(2)


def test_stop_sign_road_is_open_and_flat_at_the_junction():
    road = load_road("stop_sign")
    lay = STOP_SIGN_LAYOUT
    assert not road.closed
    assert 1000.0 <= lay.junction_s_m <= 2000.0
    assert road.edge_at(lay.junction_s_m - 1.0)[0].startswith("approach")
    assert road.edge_at(lay.junction_s_m + 1.0)[0].startswith("exit")
    assert any(e.end_s_m == lay.junction_s_m for e in road.edges)
    assert road.grade_at(np.linspace(lay.junction_s_m - 200.0, road.length_m, 50)) == (
        pytest.approx(0.0, abs=1e-12)
    )
    assert road.at(10.0).heading_rad == 0.0  # east-bound
    assert road.grade.min() == pytest.approx(-0.04)
    with pytest.raises(ValueError, match="outside the open road"):
        road.at(road.length_m + 1.0)


def _square(**kw) -> RoadDesign:
    c = Curve(300.0, math.pi / 2.0, 50.0)
    base = RoadDesign(
        name="square",
        description="test",
        plan=(Straight(None), c, Straight(None), c, Straight(500.0), c, Straight(700.0), c),
        profile=GradeProfile((GradeSection(600.0, 0.05), GradeSection(None, 0.0)), 200.0),
        speed_limit_mps=30.0,
    )
    return replace(base, **kw)


def test_closure_is_solved_for_the_free_straights():
    plan = resolved_plan(_square(profile=GradeProfile((GradeSection(None, 0.0),), 200.0)))
    assert plan[0][0].length_m == pytest.approx(500.0, abs=1e-6)
    assert plan[2][0].length_m == pytest.approx(700.0, abs=1e-6)


def test_bad_designs_raise_naming_the_cause():
    with pytest.raises(ValueError, match="climbs"):
        build_road(_square())
    flat = GradeProfile((GradeSection(None, 0.0),), 200.0)
    with pytest.raises(ValueError, match="turn"):
        build_road(_square(profile=flat, plan=(Straight(None), Curve(300.0, 1.0), Straight(None))))
    with pytest.raises(ValueError, match="parallel"):
        c = Curve(300.0, math.pi)
        build_road(_square(profile=flat, plan=(Straight(None), c, Straight(None), c)))
    with pytest.raises(ValueError, match="clothoids"):
        build_road(_square(profile=flat, plan=(Straight(None), Curve(300.0, 0.1, 100.0))))
    short = GradeProfile((GradeSection(100.0, 0.0), GradeSection(None, 0.0)), 200.0)
    with pytest.raises(ValueError, match="shorter than its ramps"):
        build_road(_square(profile=short))
    with pytest.raises(ValueError, match="unknown road 'nope'"):
        road_design("nope")
    with pytest.raises(ValueError, match="unknown road"):
        net_path("nope")
    road = load_road("oval_climb")
    with pytest.raises(ValueError, match="finite"):
        road.at(float("nan"))
    with pytest.raises(ValueError, match="finite"):
        road.project(0.0, float("inf"), 0.0)


@pytest.mark.parametrize("name", ROAD_NAMES)
def test_net_path_finds_the_committed_network(name):
    path = net_path(name)
    assert path.name == f"{name}.net.xml" and path.is_file()


@pytest.mark.parametrize("name", ["twisty_rolling", "stop_sign"])
def test_frame_at_fast_path_equals_vectorised_queries(name):
    road = load_road(name)
    top = road.length_m * (3.0 if road.closed else 1.0)
    for s in np.linspace(0.0, top, 613):
        for lateral in (-1.8, 0.4):
            x, y, z, heading, grade, curvature = road.frame_at(s, lateral)
            np.testing.assert_allclose((x, y, z), road.to_xyz(s, lateral), atol=1e-9)
            p = road.at(s)
            assert math.isclose(math.cos(heading - p.heading_rad), 1.0, abs_tol=1e-12)
            assert grade == pytest.approx(p.grade, abs=1e-12)
            assert curvature == pytest.approx(p.curvature_1pm, abs=1e-12)
    with pytest.raises(ValueError, match="finite"):
        road.frame_at(math.nan)
