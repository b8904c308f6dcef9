"""Figures from a synthetic run folder: every PNG exists, has a sane size and is not blank."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.image import imread
from synthetic_run import write_run

from rant.analysis import figures
from rant.analysis.rundata import load_run, localisation_error


def _assert_png(path: Path, min_px: int = 300) -> None:
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] >= min_px and img.shape[1] >= min_px, img.shape
    rgb = img[..., :3]
    assert rgb.std() > 0.02, f"{path.name} looks blank"
    # more than a handful of distinct colours: something was drawn, not just axes
    q = (rgb * 255).astype(np.uint32)
    packed = (q[..., 0] << 16) | (q[..., 1] << 8) | q[..., 2]
    assert np.unique(packed).size > 20


def test_run_figures_are_written_and_not_blank(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", robots=3)
    made = figures.make_run_figures(run_dir)
    names = {p.name for p in made}
    assert names == {"richness_2d.png", "richness_3d.png", "blob_mask.png", "visits.png",
                     "particles.png", "localisation_error.png"}
    for p in made:
        assert p.parent == run_dir / "figures"
        _assert_png(p)


def test_figures_skip_missing_files(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", robots=1)
    (run_dir / "particles.npz").unlink()
    (run_dir / "telemetry.npz").unlink()
    names = {p.name for p in figures.make_run_figures(run_dir, tmp_path / "f")}
    assert "particles.png" not in names and "localisation_error.png" not in names
    assert "blob_mask.png" in names


def test_localisation_error_matches_by_tick(tmp_path: Path) -> None:
    run = load_run(write_run(tmp_path / "run", robots=3))
    errs = localisation_error(run)
    assert set(errs) == {0, 1, 2}
    tk, e = errs[2]
    assert tk.max() < 100  # robot 2 died at tick 100: no error after its death
    assert 0.0 < float(np.mean(e)) < 0.2  # telemetry noise is 0.05 m per axis


def test_experiment_panels(tmp_path: Path) -> None:
    run = load_run(write_run(tmp_path / "run", robots=3))
    assert run.maps is not None
    C, mask = run.maps["C"], run.maps["mask"]
    p1 = figures.visit_heatmaps([("N=1", C * 0.2), ("N=3", C), ("N=5", C * 2)],
                                tmp_path / "v.png")
    p2 = figures.mask_panels([("on", mask), ("off", mask)], tmp_path / "m.png")
    p3 = figures.metric_bars("coverage (%)", ["on", "off"], [18.0, 14.0], [15.0, float("nan")],
                             [21.0, float("nan")], tmp_path / "b.png", paper=[18.1, 14.6])
    _assert_png(p1)
    _assert_png(p2)
    _assert_png(p3, min_px=250)
    assert imread(p1).shape[1] > 2 * imread(p1).shape[0]  # three panels side by side
