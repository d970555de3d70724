"""Frenet pose kinematics and footprint geometry against closed forms."""

import math

import numpy as np
import pytest

from ua_sumo.signals import EgoPose
from ua_sumo.sim.pose import advance_pose, boxes_overlap, lanes_covered, rectangle_corners


def test_following_a_curve_keeps_the_lane():
    # On a curve of radius R, yaw rate v/R keeps lateral offset and relative heading at zero.
    radius, v, dt = 500.0, 30.0, 0.02
    pose = EgoPose(0.0, 0.0, 0.0, v)
    for _ in range(1000):
        pose = advance_pose(pose, v, 0.0, v / radius, 1.0 / radius, dt)
    assert pose.lateral_m == pytest.approx(0.0, abs=1e-9)
    assert pose.heading_rad == pytest.approx(0.0, abs=1e-12)
    assert pose.s_m == pytest.approx(v * 1000 * dt, rel=1e-12)


def test_lane_offset_shortens_progress_on_a_curve():
    # A car 1.8 m left of the centre line on a left curve travels on radius R - 1.8:
    # ds/dt = v R / (R - d)... here with the car's own yaw rate v / (R - d).
    radius, d, v = 400.0, 1.8, 25.0
    pose = EgoPose(0.0, d, 0.0, v)
    new = advance_pose(pose, v, 0.0, v / (radius - d), 1.0 / radius, 0.02)
    assert (new.s_m - pose.s_m) / 0.02 == pytest.approx(v * radius / (radius - d), rel=1e-12)
    assert new.heading_rad == pytest.approx(0.0, abs=1e-12)


def test_straight_drift_at_an_angle():
    pose = EgoPose(0.0, 0.0, 0.05, 20.0)
    new = advance_pose(pose, 20.0, 0.0, 0.0, 0.0, 1.0)
    assert new.lateral_m == pytest.approx(20.0 * math.sin(0.05), rel=1e-12)
    assert new.s_m == pytest.approx(20.0 * math.cos(0.05), rel=1e-12)


def test_box_overlap_separating_axis():
    a = rectangle_corners(0.0, 0.0, 0.0, 4.8, 1.8)
    assert boxes_overlap(a, rectangle_corners(4.7, 0.0, 0.0, 4.7, 1.8))  # 0.05 m overlap
    assert not boxes_overlap(a, rectangle_corners(4.8, 0.0, 0.0, 4.7, 1.8))  # 0.05 m apart
    assert not boxes_overlap(a, rectangle_corners(0.0, 1.85, 0.0, 4.8, 1.8))  # side by side
    assert boxes_overlap(a, rectangle_corners(0.0, 1.75, 0.0, 4.8, 1.8))
    # Rotated: a box turned 45 deg whose corner reaches 0.1 m into the other.
    half_diag = math.hypot(1.0, 1.0) / 2
    b = rectangle_corners(2.4 + half_diag - 0.1, 0.0, math.pi / 4, 1.0, 1.0)
    assert boxes_overlap(a, b) and boxes_overlap(b, a)
    b = rectangle_corners(2.4 + half_diag + 0.1, 0.0, math.pi / 4, 1.0, 1.0)
    assert not boxes_overlap(a, b)
    np.testing.assert_allclose(np.mean(a, axis=0), [0.0, 0.0], atol=1e-12)


def test_lanes_covered_from_the_body_extent():
    w = 3.6
    assert lanes_covered(-1.8, 0.0, 4.8, 1.8, w) == (0,)
    assert lanes_covered(-0.91, 0.0, 4.8, 1.8, w) == (0,)
    assert lanes_covered(-0.89, 0.0, 4.8, 1.8, w) == (0, 1)
    assert lanes_covered(1.8, 0.0, 4.8, 1.8, w) == (1,)
    # Turned 5 deg, the body reaches 0.5 * 4.8 * sin(5 deg) = 0.21 m further sideways.
    assert lanes_covered(-1.1, math.radians(5), 4.8, 1.8, w) == (0, 1)
