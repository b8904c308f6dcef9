"""The robot's private belief grid (paper III-A): visit counts and running means of richness.

A 40 x 40 window of 0.1 m cells, anchored on the robot's first pose estimate and kept
inside the arena. It is for offline inspection only (saved as ``.npz`` at the end of a
run); the controller does not read it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rant.core.files import npz_bytes, write_atomic


class BeliefGrid:
    """Counts ``c_ij`` and running means ``M_ij`` of the richness samples in a square window."""

    def __init__(self, cells: int, cell_m: float, arena_half_m: float) -> None:
        self.cells = cells
        self.cell_m = cell_m
        self.arena_half_m = arena_half_m
        self.counts = np.zeros((cells, cells), dtype=np.int64)
        self.means = np.zeros((cells, cells), dtype=np.float64)
        self.origin: tuple[float, float] | None = None  # (x_min, y_min) of the window, m
        self.outside = 0  # samples that fell outside the window

    def anchor(self, x: float, y: float) -> None:
        """Centre the window on (x, y), shifted so that it lies inside the arena."""
        span = self.cells * self.cell_m
        lo, hi = -self.arena_half_m, self.arena_half_m - span
        ox = float(np.clip(x - span / 2, lo, max(lo, hi)))
        oy = float(np.clip(y - span / 2, lo, max(lo, hi)))
        self.origin = (ox, oy)

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        """Grid index (row j from y, column i from x) of (x, y), or None outside the window."""
        if self.origin is None:
            return None
        i = int(np.floor((x - self.origin[0]) / self.cell_m))
        j = int(np.floor((y - self.origin[1]) / self.cell_m))
        if 0 <= i < self.cells and 0 <= j < self.cells:
            return j, i
        return None

    def add(self, x: float, y: float, r: float) -> bool:
        """Fold the sample ``r`` at (x, y) into its cell's running mean; False if outside."""
        if self.origin is None:
            self.anchor(x, y)
        ji = self.cell(x, y)
        if ji is None:
            self.outside += 1
            return False
        self.counts[ji] += 1
        self.means[ji] += (r - self.means[ji]) / self.counts[ji]
        return True

    def save(self, path: Path, **extra: np.ndarray) -> None:
        """Write counts, means, window origin and cell size (plus ``extra`` arrays) to .npz."""
        origin = np.array(self.origin if self.origin is not None else (np.nan, np.nan))
        # One dict typed Any: numpy's stub would match ``**extra`` against ``allow_pickle``.
        arrays: dict[str, Any] = {"counts": self.counts, "means": self.means,
                                  "origin_m": origin, "cell_m": np.array(self.cell_m),
                                  "outside": np.array(self.outside), **extra}
        # Same arrays, same bytes (no timestamps): the launching host can check an agent's
        # outputs sent over Zenoh against its own copy (rant.net.outputs).
        write_atomic(path, npz_bytes(arrays))
