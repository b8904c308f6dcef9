"""Metric-versus-time curves of an experiment: per condition, mean over seeds with a 95 % band.

The paper's Fig. 2 shows a run before and after; these curves show the whole mission. Each
run's ``metrics_timeline.csv`` is read at common times (:func:`rant.analysis.timeline.values_at`:
the last snapshot at or before t, a finished run keeping its end value), then every time
point gets the mean and Student-t 95 % interval over the runs that had a snapshot by then
(:func:`rant.analysis.stats.summarize`). Matplotlib without pyplot, like figures.py.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rant.analysis import stats
from rant.analysis.timeline import TIME, values_at

DPI = 110
MAX_POINTS = 400  # time points per curve; more snapshots are read on an even grid instead
Columns = Mapping[str, np.ndarray]


def time_grid(runs: Sequence[Columns]) -> np.ndarray:
    """Every snapshot time of ``runs`` (or an even grid of MAX_POINTS over them)."""
    times = np.unique(np.concatenate([r[TIME] for r in runs if TIME in r] or [np.zeros(0)]))
    if times.size > MAX_POINTS:
        times = np.linspace(times[0], times[-1], MAX_POINTS)
    return times


def band(runs: Sequence[Columns], key: str, times: np.ndarray,
         scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, 95 % low and high, and n of ``key`` x ``scale`` over ``runs`` at ``times``."""
    if not runs:
        nan = np.full(times.shape, np.nan)
        return nan, nan, nan, np.zeros(times.shape, dtype=int)
    values = np.array([values_at(r, key, times) for r in runs]) * scale
    sums = [stats.summarize(values[:, k].tolist()) for k in range(times.size)]
    return (np.array([s.mean for s in sums]), np.array([s.lo for s in sums]),
            np.array([s.hi for s in sums]), np.array([s.n for s in sums]))


def metric_curves(label: str, key: str, by_condition: Mapping[str, Sequence[Columns]],
                  path: Path, scale: float = 1.0, marks: Sequence[float] = ()) -> Path | None:
    """One metric over mission time, a line and 95 % band per condition; dashed lines at
    ``marks`` (the report's --at times). None when no run has the metric."""
    runs = [r for rs in by_condition.values() for r in rs if key in r]
    if not runs:
        return None
    times = time_grid(runs)
    fig = Figure(figsize=(6.4, 3.8))
    ax = fig.add_subplot(111)
    for k, (cond, rs) in enumerate(by_condition.items()):
        mean, lo, hi, n = band([r for r in rs if key in r], key, times, scale)
        if not np.isfinite(mean).any():
            continue
        colour = f"C{k % 10}"
        ax.plot(times, mean, color=colour, lw=1.5, label=f"{cond} (n={int(n.max())})")
        ok = np.isfinite(lo) & np.isfinite(hi)
        ax.fill_between(times, np.where(ok, lo, mean), np.where(ok, hi, mean), color=colour,
                        alpha=0.2, lw=0)
    for t in marks:
        ax.axvline(t, color="0.4", ls="--", lw=0.8)
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{label}: mean and 95 % interval over seeds", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path
