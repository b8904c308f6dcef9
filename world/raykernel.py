"""Compiled IR ray cast (numba): every robot's rays against walls, circles and robot boxes.

At the swarm sizes of the paper (5-50 robots) a numpy cast's cost was set by the number of
numpy calls (1-4 us each on this machine), not by arithmetic, so the loop is compiled.
It uses plain IEEE arithmetic only (numba's default: no fastmath, so nothing fused or
reordered), which makes it bit for bit equal on any CPU to :func:`cast_rays_numpy`, the
same formulas vectorised with numpy and :mod:`world.geometry`, tested on every shape
(``tests/test_raykernel.py``); pymunk's per-ray query is the independent reference
(``world.sensors.cast_reference``, compared to 1e-9 m).

Geometry as :mod:`world.geometry`: walls are the inside faces of ``[-half, half]^2``; a ray
starting inside a circle or box reads 0; a grazing ray misses a circle. A shape is tested
only by robots whose centre is within reach of it, which cannot change a result: farther
shapes are out of every ray's range (the numpy cast tests every shape, and agrees).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from world.geometry import ray_box_local, ray_circle


@njit(inline="always")
def cmul_re(ar: float, ai: float, br: float, bi: float) -> float:
    """Real part of the complex product ``a * b``: ``ar * br - ai * bi``."""
    return ar * br - ai * bi


@njit(inline="always")
def cmul_im(ar: float, ai: float, br: float, bi: float) -> float:
    """Imaginary part of ``a * b``: ``ar * bi + ai * br``."""
    return ar * bi + ai * br


_F = types.float64
_V = types.float64[:]
_SIGNATURE = types.void(_V, _V, _V, _V, _V, _V, _V, _V, _V, _F, _V, _V, _V, _V, _F, _F, _F,
                        types.float64[:, ::1])


# One explicit signature: compiled once and cached next to this file (later processes load
# it in about 0.1 s); numpy's error model gives inf for x / 0, as the numpy cast did.
@njit(_SIGNATURE, cache=True, error_model="numpy", nogil=True)
def cast_rays(x: np.ndarray, y: np.ndarray, er: np.ndarray, ei: np.ndarray,
              mount_r: np.ndarray, mount_i: np.ndarray, head_r: np.ndarray,
              head_i: np.ndarray, range_m: np.ndarray, half: float, cx: np.ndarray,
              cy: np.ndarray, cr2: np.ndarray, circle_reach2: np.ndarray,
              robot_reach2: float, hl: float, hw: float, out: np.ndarray) -> None:
    """Fill ``out`` (n, k) with the distance (m) each ray sees, inf where nothing is in range.

    Robots at (x, y) with pymunk heading ``e = er + i ei`` (unit complex); ray k of a robot
    starts at ``z + e * mount[k]`` in direction ``e * head[k]`` with range ``range_m[k]``.
    Circles (cx, cy, squared radius cr2); robots are boxes of half sizes (hl, hw).
    """
    n = x.shape[0]
    rays = mount_r.shape[0]
    nc = cx.shape[0]
    near_c = np.empty(nc, dtype=np.bool_)
    near_r = np.empty(n, dtype=np.bool_)
    inf = np.inf
    for i in range(n):
        xi = x[i]
        yi = y[i]
        for c in range(nc):
            fx = xi - cx[c]
            fy = yi - cy[c]
            near_c[c] = fx * fx + fy * fy < circle_reach2[c]
        for j in range(n):
            fx = xi - x[j]
            fy = yi - y[j]
            near_r[j] = j != i and fx * fx + fy * fy < robot_reach2
        a = er[i]
        b = ei[i]
        for k in range(rays):
            ox = xi + cmul_re(a, b, mount_r[k], mount_i[k])
            oy = yi + cmul_im(a, b, mount_r[k], mount_i[k])
            dx = cmul_re(a, b, head_r[k], head_i[k])
            dy = cmul_im(a, b, head_r[k], head_i[k])
            t = np.maximum(np.minimum((np.copysign(half, dx) - ox) / dx,
                                      (np.copysign(half, dy) - oy) / dy), 0.0)
            for c in range(nc):
                if not near_c[c]:
                    continue
                fx = ox - cx[c]
                fy = oy - cy[c]
                bb = fx * dx + fy * dy
                cc = fx * fx + fy * fy - cr2[c]
                disc = bb * bb - cc
                root = np.sqrt(np.maximum(disc, 0.0))
                tc = 0.0 if cc <= 0.0 else -bb - root
                if disc > 0.0 and tc >= 0.0:
                    t = np.minimum(t, tc)
            for j in range(n):
                if not near_r[j]:
                    continue
                # Ray in box j's frame: (o - z_j) * conj(e_j) and u * conj(e_j).
                fx = ox - x[j]
                fy = oy - y[j]
                cj = er[j]
                sj = -ei[j]
                lx = cmul_re(fx, fy, cj, sj)
                ly = cmul_im(fx, fy, cj, sj)
                ux = cmul_re(dx, dy, cj, sj)
                uy = cmul_im(dx, dy, cj, sj)
                ix = 1.0 / ux
                iy = 1.0 / uy
                ax = (-hl - lx) * ix
                bx = (hl - lx) * ix
                ay = (-hw - ly) * iy
                by = (hw - ly) * iy
                t_in = np.maximum(np.maximum(np.minimum(ax, bx), np.minimum(ay, by)), 0.0)
                t_out = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
                if t_out >= t_in:
                    t = np.minimum(t, t_in)
            out[i, k] = t if t < range_m[k] else inf


def cast_rays_numpy(x: np.ndarray, y: np.ndarray, er: np.ndarray, ei: np.ndarray,
                    mount_r: np.ndarray, mount_i: np.ndarray, head_r: np.ndarray,
                    head_i: np.ndarray, range_m: np.ndarray, half: float, cx: np.ndarray,
                    cy: np.ndarray, cr: np.ndarray, hl: float, hw: float) -> np.ndarray:
    """:func:`cast_rays` in numpy (every shape, no reach gating), (n, k) distances;
    circles by radius ``cr`` (the kernel takes their squares).

    The reference the kernel must equal bit for bit: the same IEEE operations in the same
    order, with circles and boxes through :mod:`world.geometry`.
    """
    # Rays (n, k): origin z + e * mount, direction e * head, as real products.
    a, b = er[:, None], ei[:, None]
    ox = x[:, None] + (a * mount_r - b * mount_i)
    oy = y[:, None] + (a * mount_i + b * mount_r)
    dx = a * head_r - b * head_i
    dy = a * head_i + b * head_r
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.maximum(np.minimum((np.copysign(half, dx) - ox) / dx,
                                  (np.copysign(half, dy) - oy) / dy), 0.0)
    if cx.size:  # circles (n, k, c)
        tc = ray_circle(ox[..., None], oy[..., None], dx[..., None], dy[..., None], cx, cy,
                        cr)
        t = np.minimum(t, tc.min(axis=-1))
    # Boxes (n, k, j): the ray in box j's frame, (o - z_j) * conj(e_j) and d * conj(e_j).
    n = x.shape[0]
    if n > 1:
        fx = ox[..., None] - x
        fy = oy[..., None] - y
        cj, sj = er, -ei
        lx = fx * cj - fy * sj
        ly = fx * sj + fy * cj
        ux = dx[..., None] * cj - dy[..., None] * sj
        uy = dx[..., None] * sj + dy[..., None] * cj
        tb = ray_box_local(lx, ly, ux, uy, hl, hw)
        tb[np.arange(n), :, np.arange(n)] = np.inf  # a robot's rays skip its own box
        t = np.minimum(t, tb.min(axis=-1))
    return np.where(t < range_m, t, np.inf)


_IR_SIGNATURE = types.void(types.float64[:, ::1], types.float64[:, ::1], _V, _F, _F, _F,
                           types.float64[:, ::1])


@njit(_IR_SIGNATURE, cache=True, error_model="numpy", nogil=True)
def ir_counts(dist: np.ndarray, noise: np.ndarray, range_m: np.ndarray, exponent: float,
              max_value: float, sigma: float, out: np.ndarray) -> None:
    """IR counts from ray distances, (n, k): :func:`world.sensors.ir_counts_numpy` in one
    compiled call, numpy's operations in numpy's order (its maximum and minimum: NaN wins).

    ``f = 1 - dist / range``; ``seen = f > 0``; ``f = max(f, 0)`` (``f ** exponent`` unless
    it is 1; as numpy, ``f * f`` for 2 and ``sqrt(f)`` for 0.5);
    ``out = clip(max_value f + (sigma seen) noise, 0, max_value)``.
    """
    for i in range(dist.shape[0]):
        for k in range(dist.shape[1]):
            f = 1.0 - dist[i, k] / range_m[k]
            seen = 1.0 if f > 0.0 else 0.0
            if not (f >= 0.0) and f == f:
                f = 0.0
            if exponent == 2.0:  # numpy's fast paths of array ** scalar: square, sqrt
                f = f * f
            elif exponent == 0.5:
                f = math.sqrt(f)
            elif exponent != 1.0:
                f = f ** exponent
            val = max_value * f + (sigma * seen) * noise[i, k]
            if not (val >= 0.0) and val == val:
                val = 0.0
            if not (val <= max_value) and val == val:
                val = max_value
            out[i, k] = val
