"""Pure ray-cast geometry against pymunk's own segment queries (the plain reference)."""

from __future__ import annotations

import math

import numpy as np
import pymunk
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from world.geometry import ray_box, ray_circle

coord = st.floats(-2.0, 2.0)
angle = st.floats(-math.pi, math.pi)
RANGE = 3.0  # m, length of the reference segment


SPACE = pymunk.Space(threaded=False)


def _pymunk_distance(shape: pymunk.Shape, o: tuple[float, float], a: float) -> float:
    """Distance to ``shape`` (on the shared space's static body) by pymunk's segment query."""
    SPACE.add(shape)
    try:
        end = (o[0] + RANGE * math.cos(a), o[1] + RANGE * math.sin(a))
        hit = SPACE.segment_query_first(o, end, 0.0, pymunk.ShapeFilter())
    finally:
        SPACE.remove(shape)
    return math.inf if hit is None else hit.alpha * RANGE


def _grazes_box(lx: float, ly: float, a: float, hx: float, hy: float) -> bool:
    """True if a ray from (lx, ly) at angle ``a`` (box frame) runs along an edge or through
    a corner of the box [-hx, hx] x [-hy, hy]: there hit or miss is a matter of rounding."""
    dx, dy = math.cos(a), math.sin(a)
    eps = 1e-9
    if (abs(dy) < eps and abs(abs(ly) - hy) < eps) or (abs(dx) < eps and abs(abs(lx) - hx) < eps):
        return True
    for cx in (-hx, hx):
        for cy in (-hy, hy):
            ahead = (cx - lx) * dx + (cy - ly) * dy
            if ahead >= 0 and abs((cx - lx) * dy - (cy - ly) * dx) < eps:
                return True
    return False


def _clip(t: float) -> float:
    return t if t < RANGE else math.inf


@settings(max_examples=100, deadline=None)
@given(ox=coord, oy=coord, a=angle, cx=coord, cy=coord, r=st.floats(0.05, 0.8))
def test_ray_circle_matches_pymunk(ox: float, oy: float, a: float, cx: float, cy: float,
                                   r: float) -> None:
    """Vectorised circle cast equals pymunk's query for rays starting outside the circle."""
    # A sensor inside a shape is not a state the world produces (the inside case has its
    # own test below); for grazing rays hit or miss is decided by rounding in either cast.
    assume(math.hypot(ox - cx, oy - cy) >= r + 1e-6)
    assume(abs(abs((cx - ox) * math.sin(a) - (cy - oy) * math.cos(a)) - r) >= 1e-9)
    ref = _pymunk_distance(pymunk.Circle(SPACE.static_body, r, (cx, cy)), (ox, oy), a)
    got = _clip(float(ray_circle(np.array(ox), np.array(oy), np.array(math.cos(a)),
                                 np.array(math.sin(a)), np.array(cx), np.array(cy),
                                 np.array(r))))
    assert math.isinf(ref) == math.isinf(got)
    if math.isfinite(ref):
        assert abs(ref - got) < 1e-7


@settings(max_examples=100, deadline=None)
@given(ox=coord, oy=coord, a=angle, bx=coord, by=coord, b=angle,
       hx=st.floats(0.05, 0.8), hy=st.floats(0.05, 0.8))
def test_ray_box_matches_pymunk(ox: float, oy: float, a: float, bx: float, by: float,
                                b: float, hx: float, hy: float) -> None:
    """Vectorised oriented-box cast equals pymunk's query on a Poly box."""
    cb, sb = math.cos(b), math.sin(b)
    lx = (ox - bx) * cb + (oy - by) * sb
    ly = (oy - by) * cb - (ox - bx) * sb
    assume(abs(lx) >= hx + 1e-6 or abs(ly) >= hy + 1e-6)  # ray starting inside the box
    assume(not _grazes_box(lx, ly, a - b, hx, hy))
    corners = [(sx * hx, sy * hy) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    verts = [(bx + u * cb - v * sb, by + u * sb + v * cb) for u, v in corners]
    ref = _pymunk_distance(pymunk.Poly(SPACE.static_body, verts), (ox, oy), a)
    got = _clip(float(ray_box(np.array(ox), np.array(oy), np.array(math.cos(a)),
                              np.array(math.sin(a)), np.array(bx), np.array(by),
                              np.array(cb), np.array(sb), np.array(hx), np.array(hy))))
    assert math.isinf(ref) == math.isinf(got), (ref, got)
    if math.isfinite(ref):
        assert abs(ref - got) < 1e-7


def test_axis_parallel_rays_hit_and_miss_boxes() -> None:
    """Direction components of exactly zero (infinite slabs) still give the right answer."""
    one = np.array(1.0)
    zero = np.array(0.0)
    box = (zero, zero, one, zero, np.array(0.5), np.array(0.5))
    hit = ray_box(np.array(-2.0), np.array(0.2), one, zero, *box)
    miss = ray_box(np.array(-2.0), np.array(0.7), one, zero, *box)
    up = ray_box(np.array(0.3), np.array(-3.0), zero, one, *box)
    assert float(hit) == 1.5
    assert math.isinf(float(miss))
    assert float(up) == 2.5


def test_ray_starting_inside_reads_zero_and_pointing_away_misses() -> None:
    """Touching a shape reads 0; a shape behind the ray is not seen."""
    inside = ray_circle(np.array(0.0), np.array(0.0), np.array(1.0), np.array(0.0),
                        np.array(0.1), np.array(0.0), np.array(0.5))
    behind = ray_circle(np.array(0.0), np.array(0.0), np.array(1.0), np.array(0.0),
                        np.array(-2.0), np.array(0.0), np.array(0.5))
    assert float(inside) == 0.0
    assert math.isinf(float(behind))
