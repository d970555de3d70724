"""The surround sensor: ranges, field of view, noise, dropouts, validity, seeding."""

import math

import numpy as np
import pytest

from ua_sumo.sensors.neighbours import (
    DRAW_BLOCK,
    N_NORMAL,
    N_UNIFORM,
    LocaliserParams,
    NeighbourReading,
    NeighbourSensor,
    NeighbourSensorParams,
    draw_block,
    in_view,
)
from ua_sumo.signals import EgoPose, Neighbour, WorldSnapshot


def snapshot(leader=None, follower=None, adj_leader=None, adj_follower=None, t=0.0):
    return WorldSnapshot(
        time_s=t,
        ego_id="ego",
        pose=EgoPose(500.0, -1.75, 0.01, 25.0),
        accel_mps2=0.0,
        lane_index=0,
        grade=0.0,
        curvature_1pm=0.0,
        speed_limit_mps=30.0,
        lane_width_m=3.5,
        leader=leader,
        follower=follower,
        adjacent_lane_index=1,
        adjacent_leader=adj_leader,
        adjacent_follower=adj_follower,
        sumo_speed_mps=25.0,
        sumo_lane_index=0,
    )


def car(vid, gap, speed, lane=0, accel=0.5):
    return Neighbour(vid, gap, speed, accel, lane, 4.5)


def exact_sensor(**kw) -> NeighbourSensor:
    s = NeighbourSensor(NeighbourSensorParams(noisy=False, **kw), LocaliserParams.exact())
    s.reset(np.random.default_rng(0))
    return s


def test_exact_reading_gives_gaps_range_rates_and_the_pose():
    s = exact_sensor()
    r = s.step(snapshot(car("a", 30.0, 22.0), car("b", 12.0, 27.0), car("c", 40.0, 31.0, 1)))
    assert r.leader.valid and r.leader.range_m == 30.0
    # Ahead: its speed minus ours (closing at 3 m/s); behind: ours minus its (closing at 2).
    assert r.leader.range_rate_mps == pytest.approx(-3.0)
    assert r.follower.range_rate_mps == pytest.approx(-2.0)
    assert r.adjacent_leader.lane == 1 and r.adjacent_leader.range_rate_mps == pytest.approx(6.0)
    assert r.leader.accel_mps2 == 0.5 and r.leader.length_m == 4.5
    assert not r.adjacent_follower.valid and math.isnan(r.adjacent_follower.range_m)
    assert r.adjacent_follower.track == -1 and r.adjacent_follower.lane == -1
    assert (r.s_m, r.lateral_m, r.heading_rad, r.lane) == (500.0, -1.75, 0.01, 0)


def test_range_limits_front_and_rear():
    s = exact_sensor()
    r = s.step(snapshot(car("a", 149.0, 25.0), car("b", 79.0, 25.0)))
    assert r.leader.valid and r.follower.valid
    r = s.step(snapshot(car("a", 151.0, 25.0), car("b", 81.0, 25.0)))
    assert not r.leader.valid and not r.follower.valid


def test_field_of_view_hides_an_adjacent_car_alongside():
    p = NeighbourSensorParams()
    # A lane width to the side: atan(3.5 / 1) = 74 deg > 60 deg; at 10 m, 19 deg.
    assert not in_view(1.0, 3.5, True, p)
    assert in_view(10.0, 3.5, True, p)
    assert in_view(3.5 / math.tan(p.half_fov_rad) + 1e-6, 3.5, True, p)
    assert not in_view(3.5 / math.tan(p.half_fov_rad) - 1e-3, 3.5, False, p)
    s = exact_sensor()
    r = s.step(snapshot(adj_leader=car("c", 1.0, 25.0, 1), adj_follower=car("d", 10.0, 25.0, 1)))
    assert not r.adjacent_leader.valid and r.adjacent_follower.valid
    # A car overlapping the ego alongside (negative gap) is not seen either.
    r = s.step(snapshot(adj_leader=car("c", -2.0, 25.0, 1)))
    assert not r.adjacent_leader.valid


def test_noise_levels_and_dropout_rate():
    p = NeighbourSensorParams(dropout_probability=0.05)
    s = NeighbourSensor(p, LocaliserParams(s_noise_std_m=0.2))
    s.reset(np.random.default_rng(3))
    n = 6000
    rng_err, rate_err, acc_err, s_err, seen = [], [], [], [], 0
    for k in range(n):
        r = s.step(snapshot(car("a", 30.0, 22.0), t=k * 0.02))
        s_err.append(r.s_m - 500.0)
        if r.leader.valid:
            seen += 1
            rng_err.append(r.leader.range_m - 30.0)
            rate_err.append(r.leader.range_rate_mps + 3.0)
            acc_err.append(r.leader.accel_mps2 - 0.5)
    for err, std in ((rng_err, 0.1), (rate_err, 0.1), (acc_err, 0.3), (s_err, 0.2)):
        assert np.std(err) == pytest.approx(std, rel=0.05)
        assert abs(np.mean(err)) < 4 * std / math.sqrt(len(err))
    # Dropouts: 5 % of steps, binomial 4-sigma band.
    miss = 1.0 - seen / n
    assert abs(miss - 0.05) < 4 * math.sqrt(0.05 * 0.95 / n)


def test_seeded_and_tracks_keep_their_numbers():
    def run(seed):
        s = NeighbourSensor()
        s.reset(np.random.default_rng(seed))
        return [s.step(snapshot(car("a", 30.0, 22.0), car("b", 12.0, 27.0))) for _ in range(50)]

    a, b, c = run(1), run(1), run(2)
    assert [x.leader.range_m for x in a] == [x.leader.range_m for x in b]
    assert [x.leader.range_m for x in a] != [x.leader.range_m for x in c]
    tracks = {(x.leader.track, x.follower.track) for x in a if x.leader.valid and x.follower.valid}
    assert len(tracks) == 1


def test_row_round_trip():
    s = NeighbourSensor()
    s.reset(np.random.default_rng(5))
    r = s.step(snapshot(car("a", 30.0, 22.0), adj_follower=car("d", 10.0, 25.0, 1), t=3.0))
    back = NeighbourReading.from_row(r.as_row("x"), "x", 3.0)
    assert back.leader == r.leader and back.adjacent_follower == r.adjacent_follower
    assert back.s_m == r.s_m and back.lane == r.lane
    assert not back.follower.valid and math.isnan(back.follower.range_m)


@pytest.mark.parametrize(
    "kw",
    [
        dict(front_range_m=0.0),
        dict(half_fov_rad=2.0),
        dict(range_noise_std_m=-0.1),
        dict(dropout_probability=1.0),
    ],
)
def test_bad_params_are_refused(kw):
    with pytest.raises(ValueError, match="NeighbourSensorParams"):
        NeighbourSensorParams(**kw)


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="reset"):
        NeighbourSensor().step(snapshot())


def test_row_values_follow_the_trace_columns():
    # The detector writes row_values against the keys of reading_columns (no dict per field):
    # every value must land in its own column.
    from ua_sumo.sensors.neighbours import SLOTS, SensedCar, reading_columns, row_keys

    cars = [SensedCar(10 * k, 10 * k + 1.0, 10 * k + 2.0, 10 * k + 3.0, 10 * k + 4.0, k % 2,
                      k != 1) for k in range(4)]  # fmt: skip
    r = NeighbourReading(3.0, 100.0, -1.5, 0.02, 0, *cars)
    row = r.as_row("x")
    assert tuple(row) == row_keys("x") == tuple(c[0] for c in reading_columns("x"))
    assert row["x_ego_s_m"] == 100.0 and row["x_ego_heading_rad"] == 0.02
    for k, slot in enumerate(SLOTS):
        assert row[f"x_{slot}_track"] == 10 * k and row[f"x_{slot}_length_m"] == 10 * k + 4.0
        assert row[f"x_{slot}_range_rate_mps"] == 10 * k + 2.0
        assert row[f"x_{slot}_lane"] == k % 2 and row[f"x_{slot}_valid"] == (k != 1)


@pytest.mark.parametrize("seed", [0, 7, [11, 101]])
def test_block_draws_equal_numpy_step_by_step(seed):
    # draw_block's rows are the floats of one standard_normal(15) and one random(4) per step,
    # in that order, on the same bit generator; 2000 steps reach numpy's slow normal paths.
    steps = 2000
    normals, uniforms = np.empty((steps, N_NORMAL)), np.empty((steps, N_UNIFORM))
    fast, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    draw_block(fast, normals, uniforms)
    for i in range(steps):
        assert normals[i].tolist() == ref.standard_normal(N_NORMAL).tolist()
        assert uniforms[i].tolist() == ref.random(N_UNIFORM).tolist()
    assert fast.bit_generator.state == ref.bit_generator.state


def test_readings_across_draw_blocks_equal_per_step_draws(monkeypatch):
    # The sensor's readings over more than two blocks (targets appearing and dropping out)
    # equal those of the per-step numpy draws the blocks replace; a reset starts a new block.
    def snaps():
        for k in range(2 * DRAW_BLOCK + 37):
            t = 0.02 * k
            lead = car("a", 30.0 + 0.1 * k, 22.0) if k % 97 < 80 else None
            adj = car("c", 20.0 - 0.05 * k, 31.0, 1)
            yield snapshot(lead, car("b", 12.0, 27.0), adj, car("d", 8.0, 26.0, 1), t=t)

    def readings():
        s = NeighbourSensor()
        out = []
        for seed in (3, 4):
            s.reset(np.random.default_rng(seed))
            out += [s.step(x) for x in snaps()]
        return out

    fast = readings()

    def per_step(self, rng):
        return rng.standard_normal(N_NORMAL).tolist(), rng.random(N_UNIFORM).tolist()

    monkeypatch.setattr(NeighbourSensor, "_draws", per_step)
    ref = readings()
    assert len(fast) == len(ref) == 2 * (2 * DRAW_BLOCK + 37)
    same = [tuple(map(repr, a.row_values())) == tuple(map(repr, b.row_values()))
            for a, b in zip(fast, ref, strict=True)]  # fmt: skip
    assert all(same)
    assert sum(r.leader.valid for r in fast) > 400  # targets seen, and some dropped
    assert sum(not r.leader.valid for r in fast) > 50
