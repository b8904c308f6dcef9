"""The evaluator: the ``metrics`` and ``localisation`` blocks of results.json from a run folder.

It reads only files: ``maps.npz``, ``hotspots.json`` and ``telemetry.npz`` (written by the
supervisor), ``trajectories_true.npz`` (written by the world) and ``config.toml`` (the
resolved config). Localisation error is TELEMETRY matched to the truth by tick, so the
agents never see the truth. ``python -m rant.analysis.evaluate RUN_DIR`` prints the blocks.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from rant.analysis.metrics import coverage_metrics, localisation_errors, match_errors
from rant.core.config import Config, load_config
from rant.core.coverage import coverage_mask

__all__ = ["blob_coverage_mask", "evaluate_run", "localisation_block"]


def _config(run_dir: Path) -> Config:
    """The run's resolved config, or the defaults when the folder has none."""
    path = run_dir / "config.toml"
    return load_config(path if path.exists() else None)


def blob_coverage_mask(run_dir: Path) -> np.ndarray:
    """The paper's blob-vs-coverage mask (-1 visited background, 1 hotspot, 2 covered, 0)."""
    with np.load(Path(run_dir) / "maps.npz") as m:
        return coverage_mask(m["V"], m["blob_mask"])


def localisation_block(run_dir: Path) -> dict[str, Any]:
    """MAE / RMSE / max (m) per robot and team; nulls when no estimate could be matched."""
    run_dir = Path(run_dir)
    tel_path, true_path = run_dir / "telemetry.npz", run_dir / "trajectories_true.npz"
    if not tel_path.exists() or not true_path.exists():
        return localisation_errors({})
    with np.load(tel_path) as tel, np.load(true_path) as tru:
        errors = match_errors(tel["robot"], tel["tick"], tel["x"], tel["y"],
                              tru["ticks"], tru["x"], tru["y"])
    return localisation_errors(errors)


def evaluate_run(run_dir: Path) -> dict[str, Any]:
    """Metrics, localisation, hotspot counts and time to STOP_ALL of the run in ``run_dir``."""
    run_dir = Path(run_dir)
    cfg = _config(run_dir)
    with np.load(run_dir / "maps.npz") as m:
        metrics = coverage_metrics(m["V"], m["blob_mask"], m["C"], m["B"], m["blob_labels"])
    hot_path = run_dir / "hotspots.json"
    hot = json.loads(hot_path.read_text(encoding="utf-8")) if hot_path.exists() else {}
    stop_tick = hot.get("stop_tick")
    return {
        "metrics": metrics,
        "localisation": localisation_block(run_dir),
        "hotspots_found": int(hot.get("hotspots_found", 0)),
        "hotspots_rejected": dict(hot.get("rejected", {"duplicate": 0, "false": 0})),
        "time_to_stop_all_s": (None if stop_tick is None
                               else round(stop_tick * cfg.clock.period_s, 6)),
    }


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
