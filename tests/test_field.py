"""Richness field: blob cell count, placement rules, grid mapping, gradient, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from rant.core.config import ConfigError, load_config
from rant.core.rng import stream
from supervisor.field import Grid, build_field, gradient

CFG = load_config()


def _field(seed: int, overrides: tuple[str, ...] = ()):
    cfg = load_config(overrides=overrides) if overrides else CFG
    return build_field(cfg, stream(seed, "supervisor", 0, "placement"),
                       stream(seed, "supervisor", 0, "field"))


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 17, 123])
def test_default_field_has_about_180_blob_cells(seed: int) -> None:
    """Paper IV: four blobs cover ~180 of 2500 cells; we allow 180 +- 15 (measured 175-193)."""
    f = _field(seed)
    n = int(f.blob_mask.sum())
    assert 165 <= n <= 195, n
    assert f.R.shape == (50, 50)
    assert f.R.min() >= 0.0 and f.R.max() <= 1.0
    assert f.R.max() > 0.95  # normalised: peaks reach 1 (up to clipped noise)
    # every blob has its own cells, about a quarter each
    counts = np.bincount(f.blob_labels.ravel(), minlength=5)[1:]
    assert counts.min() >= 35 and counts.max() <= 55


@pytest.mark.parametrize("seed", range(10))
def test_blob_placement_rules(seed: int) -> None:
    """Blobs apart from each other, from the spawn centre and from the walls."""
    s, a = CFG.supervisor, CFG.world.arena
    c = _field(seed).centres_m
    assert c.shape == (4, 2)
    spawn = np.array(a.spawn_center_m)
    assert np.all(np.hypot(*(c - spawn).T) >= s.blob_spawn_clearance_m)
    d = np.hypot(c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1])
    assert d[np.triu_indices(4, 1)].min() >= s.blob_min_separation_m
    assert np.abs(c).max() <= a.half_size_m - s.blob_wall_margin_m


def test_blob_centres_from_config_and_blob_cells_around_them() -> None:
    """Configured centres are used as is; blob cells lie around them."""
    centres = "supervisor.blob_centers_m=[[-3.0, 3.0], [3.0, 3.0], [-3.0, -1.0], [3.0, -1.0]]"
    f = _field(9, (centres,))
    assert f.centres_m.tolist() == [[-3.0, 3.0], [3.0, 3.0], [-3.0, -1.0], [3.0, -1.0]]
    i, j = f.grid.index(-3.0, 3.0)
    assert f.blob_mask[j, i] and f.blob_labels[j, i] == 1
    i, j = f.grid.index(0.0, 0.0)
    assert not f.blob_mask[j, i]
    with pytest.raises(ValueError, match="blob_count"):
        _field(9, ("supervisor.blob_centers_m=[[0.0, 0.0]]",))


def test_impossible_placement_and_bad_threshold_are_refused() -> None:
    """A layout that cannot fit, or a threshold outside (0, 1), is an error naming the key."""
    with pytest.raises(ValueError, match="blob_count"):
        _field(1, ("supervisor.blob_min_separation_m=20.0",))
    with pytest.raises(ConfigError, match=r"supervisor\.blob_threshold"):
        load_config(overrides=["supervisor.blob_threshold=1.5"])


def test_grid_index_mapping() -> None:
    """x -> column i, y -> row j, 0.2 m cells over [-5, 5], clamped outside the arena."""
    g = Grid(50, 5.0)
    assert g.cell_m == pytest.approx(0.2)
    assert g.index(-5.0, -5.0) == (0, 0)
    assert g.index(4.999, 4.999) == (49, 49)
    assert g.index(5.0, 5.0) == (49, 49)
    assert g.index(0.0, 0.0) == (25, 25)
    assert g.index(-0.01, 0.01) == (24, 25)
    assert g.index(1.0, -3.0) == (30, 10)
    assert g.index(-7.0, 12.0) == (0, 49)
    assert g.center(30, 10) == pytest.approx((1.1, -2.9))
    i, j = g.index(*g.center(7, 41))
    assert (i, j) == (7, 41)


def test_gradient_on_known_field() -> None:
    """A ramp R = a i + b j: central difference inside, half one-sided at the clamped border."""
    dx, a, b = 0.2, 0.01, -0.02
    jj, ii = np.mgrid[0:50, 0:50]
    R = a * ii + b * jj
    assert gradient(R, 10, 20, dx) == pytest.approx((a / dx, b / dx))
    assert gradient(R, 0, 20, dx) == pytest.approx((a / (2 * dx), b / dx))
    assert gradient(R, 49, 49, dx) == pytest.approx((a / (2 * dx), b / (2 * dx)))
    # x is columns, y is rows: a field that varies only along rows has no x gradient
    assert gradient(np.asarray(jj, float), 5, 5, dx) == pytest.approx((0.0, 1 / (2 * dx) * 2))


def test_gradient_points_up_the_blob() -> None:
    """On a real field the gradient beside a blob centre points towards it."""
    f = _field(3, ("supervisor.field_noise_sigma=0.0",))
    x, y = f.centres_m[0]
    i, j = f.grid.index(x + 0.5, y)
    gx, gy = f.grad(i, j)
    assert gx < -0.3 and abs(gy) < abs(gx)
    i, j = f.grid.index(x, y - 0.5)
    gx, gy = f.grad(i, j)
    assert gy > 0.3 and abs(gx) < abs(gy)


def test_field_is_deterministic_per_seed() -> None:
    """Same seed -> identical field; another seed -> another field."""
    a, b, c = _field(11), _field(11), _field(12)
    assert np.array_equal(a.R, b.R) and np.array_equal(a.centres_m, b.centres_m)
    assert not np.array_equal(a.centres_m, c.centres_m)
