"""Sensor models: sixteen Koala-like IR rays (vectorised and per-ray reference), GPS, compass.

IR: each sensor ``ds0..ds15`` is a ray from a mount point on the body box, in a fixed
direction in the body frame (layout in ``world.sensors.ir_layout``, numbered as on the
Koala: front-right, right side, rear, left side, front-left). Its reading falls
monotonically from ``ir_max_value`` at contact to 0 at its range:
``value = max * (1 - d / range) ** ir_response_exponent`` for ``d < range``, else 0;
Gaussian noise is added to readings that see something, clipped to ``[0, max]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from rant.core.config import ConfigError, SensorSection
from world.raykernel import cast_rays, ir_counts

IR_COUNT = 16


@dataclass(frozen=True)
class IRLayout:
    """Mount points (m, body frame: fwd, left), bearings (rad CCW from forward), ranges (m)."""

    fwd: np.ndarray
    left: np.ndarray
    bearing: np.ndarray
    range_m: np.ndarray

    @classmethod
    def from_config(cls, s: SensorSection) -> IRLayout:
        """Layout from the config table, corner sensors given the shorter range."""
        if len(s.ir_layout) != IR_COUNT:
            raise ConfigError(f"'world.sensors.ir_layout' needs {IR_COUNT} rows, "
                              f"got {len(s.ir_layout)}")
        rows = np.array(s.ir_layout, dtype=float)
        rng = np.full(IR_COUNT, s.ir_range_m)
        for k in s.ir_corner:
            if not 0 <= k < IR_COUNT:
                raise ConfigError(f"'world.sensors.ir_corner' index {k} out of range")
            rng[k] = s.ir_corner_range_m
        return cls(rows[:, 0], rows[:, 1], rows[:, 2], rng)


def ir_response(dist: np.ndarray, range_m: np.ndarray | float, max_value: float,
                exponent: float) -> np.ndarray:
    """Noise-free reading at distance ``dist`` (m): max at contact, 0 at and beyond range."""
    frac = np.clip(1.0 - np.asarray(dist) / range_m, 0.0, 1.0)
    return max_value * frac ** exponent


def ir_distance(value: np.ndarray, range_m: np.ndarray | float, max_value: float,
                exponent: float) -> np.ndarray:
    """Inverse of :func:`ir_response`: distance (m) for a reading; range for a 0 reading."""
    frac = np.clip(np.asarray(value) / max_value, 0.0, 1.0) ** (1.0 / exponent)
    return (1.0 - frac) * range_m


def ray_frames(x: np.ndarray, y: np.ndarray, phi: np.ndarray,
               layout: IRLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World origins and unit directions of every robot's rays, each (n, 16); phi pymunk angle."""
    c = np.cos(phi)[:, None]
    s = np.sin(phi)[:, None]
    ox = x[:, None] + c * layout.fwd - s * layout.left
    oy = y[:, None] + s * layout.fwd + c * layout.left
    a = phi[:, None] + layout.bearing
    return ox, oy, np.cos(a), np.sin(a)


class RayCaster:
    """Every robot's IR rays against the arena walls, static circles and the robots' boxes.

    Walls are taken as the inside of the square ``[-half, half]^2`` (their inner faces),
    exact for rays starting inside the arena. The cast is the compiled loop of
    :mod:`world.raykernel`, a shape tested only against robots within reach of it.
    """

    def __init__(self, layout: IRLayout, half_size: float, circles: np.ndarray,
                 half_length: float, half_width: float) -> None:
        """``circles`` rows (x, y, r), m; robot body boxes of the given half sizes."""
        self.half = float(half_size)
        circles = np.ascontiguousarray(circles.reshape(-1, 3), dtype=float)
        self.cx, self.cy, self.cr = (circles[:, k].copy() for k in range(3))
        self.cr2 = self.cr * self.cr
        mount = layout.fwd + 1j * layout.left
        heading = np.exp(1j * layout.bearing)
        self.mount_r, self.mount_i = mount.real.copy(), mount.imag.copy()
        self.head_r, self.head_i = heading.real.copy(), heading.imag.copy()
        self.hl = float(half_length)
        self.hw = float(half_width)
        self.range_m = np.ascontiguousarray(layout.range_m, dtype=float)
        # Farthest a ray can reach from its robot's centre; beyond it a shape is unseen.
        reach = float(np.hypot(layout.fwd, layout.left).max() + layout.range_m.max())
        self.circle_r2 = (reach + self.cr) ** 2
        self.robot_r2 = float((reach + math.hypot(half_length, half_width)) ** 2)

    def cast(self, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Distance (m) seen by each ray, (n, 16); inf where nothing is within its range.

        ``phi`` is pymunk's angle; the heading ``exp(i phi)`` is one numpy call.
        """
        e = np.exp(1j * phi)
        out = np.empty((len(x), IR_COUNT))
        cast_rays(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float),
                  e.real.copy(), e.imag.copy(), self.mount_r, self.mount_i, self.head_r,
                  self.head_i, self.range_m, self.half, self.cx, self.cy, self.cr2,
                  self.circle_r2, self.robot_r2, self.hl, self.hw, out)
        return out


def cast_reference(space: pymunk.Space, x: np.ndarray, y: np.ndarray, phi: np.ndarray,
                   layout: IRLayout, groups: list[int]) -> np.ndarray:
    """Plain per-ray cast with pymunk's segment query (own body excluded by shape group)."""
    ox, oy, dx, dy = ray_frames(x, y, phi, layout)
    out = np.full(ox.shape, np.inf)
    for i in range(ox.shape[0]):
        filt = pymunk.ShapeFilter(group=groups[i])
        for k in range(IR_COUNT):
            rk = float(layout.range_m[k])
            start = (float(ox[i, k]), float(oy[i, k]))
            end = (start[0] + rk * float(dx[i, k]), start[1] + rk * float(dy[i, k]))
            hit = space.segment_query_first(start, end, 0.0, filt)
            if hit is not None and hit.alpha * rk < rk:
                out[i, k] = hit.alpha * rk
    return out


def ir_readings(dist: np.ndarray, layout: IRLayout, s: SensorSection,
                rng: np.random.Generator) -> np.ndarray:
    """Noisy IR counts from ray distances (n, 16); exactly 0 where nothing is in range.

    One compiled call (:func:`world.raykernel.ir_counts`), the bits of
    :func:`ir_counts_numpy`."""
    noise = rng.standard_normal(dist.shape)
    out = np.empty(dist.shape)
    ir_counts(np.ascontiguousarray(dist, dtype=float), noise, layout.range_m,
              float(s.ir_response_exponent), float(s.ir_max_value), float(s.ir_noise_sigma),
              out)
    return out


def ir_counts_numpy(dist: np.ndarray, noise: np.ndarray, layout: IRLayout,
                    s: SensorSection) -> np.ndarray:
    """The reference of :func:`ir_readings`' counts, given the noise draws, in numpy."""
    frac = 1.0 - dist / layout.range_m  # -inf where nothing is seen
    seen = frac > 0.0
    frac = np.maximum(frac, 0.0)
    if s.ir_response_exponent != 1.0:
        frac = frac ** s.ir_response_exponent
    val = s.ir_max_value * frac + (s.ir_noise_sigma * seen) * noise
    return np.minimum(np.maximum(val, 0.0), s.ir_max_value)


def gps_lost(u: np.ndarray, was_lost: np.ndarray, s: SensorSection) -> np.ndarray:
    """Which fixes are lost now, from one uniform draw ``u`` per robot.

    Independent per fix when ``gps_outage_mean_s`` is 0. Otherwise a two-state (Gilbert)
    chain per robot: an outage ends with probability 1 / L a fix (L fixes = outage_mean_s /
    gps_period_s, at least 1) and starts with p / (1 - p) / L, so outages last L fixes on
    average and the long-run fraction lost is still ``gps_dropout`` = p.
    """
    p = s.gps_dropout
    if s.gps_outage_mean_s == 0 or p == 0:
        return u < p
    fixes = max(1.0, s.gps_outage_mean_s / s.gps_period_s)
    end = 1.0 / fixes
    start = min(1.0, p / (1.0 - p) * end)
    return np.where(was_lost, u >= end, u < start)


def gps_readings(x: np.ndarray, y: np.ndarray, s: SensorSection, rng: np.random.Generator,
                 dropout_rng: np.random.Generator, was_lost: np.ndarray | None = None
                 ) -> list[tuple[float, float] | None]:
    """Position plus N(0, gps_sigma^2) per axis; None where the fix drops out.

    ``was_lost`` (per robot, updated in place) carries the outage state between fixes.
    """
    e = s.gps_sigma_m * rng.standard_normal((len(x), 2))
    prev = np.zeros(len(x), dtype=bool) if was_lost is None else was_lost
    lost = gps_lost(dropout_rng.random(len(x)), prev, s)
    if was_lost is not None:
        was_lost[:] = lost
    gx = (x + e[:, 0]).tolist()
    gy = (y + e[:, 1]).tolist()
    return [None if lost[k] else (gx[k], gy[k]) for k in range(len(x))]
