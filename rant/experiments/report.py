"""The experiment report: paper-style table (mean, 95 % CI, paper value), verdicts, figures."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rant.analysis import figures, stats
from rant.experiments.definitions import Experiment
from rant.experiments.hypotheses import Verdict, evaluate
from rant.experiments.records import number

Record = Mapping[str, Any]


@dataclass(frozen=True)
class Row:
    """A table row: record key, label, display scale (100 for %) and decimals."""

    key: str
    label: str
    scale: float = 1.0
    digits: int = 1


ROWS = (
    Row("metrics.world_coverage", "World coverage (%)", 100),
    Row("metrics.blob_recall", "Blob recall (%)", 100),
    Row("metrics.precision", "Precision on coverage (%)", 100),
    Row("metrics.f1", "F1 score", 1, 3),
    Row("metrics.accuracy", "Accuracy (whole world, %)", 100),
    Row("metrics.blobs_detected", "Blobs detected (>= 1 cell, of 4)", 1, 2),
    Row("hotspots_found", "Hotspots validated (BULLSEYE)", 1, 2),
    Row("time_to_stop_all_s", "Time to STOP_ALL (s), runs that stopped", 1, 0),
    Row("metrics.blob_cells", "Blob cells (total)", 1, 0),
    Row("metrics.blob_cells_covered", "Blob cells covered", 1, 0),
    Row("metrics.covered_cells", "Covered cells (any)", 1, 0),
    Row("metrics.samples", "Samples", 1, 0),
    Row("metrics.redundancy", "Redundancy", 1, 3),
    Row("metrics.visit_entropy", "Visit entropy", 1, 2),
    Row("metrics.blocked_fraction", "Blocked fraction (%)", 100),
    Row("derived.blob_mode_fraction", "Telemetry in BLOB mode (%)", 100),
    Row("localisation.mae_m", "Localisation MAE (m)", 1, 3),
    Row("localisation.rmse_m", "Localisation RMSE (m)", 1, 3),
    Row("localisation.max_m", "Localisation max (m)", 1, 3),
    Row("messages.dropped", "Radio messages dropped", 1, 0),
    Row("robots_lost.count", "Robots lost", 1, 2),
    Row("wall_time_s", "Wall time per run (s)", 1, 1),
)
# Readable names of the experiments' factors, for the x axis of the metric figures.
FACTOR_NAMES = {"run.robots": "team size N", "run.coordination": "coordination",
                "run.localisation": "localisation", "run.weather": "weather"}
BAR_ROWS = ("metrics.world_coverage", "metrics.blob_recall", "metrics.f1",
            "metrics.redundancy", "localisation.mae_m")


def _ok(records: Sequence[Record], cond: str) -> list[Record]:
    return [r for r in records if r["condition"] == cond and r["status"] == "ok"]


def cell(values: Sequence[float], row: Row) -> str:
    """'mean [lo, hi]' in display units; '--' when no run defined the metric."""
    s = stats.summarize([v * row.scale for v in values])
    if s.n == 0:
        return "--"
    d = row.digits
    if s.n == 1 or math.isnan(s.lo):
        return f"{s.mean:.{d}f} (n=1)"
    return f"{s.mean:.{d}f} [{s.lo:.{d}f}, {s.hi:.{d}f}]"


def table(exp: Experiment, records: Sequence[Record]) -> list[str]:
    """Markdown table: one row per metric, per condition ours then the paper's value."""
    has_paper = {c.label for c in exp.conditions if exp.paper.get(c.label)}
    head = ["Metric"]
    for c in exp.conditions:
        head.append(f"{c.label}")
        if c.label in has_paper:
            head.append(f"{c.label} paper")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in ROWS:
        cells = [row.label]
        for c in exp.conditions:
            cells.append(cell([number(r, row.key) for r in _ok(records, c.label)], row))
            if c.label in has_paper:
                p = exp.paper[c.label].get(row.key)
                cells.append("--" if p is None else f"{p * row.scale:.{row.digits}f}")
        lines.append("| " + " | ".join(cells) + " |")
    counts = ["Runs ok / total"]
    stops = ["STOP_ALL reached (runs)"]
    for c in exp.conditions:
        mine = [r for r in records if r["condition"] == c.label]
        ok = _ok(records, c.label)
        counts.append(f"{len(ok)}/{len(mine)}")
        stops.append(f"{sum(r.get('stop_reason') == 'all_hotspots' for r in ok)}/{len(ok)}")
        if c.label in has_paper:
            counts.append("1 run")
            stops.append("yes" if "time_to_stop_all_s" in exp.paper[c.label] else "no")
    lines += ["| " + " | ".join(counts) + " |", "| " + " | ".join(stops) + " |"]
    return lines


def verdict_lines(verdicts: Sequence[Verdict]) -> list[str]:
    """Markdown for each hypothesis: held / not held / undecided, statistic and p."""
    out = []
    for v in verdicts:
        word = {True: "**held**", False: "**not held**", None: "**undecided** (too few runs)"}
        out += [f"- **{v.name}** {word[v.held]}: {v.claim}", f"  - test: {v.method}",
                f"  - result: {v.line()}"]
    return out


def _maps(record: Record) -> dict[str, np.ndarray] | None:
    path = Path(str(record.get("run_dir", ""))) / "maps.npz"
    if not path.exists():
        return None
    with np.load(path) as m:
        return {k: m[k] for k in ("C", "mask") if k in m.files}


def make_figures(exp: Experiment, records: Sequence[Record], out: Path) -> list[Path]:
    """Per-condition panels (mean visit counts, first seed's mask), metric bars, run figures."""
    made: list[Path] = []
    heat, masks = [], []
    for c in exp.conditions:
        loaded = [(r, m) for r in _ok(records, c.label) if (m := _maps(r)) is not None]
        if loaded:
            heat.append((f"{c.label} (mean of {len(loaded)})",
                         np.mean([m["C"] for _, m in loaded], axis=0)))
            masks.append((f"{c.label}, seed {loaded[0][0]['seed']}", loaded[0][1]["mask"]))
            made += figures.make_run_figures(loaded[0][0]["run_dir"])
    if heat:
        made.append(figures.visit_heatmaps(heat, out / "visits_by_condition.png",
                                           f"{exp.name}: visit counts per condition"))
        made.append(figures.mask_panels(masks, out / "masks_by_condition.png",
                                         f"{exp.name}: blob vs coverage"))
    factor = f"{FACTOR_NAMES.get(exp.factor, exp.factor)} ({exp.factor})"
    for key in BAR_ROWS:
        row = next(r for r in ROWS if r.key == key)
        values = [[number(r, key) * row.scale for r in _ok(records, c.label)]
                  for c in exp.conditions]
        if all(stats.summarize(v).n == 0 for v in values):
            continue
        paper = [exp.paper.get(c.label, {}).get(key) for c in exp.conditions]
        made.append(figures.metric_by_condition(
            row.label, [c.label for c in exp.conditions], values,
            out / f"{key.split('.')[-1]}.png", factor, exp.name,
            [None if p is None else p * row.scale for p in paper]))
    return made


def write_report(exp: Experiment, records: Sequence[Record], out: Path,
                 seeds: Sequence[int], plots: bool = True) -> Path:
    """Write ``out/report.md`` (and ``out/figures/*.png`` when ``plots``); returns its path."""
    sizes = [int(c.value) for c in exp.conditions] if exp.name == "team-size" else []
    verdicts = evaluate(exp.name, records, sizes)
    failed = [r for r in records if r["status"] != "ok"]
    made = make_figures(exp, records, out / "figures") if plots else []
    lines = [f"# Experiment {exp.name}", "", exp.description + ".", "",
             f"{len(records)} runs: {len(exp.conditions)} conditions x {len(seeds)} seeds "
             f"({', '.join(map(str, seeds))}); {len(failed)} failed. Cells: mean "
             "[95 % confidence interval, Student t] over the runs that completed; 'paper' is "
             "the paper's single run where it reports one.", "", *table(exp, records), ""]
    if verdicts:
        lines += ["## Hypotheses (alpha = 0.05, over seeds)", "", *verdict_lines(verdicts), ""]
    else:
        lines += ["## Hypotheses", "", "This experiment is descriptive: the paper states no "
                  "hypothesis for it." if exp.name == "weather" else
                  "Not enough conditions to test the hypotheses.", ""]
    if failed:
        lines += ["## Failed runs", "", "| run | error |", "|---|---|"]
        lines += [f"| {Path(str(r['run_dir'])).name} | {str(r['error'])[:200]} |"
                  for r in failed]
        lines.append("")
    if made:
        lines += ["## Figures", ""]
        rel = [p.relative_to(out) if p.is_relative_to(out) else p for p in made]
        lines += [f"- [{r}]({r})" for r in sorted(rel, key=lambda r: (len(r.parts), str(r)))]
        lines.append("")
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
