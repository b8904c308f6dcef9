"""The hidden richness field R_g and the grid geometry it lives on (paper II-A, III-A).

R_g is a 50 x 50 array indexed ``R[j, i]`` (row j is y, column i is x). It is the sum of
four Gaussian blobs, normalised to [0, 1], plus a small seeded perturbation. Blob cells,
the positives of every coverage metric, are the cells where the *noise-free* normalised
mixture exceeds ``supervisor.blob_threshold`` (docs/supervisor.md says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rant.core.config import Config

# Rejection sampling of blob centres gives up after this many draws (the defaults need
# a handful); reaching it means the config asks for an impossible layout.
_MAX_PLACEMENT_DRAWS = 10_000


@dataclass(frozen=True)
class Grid:
    """Square grid of ``n`` x ``n`` cells over the arena ``[-half, half]^2`` (metres)."""

    n: int
    half_size_m: float

    @property
    def cell_m(self) -> float:
        """Cell side in metres (0.2 m by default): the paper's Delta x = Delta y."""
        return 2.0 * self.half_size_m / self.n

    def index(self, x: float, y: float) -> tuple[int, int]:
        """World (x, y) in metres -> cell (i, j), clamped to the grid (i column, j row)."""
        i = math.floor((x + self.half_size_m) / self.cell_m)
        j = math.floor((y + self.half_size_m) / self.cell_m)
        return min(max(i, 0), self.n - 1), min(max(j, 0), self.n - 1)

    def center(self, i: int, j: int) -> tuple[float, float]:
        """World coordinates (m) of the centre of cell (i, j)."""
        return (-self.half_size_m + (i + 0.5) * self.cell_m,
                -self.half_size_m + (j + 0.5) * self.cell_m)

    def to_cells(self, x: float, y: float) -> tuple[float, float]:
        """Continuous cell coordinates of a world point: cell (i, j) centre maps to (i, j)."""
        return ((x + self.half_size_m) / self.cell_m - 0.5,
                (y + self.half_size_m) / self.cell_m - 0.5)

    def center_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates along x (columns) and y (rows), metres."""
        c = -self.half_size_m + (np.arange(self.n) + 0.5) * self.cell_m
        return c, c.copy()

    def disc(self, x: float, y: float, r: float) -> np.ndarray:
        """Boolean (n, n) mask of cells whose centre lies within ``r`` m of (x, y).

        A nanometre of slack keeps centres exactly on the circle inside despite rounding.
        """
        cx, cy = self.center_axes()
        d2 = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2
        return d2 <= (r + 1e-9) ** 2


def gradient(A: np.ndarray, i: int, j: int, cell_m: float) -> tuple[float, float]:
    """Central-difference gradient of ``A[j, i]`` per metre, indices clamped at the border.

    Exactly the paper's eqs: (A[j, i+1] - A[j, i-1]) / (2 dx), with i+-1 clamped to the
    grid, so a border cell gets half the one-sided difference.
    """
    n_rows, n_cols = A.shape
    ip, im = min(i + 1, n_cols - 1), max(i - 1, 0)
    jp, jm = min(j + 1, n_rows - 1), max(j - 1, 0)
    gx = (A[j, ip] - A[j, im]) / (2.0 * cell_m)
    gy = (A[jp, i] - A[jm, i]) / (2.0 * cell_m)
    return float(gx), float(gy)


def place_blobs(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """Blob centres (k, 2) in metres: from config, or drawn apart from each other and spawn."""
    s = cfg.supervisor
    if s.blob_centers_m:
        if len(s.blob_centers_m) != s.blob_count:
            raise ValueError(f"supervisor.blob_centers_m has {len(s.blob_centers_m)} centres "
                             f"but supervisor.blob_count is {s.blob_count}")
        return np.array(s.blob_centers_m, dtype=float)
    lim = cfg.world.arena.half_size_m - s.blob_wall_margin_m
    if lim <= 0:
        raise ValueError("supervisor.blob_wall_margin_m leaves no room for blobs")
    spawn = np.array(cfg.world.arena.spawn_center_m, dtype=float)
    centres: list[np.ndarray] = []
    for _ in range(_MAX_PLACEMENT_DRAWS):
        if len(centres) == s.blob_count:
            break
        c = rng.uniform(-lim, lim, size=2)
        if np.hypot(*(c - spawn)) < s.blob_spawn_clearance_m:
            continue
        if any(np.hypot(*(c - o)) < s.blob_min_separation_m for o in centres):
            continue
        centres.append(c)
    else:
        raise ValueError("cannot place supervisor.blob_count blobs with the configured "
                         "separation, spawn clearance and wall margin")
    return np.array(centres, dtype=float).reshape(s.blob_count, 2)


def mixture(grid: Grid, centres_m: np.ndarray, sigma_cells: float) -> np.ndarray:
    """Noise-free sum of Gaussian blobs on the grid, divided by its maximum (paper eq. 6)."""
    ii = np.arange(grid.n)[None, :]
    jj = np.arange(grid.n)[:, None]
    total = np.zeros((grid.n, grid.n))
    for x, y in centres_m:
        mu_i, mu_j = grid.to_cells(float(x), float(y))
        total += np.exp(-((ii - mu_i) ** 2 + (jj - mu_j) ** 2) / (2.0 * sigma_cells**2))
    peak = total.max()
    return total / peak if peak > 0 else total


def label_blobs(grid: Grid, mask: np.ndarray, centres_m: np.ndarray) -> np.ndarray:
    """Int (n, n): 0 off-blob, k+1 for a blob cell nearest blob k (for 'blobs detected')."""
    cx, cy = grid.center_axes()
    d2 = np.stack([(cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 for x, y in centres_m])
    labels = np.argmin(d2, axis=0) + 1 if len(centres_m) else np.zeros(mask.shape, int)
    return np.where(mask, labels, 0).astype(np.int32)


@dataclass(frozen=True)
class Field:
    """The supervisor's ground truth: R_g, blob mask and labels, blob centres (m)."""

    grid: Grid
    R: np.ndarray
    blob_mask: np.ndarray
    blob_labels: np.ndarray
    centres_m: np.ndarray

    def value(self, i: int, j: int) -> float:
        """R_g at cell (i, j) (column i, row j)."""
        return float(self.R[j, i])

    def grad(self, i: int, j: int) -> tuple[float, float]:
        """Central-difference gradient of R_g at cell (i, j), richness per metre."""
        return gradient(self.R, i, j, self.grid.cell_m)

    def arrays(self) -> dict[str, np.ndarray]:
        """R_g, blob mask, labels and centres as arrays (copies), for a checkpoint to record
        which field it was made with."""
        return {"R": self.R.copy(), "blob_mask": self.blob_mask.copy(),
                "blob_labels": self.blob_labels.copy(), "centres_m": self.centres_m.copy()}


def build_field(cfg: Config, placement_rng: np.random.Generator,
                noise_rng: np.random.Generator) -> Field:
    """Make R_g: place blobs, sum Gaussians, threshold the clean mixture, add seeded noise."""
    s = cfg.supervisor
    grid = Grid(s.grid_cells, cfg.world.arena.half_size_m)
    centres = place_blobs(cfg, placement_rng)
    clean = mixture(grid, centres, s.blob_sigma_cells)
    mask = clean > s.blob_threshold
    noise = noise_rng.normal(0.0, s.field_noise_sigma, size=clean.shape)
    R = np.clip(clean + noise, 0.0, 1.0)
    return Field(grid, R, mask, label_blobs(grid, mask, centres), centres)
