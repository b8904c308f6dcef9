"""Build a synthetic run folder with the file shapes a real run writes (for tests).

No key list is kept here: ``results.json`` is assembled by the launcher's own code
(:func:`rant.launch.results.assemble_results`) from synthetic per-process stats and a
synthetic evaluation, so a key the runtime adds appears here too. ``tests/
test_synthetic_run.py`` holds the folder against the real writers: every key of a real
``results.json``, the arrays of the supervisor's and the world's files, the real
evaluator reading the folder without error.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import tomli_w
from scipy import ndimage

from rant.core.config import Config, default_dict, load_config
from rant.core.messages import EnvState
from rant.launch.results import assemble_results

G = 50
HALF = 5.0
CENTRES = np.array([[-2.5, 2.5], [2.5, 2.5], [-2.5, -1.0], [2.5, -1.0]])
MODE_NAMES = ("EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE")
HOTSPOTS_FOUND = 2


def cell_centres() -> tuple[np.ndarray, np.ndarray]:
    """X and Y (G,G) of cell centres; row j = y, column i = x."""
    c = -HALF + (np.arange(G) + 0.5) * (2 * HALF / G)
    return np.meshgrid(c, c)


def _config(robots: int, seed: int) -> Config:
    return load_config(overrides=[f"run.robots={robots}", f"run.seed={seed}"])


def process_stats(robots: int, ticks: int = 200) -> dict[str, dict[str, Any]]:
    """What world, supervisor and each agent write to ``proc/<name>.json`` (the fields
    :func:`assemble_results` reads), for a run that ran to its time limit."""
    period = load_config().clock.period_s
    counts = {"invalid": 0, "lost_in_transit": 0}
    world = {"role": "world", "ticks": ticks, "sim_time_s": round(ticks * period, 6),
             "stop_reason": "time_limit", "robots_lost": [], "hotspots": HOTSPOTS_FOUND,
             "robots_joined": [{"robot": r, "tick": 0} for r in range(robots)],
             "supervisor_events": [], "sent": 0, "dropped": 0, "digest": "11" * 16, **counts}
    supervisor = {"role": "supervisor", "hotspots": HOTSPOTS_FOUND, "resumed": None,
                  "sent": 400, "dropped": 4, "digest": "22" * 16, **counts}
    agents = {f"agent-{r}": {"role": "agent", "robot": r, "sent": 600 // robots,
                             "dropped": 8 // robots, "digest": f"{r + 3:02x}" * 16, **counts}
              for r in range(robots)}
    return {"world": world, "supervisor": supervisor, **agents}


def _write_stats(folder: Path, stats: dict[str, dict[str, Any]]) -> None:
    proc = folder / "proc"
    proc.mkdir(parents=True, exist_ok=True)
    for name, data in stats.items():
        (proc / f"{name}.json").write_text(json.dumps(data), encoding="utf-8")


def evaluation(robots: int, metrics: dict[str, float] | None = None) -> dict[str, Any]:
    """The blocks the evaluator adds (``rant.analysis.evaluate.evaluate_run``), synthetic."""
    m = {"world_coverage": 0.12, "blob_recall": 0.4, "precision": 0.2, "f1": 0.27,
         "accuracy": 0.84, "blobs_detected": 3, "redundancy": 0.5, "visit_entropy": 4.2,
         "blocked_fraction": 0.03, "blob_cells": 180, "blob_cells_covered": 72,
         "covered_cells": 300, "samples": 600}
    m.update(metrics or {})
    per = {str(r): {"mae_m": 0.1 + 0.01 * r, "rmse_m": 0.15, "max_m": 0.6, "samples": 20}
           for r in range(robots)}
    return {"metrics": m,
            "localisation": {"mae_m": 0.12, "rmse_m": 0.15, "max_m": 0.6,
                             "samples": 20 * robots, "per_robot": per},
            "hotspots_found": HOTSPOTS_FOUND,
            "hotspots_rejected": {"duplicate": 0, "false": 1},
            "time_to_stop_all_s": None}


def results_dict(robots: int, seed: int, metrics: dict[str, float] | None = None,
                 ticks: int = 200, **top: Any) -> dict[str, Any]:
    """A results.json dict with every key a real run writes (see the module docstring).

    ``metrics`` replaces some metric values; ``top`` some top-level values (only keys a
    real results.json has).
    """
    with tempfile.TemporaryDirectory() as tmp:
        _write_stats(Path(tmp), process_stats(robots, ticks))
        out = assemble_results(_config(robots, seed), Path(tmp), 1.5,
                               evaluate=lambda _: evaluation(robots, metrics))
    out["supervisor_restarts"] = []  # rant.launch.launcher.launch adds it after assembling
    unknown = set(top) - set(out)
    if unknown:
        raise KeyError(f"not keys of results.json: {sorted(unknown)}")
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
    _write_stats(folder, process_stats(robots, ticks))
    (folder / "results.json").write_text(
        json.dumps(results or results_dict(robots, seed, ticks=ticks)), encoding="utf-8")
    weather = _config(robots, seed).active_weather
    env = EnvState(weather="clear", **{f: getattr(weather, f)
                                       for f in EnvState.__struct_fields__ if f != "weather"})
    (folder / "environment_state.json").write_text(
        json.dumps(msgspec.to_builtins(env)), encoding="utf-8")

    X, Y = cell_centres()
    centres = CENTRES
    R = sum(np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 0.6**2)) for cx, cy in centres)
    R = R / R.max()
    blob = R > 0.45
    labels = ndimage.label(blob)[0].astype(np.int32)  # 0 off-blob, k + 1 on blob k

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

    C = np.zeros((G, G), dtype=np.int64)
    events = []  # (tick, j, i) of every sample, for the timeline
    for r in range(robots):
        ok = np.isfinite(x[r])
        i = np.clip(((x[r][ok] + HALF) / 0.2).astype(int), 0, G - 1)
        j = np.clip(((y[r][ok] + HALF) / 0.2).astype(int), 0, G - 1)
        np.add.at(C, (j, i), 1)
        events += list(zip(t[ok], j, i, strict=True))
    extra = blob & (rng.random((G, G)) < 0.3)
    C[extra] += 2
    V = C > 0
    B = (X - centres[0, 0]) ** 2 + (Y - centres[0, 1]) ** 2 < 0.8**2
    mask = np.where(blob, np.where(V > 0, 2, 1), np.where(V > 0, -1, 0)).astype(np.int8)
    np.savez(folder / "maps.npz", R=R, blob_mask=blob, blob_labels=labels, P=C * 0.5, V=V,
             B=B, C=C, mask=mask, blob_centers=centres,
             extent=np.array([-HALF, HALF, -HALF, HALF]))

    rows = [(r, k) for k in range(0, ticks, 10) for r in range(robots) if np.isfinite(x[r, k])]
    rid = np.array([r for r, _ in rows], dtype=np.int64)
    tk = np.array([k for _, k in rows], dtype=np.int64)
    tx = x[rid, tk] + rng.normal(0, 0.05, rid.size)
    ty = y[rid, tk] + rng.normal(0, 0.05, rid.size)
    mode = ((tk // 50) % 3).astype(np.int8)
    np.savez(folder / "telemetry.npz", robot=rid, tick=tk, x=tx, y=ty, theta=theta[rid, tk],
             mode=mode, neff=np.full(rid.size, 120.0), mode_names=np.array(MODE_NAMES))
    K = 30
    np.savez(folder / "particles.npz", robot=rid, tick=tk,
             px=tx[:, None] + rng.normal(0, 0.05, (rid.size, K)),
             py=ty[:, None] + rng.normal(0, 0.05, (rid.size, K)))
    hot = {"hotspots_found": HOTSPOTS_FOUND, "hotspots_to_stop": len(centres),
           "validated": [{"blob": b, "tick": 40 * (b + 1), "robot": 0, "seq": b,
                          "x": float(centres[b, 0]) + 0.1, "y": float(centres[b, 1]),
                          "center_m": centres[b].tolist(), "error_m": 0.1, "blocked": True}
                         for b in range(HOTSPOTS_FOUND)],
           "rejected": {"duplicate": 0, "false": 1}, "stop_reason": "", "stop_tick": None,
           "counts": {"sample_requests": 600}, "blob_centers_m": centres.tolist()}
    (folder / "hotspots.json").write_text(json.dumps(hot, indent=2), encoding="utf-8")
    if timeline_period > 0:  # the timeline's own hotspots.json, validated along the way
        _write_timeline(folder, ticks, timeline_period, events, extra, B, seed)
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
