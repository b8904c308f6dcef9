"""Layout, spawn, terrain and determinism of the world simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rant.core.config import load_config, with_overrides
from rant.core.rng import stream
from world.arena import place_obstacles, robot_radius, spawn_poses
from world.sim import WorldSim
from world.terrain import TerrainField

CFG = load_config()
A = CFG.world.arena


@pytest.mark.parametrize("robots", [1, 5, 20, 50])
def test_spawn_poses_inside_apart_and_obstacles_keep_clear(robots: int) -> None:
    """Robots start apart, inside the walls, facing north; obstacles keep their gaps."""
    cfg = with_overrides(CFG, [f"run.robots={robots}"])
    sim = WorldSim(cfg, seed=robots)
    p = sim.spawn
    assert p.shape == (robots, 3)
    assert np.all(np.abs(p[:, :2]) < A.half_size_m - robot_radius(CFG.world.robot))
    assert np.all(np.abs(p[:, 2] - A.spawn_heading_rad) <= A.spawn_heading_jitter_rad)
    if robots > 1:
        d = np.hypot(p[:, None, 0] - p[:, 0], p[:, None, 1] - p[:, 1])
        np.fill_diagonal(d, np.inf)
        assert d.min() > A.spawn_spacing_m - 2 * math.sqrt(2) * A.spawn_jitter_m
    obs = sim.obstacle_list
    assert len(obs) == A.rocks + A.trees
    assert {o.kind for o in obs} == {"rock", "tree"}
    for k, o in enumerate(obs):
        assert A.half_size_m - max(abs(o.x), abs(o.y)) >= o.radius + A.obstacle_clearance_m
        assert math.hypot(o.x - A.spawn_center_m[0], o.y - A.spawn_center_m[1]) >= (
            A.spawn_radius_m + o.radius)
        assert np.all(np.hypot(p[:, 0] - o.x, p[:, 1] - o.y) > o.radius
                      + robot_radius(CFG.world.robot))
        for q in obs[k + 1:]:
            assert math.hypot(o.x - q.x, o.y - q.y) >= o.radius + q.radius + A.obstacle_clearance_m


def test_too_many_robots_or_obstacles_are_refused() -> None:
    """A swarm or layout that cannot fit raises with a message, never overlaps silently."""
    with pytest.raises(ValueError, match="fit"):
        spawn_poses(A, CFG.world.robot, 500, stream(1, "world", 0, "spawn"))
    crowded = with_overrides(CFG, ["world.arena.rocks=400", "world.arena.layout_attempts=200"])
    spawn = spawn_poses(A, CFG.world.robot, 5, stream(1, "world", 0, "spawn"))
    with pytest.raises(ValueError, match="crowded"):
        place_obstacles(crowded.world.arena, spawn, CFG.world.robot, stream(1, "world", 0, "l"))


def test_layout_depends_on_seed_only() -> None:
    """Same seed, same rocks and trees; another seed, another layout."""
    assert WorldSim(CFG, 3).obstacles == WorldSim(CFG, 3).obstacles
    assert WorldSim(CFG, 3).obstacles != WorldSim(CFG, 4).obstacles


def test_terrain_multipliers_have_mean_one_and_the_configured_spread() -> None:
    """Log-normal patches: log-mean -s^2/2 and log-std s, within sampling error."""
    cfg = with_overrides(CFG, ["world.arena.terrain_cells=100"])
    t = TerrainField(cfg.world.arena, stream(1, "world", 0, "terrain"))
    s = A.terrain_roughness
    logs = np.log(t.grid).ravel()
    n = logs.size
    assert abs(logs.mean() + 0.5 * s * s) < 4 * s / math.sqrt(n)
    assert abs(logs.std() - s) < 4 * s / math.sqrt(2 * n)
    m = t.multiplier(np.array([-10.0, 0.0, 10.0]), np.array([0.0, -10.0, 10.0]))
    assert m[0] == t.grid[0, 50] and m[1] == t.grid[50, 0] and m[2] == t.grid[-1, -1]


def _record(seed: int, weather: str = "rain") -> tuple[np.ndarray, list[tuple]]:
    """Trajectory and every sensor value of a 5-robot run with seeded commands."""
    cfg = with_overrides(CFG, [f"run.weather={weather}", "world.sensors.gps_dropout=0.2"])
    sim = WorldSim(cfg, seed)
    rng = np.random.default_rng(0)
    poses, reads = [], []
    for t in range(300):
        if t % 25 == 0:
            for i in range(sim.n_robots):
                sim.set_wheels(i, *rng.uniform(-2.0, 9.0, size=2))
        if t == 150:
            sim.disable(2)
        sim.step()
        poses.append(sim.true_poses())
        reads += [(r.enc_l, r.enc_r, r.compass, r.gps, tuple(r.ir)) for r in sim.sense(t)]
    return np.array(poses), reads


def test_same_seed_same_trajectory_and_readings() -> None:
    """Determinism: twin runs match bit for bit; another seed differs."""
    p1, r1 = _record(8)
    p2, r2 = _record(8)
    np.testing.assert_array_equal(p1, p2)
    assert r1 == r2
    p3, r3 = _record(9)
    assert not np.array_equal(p1, p3) and r1 != r3
