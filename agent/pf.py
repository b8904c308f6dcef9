"""Particle filter for one robot's pose (x, y, theta), paper section III-B.

Heading convention of the paper: theta is measured from +y towards +x, so a forward
move ``d`` gives ``x += d sin theta``, ``y += d cos theta``. The filter fuses wheel
odometry (predict), GPS fixes and compass headings (update), estimates by weighted mean
(circular for heading) and resamples systematically when ``N_eff < alpha N``. Every
random draw comes from the generator handed to it; weights are kept in log space so
they never underflow, and a fix that no particle can explain re-initialises the cloud.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent.resample import systematic_resample
from rant.core.angles import wrap_angle
from rant.core.config import PFSection


@dataclass(frozen=True)
class Pose:
    """A pose estimate in the paper's frame: metres, and radians from +y towards +x."""

    x: float
    y: float
    theta: float


class ParticleFilter:
    """N weighted pose hypotheses; predict from odometry, update from GPS and compass."""

    def __init__(self, params: PFSection, rng: np.random.Generator) -> None:
        self.p = params
        self.rng = rng
        self.n = params.particles
        self.state = np.zeros((3, self.n))  # rows x, y, theta: contiguous for speed
        self.log_w = np.full(self.n, -np.log(self.n))
        self._w = np.full(self.n, 1.0 / self.n)
        self.initialised = False
        self.resamples = 0
        self.reinits = 0

    @property
    def particles(self) -> NDArray[np.float64]:
        """The cloud as an (N, 3) view, rows (x, y, theta)."""
        return self.state.T

    @particles.setter
    def particles(self, value: NDArray[np.float64]) -> None:
        self.state = np.ascontiguousarray(np.asarray(value, dtype=np.float64).T)

    def _uniform(self) -> None:
        self.log_w[:] = -np.log(self.n)
        self._w[:] = 1.0 / self.n

    # ------------------------------------------------------------------ lifecycle

    def initialise(self, gps: tuple[float, float], heading: float) -> None:
        """Gaussian cloud around the first GPS fix and compass heading, uniform weights."""
        self.state[0] = gps[0] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self.state[1] = gps[1] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self.state[2] = wrap_angle(
            heading + self.rng.normal(0.0, self.p.init_sigma_theta_rad, self.n))
        self._uniform()
        self.initialised = True

    def _reinit_position(self, gps: tuple[float, float]) -> None:
        """Scatter positions around ``gps`` again (headings kept): the cloud lost the robot."""
        self.state[0] = gps[0] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self.state[1] = gps[1] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self._uniform()
        self.reinits += 1

    # ------------------------------------------------------------------ predict

    def predict(self, d: float, dtheta: float, noise_factor: float = 1.0) -> None:
        """Motion model: theta' = theta + dtheta + N, then move ``d`` along theta' plus N.

        Noise grows with |d| and |dtheta| (slip, unmodelled dynamics), scaled by weather.
        """
        p = self.p
        ad, adt = abs(d), abs(dtheta)
        sigma_t = noise_factor * (p.motion_k_theta * adt + p.motion_k_theta_per_m * ad
                                  + p.motion_floor_theta_rad)
        sigma_d = noise_factor * (p.motion_k_d * ad + p.motion_floor_xy_m)
        noise = self.rng.standard_normal((3, self.n))
        st = self.state
        theta = st[2] + dtheta + sigma_t * noise[0]
        st[0] += d * np.sin(theta) + sigma_d * noise[1]
        st[1] += d * np.cos(theta) + sigma_d * noise[2]
        st[2] = wrap_angle(theta)

    # ------------------------------------------------------------------ update

    def update(self, gps: tuple[float, float] | None, heading: float | None) -> None:
        """Multiply weights by the GPS and heading likelihoods that are present this tick."""
        p = self.p
        if gps is not None:
            dx = self.state[0] - gps[0]
            dy = self.state[1] - gps[1]
            d2 = (dx * dx + dy * dy) / (p.gps_sigma_m * p.gps_sigma_m)
            if float(np.min(d2)) > p.reinit_gate_sigma ** 2:
                self._reinit_position(gps)
                d2 = np.zeros(self.n)
            self.log_w -= 0.5 * d2
        if heading is not None:
            e = wrap_angle(self.state[2] - heading) / p.heading_sigma_rad
            self.log_w -= 0.5 * e * e
        self._normalise(gps)

    def _normalise(self, gps: tuple[float, float] | None) -> None:
        """Renormalise log weights; on NaN or collapse fall back to GPS or uniform weights."""
        top = float(np.max(self.log_w))  # NaN if any weight is NaN
        if not np.isfinite(top) or not np.isfinite(self.state.sum()):
            self._recover(gps)
            return
        w = np.exp(self.log_w - top)
        total = float(w.sum())
        self.log_w -= top + np.log(total)
        self._w = w / total

    def _recover(self, gps: tuple[float, float] | None) -> None:
        """Weights or particles became unusable: restart from GPS, else from the cloud mean."""
        ok = np.isfinite(self.particles).all(axis=1)
        if gps is not None or not ok.any():
            centre = gps if gps is not None else (0.0, 0.0)
            heading = float(np.arctan2(np.mean(np.sin(self.particles[ok, 2])),
                                       np.mean(np.cos(self.particles[ok, 2])))) if ok.any() else 0.0
            self.initialise(centre, heading)
        else:
            good = self.particles[ok]
            self.particles = good[self.rng.integers(0, good.shape[0], self.n)]
            self._uniform()
        self.reinits += 1

    # ------------------------------------------------------------------ resample

    @property
    def weights(self) -> NDArray[np.float64]:
        """Normalised weights (sum 1)."""
        return self._w

    def neff(self) -> float:
        """Effective particle count 1 / sum w^2, between 1 and N."""
        w = self.weights
        return float(1.0 / np.sum(w * w))

    def maybe_resample(self) -> bool:
        """Systematic resampling when N_eff < alpha N; True if it resampled."""
        if self.neff() >= self.p.alpha * self.n:
            return False
        idx = systematic_resample(self.weights, self.rng)
        self.state = self.state[:, idx]
        self._uniform()
        self.resamples += 1
        return True

    # ------------------------------------------------------------------ estimate

    def estimate(self) -> Pose:
        """Weighted mean position and circular weighted mean heading."""
        w, st = self._w, self.state
        x = float(w @ st[0])
        y = float(w @ st[1])
        s = float(w @ np.sin(st[2]))
        c = float(w @ np.cos(st[2]))
        return Pose(x, y, float(np.arctan2(s, c)))

    def step(self, d: float, dtheta: float, gps: tuple[float, float] | None,
             heading: float | None, noise_factor: float = 1.0) -> Pose:
        """One control cycle: predict, update, resample if needed; returns the estimate."""
        self.predict(d, dtheta, noise_factor)
        self.update(gps, heading)
        self.maybe_resample()
        return self.estimate()
