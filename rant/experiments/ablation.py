"""Paired contrasts of the coordination ablation (issue 12, item 4), from its runs.csv.

The ablation's grid (``rant/experiments/grids/coordination-ablation*.toml``) crosses
coordination, the BLOB survey radius, the BLOCK radius and the two readings of the paper's
OFF. Which factor makes coordination help or hurt is read from paired differences (every
cell shares seeds 1..K: the same field, layout and spawn), one family per report:

- ON against OFF (the default reading, own forbidden list) and against strict OFF, for every
  survey radius and BLOCK radius: 2 x 2 x 3 contrasts;
- the survey against none, with coordination ON (today's BLOCK) and OFF (default reading).

Each is :func:`rant.analysis.stats.paired` (two-sided), Holm-adjusted over the family.
``python -m rant.experiments.ablation DIR`` prints them as the bullets of the report.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rant.analysis import stats
from rant.core.config import load_config
from rant.experiments.hypotheses import describe
from rant.experiments.records import experiment_meta, number, read_csv

COORD = "grid.run.coordination"
SURVEY = "grid.agent.fsm.survey_radius_m"
BLOCK = "grid.supervisor.block_radius_m"
FORBID = "grid.agent.fsm.forbid_when_uncoordinated"
Record = Mapping[str, Any]


@dataclass(frozen=True)
class Contrast:
    """One paired contrast: its label and the test of a - b over the shared seeds."""

    label: str
    result: stats.TestResult


def _cell(records: Sequence[Record], metric: str, coord: bool, survey: float,
          block: float, forbid: bool) -> dict[int, float]:
    """``metric`` by seed in one cell of the grid (completed runs only); the boolean factors
    are bools as :func:`rant.experiments.records.read_csv` parses them."""
    return {int(r["seed"]): number(r, metric) for r in records
            if r["status"] == "ok" and r[COORD] == coord
            and float(r[SURVEY]) == survey and float(r[BLOCK]) == block
            and r[FORBID] == forbid}


def _levels(records: Sequence[Record], key: str) -> list[float]:
    """The sorted levels of a numeric grid factor."""
    return sorted({float(r[key]) for r in records})


def contrasts(records: Sequence[Record], metric: str = "metrics.blob_recall",
              preset: str | None = None) -> list[Contrast]:
    """The family of paired contrasts above, Holm-adjusted; the survey contrasts are taken
    at the BLOCK radius of ``preset`` (today's design)."""
    today = load_config(preset=preset).supervisor.block_radius_m
    out: list[tuple[str, stats.TestResult]] = []

    def test(label: str, a: dict[int, float], b: dict[int, float]) -> None:
        x, y = stats.pair_up(a, b)
        out.append((label, stats.paired(x, y)))

    surveys, blocks = _levels(records, SURVEY), _levels(records, BLOCK)
    for s in surveys:
        for b in blocks:
            on = _cell(records, metric, True, s, b, True)
            test(f"ON vs OFF | survey {s:g} m, block {b:g} m",
                 on, _cell(records, metric, False, s, b, True))
            test(f"ON vs strict OFF | survey {s:g} m, block {b:g} m",
                 on, _cell(records, metric, False, s, b, False))
    if len(surveys) == 2:
        none, survey = surveys
        test(f"survey {survey:g} m vs 0 | ON, block {today:g} m",
             _cell(records, metric, True, survey, today, True),
             _cell(records, metric, True, none, today, True))
        test(f"survey {survey:g} m vs 0 | OFF (default reading)",
             _cell(records, metric, False, survey, today, True),
             _cell(records, metric, False, none, today, True))
    adjusted = stats.holm([t for _, t in out])
    return [Contrast(label, t) for (label, _), t in zip(out, adjusted, strict=True)]


def bullet(c: Contrast, metric: str) -> str:
    """One markdown line: the label, the mean paired difference and the test."""
    e = c.result.estimate
    short = metric.rsplit(".", 1)[-1].replace("_", " ")
    diff = (f"{short} {100 * e.mean:+.1f} pp [{100 * e.lo:+.1f}, {100 * e.hi:+.1f}]"
            if e is not None and e.n else f"{short}: no pairs")
    test = describe(replace(c.result, estimate=None))  # the difference is given above, in pp
    return f"- {c.label}: {diff} (mean paired difference, t 95 % CI); {test}"


def main(argv: Sequence[str] | None = None) -> int:
    """Print the contrasts of an ablation folder (``runs.csv`` inside); 2 on bad input."""
    ap = argparse.ArgumentParser(prog="python -m rant.experiments.ablation",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="an ablation's output folder (holds runs.csv)")
    ap.add_argument("--metric", default="metrics.blob_recall",
                    help="a runs.csv column (a fraction; default metrics.blob_recall)")
    args = ap.parse_args(argv)
    path = args.folder / "runs.csv"
    if not path.is_file():
        print(f"error: {path} not found: give the folder an ablation sweep wrote "
              "(rant experiment sweep --grid .../coordination-ablation*.toml --out DIR)",
              file=sys.stderr)
        return 2
    records = read_csv(path)
    missing = [k for k in (COORD, SURVEY, BLOCK, FORBID) if records and k not in records[0]]
    if not records or missing:
        print(f"error: {path} is not a coordination ablation: no column {', '.join(missing)}"
              if missing else f"error: {path} holds no runs", file=sys.stderr)
        return 2
    preset = experiment_meta(args.folder).get("preset")
    for c in contrasts(records, args.metric, preset):
        print(bullet(c, args.metric))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
