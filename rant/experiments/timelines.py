"""An experiment's metrics over time: every run's timeline in one file, values at --at times.

``timelines.csv`` in the experiment folder concatenates the ``metrics_timeline.csv`` of
every completed run with its ``condition`` and ``seed``, so ``rant report`` can rebuild the
at-time tables and the curves after the run folders are gone (docs/results keep only the
experiment folder's files).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rant.analysis.evaluate import TIMELINE_CSV
from rant.analysis.timeline import values_at

TIMELINES = "timelines.csv"
Record = Mapping[str, Any]
Key = tuple[str, int]  # (condition, seed)


def _read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def collect(records: Sequence[Record], out: Path) -> Path | None:
    """Write ``out/timelines.csv`` from the run folders of the completed ``records``.

    Runs whose folder has no timeline keep the rows an earlier ``timelines.csv`` had for
    them; returns the path, or None when no run has a timeline.
    """
    path = out / TIMELINES
    old = _read_rows(path) if path.exists() else []
    wanted = {(str(r["condition"]), int(r["seed"])) for r in records if r["status"] == "ok"}
    rows: list[dict[str, str]] = []
    fresh: set[Key] = set()
    for r in records:
        src = Path(str(r.get("run_dir", ""))) / TIMELINE_CSV
        if r["status"] != "ok" or not src.is_file():
            continue
        key = (str(r["condition"]), int(r["seed"]))
        fresh.add(key)
        rows += [{"condition": key[0], "seed": str(key[1]), **row} for row in _read_rows(src)]
    rows += [row for row in old if (row["condition"], int(row["seed"])) in wanted - fresh]
    if not rows:
        return path if path.exists() else None
    cols = ["condition", "seed", *dict.fromkeys(k for row in rows for k in row
                                                  if k not in ("condition", "seed"))]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=cols, restval="")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
    return path


def load(out: Path) -> dict[Key, dict[str, np.ndarray]]:
    """``out/timelines.csv`` as (condition, seed) -> columns (float arrays, NaN if empty)."""
    path = out / TIMELINES
    if not path.exists():
        return {}
    grouped: dict[Key, list[dict[str, str]]] = {}
    for row in _read_rows(path):
        grouped.setdefault((row["condition"], int(row["seed"])), []).append(row)
    return {key: {k: np.array([float(r[k]) if r[k] else np.nan for r in rows])
                  for k in rows[0] if k not in ("condition", "seed")}
            for key, rows in grouped.items()}


def by_condition(timelines: Mapping[Key, Mapping[str, np.ndarray]], conditions: Sequence[str],
                 records: Sequence[Record]) -> dict[str, list[Mapping[str, np.ndarray]]]:
    """The timelines of the completed runs of each condition, in the conditions' order."""
    ok = {(str(r["condition"]), int(r["seed"])) for r in records if r["status"] == "ok"}
    return {c: [tl for (cond, seed), tl in sorted(timelines.items())
                if cond == c and (cond, seed) in ok] for c in conditions}


def at_values(runs: Sequence[Mapping[str, np.ndarray]], key: str, time_s: float) -> list[float]:
    """``key`` of each run at mission time ``time_s`` (NaN for a run without it)."""
    return [float(values_at(r, key, [time_s])[0]) for r in runs]


def ended_by(runs: Sequence[Mapping[str, np.ndarray]], time_s: float) -> int:
    """How many of ``runs`` had ended (their last snapshot) before ``time_s``."""
    return sum(bool(r["sim_time_s"].size) and float(np.max(r["sim_time_s"])) < time_s
               for r in runs)
