"""Pure numpy ray casts against circles and oriented boxes, kept apart from the engine.

All functions broadcast: pass ``(M, 1)`` rays against ``(K,)`` shapes for a dense table,
or equal-length arrays for a list of (ray, shape) pairs. Rays are unit directions; the
result is the distance along the ray to the first point of the shape's boundary at or
ahead of the origin, ``inf`` where the ray misses. A ray that starts inside a shape reads
0 (the sensor is touching it). The plain per-ray reference is pymunk's
``segment_query_first`` (see :mod:`world.sensors`); tests compare the two.
"""

from __future__ import annotations

import numpy as np


def ray_circle(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
               cx: np.ndarray, cy: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Distance along unit rays (o, d) to circles (c, r); inf where the ray misses."""
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    t = np.where(c <= 0.0, 0.0, -b - root)
    return np.where((disc > 0.0) & (t >= 0.0), t, np.inf)  # a grazing ray misses


def ray_box_local(lx: np.ndarray, ly: np.ndarray, ux: np.ndarray, uy: np.ndarray,
                  hx: float | np.ndarray, hy: float | np.ndarray) -> np.ndarray:
    """Slab test of rays already in a box's frame (origin l, unit direction u, half sizes h)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ix = 1.0 / ux  # +-inf for an axis-parallel ray: its slab is all or nothing
        iy = 1.0 / uy
        ax = (-hx - lx) * ix
        bx = (hx - lx) * ix
        ay = (-hy - ly) * iy
        by = (hy - ly) * iy
        t = np.maximum(np.maximum(np.minimum(ax, bx), np.minimum(ay, by)), 0.0)
        tmax = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
    return np.where(tmax >= t, t, np.inf)


def ray_box(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
            bx: np.ndarray, by: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray,
            hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
    """Distance along unit rays to boxes (centre b, axis angle cos/sin, half sizes h)."""
    px = ox - bx
    py = oy - by
    return ray_box_local(px * cos_b + py * sin_b, py * cos_b - px * sin_b,
                         dx * cos_b + dy * sin_b, dy * cos_b - dx * sin_b, hx, hy)
