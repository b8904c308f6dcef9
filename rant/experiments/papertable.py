"""Every number the paper reports, beside the runs of each preset, each with a verdict.

The paper reports one run per condition; we run many seeds. A paper number is
**reproduced** when it lies within the central 95 % of our runs (2.5th-97.5th percentile:
one draw compared with the spread of draws, not with the interval of our mean). Otherwise,
where the paper compares conditions (N = 1 -> 3 -> 5; coordination off -> on), the
verdict is about the comparison: **same direction** when our mean moves the way the
paper's number moves, **contradicted** when it moves the other way; a number with no
comparison is **not reproduced** (ours higher or lower).

``python -m rant.experiments.papertable docs/results`` prints the markdown table that
``docs/results/README.md`` carries.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rant.experiments.definitions import experiment
from rant.experiments.records import number, read_csv
from rant.experiments.report import ROWS, Row

STUDIES = ("team-size", "coordination", "localisation")
PRESETS = ("default", "paper")
# The condition each paper number is compared with (the paper's own comparisons).
BASELINE = {("team-size", "N=3"): "N=1", ("team-size", "N=5"): "N=3",
            ("coordination", "on"): "off"}
_ROW = {r.key: r for r in ROWS} | {"time_to_stop_all_s": Row("time_to_stop_all_s",
                                                             "Time to STOP_ALL (s)", 1, 0)}


@dataclass(frozen=True)
class Cell:
    """Our runs of one condition for one metric: mean, 2.5-97.5 % range, verdict."""

    n: int
    mean: float
    lo: float
    hi: float
    verdict: str


def _values(records: Sequence[Mapping[str, Any]], cond: str, key: str) -> list[float]:
    ok = [r for r in records if r["condition"] == cond and r["status"] == "ok"]
    vals = [number(r, key) for r in ok]
    return [v for v in vals if not math.isnan(v)]


def judge(paper: float, ours: Sequence[float], paper_base: float | None = None,
          ours_base: Sequence[float] = ()) -> Cell:
    """The verdict on one paper number given our runs (and the compared condition's)."""
    if not ours:
        return Cell(0, math.nan, math.nan, math.nan, "no runs")
    a = np.asarray(ours, dtype=float)
    lo, hi = (float(q) for q in np.percentile(a, [2.5, 97.5]))
    mean = float(a.mean())
    if lo - 1e-12 <= paper <= hi + 1e-12:
        return Cell(len(a), mean, lo, hi, "reproduced")
    if paper_base is not None and ours_base and paper != paper_base:
        d_paper = paper - paper_base
        d_ours = mean - float(np.mean(ours_base))
        same = d_ours * d_paper > 0
        return Cell(len(a), mean, lo, hi, "same direction" if same else "contradicted")
    return Cell(len(a), mean, lo, hi,
                "not reproduced (ours higher)" if mean > paper else "not reproduced (ours lower)")


def _fmt(cell: Cell, row: Row) -> str:
    if cell.n == 0:
        return "--"
    s, d = row.scale, row.digits
    return f"{cell.mean * s:.{d}f} [{cell.lo * s:.{d}f}, {cell.hi * s:.{d}f}]"


def rows(results: Path, presets: Sequence[str] = PRESETS) -> list[str]:
    """Markdown table rows: study, condition, metric, paper, then per preset ours + verdict."""
    head = ["Study", "Condition", "Metric", "Paper"]
    for p in presets:
        head += [f"{p}: mean [2.5-97.5 % of runs]", f"{p}: verdict"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for study in STUDIES:
        exp = experiment(study)
        recs = {p: _read(results / study / p / "runs.csv") for p in presets}
        for cond, values in exp.paper.items():
            base = BASELINE.get((study, cond))
            for key, paper in values.items():
                row = _ROW.get(key, Row(key, key, 1, 3))
                cells = [study, cond, row.label, f"{paper * row.scale:.{row.digits}f}"]
                for p in presets:
                    ours = _values(recs[p], cond, key)
                    pb = exp.paper.get(base, {}).get(key) if base else None
                    c = judge(paper, ours, pb, _values(recs[p], base, key) if base else ())
                    cells += [_fmt(c, row), c.verdict]
                out.append("| " + " | ".join(cells) + " |")
    return out


def _read(path: Path) -> list[dict[str, Any]]:
    return read_csv(path) if path.is_file() else []


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table for a results folder laid out as ``DIR/<study>/<preset>/runs.csv``."""
    ap = argparse.ArgumentParser(prog="python -m rant.experiments.papertable",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="folder of <study>/<preset>/runs.csv")
    ap.add_argument("--presets", default=",".join(PRESETS), help="comma-separated preset folders")
    a = ap.parse_args(argv)
    if not a.results.is_dir():
        ap.error(f"{a.results} is not a folder (expected DIR/<study>/<preset>/runs.csv)")
    print("\n".join(rows(a.results, [p for p in a.presets.split(",") if p])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
