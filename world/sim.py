"""The world's simulation core: pymunk arena, robot bodies and sensors, with no transport.

:class:`WorldSim` is what the world process steps once per control tick: it holds the only
true poses. Every random draw comes from ``rant.core.rng.stream(seed, "world", 0, purpose)``
with one purpose per use, so adding a draw for one purpose never shifts the others.
It implements the :class:`rant.core.contract.Sim` protocol (``SensorReading`` lives there).
Headings in and out follow the paper (theta from +y towards +x); pymunk's angle is
``phi = pi/2 - theta``.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from rant.core.angles import wrap_angle
from rant.core.config import Config
from rant.core.contract import SensorReading, Sim
from rant.core.rng import stream
from world.arena import Obstacle, add_static_shapes, place_obstacles, spawn_poses
from world.body import DiffDrive, make_robot
from world.sensors import (
    IRLayout,
    RayCaster,
    cast_reference,
    gps_readings,
    ir_readings,
)
from world.terrain import TerrainField

HALF_PI = 0.5 * math.pi
PI = math.pi
TWO_PI = 2.0 * math.pi


class WorldSim(Sim):
    """Arena, obstacles and ``cfg.run.robots`` Koala-like robots in one pymunk space."""

    def __init__(self, cfg: Config, seed: int) -> None:
        w = cfg.world
        self.cfg = cfg
        self.n_robots = cfg.run.robots

        def rng(purpose: str) -> np.random.Generator:
            return stream(seed, "world", 0, purpose)

        self.spawn = spawn_poses(w.arena, w.robot, self.n_robots, rng("spawn"))
        self._obstacles = place_obstacles(w.arena, self.spawn, w.robot, rng("layout"))
        self.terrain = TerrainField(w.arena, rng("terrain"))
        self.substeps = w.physics_substeps
        self.dt = cfg.clock.period_s / w.physics_substeps
        self.space = pymunk.Space(threaded=False)
        self.space.gravity = (0.0, 0.0)
        self.space.damping = 1.0
        self.space.collision_slop = w.collision_slop_m
        # pymunk wants the fraction of overlap left after one second.
        self.space.collision_bias = (1.0 - w.contact_push_out) ** (1.0 / self.dt)
        add_static_shapes(self.space, w.arena, self._obstacles, w.robot.friction)
        self.groups = [i + 1 for i in range(self.n_robots)]
        self.bodies = [make_robot(self.space, w.robot, float(x), float(y), HALF_PI - float(t),
                                  g, w.robot.friction)
                       for (x, y, t), g in zip(self.spawn, self.groups, strict=True)]
        self.drive = DiffDrive(self.n_robots, w.robot, cfg.active_weather, cfg.clock.period_s,
                               w.physics_substeps, rng("slip"))
        self.layout = IRLayout.from_config(w.sensors)
        circles = np.array([(o.x, o.y, o.radius) for o in self._obstacles]).reshape(-1, 3)
        self.caster = RayCaster(self.layout, w.arena.half_size_m, circles,
                                0.5 * w.robot.length_m, 0.5 * w.robot.width_m)
        self.gps_every = max(1, round(w.sensors.gps_period_s / cfg.clock.period_s))
        self._rng_ir = rng("ir")
        self._rng_gps = rng("gps")
        self._rng_dropout = rng("gps_dropout")
        self._gps_lost = np.zeros(self.n_robots, dtype=bool)  # outage state per robot
        self._rng_compass = rng("compass")
        self.ticks = 0
        # Chipmunk handles: per-tick body reads and writes skip pymunk's Python wrappers.
        self._handles = [b._body for b in self.bodies]
        self._space_handle = self.space._space
        self._read_state()

    @property
    def obstacles(self) -> list[tuple[str, float, float, float]]:
        """Static obstacles as (kind, x, y, radius), m, for plotting."""
        return [(o.kind, o.x, o.y, o.radius) for o in self._obstacles]

    @property
    def obstacle_list(self) -> tuple[Obstacle, ...]:
        """Static obstacles as dataclasses."""
        return self._obstacles

    def set_wheels(self, robot: int, left: float, right: float) -> None:
        """Command wheel angular speeds (rad/s) held until changed; clipped to top speed."""
        self.drive.command(robot, left, right)

    def disable(self, robot: int) -> None:
        """The robot's process died: wheels zero, its body stays as an obstacle."""
        self.drive.disable(robot)

    def enable(self, robot: int) -> None:
        """The robot's process rejoined: it drives again from where its body stopped."""
        self.drive.enable(robot)

    def _read_state(self) -> None:
        """Cache positions (m) and pymunk angles (rad) of all bodies, arrays of shape (n,).

        Called after anything that moves a body; :meth:`step` relies on the cached angles.
        """
        get_pos = _cp.cpBodyGetPosition
        get_angle = _cp.cpBodyGetAngle
        rows = []
        for h in self._handles:
            p = get_pos(h)
            rows.append((p.x, p.y, get_angle(h)))
        a = np.array(rows).reshape(-1, 3)
        self._x = a[:, 0]
        self._y = a[:, 1]
        self._phi = a[:, 2]
        self._angles = [r[2] for r in rows]
        self._rows = rows  # (x, y, angle) Python floats: true_pose without numpy indexing

    def step(self) -> None:
        """Advance one control period in ``physics_substeps`` fixed physics steps."""
        v, w = self.drive.advance(self._x, self._y, self.terrain)
        # Body velocity set once per tick along the chord of its arc (heading at mid-tick):
        # exact to third order in the turn angle; the substeps resolve contacts.
        half_t = 0.5 * self.cfg.clock.period_s
        cos = math.cos
        sin = math.sin
        set_velocity = _cp.cpBodySetVelocity
        set_spin = _cp.cpBodySetAngularVelocity
        for h, phi, vi, wi in zip(self._handles, self._angles, v, w, strict=True):
            a = phi + wi * half_t
            set_velocity(h, (vi * cos(a), vi * sin(a)))
            set_spin(h, wi)
        dt = self.dt
        # The first substep through pymunk keeps its bookkeeping (checks, deferred adds and
        # removals, post-step callbacks: none are queued between substeps); the rest are the
        # same chipmunk call without the wrapper.
        self.space.step(dt)
        step = _cp.cpSpaceStep
        handle = self._space_handle
        for _ in range(self.substeps - 1):
            step(handle, dt)
        self._read_state()
        self.ticks += 1

    def sense(self, tick: int) -> list[SensorReading]:
        """Every robot's sensors now; GPS only on ticks that are multiples of its period."""
        s = self.cfg.world.sensors
        x, y, phi = self._x, self._y, self._phi
        enc = self.drive.take_encoders().tolist()
        # Compass: heading (paper convention) plus N(0, compass_sigma^2), wrapped to
        # [-pi, pi), per robot in Python floats: fewer numpy calls for a handful of robots.
        sigma = s.compass_sigma_rad
        noise = self._rng_compass.standard_normal(self.n_robots).tolist()
        compass = [wrap_angle((HALF_PI - p) + sigma * z)
                   for p, z in zip(self._angles, noise, strict=True)]
        if tick % self.gps_every == 0:
            gps = gps_readings(x, y, s, self._rng_gps, self._rng_dropout, self._gps_lost)
        else:
            gps = [None] * self.n_robots
        ir = ir_readings(self.caster.cast(x, y, phi), self.layout, s, self._rng_ir)
        return [SensorReading(e[0], e[1], c, g, r)
                for e, c, g, r in zip(enc, compass, gps, ir, strict=True)]

    def true_pose(self, robot: int) -> tuple[float, float, float]:
        """True (x, y, theta) in m and rad, theta from +y towards +x, wrapped to [-pi, pi).

        From the state read after the last step or placement (:meth:`_read_state`, the same
        chipmunk getters as pymunk's properties): nothing else moves a body."""
        x, y, angle = self._rows[robot]
        return (x, y, float(wrap_angle(HALF_PI - angle)))

    def true_poses(self) -> np.ndarray:
        """True poses of all robots, (n, 3) rows (x, y, theta), paper heading."""
        x, y, phi = self._x, self._y, self._phi
        return np.stack([x, y, wrap_angle(HALF_PI - phi)], axis=1)

    def ray_distances(self, reference: bool = False) -> np.ndarray:
        """IR ray distances (m, inf = nothing in range), (n, 16): compiled or pymunk's cast."""
        x, y, phi = self._x, self._y, self._phi
        if reference:
            return cast_reference(self.space, x, y, phi, self.layout, self.groups)
        return self.caster.cast(x, y, phi)

    def place(self, robot: int, x: float, y: float, theta: float) -> None:
        """Teleport a robot to a pose (paper heading), at rest; for tests and scenarios."""
        b = self.bodies[robot]
        b.position = (x, y)
        b.angle = HALF_PI - theta
        b.velocity = (0.0, 0.0)
        b.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(b)
        self._read_state()
