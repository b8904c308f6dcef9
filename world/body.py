"""Differential drive of every robot at once: wheel speeds, acceleration limits, slip, encoders.

The motors hold commanded wheel angular speeds (clipped to the weather's top speed and
reached under an acceleration limit); the encoders count that wheel rotation exactly. The
ground moves each wheel's contact by ``r * omega * (1 - s)``, where the slip ratio ``s``
is a per-wheel Ornstein-Uhlenbeck process with mean ``slip_mean_ratio * sigma`` and spread
``sigma = weather.slip_sigma * terrain multiplier``. So odometry over-reads the distance a
little in clear weather and clearly in rain, and left/right slip differences make the
heading drift. Pymunk then resolves contacts with walls, obstacles and other robots.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from rant.core.config import RobotSection, Weather
from world.drivekernel import drive_tick
from world.terrain import TerrainField


class DiffDrive:
    """Wheel state of ``n`` robots as (n, 2) arrays, columns (left, right)."""

    def __init__(self, n: int, robot: RobotSection, weather: Weather, period_s: float,
                 substeps: int, rng: np.random.Generator) -> None:
        self.n = n
        self.r = robot.wheel_radius_m
        self.track = robot.track_m
        self.max_wheel = robot.max_speed_mps * weather.speed_factor / robot.wheel_radius_m
        self.dt = period_s / substeps
        self.max_dw = robot.max_wheel_accel_radps2 * self.dt
        self.slip_mean = robot.slip_mean_ratio
        self.slip_max = robot.slip_max_ratio
        self.slip_sigma = weather.slip_sigma
        self.keep = math.exp(-period_s / robot.slip_correlation_s)
        self.keep_c = math.sqrt(1.0 - self.keep * self.keep)  # the OU draw's weight
        self.rng = rng
        self.cmd = np.zeros((n, 2))
        self.omega = np.zeros((n, 2))
        self.alive = np.ones(n, dtype=bool)
        self.enc = np.zeros((n, 2))
        self.noise = rng.standard_normal((n, 2))  # unit-variance OU state, stationary start
        self.slip = np.zeros((n, 2))
        ramp = self.max_dw * np.arange(1, substeps + 1, dtype=float)[:, None, None]
        self._ramp = ramp
        self._neg_ramp = -ramp
        self._ramp_1d = np.ascontiguousarray(ramp[:, 0, 0])  # the same products, for advance
        self._v = np.empty(n)
        self._w = np.empty(n)

    def command(self, i: int, left: float, right: float) -> None:
        """Hold wheel speeds (rad/s), clipped to top speed; ignored for a disabled robot."""
        if not (math.isfinite(left) and math.isfinite(right)):
            raise ValueError(f"robot {i}: wheel speeds must be finite, got {left}, {right}")
        if self.alive[i]:
            m, cmd = self.max_wheel, self.cmd
            cmd[i, 0] = min(max(left, -m), m)  # two scalar stores: a tuple into the row
            cmd[i, 1] = min(max(right, -m), m)  # costs numpy an array conversion

    def disable(self, i: int) -> None:
        """Wheels stop now, until the robot's process rejoins (it died or was cut off)."""
        self.alive[i] = False
        self.cmd[i] = 0.0
        self.omega[i] = 0.0

    def enable(self, i: int) -> None:
        """The robot's process (re)joined: its wheels obey commands again, from rest."""
        self.alive[i] = True

    def update_slip(self, terrain: np.ndarray) -> None:
        """Advance the slip processes by one control period, scaled by terrain (n,)."""
        a = self.keep
        z = self.rng.standard_normal((self.n, 2))
        self.noise = a * self.noise + self.keep_c * z
        s = (self.slip_sigma * terrain)[:, None] * (self.slip_mean + self.noise)
        self.slip = np.minimum(np.maximum(s, -self.slip_max), self.slip_max)

    def tick(self) -> tuple[list[float], list[float]]:
        """Wheel speeds over one control period's substeps; counts encoders.

        The command is constant within a period, so the acceleration-limited speed after
        substep k is ``omega0 + clip(cmd - omega0, -k dw, k dw)``: all substeps in one pass.
        Returns each body's mean speeds over the period, ``v`` (m/s) and ``w`` (rad/s, CCW),
        which move it exactly as far as its wheels' ground travel.
        """
        delta = self.cmd - self.omega
        om = self.omega + np.minimum(np.maximum(delta, self._neg_ramp), self._ramp)
        total = om.sum(axis=0)
        self.enc += total * self.dt
        self.omega = om[-1]
        ground = total * (self.r * (1.0 - self.slip) / len(om))
        # Per-robot scalars in Python floats: the same IEEE operations, fewer numpy calls.
        track = self.track
        g = ground.tolist()
        return [0.5 * (gl + gr) for gl, gr in g], [(gr - gl) / track for gl, gr in g]

    def advance(self, x: np.ndarray, y: np.ndarray,
                terrain: TerrainField) -> tuple[list[float], list[float]]:
        """:meth:`update_slip` at the terrain under (x, y), m, then :meth:`tick`, in one
        compiled call (:mod:`world.drivekernel`): the same draws and the same bits."""
        z = self.rng.standard_normal((self.n, 2))
        v, w = self._v, self._w
        drive_tick(x, y, terrain.grid, terrain.half, terrain.cell_m, self.cmd, self.omega,
                   self.noise, z, self.keep, self.keep_c, self.slip_sigma, self.slip_mean,
                   self.slip_max, self.slip, self._ramp_1d, self.enc, self.dt, self.r,
                   self.track, v, w)
        return v.tolist(), w.tolist()

    def take_encoders(self) -> np.ndarray:
        """Wheel rotation (rad) of each wheel since the last call, (n, 2); resets the count."""
        out = self.enc
        self.enc = np.zeros((self.n, 2))
        return out


def make_robot(space: pymunk.Space, robot: RobotSection, x: float, y: float, phi: float,
               group: int, friction: float) -> pymunk.Body:
    """A dynamic box body for one robot at (x, y), pymunk angle phi; its own shape group."""
    size = (robot.length_m, robot.width_m)
    body = pymunk.Body(robot.mass_kg, pymunk.moment_for_box(robot.mass_kg, size))
    body.position = (x, y)
    body.angle = phi
    shape = pymunk.Poly.create_box(body, size)
    shape.friction = friction
    shape.elasticity = 0.0
    shape.filter = pymunk.ShapeFilter(group=group)
    space.add(body, shape)
    return body
