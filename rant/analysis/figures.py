"""PNG figures of a run folder and of an experiment (matplotlib, no pyplot, no display).

Per run: ground-truth richness in 2-D and 3-D, the blob-vs-coverage mask with true
trajectories (paper Fig. 2), the visit-count heatmap, particle clouds with true poses
(Fig. 5) and localisation error over time. Per experiment: visit heatmaps and masks side by
side per condition (Fig. 3) and the main metrics per condition with 95 % intervals.
Grids are drawn with row j = y and column i = x over the arena ``[-h, h]^2`` in metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from rant.analysis.rundata import RunData, load_run, localisation_error

DPI = 110
# Paper Fig. 2 encoding: -1 visited background, 0 unvisited background, 1 missed blob cell,
# 2 covered blob cell; colours: background blue, missed hotspot white, covered hotspot red.
MASK_CMAP = ListedColormap(["#7fb2e5", "#1f4e8c", "#ffffff", "#d62728"])
MASK_LABELS = ("visited background", "background", "hotspot (missed)", "hotspot (covered)")


def _extent(h: float) -> list[float]:
    return [-h, h, -h, h]


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _arena_axes(fig: Figure, ax_index: int = 111, h: float = 5.0):
    ax = fig.add_subplot(ax_index)
    ax.set_xlim(-h, h)
    ax.set_ylim(-h, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def _draw_mask(ax, mask: np.ndarray, h: float) -> None:
    ax.imshow(mask + 1, origin="lower", extent=_extent(h), cmap=MASK_CMAP, vmin=-0.5,
              vmax=3.5, interpolation="nearest")


def richness_2d(run: RunData, path: Path) -> Path:
    """Ground-truth richness R_g as a heatmap with the blob centres marked."""
    assert run.maps is not None
    fig = Figure(figsize=(5.5, 4.6))
    ax = _arena_axes(fig, h=run.half_size_m)
    im = ax.imshow(run.maps["R"], origin="lower", extent=_extent(run.half_size_m),
                   cmap="viridis")
    if "blob_centers" in run.maps:
        c = run.maps["blob_centers"]
        ax.plot(c[:, 0], c[:, 1], "w+", ms=10, mew=2, label="blob centres")
        ax.legend(loc="upper right", fontsize=7)
    fig.colorbar(im, ax=ax, label="richness")
    ax.set_title("Ground-truth richness $R_g$")
    fig.tight_layout()
    return _save(fig, path)


def richness_3d(run: RunData, path: Path) -> Path:
    """Ground-truth richness R_g as a 3-D surface."""
    assert run.maps is not None
    R = run.maps["R"]
    g = R.shape[0]
    c = -run.half_size_m + (np.arange(g) + 0.5) * (2 * run.half_size_m / g)
    X, Y = np.meshgrid(c, c)
    fig = Figure(figsize=(6, 4.8))
    ax = fig.add_subplot(111, projection="3d")
    ax.plot_surface(X, Y, R, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("richness")
    ax.set_title("Ground-truth richness $R_g$ (3-D)")
    fig.tight_layout()
    return _save(fig, path)


def blob_mask(run: RunData, path: Path) -> Path:
    """Blob-vs-coverage mask (-1/0/1/2) with the true trajectories in grey (paper Fig. 2)."""
    assert run.maps is not None
    fig = Figure(figsize=(5.5, 5.2))
    ax = _arena_axes(fig, h=run.half_size_m)
    _draw_mask(ax, run.maps["mask"], run.half_size_m)
    if run.truth is not None:
        for r in range(run.truth["x"].shape[0]):
            ax.plot(run.truth["x"][r], run.truth["y"][r], color="0.45", lw=0.8)
    m = run.results.get("metrics", {})
    ax.set_title(f"Blob vs coverage: recall {100 * m.get('blob_recall', np.nan):.1f} %, "
                 f"{m.get('blobs_detected', '?')}/4 blobs", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def visits(run: RunData, path: Path) -> Path:
    """Visit-count heatmap C."""
    assert run.maps is not None
    fig = Figure(figsize=(5.5, 4.6))
    ax = _arena_axes(fig, h=run.half_size_m)
    im = ax.imshow(run.maps["C"], origin="lower", extent=_extent(run.half_size_m),
                   cmap="inferno", interpolation="nearest")
    fig.colorbar(im, ax=ax, label="samples per cell")
    ax.set_title("Visit counts C")
    fig.tight_layout()
    return _save(fig, path)


def _snapshot_tick(run: RunData, tick: int | None) -> int:
    assert run.particles is not None
    if tick is not None:
        return int(tick)
    ticks, counts = np.unique(run.particles.tick, return_counts=True)
    return int(ticks[counts == counts.max()][-1])  # latest tick where most robots report


def _true_pose(run: RunData, robot: int, tick: int) -> tuple[float, float] | None:
    if run.truth is None or robot >= run.truth["x"].shape[0]:
        return None
    idx = np.flatnonzero(run.truth["ticks"] == tick)
    if not idx.size or not np.isfinite(run.truth["x"][robot, idx[0]]):
        return None
    return float(run.truth["x"][robot, idx[0]]), float(run.truth["y"][robot, idx[0]])


ZOOM_M = 0.4  # half width of each robot's zoom window: clouds are centimetres wide


def particles(run: RunData, path: Path, tick: int | None = None) -> Path:
    """True poses on R_g beside a zoom on each robot's particle cloud at one tick (Fig. 5)."""
    assert run.particles is not None
    pt = run.particles
    k = _snapshot_tick(run, tick)
    rows = np.flatnonzero(pt.tick == k)[:6]
    h = run.half_size_m
    fig = Figure(figsize=(12, 5.2))
    gs = fig.add_gridspec(2, 5)
    arena = fig.add_subplot(gs[:, :2])
    arena.set_aspect("equal")
    arena.set_xlim(-h, h)
    arena.set_ylim(-h, h)
    if run.maps is not None:
        arena.imshow(run.maps["R"], origin="lower", extent=_extent(h), cmap="viridis")
    for n, row in enumerate(rows):
        r = int(pt.robot[row])
        col = f"C{r % 10}"
        ax = fig.add_subplot(gs[n // 3, 2 + n % 3])
        cx, cy = float(np.nanmean(pt.px[row])), float(np.nanmean(pt.py[row]))
        ax.scatter(pt.px[row], pt.py[row], s=6, color=col, alpha=0.6)
        ax.plot(cx, cy, "o", mfc="none", mec="k", ms=8, label="cloud mean")
        true = _true_pose(run, r, k)
        if true is not None:
            ax.plot(*true, "kx", ms=9, mew=2, label="true pose")
            arena.plot(*true, "x", color=col, ms=9, mew=2.5)
            cx, cy = true
        arena.scatter(pt.px[row], pt.py[row], s=2, color=col)
        ax.set_xlim(cx - ZOOM_M, cx + ZOOM_M)
        ax.set_ylim(cy - ZOOM_M, cy + ZOOM_M)
        ax.set_aspect("equal")
        ax.set_title(f"robot {r}", fontsize=8)
        ax.tick_params(labelsize=6)
        if n == 0:
            ax.legend(fontsize=6, loc="upper right")
    arena.set_title(f"True poses (x) and particles at t = {k * run.period_s:.1f} s", fontsize=9)
    arena.set_xlabel("x (m)")
    arena.set_ylabel("y (m)")
    fig.tight_layout()
    return _save(fig, path)


def localisation(run: RunData, path: Path) -> Path:
    """Localisation error (estimate vs truth, matched by tick) over sim time per robot."""
    errs = localisation_error(run)
    fig = Figure(figsize=(7, 3.8))
    ax = fig.add_subplot(111)
    for r, (tk, e) in sorted(errs.items()):
        ax.plot(tk * run.period_s, e, lw=1, label=f"robot {r}")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("position error (m)")
    loc = run.results.get("localisation") or {}
    mae = loc.get("mae_m")
    ax.set_title("Localisation error" + (f" (team MAE {mae:.3f} m)" if mae is not None else ""))
    if errs:
        ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def make_run_figures(run_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write every figure the run folder has data for into ``out_dir`` (default run/figures)."""
    run = load_run(run_dir)
    out = Path(out_dir) if out_dir is not None else run.path / "figures"
    made: list[Path] = []
    if run.maps is not None:
        made += [richness_2d(run, out / "richness_2d.png"),
                 richness_3d(run, out / "richness_3d.png"),
                 blob_mask(run, out / "blob_mask.png"),
                 visits(run, out / "visits.png")]
    if run.particles is not None:
        made.append(particles(run, out / "particles.png"))
    if run.telemetry is not None and run.truth is not None:
        made.append(localisation(run, out / "localisation_error.png"))
    return made


# ------------------------------------------------------------------------ experiments


def _panels(n: int, size: float = 3.6) -> tuple[Figure, list]:
    fig = Figure(figsize=(size * max(n, 1) + 0.8, size + 0.6))
    return fig, [fig.add_subplot(1, max(n, 1), i + 1) for i in range(max(n, 1))]


def visit_heatmaps(panels: Sequence[tuple[str, np.ndarray]], path: Path,
                   title: str = "Visit counts", half_size_m: float = 5.0) -> Path:
    """Visit heatmaps side by side, one per condition, on one shared colour scale (Fig. 3)."""
    fig, axes = _panels(len(panels))
    vmax = max([float(np.nanmax(c)) for _, c in panels if c.size] + [1.0])
    im = None
    for ax, (label, C) in zip(axes, panels, strict=False):
        im = ax.imshow(C, origin="lower", extent=_extent(half_size_m), cmap="inferno",
                       vmin=0, vmax=vmax, interpolation="nearest")
        ax.set_title(label, fontsize=9)
        ax.set_aspect("equal")
    if im is not None:
        fig.colorbar(im, ax=axes, shrink=0.8, label="samples per cell")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def mask_panels(panels: Sequence[tuple[str, np.ndarray]], path: Path,
                title: str = "Blob vs coverage", half_size_m: float = 5.0) -> Path:
    """Blob-vs-coverage masks side by side, one per condition (paper Fig. 2 per condition)."""
    fig, axes = _panels(len(panels))
    for ax, (label, mask) in zip(axes, panels, strict=False):
        _draw_mask(ax, mask, half_size_m)
        ax.set_title(label, fontsize=9)
    fig.suptitle(title + ": blue background, white missed hotspot, red covered", fontsize=10)
    return _save(fig, path)


def metric_bars(metric: str, labels: Sequence[str], means: Sequence[float],
                lows: Sequence[float], highs: Sequence[float], path: Path,
                paper: Sequence[float | None] | None = None) -> Path:
    """One metric per condition: mean with its 95 % interval, paper values as diamonds."""
    fig = Figure(figsize=(1.4 * len(labels) + 2.5, 3.6))
    ax = fig.add_subplot(111)
    m = np.asarray(means, dtype=float)
    lo = np.where(np.isfinite(lows), m - np.asarray(lows, dtype=float), 0.0)
    hi = np.where(np.isfinite(highs), np.asarray(highs, dtype=float) - m, 0.0)
    x = np.arange(len(labels))
    ax.bar(x, np.nan_to_num(m), yerr=[lo, hi], capsize=4, color="C0", alpha=0.8, label="ours")
    if paper is not None and any(p is not None for p in paper):
        pv = [np.nan if p is None else p for p in paper]
        ax.plot(x, pv, "D", color="C3", label="paper")
    ax.set_xticks(x, labels)
    ax.set_ylabel(metric)
    ax.legend(fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)
