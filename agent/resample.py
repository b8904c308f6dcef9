"""Seeded, vectorised systematic resampling for the particle filter.

Same algorithm as filterpy's ``systematic_resample`` (one uniform offset, N evenly spaced
positions, each mapped to the first cumulative weight above it), but it draws from a
``numpy.random.Generator`` handed in by the caller and runs as one ``searchsorted``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def systematic_positions(n: int, u: float) -> NDArray[np.float64]:
    """The ``n`` evenly spaced positions ``(u + k) / n`` in [0, 1) for offset ``u``."""
    return (u + np.arange(n, dtype=np.float64)) / n


_BELOW_ONE = float(np.nextafter(1.0, 0.0))  # the largest float below 1


def systematic_indices(weights: NDArray[np.float64], u: float) -> NDArray[np.intp]:
    """Indices chosen by systematic resampling of ``weights`` for the offset ``u`` in [0, 1).

    ``weights`` need not be normalised; they must be finite, non-negative and not all zero.
    """
    w = np.asarray(weights, dtype=np.float64)
    n = w.shape[0]
    cumulative = np.cumsum(w)
    total = cumulative[-1]
    if not np.isfinite(total) or total <= 0.0:
        raise ValueError("weights must be finite, non-negative and not all zero")
    cumulative /= total
    cumulative[-1] = 1.0  # round-off must never leave a position above the last bin
    # (n - 1 + u) / n rounds to 1.0 for u within an ulp of 1: kept below 1 so it falls in
    # the last bin of positive weight, never past the end (Hypothesis found w = [1, 0]).
    positions = np.minimum(systematic_positions(n, u), _BELOW_ONE)
    idx = np.searchsorted(cumulative, positions, side="right")
    return np.minimum(idx, n - 1)


def systematic_resample(weights: NDArray[np.float64],
                        rng: np.random.Generator) -> NDArray[np.intp]:
    """Systematic resampling of ``weights`` with the offset drawn from ``rng`` (seeded runs)."""
    return systematic_indices(weights, float(rng.random()))
