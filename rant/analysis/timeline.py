"""Read ``metrics_timeline.csv`` and ask it for a metric at a mission time.

A run's timeline (written by :mod:`rant.analysis.evaluate`) holds one row per supervisor
map snapshot. The value of a metric at mission time t is the one of the last snapshot at
or before t (at most one ``supervisor.snapshot_period_s`` old); once a run has ended
(STOP_ALL or its time limit) its last row holds for every later t, because a mission that
stopped changes no map any more. Before the first snapshot the value is NaN.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

TIME = "sim_time_s"
TOLERANCE_S = 1e-6  # s ; a snapshot at t up to float rounding counts as "at t"


def read_timeline(path: Path) -> dict[str, np.ndarray]:
    """Columns of a ``metrics_timeline.csv`` as float arrays (empty cells are NaN)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
            for k in rows[0]}


def values_at(columns: Mapping[str, np.ndarray], key: str,
              times: Sequence[float] | np.ndarray) -> np.ndarray:
    """``key`` at each mission time of ``times`` (last snapshot at or before it; NaN when
    the timeline has no such column or no snapshot yet)."""
    t_query = np.asarray(times, dtype=float)
    if key not in columns or TIME not in columns or columns[TIME].size == 0:
        return np.full(t_query.shape, np.nan)
    t, v = columns[TIME], columns[key]
    order = np.argsort(t, kind="stable")
    idx = np.searchsorted(t[order], t_query + TOLERANCE_S, side="right") - 1
    out = np.where(idx >= 0, v[order][np.clip(idx, 0, None)], np.nan)
    return out.astype(float)


def value_at(columns: Mapping[str, np.ndarray], key: str, time_s: float) -> float:
    """``key`` at mission time ``time_s`` (see :func:`values_at`)."""
    return float(values_at(columns, key, [time_s])[0])
