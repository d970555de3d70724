"""Recording an episode to .rrd: file soundness, values read back, road geometry, boxes."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

from ua_sumo.viz import record_episode
from ua_sumo.viz import recording as rec_mod

STEPS = 200
DT_S = 0.02
NEIGHBOURS = 4  # plus the ego: 5 vehicles


class RingRoad:
    """A circular two-lane road of radius R with a sinusoidal height profile.

    The centre line runs counter-clockwise; lateral offsets are positive to the left, which
    on a counter-clockwise circle is towards the centre.
    """

    radius_m = 150.0
    lane_width_m = 3.6
    amplitude_m = 6.0

    @property
    def length_m(self) -> float:
        return 2.0 * math.pi * self.radius_m

    def z_at(self, s_m):
        return self.amplitude_m * np.sin(2.0 * math.pi * np.asarray(s_m) / self.length_m)

    def to_xyz(self, s_m, lateral_m=0.0):
        s = np.asarray(s_m, dtype=np.float64)
        theta = s / self.radius_m
        r = self.radius_m - np.asarray(lateral_m, dtype=np.float64)
        return np.stack(
            np.broadcast_arrays(r * np.cos(theta), r * np.sin(theta), self.z_at(s)), axis=-1
        )

    def lane_polyline_3d(self, lane_index: int, step_m: float = 5.0):
        n = max(2, math.ceil(self.length_m / step_m) + 1)
        s = np.linspace(0.0, self.length_m, n)
        return self.to_xyz(s, (lane_index - 0.5) * self.lane_width_m)


def make_trace(steps: int = STEPS) -> pd.DataFrame:
    t = np.arange(steps) * DT_S
    rng = np.random.default_rng(7)
    speed = 25.0 + 2.0 * np.sin(t) + 0.01 * rng.standard_normal(steps)
    ua = (t >= 1.0) & (t < 2.0)
    gap = 30.0 + t
    gap[150:170] = np.nan  # no leader for a while
    return pd.DataFrame(
        {
            "time_s": t,
            "speed_mps": speed,
            "accel_mps2": np.gradient(speed, DT_S),
            "accel_pedal": np.clip(0.2 + 0.6 * ua, 0.0, 1.0),
            "brake_pedal": np.zeros(steps),
            "accel_pedal_cmd": np.full(steps, 0.2),
            "brake_pedal_cmd": np.zeros(steps),
            "steering_wheel_rad": 0.05 * np.sin(t),
            "leader_gap_m": gap,
            "follower_gap_m": np.full(steps, 20.0),
            "adjacent_leader_gap_m": np.full(steps, np.nan),
            "adjacent_follower_gap_m": np.full(steps, 40.0),
            "ua_active": ua,
            "lane": np.where(t < 3.0, 0, 1),
            "collision": t >= 3.8,
        }
    )


def make_vehicles(road: RingRoad, steps: int = STEPS, neighbour_every: int = 5) -> pd.DataFrame:
    """Ego at 50 Hz in lane 0; four neighbours at 10 Hz, one of them leaving half way."""
    rows = []
    t = np.arange(steps) * DT_S
    s_ego = 10.0 + 25.0 * t
    xyz = road.to_xyz(s_ego, -0.5 * road.lane_width_m)
    for k in range(steps):
        rows.append(
            (t[k], "ego", *xyz[k], s_ego[k] / road.radius_m + math.pi / 2, 4.6, 1.8, 1.5, True)
        )
        if k % neighbour_every:
            continue
        for j in range(NEIGHBOURS):
            if j == 3 and k >= steps // 2:
                continue  # vehicle 3 has left the ego's surroundings
            s = s_ego[k] + 20.0 * (j - 1.5)
            lat = (j % 2 - 0.5) * road.lane_width_m
            p = road.to_xyz(s, lat)
            length = 12.0 if j == 2 else 4.5
            rows.append(
                (t[k], f"bg.{j}", *p, s / road.radius_m + math.pi / 2, length, 2.0, 1.6, False)
            )
    return pd.DataFrame(rows, columns=list(rec_mod.VEHICLE_COLUMNS))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, RingRoad, pd.DataFrame, pd.DataFrame]:
    road = RingRoad()
    trace, vehicles = make_trace(), make_vehicles(road)
    path = tmp_path_factory.mktemp("viz") / "episode.rrd"
    out = record_episode(path, road, trace, vehicles, episode_name="test-episode")
    return out, road, trace, vehicles


def chunks(path: Path, content: str) -> list:
    return list(RrdReader(path).stream().filter(content=content).to_chunks())


def column(path: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(sim_time ns, values) of one temporal component of an entity, sorted by time."""
    times, values = [], []
    for ch in chunks(path, entity):
        if ch.entity_path != entity or ch.is_static:
            continue
        rb = ch.to_record_batch()
        if component not in rb.schema.names:
            continue
        times += rb.column("sim_time").cast("int64").to_pylist()
        values += rb.column(component).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


def static_value(path: Path, entity: str, component: str):
    for ch in chunks(path, entity):
        if ch.entity_path == entity and ch.is_static:
            rb = ch.to_record_batch()
            if component in rb.schema.names:
                return rb.column(component).to_pylist()[-1]
    raise AssertionError(f"no static {component} on {entity}")


def test_file_exists_and_verifies(recorded):
    path = recorded[0]
    assert path.is_file() and path.stat().st_size > 0
    rerun_cli = Path(sys.executable).with_name("rerun")
    result = subprocess.run(
        [str(rerun_cli), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr


def test_speed_timeline_reads_back_exactly(recorded):
    path, _, trace, _ = recorded
    times, values = column(path, "/timeline/speed/speed_mps", "Scalars:scalars")
    assert len(times) == STEPS
    expected_ns = np.round(trace["time_s"].to_numpy() * 1e9).astype(np.int64)
    np.testing.assert_array_equal(times, expected_ns)
    # 20 ms steps are whole nanoseconds: step k is at exactly k * 20_000_000 ns.
    assert times[137] == 137 * 20_000_000
    got = np.array([v[0] for v in values])
    np.testing.assert_array_equal(got, trace["speed_mps"].to_numpy())


def test_gap_keeps_nan_where_no_vehicle(recorded):
    path, _, trace, _ = recorded
    _, values = column(path, "/timeline/gaps/leader_gap_m", "Scalars:scalars")
    got = np.array([v[0] for v in values])
    np.testing.assert_array_equal(np.isnan(got), trace["leader_gap_m"].isna().to_numpy())
    assert got[10] == pytest.approx(30.0 + 10 * DT_S, abs=1e-12)


def test_every_numeric_column_has_a_timeline_in_its_group(recorded):
    path, _, trace, _ = recorded
    entities = {ch.entity_path for ch in chunks(path, "/timeline/**")}
    expected = {
        f"/timeline/{rec_mod.timeline_group(c)}/{c}" for c in trace.columns if c != "time_s"
    }
    assert entities == expected
    assert "/timeline/pedals/accel_pedal_cmd" in entities
    assert "/timeline/acceleration/accel_mps2" in entities
    assert "/timeline/faults/ua_active" in entities
    _, ua = column(path, "/timeline/faults/ua_active", "Scalars:scalars")
    assert sum(v[0] for v in ua) == pytest.approx(trace["ua_active"].sum())


def test_timeline_groups():
    g = rec_mod.timeline_group
    assert g("speed_mps") == "speed"
    assert g("accel_mps2") == "acceleration"
    assert g("accel_pedal") == g("brake_pedal_cmd") == g("throttle") == "pedals"
    assert g("adjacent_follower_gap_m") == "gaps"
    assert g("drive_wheel_speed_offset_mps") == g("ua_active") == g("collision") == "faults"
    assert g("engine_rpm") == "other"


def test_road_lines_follow_the_road_elevation(recorded):
    path, road, _, _ = recorded
    n_expected = math.ceil(road.length_m / 5.0) + 1  # the polyline's 5 m sampling
    for name, lateral in (
        ("lane_0", -1.8),
        ("lane_1", 1.8),
        ("divider", 0.0),
        ("edge_right", -3.6),
        ("edge_left", 3.6),
    ):
        strips = static_value(path, f"/world/road/{name}", "LineStrips3D:strips")
        pts = np.array(strips[0])
        assert pts.shape == (n_expected, 3), name
        # z is the road height at the point's arc length (angle around the ring times R).
        s = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0])) * road.radius_m
        np.testing.assert_allclose(pts[:, 2], road.z_at(s), atol=1e-5, err_msg=name)
        np.testing.assert_allclose(
            np.hypot(pts[:, 0], pts[:, 1]), road.radius_m - lateral, rtol=1e-6, err_msg=name
        )
    verts = np.array(static_value(path, "/world/road/surface", "Mesh3D:vertex_positions"))
    assert verts.shape == (2 * n_expected, 3)
    tris = np.array(static_value(path, "/world/road/surface", "Mesh3D:triangle_indices"))
    assert tris.shape == (2 * (n_expected - 1), 3)
    # Every triangle faces up (the road is drawn from above).
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0.0)


def test_grade_colours_are_grey_when_flat_red_uphill_blue_downhill():
    flat = np.stack([np.arange(10.0), np.zeros(10), np.zeros(10)], axis=1)
    np.testing.assert_array_equal(rec_mod.grade_colours(flat)[:, :3], 150)
    up = flat.copy()
    up[:, 2] = 0.08 * up[:, 0]  # the saturation grade
    np.testing.assert_array_equal(rec_mod.grade_colours(up)[0, :3], [200, 80, 60])
    down = up * np.array([1.0, 1.0, -1.0])
    np.testing.assert_array_equal(rec_mod.grade_colours(down)[0, :3], [60, 100, 200])
    half = up * np.array([1.0, 1.0, 0.5])  # 4 %: half way from grey to red
    np.testing.assert_array_equal(rec_mod.grade_colours(half)[5, :3], [175, 115, 105])


def test_ego_transform_follows_the_table(recorded):
    path, _, _, vehicles = recorded
    entity = rec_mod.ego_entity("ego")
    ego = vehicles.loc[vehicles["is_ego"]]
    times, translation = column(path, entity, "Transform3D:translation")
    assert len(times) == STEPS
    np.testing.assert_allclose(
        np.array(translation)[:, 0], ego[["x_m", "y_m", "z_m"]].to_numpy(), rtol=0, atol=1e-4
    )
    _, quat = column(path, entity, "Transform3D:quaternion")
    q = np.array(quat)[:, 0]
    np.testing.assert_allclose(q[:, :2], 0.0, atol=1e-12)  # a pure yaw
    yaw = 2.0 * np.arctan2(q[:, 2], q[:, 3])
    np.testing.assert_allclose(np.cos(yaw - ego["heading_rad"].to_numpy()), 1.0, atol=1e-6)
    half = static_value(path, entity, "Boxes3D:half_sizes")
    np.testing.assert_allclose(half[0], [2.3, 0.9, 0.75], rtol=1e-6)


def test_ego_colour_marks_ua_and_collision(recorded):
    path, _, _, _ = recorded
    times, colours = column(path, rec_mod.ego_entity("ego"), "Boxes3D:colors")
    # Normal at 0 s, UA from 1 s, normal from 2 s, collision from 3.8 s.
    np.testing.assert_array_equal(times, [0, 1_000_000_000, 2_000_000_000, 3_800_000_000])
    assert len({c[0] for c in colours}) == 3
    assert colours[0] == colours[2]


def test_events_log_ua_collision_and_lane_change(recorded):
    path, _, _, _ = recorded
    times, texts = column(path, "/events", "TextLog:text")
    assert [t[0] if isinstance(t, list) else t for t in texts] == [
        "UA active",
        "UA ended",
        "lane change 0 -> 1",
        "collision",
    ]
    np.testing.assert_array_equal(times, [1.0e9, 2.0e9, 3.0e9, 3.8e9])


def test_neighbour_boxes_match_the_table(recorded):
    path, _, _, vehicles = recorded
    nb = vehicles.loc[~vehicles["is_ego"]]
    times, centres = column(path, "/world/neighbours", "Boxes3D:centers")
    per_time = nb.groupby("time_s").size()
    assert len(times) == len(per_time) == STEPS // 5
    assert [len(c) for c in centres] == per_time.tolist()
    assert sum(len(c) for c in centres) == len(nb)
    assert len(centres[0]) == NEIGHBOURS and len(centres[-1]) == NEIGHBOURS - 1
    np.testing.assert_allclose(
        np.concatenate([np.array(c) for c in centres]),
        nb.sort_values(["time_s", "vehicle_id"])[["x_m", "y_m", "z_m"]].to_numpy(),
        atol=1e-4,
    )
    _, half = column(path, "/world/neighbours", "Boxes3D:half_sizes")
    assert max(h[0] for c in half for h in c) == pytest.approx(6.0)  # the 12 m truck
    # One ego entity and one neighbour entity hold every box.
    box_entities = {ch.entity_path for ch in chunks(path, "/world/**")} - {
        e for e in (ch.entity_path for ch in chunks(path, "/world/road/**"))
    }
    assert box_entities == {"/world", rec_mod.ego_entity("ego"), "/world/neighbours"}


def test_neighbour_pause_clears_the_boxes():
    # Samples every 0.1 s, then nobody for 0.5 s: one empty batch 0.1 s after the last sample.
    times_s = [0.0, 0.1, 0.2, 0.7, 0.8]
    v = pd.DataFrame(
        {
            "time_ns": rec_mod.time_ns(times_s),
            "is_ego": False,
        }
    )
    t, n = rec_mod.neighbour_batches(v)
    np.testing.assert_array_equal(t, rec_mod.time_ns([0.0, 0.1, 0.2, 0.3, 0.7, 0.8]))
    np.testing.assert_array_equal(n, [1, 1, 1, 0, 1, 1])


def test_bad_input_is_refused(tmp_path):
    road, trace = RingRoad(), make_trace(20)
    vehicles = make_vehicles(road, 20)
    out = tmp_path / "x.rrd"
    with pytest.raises(ValueError, match="time_s"):
        record_episode(out, road, trace.drop(columns="time_s"), vehicles, episode_name="e")
    bad = trace.copy()
    bad.loc[3, "time_s"] = np.nan
    with pytest.raises(ValueError, match="time_s"):
        record_episode(out, road, bad, vehicles, episode_name="e")
    bad = vehicles.copy()
    bad.loc[2, "x_m"] = np.nan
    with pytest.raises(ValueError, match="x_m"):
        record_episode(out, road, trace, bad, episode_name="e")
    with pytest.raises(ValueError, match="heading_rad"):
        record_episode(out, road, trace, vehicles.drop(columns="heading_rad"), episode_name="e")
    with pytest.raises(ValueError, match="twice"):
        record_episode(out, road, trace, pd.concat([vehicles, vehicles.iloc[:1]]), episode_name="e")
    with pytest.raises(ValueError, match="episode_name"):
        record_episode(out, road, trace, vehicles, episode_name="")
    with pytest.raises(ValueError, match=".rrd"):
        record_episode(tmp_path / "x.txt", road, trace, vehicles, episode_name="e")
    assert not out.exists()


def test_viewer_spawns_only_with_a_display(tmp_path, monkeypatch):
    launched = []
    monkeypatch.setattr(rec_mod.subprocess, "Popen", lambda cmd, **kw: launched.append(cmd))
    road, trace = RingRoad(), make_trace(10)
    vehicles = make_vehicles(road, 10)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = record_episode(
        tmp_path / "a.rrd", road, trace, vehicles, episode_name="a", spawn_viewer=True
    )
    assert out.is_file() and launched == []
    monkeypatch.setenv("WAYLAND_DISPLAY", "wayland-0")
    record_episode(tmp_path / "b.rrd", road, trace, vehicles, episode_name="b", spawn_viewer=True)
    assert launched == [rec_mod.viewer_command(tmp_path / "b.rrd")]
    assert rec_mod.has_display({"DISPLAY": ":0"}) and not rec_mod.has_display({})


def content(path: Path) -> list:
    """Every chunk's data without row ids (they carry the wall clock), in a stable order."""
    out = []
    for ch in RrdReader(path).stream().to_chunks():
        rb = ch.to_record_batch()
        data = {k: v for k, v in rb.to_pydict().items() if k != "rerun.controls.RowId"}
        out.append((ch.entity_path, repr(data)))
    return sorted(out)


def test_same_episode_gives_the_same_content(tmp_path):
    road, trace = RingRoad(), make_trace(50)
    vehicles = make_vehicles(road, 50)
    a = record_episode(tmp_path / "a.rrd", road, trace, vehicles, episode_name="same")
    b = record_episode(tmp_path / "b.rrd", road, trace, vehicles, episode_name="same")
    assert content(a) == content(b)
    trace2 = trace.assign(speed_mps=trace["speed_mps"] + 1e-3)
    c = record_episode(tmp_path / "c.rrd", road, trace2, vehicles, episode_name="same")
    assert content(a) != content(c)
