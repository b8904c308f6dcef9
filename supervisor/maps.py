"""The supervisor's shared maps P, V, B, C over the grid (paper II-D, eqs. 4-5).

P is the pheromone (+1 per confirmed sample, times the evaporation factor every tick), V the
visited mask, B the blocked mask (union of confirmed hotspot discs), C the visit counts.
"""

from __future__ import annotations

import numpy as np

from rant.core.plain import Reader, State
from supervisor.field import Grid


class SharedMaps:
    """P (float), V (bool), B (bool), C (int) arrays indexed ``[j, i]`` like R_g."""

    def __init__(self, grid: Grid, evaporation: float) -> None:
        """Empty maps on ``grid``; ``evaporation`` is the per-tick pheromone factor."""
        shape = (grid.n, grid.n)
        self.grid = grid
        self.evaporation = evaporation
        self.P = np.zeros(shape, dtype=np.float64)
        self.V = np.zeros(shape, dtype=bool)
        self.B = np.zeros(shape, dtype=bool)
        self.C = np.zeros(shape, dtype=np.int64)

    def deposit(self, i: int, j: int) -> None:
        """Record one confirmed sample at cell (i, j): P += 1, C += 1, V = 1 (paper eq. 4)."""
        self.P[j, i] += 1.0
        self.C[j, i] += 1
        self.V[j, i] = True

    def evaporate(self) -> None:
        """One tick of pheromone decay: P <- evaporation * P (paper eq. 5)."""
        self.P *= self.evaporation

    def block(self, x: float, y: float, r: float) -> None:
        """Add the disc of radius ``r`` m around (x, y) m to B (cells by their centre)."""
        self.B |= self.grid.disc(x, y, r)

    def blocked(self, i: int, j: int) -> bool:
        """Whether cell (i, j) lies in a blocked disc."""
        return bool(self.B[j, i])

    @property
    def samples(self) -> int:
        """Confirmed samples so far (sum of C)."""
        return int(self.C.sum())

    def state(self) -> State:
        """The four maps as arrays (copies), for a checkpoint."""
        return {"P": self.P.copy(), "V": self.V.copy(), "B": self.B.copy(), "C": self.C.copy()}

    def restore(self, r: Reader) -> None:
        """Take the maps of :meth:`state`, checked against this grid's shape."""
        r.keys(("P", "V", "B", "C"))
        shape = (self.grid.n, self.grid.n)
        P = r.array("P", "f", shape)
        V = r.array("V", "b", shape)
        B = r.array("B", "b", shape)
        C = r.array("C", "i", shape)
        if not np.isfinite(P).all() or (P < 0).any():
            raise r.error("P", "pheromone must be finite and non-negative")
        if (C < 0).any() or not np.array_equal(V, C > 0):
            raise r.error("C", "visit counts must be non-negative, and V exactly C > 0")
        self.P, self.V, self.B, self.C = P.copy(), V.copy(), B.copy(), C.copy()
