"""The arena's static layout: walls, seeded rocks and trees, and the robots' spawn poses.

Pure functions of the config and a generator, so the layout can be tested and plotted
without an engine; :func:`add_static_shapes` puts it into a pymunk space. Poses here are
``(x, y, theta)`` with the paper's heading (theta from +y towards +x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from rant.core.config import ArenaSection, RobotSection


@dataclass(frozen=True)
class Obstacle:
    """A static round obstacle (rock or tree trunk), m."""

    kind: str
    x: float
    y: float
    radius: float


def robot_radius(robot: RobotSection) -> float:
    """Half the diagonal of the body box: the disc a robot sweeps when it turns in place."""
    return 0.5 * math.hypot(robot.length_m, robot.width_m)


def wall_boxes(arena: ArenaSection) -> np.ndarray:
    """The four walls as rows (cx, cy, half_x, half_y), inner faces on the arena border."""
    h = arena.half_size_m
    t = arena.wall_thickness_m
    c = h + 0.5 * t
    long_half = h + t
    return np.array([
        [0.0, c, long_half, 0.5 * t],
        [0.0, -c, long_half, 0.5 * t],
        [c, 0.0, 0.5 * t, long_half],
        [-c, 0.0, 0.5 * t, long_half],
    ])


def spawn_poses(arena: ArenaSection, robot: RobotSection, n: int,
                rng: np.random.Generator) -> np.ndarray:
    """Robots side by side in rows from the spawn centre into the arena, jittered: (n, 3).

    Rows run along x, centred on the spawn centre, alternate rows offset by half a spacing
    (the paper's "slightly offset" poses); rows are added towards the arena's centre. A row
    holds as many robots as fit across the spawn disc, more if the arena needs it.
    """
    cx, cy = arena.spawn_center_m
    sp = arena.spawn_spacing_m
    margin = robot_radius(robot) + arena.spawn_jitter_m
    lim = arena.half_size_m - margin
    per_row_disc = int(2.0 * arena.spawn_radius_m // sp) + 1
    per_row_max = int(2.0 * lim // sp) + 1
    toward = 1.0 if cy <= 0.0 else -1.0
    rows_max = int(abs(toward * lim - cy) // sp) + 1
    per_row = min(n, max(per_row_disc, math.ceil(n / rows_max)))
    if per_row > per_row_max:
        raise ValueError(f"{n} robots do not fit in the arena at spacing {sp} m")
    poses = np.empty((n, 3))
    for k in range(n):
        row, col = divmod(k, per_row)
        in_row = min(per_row, n - row * per_row)
        offset = 0.5 * sp * (row % 2)
        x = cx + (col - 0.5 * (in_row - 1)) * sp + offset
        poses[k] = (x, cy + toward * row * sp, arena.spawn_heading_rad)
    poses[:, 0] = np.clip(poses[:, 0], -lim, lim)
    jit = rng.uniform(-1.0, 1.0, size=(n, 3))
    poses[:, :2] += arena.spawn_jitter_m * jit[:, :2]
    poses[:, 2] += arena.spawn_heading_jitter_rad * jit[:, 2]
    if np.any(np.abs(poses[:, :2]) > lim):
        raise ValueError(f"{n} robots do not fit between the spawn centre and the walls")
    return poses


def place_obstacles(arena: ArenaSection, spawn: np.ndarray, robot: RobotSection,
                    rng: np.random.Generator) -> tuple[Obstacle, ...]:
    """Rocks then trees at seeded places, apart from walls, each other and the spawn area."""
    gap = arena.obstacle_clearance_m
    h = arena.half_size_m
    clear_r = robot_radius(robot) + gap
    placed: list[Obstacle] = []
    wanted = [("rock", arena.rock_radius_m)] * arena.rocks
    wanted += [("tree", arena.tree_radius_m)] * arena.trees
    for kind, (r_lo, r_hi) in wanted:
        for _ in range(arena.layout_attempts):
            r = float(rng.uniform(r_lo, r_hi))
            lim = h - gap - r
            x, y = (float(v) for v in rng.uniform(-lim, lim, size=2))
            if math.hypot(x - arena.spawn_center_m[0],
                          y - arena.spawn_center_m[1]) < arena.spawn_radius_m + r:
                continue
            if np.any(np.hypot(spawn[:, 0] - x, spawn[:, 1] - y) < clear_r + r):
                continue
            if any(math.hypot(o.x - x, o.y - y) < o.radius + r + gap for o in placed):
                continue
            placed.append(Obstacle(kind, x, y, r))
            break
        else:
            raise ValueError(f"could not place {kind} {len(placed)} in "
                             f"{arena.layout_attempts} attempts; arena too crowded")
    return tuple(placed)


def add_static_shapes(space: pymunk.Space, arena: ArenaSection,
                      obstacles: tuple[Obstacle, ...], friction: float) -> None:
    """Walls as boxes and obstacles as circles on the space's static body."""
    static = space.static_body
    shapes: list[pymunk.Shape] = []
    for cx, cy, hx, hy in wall_boxes(arena):
        verts = [(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)]
        shapes.append(pymunk.Poly(static, verts))
    for o in obstacles:
        shapes.append(pymunk.Circle(static, o.radius, (o.x, o.y)))
    for s in shapes:
        s.friction = friction
        s.elasticity = 0.0
    space.add(*shapes)
