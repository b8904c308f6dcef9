"""Figures of a run folder and of an experiment (matplotlib, no pyplot, no display).

Per run: ground-truth richness in 2-D and 3-D, the blob-vs-coverage mask with true
trajectories (paper Fig. 2), the visit-count map, particle clouds with true poses (Fig. 5)
and localisation error over time. Per experiment: visit maps and masks side by side per
condition (Fig. 3) and each main metric per condition, every run as a point behind the
mean and its Student-t 95 % interval. Each kind has a ``build_*`` function returning the
``Figure`` (tests inspect labels, legends and colorbars on it) and a writer that saves it
through :func:`rant.analysis.style.save` (PNG at 300 dpi and PDF). The look (fonts,
colours, sizes) lives in :mod:`rant.analysis.style`. Grids are drawn with row j = y and
column i = x over the arena ``[-h, h]^2`` in metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from rant.analysis import stats, style
from rant.analysis.rundata import RunData, load_run, localisation_error

# ------------------------------------------------------------------------ one run


def _draw_mask(ax: Axes, mask: np.ndarray, h: float):
    return ax.imshow(mask, origin="lower", extent=style.grid_extent(h), cmap=style.MASK_CMAP,
                     norm=style.MASK_NORM, interpolation="nearest")


def _draw_visits(ax: Axes, C: np.ndarray, h: float, norm):
    return ax.imshow(style.zero_masked(C), origin="lower", extent=style.grid_extent(h),
                     cmap=style.VISITS_CMAP, norm=norm, interpolation="nearest")


def _visits_label(C: np.ndarray, h: float, what: str = "visits") -> str:
    cell = style.cell_size_m(C, h)
    return f"{what} (samples per {cell:.2g} m × {cell:.2g} m cell)\nlog scale; white = 0"


@style.styled
def build_richness_2d(run: RunData) -> Figure:
    """Ground-truth richness R_g as a heatmap with the blob centres marked."""
    assert run.maps is not None
    h = run.half_size_m
    fig = Figure(figsize=(4.2, 3.5))
    ax = style.arena_axes(fig.add_subplot(111), h)
    im = ax.imshow(run.maps["R"], origin="lower", extent=style.grid_extent(h),
                   cmap=style.RICHNESS_CMAP, vmin=0.0, vmax=1.0)
    if "blob_centers" in run.maps:
        c = run.maps["blob_centers"]
        ax.plot(c[:, 0], c[:, 1], "+", color="white", ms=9, mew=1.8, label="blob centre")
        ax.legend(loc="upper right", framealpha=0.8)
    fig.colorbar(im, ax=ax, label=style.RICHNESS_LABEL)
    ax.set_title("Ground-truth richness $R_g$")
    return fig


@style.styled
def build_richness_3d(run: RunData) -> Figure:
    """Ground-truth richness R_g as a 3-D surface."""
    assert run.maps is not None
    R = run.maps["R"]
    g = R.shape[0]
    c = -run.half_size_m + (np.arange(g) + 0.5) * (2 * run.half_size_m / g)
    X, Y = np.meshgrid(c, c)
    fig = Figure(figsize=(5.0, 3.6))
    ax = fig.add_subplot(111, projection="3d")
    ax.set_box_aspect(None, zoom=0.88)  # room for the z label inside the figure
    surf = ax.plot_surface(X, Y, R, cmap=style.RICHNESS_CMAP, vmin=0.0, vmax=1.0,
                           linewidth=0, antialiased=True)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("richness (0–1)")
    ax.set_title("Ground-truth richness $R_g$ (3-D)")
    fig.colorbar(surf, ax=ax, shrink=0.6, pad=0.16, label=style.RICHNESS_LABEL)
    return fig


@style.styled
def build_blob_mask(run: RunData) -> Figure:
    """Blob-vs-coverage mask (-1/0/1/2) with the true trajectories in grey (paper Fig. 2)."""
    assert run.maps is not None
    h = run.half_size_m
    fig = Figure(figsize=(5.6, 3.5))
    ax = style.arena_axes(fig.add_subplot(111), h)
    _draw_mask(ax, run.maps["mask"], h)
    handles: list[Artist] = [*style.mask_handles()]
    if run.truth is not None:
        for r in range(run.truth["x"].shape[0]):
            ax.plot(run.truth["x"][r], run.truth["y"][r], color=style.TRAJECTORY_COLOR,
                    lw=0.8)
        handles.append(style.trajectory_handle())
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.03, 1.0),
              borderaxespad=0.0, title="cells (paper Fig. 2)")
    m = run.results.get("metrics", {})
    blobs = len(run.maps["blob_centers"]) if "blob_centers" in run.maps else 4
    ax.set_title(f"Blob vs coverage: recall {100 * m.get('blob_recall', np.nan):.1f} %, "
                 f"{m.get('blobs_detected', '?')}/{blobs} blobs")
    return fig


@style.styled
def build_visits(run: RunData) -> Figure:
    """Visit-count map C on a log scale, never-visited cells white."""
    assert run.maps is not None
    h, C = run.half_size_m, run.maps["C"]
    fig = Figure(figsize=(4.4, 3.5))
    ax = style.arena_axes(fig.add_subplot(111), h)
    im = _draw_visits(ax, C, h, style.visits_norm([C]))
    cbar = fig.colorbar(im, ax=ax, label=_visits_label(C, h))
    style.log_colorbar_ticks(cbar)
    ax.set_title(f"Visit counts C ({int(np.count_nonzero(C > 0))} cells visited)")
    return fig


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


ZOOM_MARGIN = 1.15  # zoom half width >= margin x the 99th-percentile particle offset
ZOOM_STEPS_CM = (1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0, 50.0, 100.0)  # round half widths
MAX_ZOOMS = 6  # robots shown in zoom panels (2 rows of 3)


def zoom_half_width_cm(dx_cm: np.ndarray, dy_cm: np.ndarray) -> float:
    """Round half width (cm) of a zoom window holding nearly all of a cloud's offsets."""
    off = np.abs(np.concatenate([dx_cm[np.isfinite(dx_cm)], dy_cm[np.isfinite(dy_cm)]]))
    need = ZOOM_MARGIN * float(np.percentile(off, 99)) if off.size else 0.0
    return next((s for s in ZOOM_STEPS_CM if s >= need), float(np.ceil(need)))


def _estimate(run: RunData, robot: int, tick: int) -> tuple[float, float] | None:
    """The pose estimate robot ``robot`` sent in the TELEMETRY of ``tick`` (None if none)."""
    tel = run.telemetry
    if tel is None:
        return None
    idx = np.flatnonzero((tel["robot"] == robot) & (tel["tick"] == tick))
    if not idx.size or not np.isfinite([tel["x"][idx[0]], tel["y"][idx[0]]]).all():
        return None
    return float(tel["x"][idx[0]]), float(tel["y"][idx[0]])


def _cloud_cm(px: np.ndarray, py: np.ndarray, true: tuple[float, float] | None,
              est: tuple[float, float] | None = None
              ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A cloud's particle offsets and its centre's offset, in cm from the true pose (or the
    centre). The centre is the filter's estimate ``est`` when given, else the cloud's plain
    mean: the estimate is the weighted mean of all the particles, and when the weights are
    degenerate (an unstable filter) the plain mean of a subsample can sit far from it."""
    ok = np.isfinite(px) & np.isfinite(py)
    centre = est if est is not None else (float(np.mean(px[ok])), float(np.mean(py[ok])))
    ref = true if true is not None else centre
    return ((px[ok] - ref[0]) * 100.0, (py[ok] - ref[1]) * 100.0,
            (centre[0] - ref[0]) * 100.0, (centre[1] - ref[1]) * 100.0)


def _centre_label(estimates: Sequence[object]) -> str:
    """What the hollow marker is: the estimate if every drawn robot sent one, else the mean."""
    return "estimate" if estimates and all(e is not None for e in estimates) else "cloud mean"


def _square(ax: Axes, half: float) -> None:
    """Equal axes from -half to half with ticks at both ends and 0 (a cloud about a pose)."""
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.set_xticks([-half, 0.0, half])
    ax.set_yticks([-half, 0.0, half])


def _cm(v: float) -> str:
    """A distance in cm, short: '1.0', '45.1', '163'."""
    return f"{v:.1f}" if v < 100 else f"{v:.0f}"


def _zoom_panel(ax: Axes, cloud: tuple[np.ndarray, np.ndarray, float, float], truth: bool,
                robot: int, half: float) -> None:
    """One robot's cloud in cm about its true pose: truth below, cloud above, hollow centre
    (the estimate, or the cloud mean)."""
    dx, dy, mx, my = cloud
    if truth:
        ax.plot(0.0, 0.0, "+", color=style.TRUTH_COLOR, ms=12, mew=0.9, zorder=2)
    ax.scatter(dx, dy, s=6, color=style.robot_color(robot), alpha=0.75, linewidths=0,
               zorder=3)
    ax.plot(mx, my, "o", mfc="none", mec=style.TRUTH_COLOR, ms=6, mew=0.9, zorder=4)
    _square(ax, half)
    ax.set_xlabel("Δx (cm)")
    ax.set_ylabel("Δy (cm)")
    err = f": {_cm(float(np.hypot(mx, my)))} cm off" if truth else ""
    ax.set_title(f"robot {robot}{err}", color=style.robot_color(robot))


CLOUD_WINDOW_S = 5.0  # s ; how far back from t a cloud snapshot of every robot is sought


def cloud_tick(run: RunData, t_s: float) -> int | None:
    """The particle snapshot to draw for mission time ``t_s``: the latest tick at or before
    it where as many robots reported as at any tick of the ``CLOUD_WINDOW_S`` before it
    (a TELEMETRY lost on the radio does not drop a robot from the figure). None when the
    run has no particles or none by ``t_s``; a run that ended before ``t_s`` gives its last.
    """
    if run.particles is None:
        return None
    k_t = int(np.floor(t_s / run.period_s + 1e-9))
    ticks, counts = np.unique(run.particles.tick, return_counts=True)
    before = ticks <= k_t
    if not before.any():
        return None
    ticks, counts = ticks[before], counts[before]
    window = ticks > k_t - CLOUD_WINDOW_S / run.period_s
    if not window.any():
        return int(ticks[-1])
    tw, cw = ticks[window], counts[window]
    return int(tw[cw == cw.max()][-1])


@style.styled
def build_particles(run: RunData, tick: int | None = None, label: str = "") -> Figure:
    """True poses on R_g beside a zoom on each robot's particle cloud at one tick (Fig. 5).

    ``label`` (e.g. the condition and seed) becomes the figure's title."""
    assert run.particles is not None
    pt = run.particles
    k = _snapshot_tick(run, tick)
    rows = np.flatnonzero(pt.tick == k)[:MAX_ZOOMS]
    h = run.half_size_m
    ncol = max(1, min(3, rows.size))
    nrow = max(1, -(-rows.size // 3))
    fig = Figure(figsize=(style.PAGE_IN, 3.6 if nrow == 1 else 4.6), layout="constrained")
    subs = np.asarray(fig.subfigures(1, 2, width_ratios=[1.0, 1.35], wspace=0.02))
    left, right = subs.flat
    arena = style.arena_axes(left.add_subplot(111), h)
    if run.maps is not None:
        im = arena.imshow(run.maps["R"], origin="lower", extent=style.grid_extent(h),
                          cmap=style.RICHNESS_BACKDROP, vmin=0.0, vmax=1.0, zorder=0)
        left.colorbar(im, ax=arena, location="bottom", shrink=0.8, aspect=30,
                      label=style.RICHNESS_LABEL)
    zooms = right.subplots(nrow, ncol, squeeze=False)
    trues = [_true_pose(run, int(pt.robot[row]), k) for row in rows]
    ests = [_estimate(run, int(pt.robot[row]), k) for row in rows]
    clouds = [_cloud_cm(pt.px[row], pt.py[row], t, e)
              for row, t, e in zip(rows, trues, ests, strict=True)]
    # one scale for every zoom panel, so clouds compare by eye
    empty = [np.zeros(0)]
    half = zoom_half_width_cm(np.concatenate([np.append(c[0], c[2]) for c in clouds] or empty),
                              np.concatenate([np.append(c[1], c[3]) for c in clouds] or empty))
    for n, row in enumerate(rows):
        r = int(pt.robot[row])
        col = style.robot_color(r)
        true = trues[n]
        if run.truth is not None and r < run.truth["x"].shape[0]:
            upto = run.truth["ticks"] <= k
            arena.plot(run.truth["x"][r, upto], run.truth["y"][r, upto], color=col, lw=0.6,
                       alpha=0.6, zorder=1)
        if true is not None:
            arena.plot(*true, "o", mfc="none", mec=col, ms=9, mew=1.4, zorder=2)
            arena.annotate(str(r), true, xytext=(6, 6), textcoords="offset points",
                           color=col, fontsize=style.BASE_PT, fontweight="bold")
        arena.scatter(pt.px[row], pt.py[row], s=2, color=col, linewidths=0, zorder=3)
        _zoom_panel(zooms[n // 3, n % 3], clouds[n], true is not None, r, half)
    for ax in zooms.flat[rows.size:]:
        ax.set_visible(False)
    arena.set_title(f"t = {k * run.period_s:.1f} s: true pose (○), track, particles")
    if rows.size:
        handles = [Line2D([], [], ls="", marker="+", color=style.TRUTH_COLOR, ms=10,
                          label="true pose"),
                   Line2D([], [], ls="", marker=".", color="0.35", label="particles"),
                   Line2D([], [], ls="", marker="o", mfc="none", mec=style.TRUTH_COLOR,
                          label=_centre_label(ests))]
        right.legend(handles=handles, loc="outside lower center", ncol=3)
    right.suptitle(f"Particle clouds about the true pose (±{half:g} cm)", fontsize=style.TITLE_PT)
    if label:
        fig.suptitle(label)
    return fig


@style.styled
def build_cloud_comparison(panels: Sequence[tuple[str, RunData, int]]) -> Figure:
    """Every robot's particle cloud about its own true pose, one panel per run (label, run,
    tick): a healthy filter is a tight cloud on the cross, an unstable one spreads and sits
    off it (paper Fig. 5 side by side). Each panel has its own round scale (in its title)."""
    n = max(1, len(panels))
    ncol = min(4, n)
    nrow = -(-n // ncol)
    fig = Figure(figsize=(min(style.PAGE_IN, 3.0 * ncol + 0.6), 2.9 * nrow + 0.8),
                 layout="constrained")
    axes = np.asarray(fig.subplots(nrow, ncol, squeeze=False))
    robots: set[int] = set()
    ests: list[tuple[float, float] | None] = []
    for ax, (label, run, tick) in zip(axes.flat, panels, strict=False):
        pt = run.particles
        assert pt is not None
        clouds, errs, mine = [], [], []
        for row in np.flatnonzero(pt.tick == tick):
            r = int(pt.robot[row])
            true = _true_pose(run, r, tick)
            if true is None:
                continue
            est = _estimate(run, r, tick)
            mine.append(est)
            c = _cloud_cm(pt.px[row], pt.py[row], true, est)
            clouds.append((r, c))
            errs.append(np.hypot(c[2], c[3]))
        empty = [np.zeros(0)]
        half = zoom_half_width_cm(
            np.concatenate([np.append(c[0], c[2]) for _, c in clouds] or empty),
            np.concatenate([np.append(c[1], c[3]) for _, c in clouds] or empty))
        ax.plot(0.0, 0.0, "+", color=style.TRUTH_COLOR, ms=12, mew=0.9, zorder=2)
        for r, (dx, dy, mx, my) in clouds:
            robots.add(r)
            ax.scatter(dx, dy, s=6, color=style.robot_color(r), alpha=0.7, linewidths=0,
                       zorder=3)
            ax.plot(mx, my, "o", mfc="none", mec=style.robot_color(r), ms=6, mew=1.0,
                    zorder=4)
        _square(ax, half)
        ax.set_xlabel("Δx from true pose (cm)")
        ax.set_ylabel("Δy from true pose (cm)")
        ests += mine
        err = (f"{_centre_label(mine)} off by {_cm(float(np.mean(errs)))} cm (mean)"
               if errs else "no true pose")
        ax.set_title(f"{label}\nt = {tick * run.period_s:.1f} s, ±{half:g} cm\n{err}")
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    handles = [Line2D([], [], ls="", marker="+", color=style.TRUTH_COLOR, ms=10,
                      label="true pose (every robot's own)"),
               *[Line2D([], [], ls="", marker="o", color=style.robot_color(r), ms=4,
                        label=f"robot {r}: particles, ○ {_centre_label(ests)}")
                 for r in sorted(robots)]]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)))
    fig.suptitle("Particle clouds about the true pose (TELEMETRY subsample)")
    return fig


@style.styled
def build_localisation(run: RunData) -> Figure:
    """Localisation error (estimate vs truth, matched by tick) over sim time per robot."""
    errs = localisation_error(run)
    fig = Figure(figsize=(style.PAGE_IN * 0.75, 2.8))
    ax = fig.add_subplot(111)
    for r, (tk, e) in sorted(errs.items()):
        ax.plot(tk * run.period_s, e, lw=1, color=style.robot_color(r), label=f"robot {r}")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("position error (m)")
    ax.set_ylim(bottom=0.0)
    loc = run.results.get("localisation") or {}
    mae = loc.get("mae_m")
    ax.set_title("Localisation error, estimate vs truth"
                 + (f" (team MAE {mae:.3f} m)" if mae is not None else ""))
    if errs:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.grid(alpha=0.3)
    return fig


def richness_2d(run: RunData, path: Path) -> Path:
    """Write :func:`build_richness_2d` (PNG + PDF); returns the PNG path."""
    return style.save(build_richness_2d(run), path)


def richness_3d(run: RunData, path: Path) -> Path:
    """Write :func:`build_richness_3d` (PNG + PDF); returns the PNG path."""
    return style.save(build_richness_3d(run), path)


def blob_mask(run: RunData, path: Path) -> Path:
    """Write :func:`build_blob_mask` (PNG + PDF); returns the PNG path."""
    return style.save(build_blob_mask(run), path)


def visits(run: RunData, path: Path) -> Path:
    """Write :func:`build_visits` (PNG + PDF); returns the PNG path."""
    return style.save(build_visits(run), path)


def particles(run: RunData, path: Path, tick: int | None = None, label: str = "") -> Path:
    """Write :func:`build_particles` (PNG + PDF); returns the PNG path."""
    return style.save(build_particles(run, tick, label), path)


def cloud_comparison(panels: Sequence[tuple[str, RunData, int]], path: Path) -> Path:
    """Write :func:`build_cloud_comparison` (PNG + PDF); returns the PNG path."""
    return style.save(build_cloud_comparison(panels), path)


def localisation(run: RunData, path: Path) -> Path:
    """Write :func:`build_localisation` (PNG + PDF); returns the PNG path."""
    return style.save(build_localisation(run), path)


def make_run_figures(run_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write every figure the run folder has data for into ``out_dir`` (default run/figures).

    Returns the PNG paths; each has a PDF of the same stem beside it.
    """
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


def _panels(n: int, size: float = 2.6, extra: float = 1.0,
            below: float = 0.9) -> tuple[Figure, list[Axes]]:
    n = max(n, 1)
    fig = Figure(figsize=(size * n + extra, size + below), layout="constrained")
    return fig, [fig.add_subplot(1, n, i + 1) for i in range(n)]


@style.styled
def build_visit_heatmaps(panels: Sequence[tuple[str, np.ndarray]],
                         title: str = "Visit counts", half_size_m: float = 5.0,
                         what: str = "mean visits") -> Figure:
    """Visit maps side by side, one per condition, on one shared log scale (Fig. 3)."""
    fig, axes = _panels(len(panels))
    norm = style.visits_norm([c for _, c in panels])
    im = None
    for ax, (label, C) in zip(axes, panels, strict=False):
        style.arena_axes(ax, half_size_m)
        im = _draw_visits(ax, C, half_size_m, norm)
        ax.set_title(label)
    if im is not None:
        cbar = fig.colorbar(im, ax=axes, shrink=0.85,
                            label=_visits_label(panels[0][1], half_size_m, what))
        style.log_colorbar_ticks(cbar)
    fig.suptitle(title)
    return fig


@style.styled
def build_mask_panels(panels: Sequence[tuple[str, np.ndarray]],
                      title: str = "Blob vs coverage", half_size_m: float = 5.0) -> Figure:
    """Blob-vs-coverage masks side by side, one per condition (paper Fig. 2 per condition)."""
    fig, axes = _panels(len(panels), extra=0.4, below=1.7)
    for ax, (label, mask) in zip(axes, panels, strict=False):
        style.arena_axes(ax, half_size_m)
        _draw_mask(ax, mask, half_size_m)
        ax.set_title(label)
    fig.legend(handles=style.mask_handles(), loc="outside lower center", ncol=2,
               title="cells (paper Fig. 2)")
    fig.suptitle(title)
    return fig


CI_NAME = "mean with Student-t 95 % CI"  # what the report's table and stats.summarize give
PAPER_SHIFT = 0.3  # paper diamonds sit right of the strip, not on the mean bar


GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0  # low-discrepancy step for the strip offsets


def strip_offsets(n: int, width: float = 0.3) -> np.ndarray:
    """Horizontal offsets for n points: spread like jitter, but fixed (no random draw)."""
    return ((np.arange(n) * GOLDEN) % 1.0 - 0.5) * width


@style.styled
def build_metric_by_condition(metric: str, labels: Sequence[str],
                              values: Sequence[Sequence[float]], factor: str,
                              title: str = "",
                              paper: Sequence[float | None] | None = None) -> Figure:
    """One metric per condition: every run as a point, mean and 95 % CI on top, paper diamonds.

    ``values[c]`` are the per-seed values of condition ``labels[c]`` (non-finite ones are
    dropped, as in the report's table); the interval is :func:`stats.summarize`'s.
    """
    fig = Figure(figsize=(max(3.4, 1.1 * len(labels) + 2.6), 3.0))
    ax = fig.add_subplot(111)
    ticks = []
    for c, vals in enumerate(values):
        x = stats.finite(vals)
        s = stats.summarize(list(x))
        ticks.append(f"{labels[c]}\nn = {s.n}")
        ax.scatter(c + strip_offsets(x.size), x, s=14, alpha=0.55, linewidths=0, zorder=2,
                   color=style.PALETTE[c % len(style.PALETTE)])
        if s.n:
            lo = s.mean - s.lo if np.isfinite(s.lo) else 0.0
            hi = s.hi - s.mean if np.isfinite(s.hi) else 0.0
            ax.errorbar([c], [s.mean], yerr=[[lo], [hi]], fmt="_", ms=22, mew=2.0,
                        color="black", ecolor="black", elinewidth=1.2, capsize=5, zorder=3)
    handles = [Line2D([], [], ls="", marker="o", color="0.5", alpha=0.6,
                      label="one run (seed)"),
               Line2D([], [], ls="-", marker="_", ms=12, color="black", label=CI_NAME)]
    if paper is not None and any(p is not None for p in paper):
        pv = [np.nan if p is None else p for p in paper]
        ax.plot(np.arange(len(labels)) + PAPER_SHIFT, pv, "D", mfc="none",
                mec=style.PAPER_COLOR, mew=1.5, ms=7, zorder=4)
        handles.append(Line2D([], [], ls="", marker="D", mfc="none", mec=style.PAPER_COLOR,
                              mew=1.5, label="paper (single run)"))
    ax.set_xticks(np.arange(len(labels)), ticks)
    ax.set_xlim(-0.6, len(labels) - 0.4)
    ax.set_xlabel(factor)
    ax.set_ylabel(metric)
    head = f"{title}: {metric}" if title else metric
    ax.set_title(f"{head}\ndots: one run per seed; bar: {CI_NAME}")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)
    ax.grid(axis="y", alpha=0.3)
    return fig


class SuccessSeries(NamedTuple):
    """One condition's runs for :func:`build_mae_vs_success`, one value per run: team MAE
    (m), hotspots validated, blob recall (fraction), time to STOP_ALL (s, NaN when it was
    never reached) and the run's end (s)."""

    label: str
    mae_m: np.ndarray
    hotspots: np.ndarray
    recall: np.ndarray
    stop_s: np.ndarray
    end_s: np.ndarray


MAE_LINTHRESH_M = 0.01  # m ; the MAE axis is linear below 1 cm (truth's 0 m), log above


@style.styled
def build_mae_vs_success(series: Sequence[SuccessSeries]) -> Figure:
    """Mission success against localisation error, every run a point coloured by condition:
    hotspots validated, blob recall and time to STOP_ALL (hollow: never reached, drawn at
    the run's end) over the team MAE on a symmetric-log axis (0 m is drawn)."""
    fig = Figure(figsize=(style.PAGE_IN, 2.9), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True)
    handles: list[Artist] = []
    top = 0.0
    for c, s in enumerate(series):
        col = style.PALETTE[c % len(style.PALETTE)]
        x = np.asarray(s.mae_m, dtype=float)
        keep = np.isfinite(x)
        if not keep.any():
            continue
        top = max(top, float(np.nanmax(x[keep])))
        hot = np.asarray(s.hotspots, dtype=float)[keep]
        # counts overlap: fixed small vertical offsets (no random draw), as in the strips
        axes[0].scatter(x[keep], hot + strip_offsets(hot.size, 0.25), s=14, color=col,
                        alpha=0.7, linewidths=0)
        axes[1].scatter(x[keep], 100.0 * np.asarray(s.recall, dtype=float)[keep], s=14,
                        color=col, alpha=0.7, linewidths=0)
        stop = np.asarray(s.stop_s, dtype=float)[keep]
        end = np.asarray(s.end_s, dtype=float)[keep]
        hit = np.isfinite(stop)
        axes[2].scatter(x[keep][hit], stop[hit], s=14, color=col, alpha=0.7, linewidths=0)
        axes[2].scatter(x[keep][~hit], end[~hit], s=16, facecolors="none", edgecolors=col,
                        linewidths=0.9)
        handles.append(Line2D([], [], ls="", marker="o", color=col,
                              label=f"{s.label} (n = {int(keep.sum())})"))
    handles.append(Line2D([], [], ls="", marker="o", mfc="none", mec="0.3",
                          label="STOP_ALL never reached (at run end)"))
    for ax, what in zip(axes, ("hotspots validated (count)", "blob recall (%)",
                               "time to STOP_ALL (s)"), strict=True):
        ax.set_xscale("symlog", linthresh=MAE_LINTHRESH_M, linscale=0.5)
        ax.set_xlim(left=0.0, right=max(2.0 * top, 2.0 * MAE_LINTHRESH_M))
        ax.set_xlabel("team localisation MAE (m)")
        ax.set_ylabel(what)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(bottom=-0.4)
    axes[1].set_ylim(bottom=0.0)
    axes[2].set_ylim(bottom=0.0)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)))
    fig.suptitle("Mission success vs localisation error, one point per run "
                 f"(MAE axis linear below {100 * MAE_LINTHRESH_M:g} cm, log above)")
    return fig


def mae_vs_success(series: Sequence[SuccessSeries], path: Path) -> Path:
    """Write :func:`build_mae_vs_success` (PNG + PDF); returns the PNG path."""
    return style.save(build_mae_vs_success(series), path)


def visit_heatmaps(panels: Sequence[tuple[str, np.ndarray]], path: Path,
                   title: str = "Visit counts", half_size_m: float = 5.0) -> Path:
    """Write :func:`build_visit_heatmaps` (PNG + PDF); returns the PNG path."""
    return style.save(build_visit_heatmaps(panels, title, half_size_m), path)


def mask_panels(panels: Sequence[tuple[str, np.ndarray]], path: Path,
                title: str = "Blob vs coverage", half_size_m: float = 5.0) -> Path:
    """Write :func:`build_mask_panels` (PNG + PDF); returns the PNG path."""
    return style.save(build_mask_panels(panels, title, half_size_m), path)


def metric_by_condition(metric: str, labels: Sequence[str],
                        values: Sequence[Sequence[float]], path: Path, factor: str,
                        title: str = "",
                        paper: Sequence[float | None] | None = None) -> Path:
    """Write :func:`build_metric_by_condition` (PNG + PDF); returns the PNG path."""
    return style.save(build_metric_by_condition(metric, labels, values, factor, title, paper),
                      path)
