"""rant.core.angles: the one angle wrap, on floats and arrays, bit for bit the same."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rant.core.angles import wrap_angle

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(finite)
def test_wrap_lands_in_half_open_range_and_keeps_direction(a: float) -> None:
    w = wrap_angle(a)
    assert isinstance(w, float)
    assert -math.pi <= w < math.pi
    # Same direction: sine and cosine agree (to the rounding of a + pi at this magnitude).
    tol = 1e-9 * max(1.0, abs(a))
    assert abs(math.sin(w) - math.sin(a)) <= tol
    assert abs(math.cos(w) - math.cos(a)) <= tol


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=1, max_size=50))
def test_float_path_and_array_path_give_the_same_bits(values: list[float]) -> None:
    arr = wrap_angle(np.array(values))
    one_by_one = np.array([wrap_angle(v) for v in values])
    assert arr.dtype == np.float64
    assert np.array_equal(arr.view(np.int64), one_by_one.view(np.int64))


def test_the_ends_of_the_range() -> None:
    assert wrap_angle(math.pi) == -math.pi  # pi itself is outside [-pi, pi)
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(0.5) == 0.5
    assert math.isclose(wrap_angle(2.5 * math.pi), 0.5 * math.pi)
    assert math.isclose(wrap_angle(-2.5 * math.pi), -0.5 * math.pi)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=-math.pi, max_value=math.pi, exclude_max=True))
def test_inside_the_range_it_moves_an_angle_by_rounding_at_most(a: float) -> None:
    # Within a rounding of pi, a + pi rounds up to 2 pi and the angle comes back as -pi:
    # the same direction, one turn away.
    shift = wrap_angle(a) - a
    assert abs(shift) <= 1e-15 or (a > 3.14 and abs(shift + 2 * math.pi) <= 1e-15)
