"""The evaluator: the ``metrics`` and ``localisation`` blocks of results.json from a run folder.

It reads only files: ``maps.npz``, ``hotspots.json`` and ``telemetry.npz`` (written by the
supervisor), ``trajectories_true.npz`` (written by the world) and ``config.toml`` (the
resolved config). Localisation error is TELEMETRY matched to the truth by tick, so the
agents never see the truth. ``python -m rant.analysis.evaluate RUN_DIR`` prints the blocks.

When the supervisor also left ``maps_timeline.npz`` (its maps every
``supervisor.snapshot_period_s`` and at the end), :func:`evaluate_run` writes
``metrics_timeline.csv``: one row per snapshot, the same metrics computed by the same
function (:func:`map_metrics`) from that snapshot, so its last row is ``results.json``.
"""

from __future__ import annotations

import csv
import json
import logging
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rant.analysis.metrics import coverage_metrics, localisation_errors, match_errors_timed
from rant.core.config import Config, load_config
from rant.core.coverage import coverage_mask

__all__ = ["TIMELINE_CSV", "TIMELINE_NPZ", "blob_coverage_mask", "evaluate_run",
           "localisation_block", "map_metrics", "metrics_timeline", "write_metrics_timeline"]

log = logging.getLogger("rant.analysis.evaluate")

TIMELINE_NPZ = "maps_timeline.npz"
TIMELINE_CSV = "metrics_timeline.csv"
# Team localisation columns of the timeline (the per-robot ones stay in results.json).
LOC_KEYS = ("mae_m", "rmse_m", "max_m", "samples")
# Map arrays that change during a run; blob_mask and blob_labels are fixed by the field.
_STATE_KEYS = ("P", "V", "B", "C", "visits", "covered")
_Matched = dict[int, tuple[np.ndarray, np.ndarray]]


def _config(run_dir: Path) -> Config:
    """The run's resolved config, or the defaults when the folder has none."""
    path = run_dir / "config.toml"
    return load_config(path if path.exists() else None)


def blob_coverage_mask(run_dir: Path) -> np.ndarray:
    """The paper's blob-vs-coverage mask (-1 visited background, 1 hotspot, 2 covered, 0)."""
    with np.load(Path(run_dir) / "maps.npz") as m:
        return coverage_mask(m["V"], m["blob_mask"])


def map_metrics(state: Mapping[str, np.ndarray],
                field: Mapping[str, np.ndarray]) -> dict[str, float | int | None]:
    """The ``metrics`` block of one map state (the final maps or one timeline snapshot).

    ``state`` holds the visited mask ``V`` and visit counts ``C`` (or their timeline
    names ``covered`` and ``visits``) and the blocked mask ``B``; ``field`` holds
    ``blob_mask`` and ``blob_labels``. The one code path for results.json and the timeline.
    """
    visited = state["V"] if "V" in state else state["covered"]
    counts = state["C"] if "C" in state else state["visits"]
    return coverage_metrics(visited, field["blob_mask"], counts, state["B"],
                            field["blob_labels"])


def _matched(run_dir: Path) -> _Matched:
    """Robot -> (ticks, errors) of TELEMETRY matched to the truth; empty without the files."""
    tel_path, true_path = run_dir / "telemetry.npz", run_dir / "trajectories_true.npz"
    if not tel_path.exists() or not true_path.exists():
        return {}
    with np.load(tel_path) as tel, np.load(true_path) as tru:
        return match_errors_timed(tel["robot"], tel["tick"], tel["x"], tel["y"],
                                  tru["ticks"], tru["x"], tru["y"])


def _cut(matched: _Matched, tick: int | None) -> dict[int, np.ndarray]:
    """The errors known by ``tick`` (all of them when ``tick`` is None)."""
    if tick is None:
        return {r: e for r, (_, e) in matched.items()}
    return {r: e[t <= tick] for r, (t, e) in matched.items()}


def localisation_block(run_dir: Path, until_tick: int | None = None) -> dict[str, Any]:
    """MAE / RMSE / max (m) per robot and team over the telemetry up to ``until_tick``
    (all of it by default); nulls when no estimate could be matched."""
    return localisation_errors(_cut(_matched(Path(run_dir)), until_tick))


def _hotspots(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "hotspots.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}


def evaluate_run(run_dir: Path) -> dict[str, Any]:
    """Metrics, localisation, hotspot counts and time to STOP_ALL of the run in ``run_dir``.

    Also writes ``metrics_timeline.csv`` when the folder has ``maps_timeline.npz``.
    """
    run_dir = Path(run_dir)
    cfg = _config(run_dir)
    with np.load(run_dir / "maps.npz") as m:
        metrics = map_metrics(m, m)
    hot = _hotspots(run_dir)
    stop_tick = hot.get("stop_tick")
    out = {
        "metrics": metrics,
        "localisation": localisation_block(run_dir),
        "hotspots_found": int(hot.get("hotspots_found", 0)),
        "hotspots_rejected": dict(hot.get("rejected", {"duplicate": 0, "false": 0})),
        "time_to_stop_all_s": (None if stop_tick is None
                               else round(stop_tick * cfg.clock.period_s, 6)),
    }
    if (run_dir / TIMELINE_NPZ).exists():
        # The timeline is an extra: a bad snapshot file must not cost the run its results.
        try:
            rows = metrics_timeline(run_dir)
            write_metrics_timeline(rows, run_dir / TIMELINE_CSV)
            if rows and any(rows[-1][f"metrics.{k}"] != v for k, v in metrics.items()):
                log.warning("%s: last snapshot differs from maps.npz", run_dir / TIMELINE_NPZ)
        except (OSError, KeyError, ValueError, IndexError) as exc:
            log.warning("metrics timeline of %s not written: %s", run_dir, exc)
    return out


def metrics_timeline(run_dir: Path) -> list[dict[str, Any]]:
    """One row per snapshot of ``maps_timeline.npz``: tick, sim_time_s, the metrics block as
    ``metrics.<name>``, team localisation as ``localisation.<name>`` over the telemetry
    received by that tick, and ``hotspots_found`` (validated by that tick)."""
    run_dir = Path(run_dir)
    with np.load(run_dir / "maps.npz") as m:
        field = {"blob_mask": m["blob_mask"], "blob_labels": m["blob_labels"]}
    with np.load(run_dir / TIMELINE_NPZ) as tl:
        ticks = np.asarray(tl["tick"], dtype=np.int64)
        times = np.asarray(tl["sim_time_s"], dtype=float)
        states = {k: tl[k] for k in _STATE_KEYS if k in tl.files}
    matched = _matched(run_dir)
    found = [int(v["tick"]) for v in _hotspots(run_dir).get("validated", [])]
    rows = []
    for k, tick in enumerate(ticks.tolist()):
        row: dict[str, Any] = {"tick": tick, "sim_time_s": float(times[k])}
        met = map_metrics({name: arr[k] for name, arr in states.items()}, field)
        row.update({f"metrics.{name}": v for name, v in met.items()})
        loc = localisation_errors(_cut(matched, tick))
        row.update({f"localisation.{name}": loc[name] for name in LOC_KEYS})
        row["hotspots_found"] = sum(t <= tick for t in found)
        rows.append(row)
    return rows


def write_metrics_timeline(rows: list[dict[str, Any]], path: Path) -> Path:
    """Write the timeline rows as CSV (None as an empty cell; floats round-trip exactly)."""
    cols = list(rows[0]) if rows else ["tick", "sim_time_s"]
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=cols)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    tmp.replace(path)
    return path


def main(argv: list[str] | None = None) -> int:
    """Print the evaluation of each run folder given on the command line as JSON."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m rant.analysis.evaluate RUN_DIR [RUN_DIR ...]", file=sys.stderr)
        return 2
    for d in args:
        print(json.dumps(evaluate_run(Path(d)), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
