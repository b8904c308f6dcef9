"""Build a synthetic run folder with the exact file shapes a real run writes (for tests)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from rant.core.config import default_dict

G = 50
HALF = 5.0


def cell_centres() -> tuple[np.ndarray, np.ndarray]:
    """X and Y (G,G) of cell centres; row j = y, column i = x."""
    c = -HALF + (np.arange(G) + 0.5) * (2 * HALF / G)
    return np.meshgrid(c, c)


def results_dict(robots: int, seed: int, metrics: dict[str, float] | None = None,
                 **top: Any) -> dict[str, Any]:
    """A results.json dict with every documented key."""
    m = {"world_coverage": 0.12, "blob_recall": 0.4, "precision": 0.2, "f1": 0.27,
         "accuracy": 0.84, "blobs_detected": 3, "redundancy": 0.5, "visit_entropy": 4.2,
         "blocked_fraction": 0.03, "blob_cells": 180, "blob_cells_covered": 72,
         "covered_cells": 300, "samples": 600}
    m.update(metrics or {})
    per = {str(r): {"mae_m": 0.1 + 0.01 * r, "rmse_m": 0.15, "max_m": 0.6} for r in range(robots)}
    out = {"robots": robots, "seed": seed, "weather": "clear", "stop_reason": "time_limit",
           "time_to_stop_all_s": None, "hotspots_found": 2, "sim_time_s": 6.4,
           "wall_time_s": 1.5, "ticks": 200, "robots_lost": [],
           "metrics": m,
           "localisation": {"mae_m": 0.12, "rmse_m": 0.15, "max_m": 0.6, "per_robot": per},
           "messages": {"sent": 1000, "dropped": 12, "invalid": 0}}
    out.update(top)
    return out


def write_run(folder: Path, robots: int = 3, seed: int = 1, ticks: int = 200,
              results: dict[str, Any] | None = None, timeline_period: int = 0) -> Path:
    """Write every run-folder file for a small fake run into ``folder``; returns it.

    ``timeline_period`` > 0 also writes ``maps_timeline.npz`` (a snapshot every that many
    ticks and at the last tick, built from the same samples as maps.npz) and
    ``hotspots.json`` with two validated hotspots.
    """
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    cfg = default_dict()
    cfg["run"].update(robots=robots, seed=seed)
    (folder / "config.toml").write_text(tomli_w.dumps(cfg), encoding="utf-8")
    (folder / "results.json").write_text(
        json.dumps(results or results_dict(robots, seed)), encoding="utf-8")
    (folder / "environment_state.json").write_text(
        json.dumps({"weather": "clear", "radio_loss": 0.0}), encoding="utf-8")

    X, Y = cell_centres()
    centres = np.array([[-2.5, 2.5], [2.5, 2.5], [-2.5, -1.0], [2.5, -1.0]])
    R = sum(np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 0.6**2)) for cx, cy in centres)
    R = R / R.max()
    blob = R > 0.45

    t = np.arange(ticks)
    theta = np.cumsum(rng.normal(0, 0.05, (robots, ticks)), axis=1)
    x = np.clip(np.cumsum(0.01 * np.sin(theta), axis=1) + np.linspace(-1, 1, robots)[:, None],
                -4.9, 4.9)
    y = np.clip(-4.0 + np.cumsum(0.01 * np.cos(theta) + 0.01, axis=1), -4.9, 4.9)
    if robots > 1:
        x[-1, ticks // 2:] = np.nan  # the last robot dies half way
        y[-1, ticks // 2:] = np.nan
        theta[-1, ticks // 2:] = np.nan
    np.savez(folder / "trajectories_true.npz", ticks=t, x=x, y=y, theta=theta)

    C = np.zeros((G, G))
    events = []  # (tick, j, i) of every sample, for the timeline
    for r in range(robots):
        ok = np.isfinite(x[r])
        i = np.clip(((x[r][ok] + HALF) / 0.2).astype(int), 0, G - 1)
        j = np.clip(((y[r][ok] + HALF) / 0.2).astype(int), 0, G - 1)
        np.add.at(C, (j, i), 1)
        events += list(zip(t[ok], j, i, strict=True))
    extra = blob & (rng.random((G, G)) < 0.3)
    C[extra] += 2
    V = (C > 0).astype(float)
    B = ((X - centres[0, 0]) ** 2 + (Y - centres[0, 1]) ** 2 < 0.8**2).astype(float)
    mask = np.where(blob, np.where(V > 0, 2, 1), np.where(V > 0, -1, 0)).astype(int)
    nearest = np.argmin([(X - cx) ** 2 + (Y - cy) ** 2 for cx, cy in centres], axis=0)
    labels = np.where(blob, nearest + 1, 0)
    np.savez(folder / "maps.npz", R=R, blob_mask=blob, blob_labels=labels, P=C * 0.5, V=V,
             B=B, C=C, mask=mask, blob_centers=centres)
    if timeline_period > 0:
        _write_timeline(folder, ticks, timeline_period, events, extra, B, seed)

    rows = [(r, k) for k in range(0, ticks, 10) for r in range(robots) if np.isfinite(x[r, k])]
    rid = np.array([r for r, _ in rows])
    tk = np.array([k for _, k in rows])
    tx = x[rid, tk] + rng.normal(0, 0.05, rid.size)
    ty = y[rid, tk] + rng.normal(0, 0.05, rid.size)
    mode = (tk // 50) % 3
    np.savez(folder / "telemetry.npz", robot=rid, tick=tk, x=tx, y=ty, theta=theta[rid, tk],
             mode=mode, neff=np.full(rid.size, 120.0))
    K = 30
    np.savez(folder / "particles.npz", robot=rid, tick=tk,
             px=tx[:, None] + rng.normal(0, 0.05, (rid.size, K)),
             py=ty[:, None] + rng.normal(0, 0.05, (rid.size, K)))
    return folder


def _write_timeline(folder: Path, ticks: int, period: int, events: list[tuple[int, int, int]],
                    extra: np.ndarray, B: np.ndarray, seed: int) -> None:
    """maps_timeline.npz whose last snapshot is exactly the maps.npz state, hotspots.json."""
    rng = np.random.default_rng(seed + 1000)  # its own stream: maps.npz stays as it was
    jj, ii = np.nonzero(extra)
    events = events + [(int(k), int(j), int(i)) for k, j, i in
                       zip(rng.integers(0, ticks, jj.size), jj, ii, strict=True)] * 2
    ev = np.array(events, dtype=np.int64).reshape(-1, 3)
    snap = sorted({*range(0, ticks, period), ticks - 1})
    C = np.zeros((len(snap), G, G))
    for k, tick in enumerate(snap):
        sel = ev[ev[:, 0] <= tick]
        np.add.at(C[k], (sel[:, 1], sel[:, 2]), 1)
    Bt = np.array([B if tick >= ticks // 2 else np.zeros_like(B) for tick in snap], dtype=bool)
    period_s = 0.032
    np.savez(folder / "maps_timeline.npz", tick=np.array(snap),
             sim_time_s=np.array(snap) * period_s, P=C * 0.5, V=C > 0, B=Bt, C=C,
             visits=C, covered=C > 0)
    validated = [{"blob": 0, "tick": ticks // 3}, {"blob": 1, "tick": ticks // 2}]
    (folder / "hotspots.json").write_text(json.dumps(
        {"hotspots_found": 2, "validated": validated, "rejected": {"duplicate": 0, "false": 0},
         "stop_reason": "", "stop_tick": None}), encoding="utf-8")
