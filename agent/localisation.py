"""Pose sources of one robot, one per localisation mode: pf | none | odometry | gps | truth.

``pf`` is the paper's particle filter; ``none`` is its PF-off ablation (no estimate, so
the robot never asks for samples); ``odometry`` dead-reckons from the first GPS fix and
compass heading; ``gps`` holds the last raw fix with the raw compass heading; ``truth`` is
an oracle for upper bounds, the only mode in which the world sends the true pose.
:class:`DeadReckoning` is the one integration of the encoders: ``odometry`` mode and the
brain's wedge detection (which needs a pose even when the mode gives none) both use it.
"""

from __future__ import annotations

import math

import numpy as np

from agent.pf import ParticleFilter, Pose
from rant.core.angles import wrap_angle
from rant.core.config import Config
from rant.core.messages import Sensors


def wheel_motion(enc_l: float, enc_r: float, wheel_radius_m: float,
                 track_m: float) -> tuple[float, float]:
    """Forward distance d (m) and heading change dtheta (rad, +y towards +x) from encoders.

    theta grows clockwise seen from above, so a faster left wheel turns it positive.
    """
    dl = enc_l * wheel_radius_m
    dr = enc_r * wheel_radius_m
    return 0.5 * (dl + dr), (dl - dr) / track_m


class DeadReckoning:
    """The paper's motion model without noise or corrections, from a starting pose.

    ``theta' = wrap(theta + dtheta)``, ``x' = x + d sin theta'``, ``y' = y + d cos theta'``,
    in Python floats (numpy's float64 sin and cos give the same bits here; Python floats
    also keep numpy scalars out of the messages built from the pose).
    """

    def __init__(self, pose: Pose) -> None:
        self.x, self.y, self.theta = pose

    @property
    def pose(self) -> Pose:
        """Where the robot is now."""
        return Pose(self.x, self.y, self.theta)

    def advance(self, d: float, dtheta: float) -> None:
        """Move by ``d`` (m) after turning by ``dtheta`` (rad)."""
        theta = self.theta = float(wrap_angle(self.theta + dtheta))
        self.x += d * math.sin(theta)
        self.y += d * math.cos(theta)


class Localiser:
    """Base: turns each tick's sensors into a pose estimate, or None when there is none."""

    mode = "none"

    def __init__(self, cfg: Config) -> None:
        self.wheel_radius_m = cfg.world.robot.wheel_radius_m
        self.track_m = cfg.world.robot.track_m

    def update(self, s: Sensors, noise_factor: float = 1.0,
               motion: tuple[float, float] | None = None) -> Pose | None:
        """Estimate after this tick's sensors (None: no estimate).

        ``motion``: this tick's ``wheel_motion`` if the caller has it already.
        """
        return None

    def neff(self) -> float:
        """Effective particle count (0 for modes without particles)."""
        return 0.0

    def particles_xy(self, k: int) -> list[float]:
        """Up to ``k`` particle positions, flat [x0, y0, x1, y1, ...] (empty without a PF)."""
        return []

    def _motion(self, s: Sensors, motion: tuple[float, float] | None) -> tuple[float, float]:
        if motion is not None:
            return motion
        return wheel_motion(s.enc_l, s.enc_r, self.wheel_radius_m, self.track_m)


class NoLocaliser(Localiser):
    """The paper's PF-off ablation: the robot never knows where it is."""


class PFLocaliser(Localiser):
    """The particle filter, initialised on the first GPS fix."""

    mode = "pf"

    def __init__(self, cfg: Config, rng: np.random.Generator) -> None:
        super().__init__(cfg)
        self.pf = ParticleFilter(cfg.agent.pf, rng)

    def update(self, s: Sensors, noise_factor: float = 1.0,
               motion: tuple[float, float] | None = None) -> Pose | None:
        """Initialise on the first fix, then predict-update-resample every tick."""
        gps = (s.gps[0], s.gps[1]) if s.gps is not None else None
        if not self.pf.initialised:
            if gps is None:
                return None
            self.pf.initialise(gps, s.compass)
            return self.pf.estimate()
        d, dtheta = self._motion(s, motion)
        return self.pf.step(d, dtheta, gps, s.compass, noise_factor)

    def neff(self) -> float:
        """N_eff of the current weights (0 before initialisation)."""
        return self.pf.neff() if self.pf.initialised else 0.0

    def particles_xy(self, k: int) -> list[float]:
        """An evenly strided subsample of ``k`` particles, flattened, for visualisation."""
        if not self.pf.initialised or k <= 0:
            return []
        step = max(1, self.pf.n // k)
        xy = self.pf.particles[::step][:k, :2]
        return xy.ravel().tolist()


class OdometryLocaliser(Localiser):
    """Dead reckoning from the first GPS fix and compass heading: encoders only after that."""

    mode = "odometry"

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg)
        self.reckoning: DeadReckoning | None = None

    @property
    def pose(self) -> Pose | None:
        """The dead-reckoned pose (None before the first fix)."""
        return self.reckoning.pose if self.reckoning is not None else None

    def update(self, s: Sensors, noise_factor: float = 1.0,
               motion: tuple[float, float] | None = None) -> Pose | None:
        """Integrate the paper's motion model without noise or corrections."""
        if self.reckoning is None:
            if s.gps is None:
                return None
            self.reckoning = DeadReckoning(Pose(s.gps[0], s.gps[1], s.compass))
        else:
            self.reckoning.advance(*self._motion(s, motion))
        return self.reckoning.pose


class GPSLocaliser(Localiser):
    """Raw fixes (held between fixes) and the raw compass heading."""

    mode = "gps"

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg)
        self.xy: tuple[float, float] | None = None

    def update(self, s: Sensors, noise_factor: float = 1.0,
               motion: tuple[float, float] | None = None) -> Pose | None:
        """Last fix, this tick's compass."""
        if s.gps is not None:
            self.xy = (s.gps[0], s.gps[1])
        if self.xy is None:
            return None
        return Pose(self.xy[0], self.xy[1], float(wrap_angle(s.compass)))


class TruthLocaliser(Localiser):
    """Oracle (upper bound only): the true pose the world sends in truth mode."""

    mode = "truth"

    def update(self, s: Sensors, noise_factor: float = 1.0,
               motion: tuple[float, float] | None = None) -> Pose | None:
        """The true pose of this tick, or None if the world did not send it."""
        if s.truth is None:
            return None
        return Pose(s.truth[0], s.truth[1], float(wrap_angle(s.truth[2])))


def make_localiser(cfg: Config, rng: np.random.Generator) -> Localiser:
    """The localiser of ``cfg.run.localisation``; ``rng`` feeds the particle filter."""
    mode = cfg.run.localisation
    if mode == "pf":
        return PFLocaliser(cfg, rng)
    if mode == "odometry":
        return OdometryLocaliser(cfg)
    if mode == "gps":
        return GPSLocaliser(cfg)
    if mode == "truth":
        return TruthLocaliser(cfg)
    return NoLocaliser(cfg)
