"""Systematic resampler: valid indices, counts within one of N*w, equal to filterpy's."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.monte_carlo import systematic_resample as filterpy_systematic
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from agent.resample import systematic_indices, systematic_resample

weights_st = arrays(np.float64, st.integers(1, 300),
                    elements=st.floats(0.0, 1e3, allow_nan=False, allow_infinity=False))


def _normalised(w: np.ndarray) -> np.ndarray:
    assume(w.sum() > 1e-9)
    return w / w.sum()


@settings(max_examples=100, deadline=None)
@given(weights_st, st.floats(0.0, 1.0, exclude_max=True))
def test_indices_valid_and_sorted(w: np.ndarray, u: float) -> None:
    """Every index is in range, the output is sorted and zero-weight particles never survive."""
    w = _normalised(w)
    idx = systematic_indices(w, u)
    assert idx.shape == w.shape
    assert idx.min() >= 0 and idx.max() < len(w)
    assert np.all(np.diff(idx) >= 0)
    assert np.all(w[idx] > 0)


@settings(max_examples=100, deadline=None)
@given(weights_st, st.floats(0.0, 1.0, exclude_max=True))
def test_counts_within_one_of_n_w(w: np.ndarray, u: float) -> None:
    """Systematic resampling copies particle j either floor(N w_j) or ceil(N w_j) times."""
    w = _normalised(w)
    n = len(w)
    counts = np.bincount(systematic_indices(w, u), minlength=n)
    assert np.all(np.abs(counts - n * w) < 1.0 + 1e-9)
    assert counts.sum() == n


@settings(max_examples=60, deadline=None)
@given(weights_st, st.integers(0, 2**32 - 1))
def test_equals_filterpy_for_the_same_offset(w: np.ndarray, seed: int) -> None:
    """Same offset u that filterpy draws from the (briefly seeded) global generator: same output."""
    w = _normalised(w)
    saved = np.random.get_state()
    try:
        np.random.seed(seed)
        try:
            expected = filterpy_systematic(w)
        except IndexError:  # filterpy's loop runs past the end when cumsum(w)[-1] < 1
            assume(False)
        np.random.seed(seed)
        u = np.random.random()
    finally:
        np.random.set_state(saved)
    np.testing.assert_array_equal(systematic_indices(w, u), expected)


def test_seeded_generator_reproduces_and_unnormalised_weights_accepted() -> None:
    """The same seed gives the same draw; weights need not sum to one."""
    w = np.array([1.0, 3.0, 0.0, 6.0])
    a = systematic_resample(w, np.random.default_rng(7))
    b = systematic_resample(w, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(systematic_indices(w, 0.5), [1, 1, 3, 3])


@pytest.mark.parametrize("bad", [[0.0, 0.0], [np.nan, 1.0], [np.inf, 1.0]])
def test_unusable_weights_raise(bad: list[float]) -> None:
    """All-zero or non-finite weights are refused, never resampled into garbage."""
    with pytest.raises(ValueError):
        systematic_indices(np.array(bad), 0.3)
