"""IR response and layout, vectorised vs per-ray casts, GPS and compass noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rant.core.config import load_config, with_overrides
from rant.core.rng import stream
from world.sensors import IR_COUNT, ir_distance, ir_response, ray_frames
from world.sim import WorldSim

CFG = load_config()
S = CFG.world.sensors
H = CFG.world.arena.half_size_m


def _empty(robots: int = 1, *extra: str) -> WorldSim:
    """A world without rocks and trees (walls only), IR noise off."""
    cfg = with_overrides(CFG, [f"run.robots={robots}", "world.arena.rocks=0",
                               "world.arena.trees=0", "world.sensors.ir_noise_sigma=0.0",
                               *extra])
    return WorldSim(cfg, seed=3)


def test_response_curve_is_monotone_and_inverts() -> None:
    """Max at contact, 0 at and beyond range, strictly falling between; ir_distance inverts it."""
    d = np.linspace(0.0, 0.6, 61)
    for exponent in (1.0, 2.0):
        v = ir_response(d, S.ir_range_m, S.ir_max_value, exponent)
        assert v[0] == S.ir_max_value
        assert np.all(v[d >= S.ir_range_m] == 0.0)
        inside = d < S.ir_range_m
        assert np.all(np.diff(v[inside]) < 0.0)
        back = ir_distance(v[inside], S.ir_range_m, S.ir_max_value, exponent)
        np.testing.assert_allclose(back, d[inside], atol=1e-12)


@pytest.mark.parametrize("dist", [0.02, 0.1, 0.25, 0.4, 0.49, 0.6])
def test_front_ray_against_wall_reads_the_response_curve(dist: float) -> None:
    """ds0 aimed straight at the north wall from a known distance reads what the curve says."""
    sim = _empty()
    bearing = sim.layout.bearing[0]
    phi = math.pi / 2 - bearing  # ray world angle pi/2: due north
    ox, oy, _, _ = ray_frames(np.zeros(1), np.zeros(1), np.array([phi]), sim.layout)
    # Put the robot so that ds0's mount point is `dist` below the wall's inner face.
    sim.place(0, -float(ox[0, 0]), H - dist - float(oy[0, 0]), math.pi / 2 - phi)
    ir = sim.sense(1)[0].ir
    expected = S.ir_max_value * max(0.0, 1.0 - dist / S.ir_range_m)
    assert ir[0] == pytest.approx(expected, abs=1e-6)
    assert sim.ray_distances()[0, 0] == (pytest.approx(dist) if dist < S.ir_range_m
                                         else math.inf)


def test_corner_sensors_are_shorter() -> None:
    """At 0.4 m a front sensor sees the wall, a corner sensor aimed the same way does not."""
    sim = _empty()
    k = S.ir_corner[0]
    for sensor, sees in ((0, True), (k, False)):
        phi = math.pi / 2 - sim.layout.bearing[sensor]
        ox, oy, _, _ = ray_frames(np.zeros(1), np.zeros(1), np.array([phi]), sim.layout)
        sim.place(0, -float(ox[0, sensor]), H - 0.4 - float(oy[0, sensor]), math.pi / 2 - phi)
        assert (sim.sense(1)[0].ir[sensor] > 0.0) == sees


def test_layout_front_sides_rear() -> None:
    """Robot in the middle facing north, a robot placed ahead, left, right, behind in turn."""
    sim = _empty(2)
    sim.place(0, 0.0, 0.0, 0.0)
    seen = {}
    for name, (x, y) in {"front": (0.0, 0.4), "right": (0.4, 0.0), "rear": (0.0, -0.4),
                         "left": (-0.4, 0.0)}.items():
        sim.place(1, x, y, 0.0)
        seen[name] = set(np.flatnonzero(sim.sense(1)[0].ir > 0).tolist())
    assert {0, 1, 2, 13, 14, 15} <= seen["front"]
    assert {4, 5} <= seen["right"] and not seen["right"] & {10, 11}
    assert {7, 8} <= seen["rear"]
    assert {10, 11} <= seen["left"] and not seen["left"] & {4, 5}


def _wander(sim: WorldSim, ticks: int, seed: int) -> None:
    """Drive every robot with seeded random wheel speeds that change every 20 ticks."""
    rng = np.random.default_rng(seed)
    top = sim.drive.max_wheel
    for t in range(ticks):
        if t % 20 == 0:
            for i in range(sim.n_robots):
                sim.set_wheels(i, *rng.uniform(-0.3 * top, top, size=2))
        sim.step()


@pytest.mark.parametrize("robots", [5, 12, 30])
def test_compiled_cast_equals_pymunk_reference(robots: int) -> None:
    """Every ray of every robot, at many states, agrees with segment_query_first."""
    cfg = with_overrides(CFG, [f"run.robots={robots}"])
    sim = WorldSim(cfg, seed=11)
    hits = 0
    for k in range(12):
        _wander(sim, 40, seed=k)
        fast = sim.ray_distances()
        ref = sim.ray_distances(reference=True)
        assert fast.shape == (robots, IR_COUNT)
        np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(ref))
        np.testing.assert_allclose(fast[np.isfinite(fast)], ref[np.isfinite(ref)], atol=1e-9)
        hits += int(np.isfinite(fast).sum())
    assert hits > 50  # the comparison saw walls, obstacles and robots, not just misses


def test_rays_see_other_robots_not_their_own_body() -> None:
    """Two robots nose to nose: front rays read the other body, no ray reads its own."""
    sim = _empty(2)
    sim.place(0, 0.0, 0.0, 0.0)
    sim.place(1, 0.0, 0.5, math.pi)
    d = sim.ray_distances()
    assert d[0, 0] == pytest.approx(0.2 / math.cos(0.1), rel=1e-9)
    assert np.all(np.isinf(d[:, 4:12]))  # sides and rear see nothing


def test_ir_noise_is_zero_where_nothing_is_seen() -> None:
    """Noise is added only to readings that see something; empty rays read exactly 0."""
    sim = WorldSim(with_overrides(CFG, ["run.robots=1", "world.arena.rocks=0",
                                        "world.arena.trees=0"]), seed=2)
    sim.place(0, 0.0, 0.0, 0.0)
    assert np.all(sim.sense(1)[0].ir == 0.0)


def test_gps_and_compass_error_statistics() -> None:
    """Errors have zero mean and the configured std, within 4 standard errors."""
    cfg = with_overrides(CFG, ["run.robots=50"])
    sim = WorldSim(cfg, seed=5)
    truth = sim.true_poses()
    k = sim.gps_every
    gps_err, head_err = [], []
    for t in range(0, 120 * k, k):
        for r, reading in zip(truth, sim.sense(t), strict=True):
            gps_err.append((reading.gps[0] - r[0], reading.gps[1] - r[1]))
            head_err.append(math.remainder(reading.compass - r[2], 2 * math.pi))
    for err, sigma in ((np.array(gps_err).ravel(), S.gps_sigma_m),
                       (np.array(head_err), S.compass_sigma_rad)):
        n = len(err)
        assert abs(err.mean()) < 4 * sigma / math.sqrt(n)
        assert abs(err.std() - sigma) < 4 * sigma / math.sqrt(2 * n)


def test_gps_only_when_due_and_dropouts_at_the_configured_rate() -> None:
    """GPS is None off its period; with dropout p, about p of the due fixes are lost."""
    sim = WorldSim(with_overrides(CFG, ["run.robots=20", "world.sensors.gps_dropout=0.3"]),
                   seed=9)
    k = sim.gps_every
    assert k == round(S.gps_period_s / CFG.clock.period_s)
    assert all(r.gps is None for r in sim.sense(k + 1))
    lost = [r.gps is None for t in range(0, 200 * k, k) for r in sim.sense(t)]
    p = float(np.mean(lost))
    assert abs(p - 0.3) < 4 * math.sqrt(0.3 * 0.7 / len(lost))


def test_streams_are_the_run_seed_world_streams() -> None:
    """Compass noise of a fresh world is the 'compass' stream of (seed, world, 0)."""
    sim = WorldSim(with_overrides(CFG, ["run.robots=3"]), seed=21)
    theta = sim.true_poses()[:, 2]
    got = np.array([r.compass for r in sim.sense(1)])
    z = stream(21, "world", 0, "compass").standard_normal(3)
    expected = np.remainder(theta + S.compass_sigma_rad * z + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_every_obstacle_is_seen_alike_by_both_casts() -> None:
    """Facing each rock and tree from close by, both casts see it at the same distance."""
    sim = WorldSim(with_overrides(CFG, ["run.robots=2"]), seed=4)
    sim.place(1, 0.0, 0.0, 0.0)
    assert sim.obstacles
    for _, x, y, r in sim.obstacles:
        sim.place(0, x, y - r - 0.35, 0.0)
        fast = sim.ray_distances()
        ref = sim.ray_distances(reference=True)
        assert np.isfinite(fast[0, 0]) and np.isfinite(fast[0, 15])
        np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(ref))
        np.testing.assert_allclose(fast[np.isfinite(fast)], ref[np.isfinite(ref)], atol=1e-9)


def _outage_runs(lost: np.ndarray) -> list[int]:
    """Lengths of the runs of True in one robot's sequence of lost fixes."""
    runs, n = [], 0
    for v in lost:
        if v:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    return runs


def test_gps_outages_come_in_bursts_of_the_configured_mean_length() -> None:
    """With outage_mean_s = 8 periods, outages last ~8 fixes and still lose p of all fixes."""
    period = CFG.clock.period_s * 8
    sim = WorldSim(with_overrides(CFG, ["run.robots=20", "world.sensors.gps_dropout=0.3",
                                        f"world.sensors.gps_period_s={period}",
                                        f"world.sensors.gps_outage_mean_s={8 * period}"]),
                   seed=9)
    k = sim.gps_every
    lost = np.array([[r.gps is None for r in sim.sense(t)] for t in range(0, 3000 * k, k)])
    assert abs(lost.mean() - 0.3) < 0.03  # correlated draws: a wider band than binomial
    runs = [n for r in range(lost.shape[1]) for n in _outage_runs(lost[:, r])]
    assert 6.5 < float(np.mean(runs)) < 9.5
    # Independent fixes (outage_mean_s = 0) would give runs of 1 / (1 - p) = 1.43 fixes.
    flat = WorldSim(with_overrides(CFG, ["run.robots=20", "world.sensors.gps_dropout=0.3"]),
                    seed=9)
    lost0 = np.array([[r.gps is None for r in flat.sense(t)] for t in range(0, 3000 * k, k)])
    runs0 = [n for r in range(lost0.shape[1]) for n in _outage_runs(lost0[:, r])]
    assert float(np.mean(runs0)) < 1.6


def test_bad_gps_dropout_settings_are_refused() -> None:
    from rant.core.config import ConfigError

    with pytest.raises(ConfigError, match="gps_dropout"):
        load_config(None, ["world.sensors.gps_dropout=1.0"])
    with pytest.raises(ConfigError, match="gps_outage_mean_s"):
        load_config(None, ["world.sensors.gps_outage_mean_s=-2"])
