"""Rough-terrain field: a seeded grid of patches, each scaling wheel slip where it lies.

The paper's Webots world uses an uneven terrain mesh; in 2-D physics we keep its effect on
motion: each square patch carries a multiplier (log-normal, mean 1, log-spread
``arena.terrain_roughness``) on the slip of a wheel driving over it.
"""

from __future__ import annotations

import numpy as np

from rant.core.config import ArenaSection


class TerrainField:
    """Per-patch slip multipliers over the arena, drawn once from the seed."""

    def __init__(self, arena: ArenaSection, rng: np.random.Generator) -> None:
        self.half = arena.half_size_m
        self.cells = arena.terrain_cells
        self.cell_m = 2.0 * self.half / self.cells
        s = arena.terrain_roughness
        z = rng.standard_normal((self.cells, self.cells))
        # Mean-one log-normal: rough patches slip more, smooth ones less, on average nominal.
        self.grid = np.exp(s * z - 0.5 * s * s)

    def multiplier(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Slip multiplier at positions (x, y) in m; points off the arena use the edge patch."""
        return self.multiplier_xy(np.stack((x, y), axis=1))

    def multiplier_xy(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`multiplier` of positions given as rows (x, y), (n, 2), as the sim keeps them."""
        ij = np.minimum(np.maximum(((xy + self.half) / self.cell_m).astype(np.intp), 0),
                        self.cells - 1)
        return self.grid[ij[:, 0], ij[:, 1]]
