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

from rant.config import ConfigError, SensorSection
from world.geometry import ray_box_local, ray_circle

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


def _fold(t: np.ndarray, rows: np.ndarray, dist: np.ndarray) -> None:
    """``t[rows[p]] = min(t[rows[p]], dist[p])`` for sorted ``rows``, in place."""
    first = np.flatnonzero(np.concatenate(([True], rows[1:] != rows[:-1])))
    r = rows[first]
    t[r] = np.minimum(t[r], np.minimum.reduceat(dist, first, axis=0))


class RayCaster:
    """Vectorised IR casts against the arena walls, static circles and the robots' boxes.

    Walls are taken as the inside of the square ``[-half, half]^2`` (their inner faces),
    exact for rays starting inside the arena. Circles and robots are cast only when some
    robot is close enough to see one; robot boxes as one dense (rays x robots) table up to
    ``dense_max`` robots, beyond that as a list of close pairs folded in by ``reduceat``.
    Few numpy calls per tick matter more than array sizes at swarm sizes of tens.
    """

    def __init__(self, layout: IRLayout, half_size: float, circles: np.ndarray,
                 half_length: float, half_width: float, dense_max: int) -> None:
        """``circles`` rows (x, y, r), m; robot body boxes of the given half sizes."""
        self.layout = layout
        self.half = half_size
        circles = circles.reshape(-1, 3)
        self.cx, self.cy, self.cr = (circles[:, k] for k in range(3))
        self.cz = self.cx + 1j * self.cy
        self.mount = layout.fwd + 1j * layout.left
        self.heading = np.exp(1j * layout.bearing)
        self.hl = half_length
        self.hw = half_width
        self.dense_max = dense_max
        self.range_m = layout.range_m
        # Farthest a ray can reach from its robot's centre; beyond it a shape is unseen.
        reach = float(np.hypot(layout.fwd, layout.left).max() + layout.range_m.max())
        self.circle_r2 = (reach + self.cr) ** 2
        self.robot_r2 = (reach + math.hypot(half_length, half_width)) ** 2
        self._masks: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._halves: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.cx_col = self.cx[:, None]
        self.cy_col = self.cy[:, None]
        self.cr2_col = (self.cr * self.cr)[:, None]

    def _mask(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tables for ``n`` robots: off-diagonal pairs, own-box exits and squared reaches.

        ``own`` is laid out (box, ray), (n, 16n), -inf where the ray is the box's own robot's:
        its exit distance is forced below every entry, so the ray misses its own body.
        ``reach`` holds the squared reach of each circle, then of each robot, (k + n,).
        """
        if n not in self._masks:
            eye = np.eye(n, dtype=bool)
            own = np.where(np.repeat(eye, IR_COUNT, axis=1), -np.inf, np.inf)
            reach = np.concatenate((self.circle_r2, np.full(n, self.robot_r2)))
            self._masks[n] = (~eye, own, reach)
        return self._masks[n]

    def _half_sizes(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """``(-hl, -hw, -hl, ...)`` and ``(hl, hw, hl, ...)`` of length 2m, for m rays."""
        if m not in self._halves:
            h = np.tile((self.hl, self.hw), m)
            self._halves[m] = (-h, h)
        return self._halves[m]

    def _slab(self, lo: np.ndarray, lu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry and exit distances of rays in box frames (complex origin lo, direction lu).

        The slab test of :func:`world.geometry.ray_box_local`, element for element, with x
        and y interleaved (a complex array viewed as floats) so each step is one numpy call.
        Returns (entry clipped at 0, exit), both of ``lo``'s shape.
        """
        lov = lo.view(np.float64)
        neg, pos = self._half_sizes(lov.shape[-1] // 2)
        inv = 1.0 / lu.view(np.float64)  # +-inf for an axis-parallel ray
        a = (neg - lov) * inv
        b = (pos - lov) * inv
        lo_t = np.minimum(a, b)
        hi_t = np.maximum(a, b)
        t = np.maximum(np.maximum(lo_t[..., 0::2], lo_t[..., 1::2]), 0.0)
        return t, np.minimum(hi_t[..., 0::2], hi_t[..., 1::2])

    def _circles(self, ov: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Nearest circle along every ray, (16n,); rays as interleaved (x, y) floats (n, 32).

        :func:`world.geometry.ray_circle` element for element, on a (circles, rays) table
        reduced along its first axis, the fast direction. Its own function, so its large
        temporaries are freed before the robots' tables are built.
        """
        ox = ov[:, 0::2].reshape(1, -1)
        oy = ov[:, 1::2].reshape(1, -1)
        dx = uv[:, 0::2].reshape(1, -1)
        dy = uv[:, 1::2].reshape(1, -1)
        fx = ox - self.cx_col
        fy = oy - self.cy_col
        b = fx * dx + fy * dy
        c = fx * fx + fy * fy - self.cr2_col
        disc = b * b - c
        root = np.sqrt(np.maximum(disc, 0.0))
        t = np.where(c <= 0.0, 0.0, -b - root)
        d = np.where((disc > 0.0) & (t >= 0.0), t, np.inf)  # a grazing ray misses
        return np.minimum.reduce(d, axis=0)

    def _boxes_dense(self, o: np.ndarray, u: np.ndarray, z: np.ndarray, e: np.ndarray,
                     own: np.ndarray) -> np.ndarray:
        """Nearest other robot's box along every ray, (16n,): all (ray, box) pairs."""
        ec = e.conj()
        lo = (o.reshape(-1, 1) - z) * ec  # every ray in every robot's box frame (16n, n)
        lu = u.reshape(-1, 1) * ec
        t_in, t_out = self._slab(lo, lu)
        # (boxes, rays), contiguous, so the minimum runs along the first axis.
        t_in = t_in.T.copy()
        t_out = np.minimum(t_out.T, own)
        return np.minimum.reduce(np.where(t_out >= t_in, t_in, np.inf), axis=0)

    def _cast_pairs(self, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """:meth:`cast` for more than ``dense_max`` robots: robots' boxes as close pairs.

        At these sizes memory traffic, not the number of numpy calls, sets the cost; x and
        y as separate strided views and per-call temporaries measured fastest.
        """
        n = len(x)
        z = x + 1j * y
        e = np.exp(1j * phi)
        e1 = e[:, None]
        o = z[:, None] + e1 * self.mount  # ray origins (n, 16)
        u = e1 * self.heading  # unit directions (n, 16)
        ox, oy, dx, dy = o.real, o.imag, u.real, u.imag
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.maximum(np.minimum((np.copysign(self.half, dx) - ox) / dx,
                                      (np.copysign(self.half, dy) - oy) / dy), 0.0)
        if len(self.cx):
            f = z[:, None] - self.cz
            if (f.real * f.real + f.imag * f.imag < self.circle_r2).any():
                d = ray_circle(ox.reshape(-1, 1), oy.reshape(-1, 1), dx.reshape(-1, 1),
                               dy.reshape(-1, 1), self.cx, self.cy, self.cr)
                t = np.minimum(t, d.min(axis=1).reshape(n, IR_COUNT))
        f = z[:, None] - z
        near = (f.real * f.real + f.imag * f.imag < self.robot_r2) & self._mask(n)[0]
        i, j = np.nonzero(near)
        if len(i):
            ec = e[j, None].conj()
            lo = (o[i] - z[j, None]) * ec
            lu = u[i] * ec
            _fold(t, i, ray_box_local(lo.real, lo.imag, lu.real, lu.imag, self.hl, self.hw))
        return np.where(t < self.range_m, t, np.inf)

    @np.errstate(divide="ignore", invalid="ignore")
    def cast(self, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Distance (m) seen by each ray, (n, 16); inf where nothing is within its range.

        Points and directions are complex numbers, so a rotation is one numpy call. The
        complex products keep their array shapes: numpy may fuse a complex multiply (FMA)
        depending on layout, and the results must not change in the last bit.
        """
        n = len(x)
        if n > self.dense_max:
            return self._cast_pairs(x, y, phi)
        z = x + 1j * y
        e = np.exp(1j * phi)
        e1 = e[:, None]
        o = z[:, None] + e1 * self.mount  # ray origins (n, 16)
        u = e1 * self.heading  # unit directions (n, 16)
        ov = o.view(np.float64)  # (n, 32): x, y interleaved
        uv = u.view(np.float64)
        w = (np.copysign(self.half, uv) - ov) / uv
        t = np.maximum(np.minimum(w[:, 0::2], w[:, 1::2]), 0.0)
        # One distance table from every robot to every circle and robot: which are in reach.
        _, own, reach = self._mask(n)
        f = z[:, None] - np.concatenate((self.cz, z))
        near = f.real * f.real + f.imag * f.imag < reach
        k = len(self.cx)
        if k and np.count_nonzero(near[:, :k]):
            t = np.minimum(t, self._circles(ov, uv).reshape(n, IR_COUNT))
        # The diagonal is each robot itself.
        if n > 1 and np.count_nonzero(near[:, k:]) > n:
            d = self._boxes_dense(o, u, z, e, own)
            t = np.minimum(t, d.reshape(n, IR_COUNT))
        return np.where(t < self.range_m, t, np.inf)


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
    """Noisy IR counts from ray distances (n, 16); exactly 0 where nothing is in range."""
    noise = rng.standard_normal(dist.shape)
    frac = 1.0 - dist / layout.range_m  # -inf where nothing is seen
    seen = frac > 0.0
    frac = np.maximum(frac, 0.0)
    if s.ir_response_exponent != 1.0:
        frac = frac ** s.ir_response_exponent
    val = s.ir_max_value * frac + (s.ir_noise_sigma * seen) * noise
    return np.minimum(np.maximum(val, 0.0), s.ir_max_value)


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def compass_readings(theta: np.ndarray, s: SensorSection, rng: np.random.Generator) -> np.ndarray:
    """Heading (paper convention) plus N(0, compass_sigma^2), wrapped; one per robot."""
    return wrap_angle(theta + s.compass_sigma_rad * rng.standard_normal(len(theta)))


def gps_readings(x: np.ndarray, y: np.ndarray, s: SensorSection, rng: np.random.Generator,
                 dropout_rng: np.random.Generator) -> list[tuple[float, float] | None]:
    """Position plus N(0, gps_sigma^2) per axis; None where the fix drops out."""
    e = s.gps_sigma_m * rng.standard_normal((len(x), 2))
    lost = dropout_rng.random(len(x)) < s.gps_dropout
    gx = (x + e[:, 0]).tolist()
    gy = (y + e[:, 1]).tolist()
    return [None if lost[k] else (gx[k], gy[k]) for k in range(len(x))]
