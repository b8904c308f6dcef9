"""The experiment report: paper-style table (mean, 95 % CI, paper value), verdicts, figures."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rant.analysis import figures, stats
from rant.experiments import timelines as tl
from rant.experiments.definitions import Experiment
from rant.experiments.hypotheses import Analysis, Verdict, describe, evaluate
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
CURVE_ROWS = ("metrics.world_coverage", "metrics.blob_recall", "metrics.precision", "metrics.f1",
              "metrics.blobs_detected", "hotspots_found", "metrics.redundancy",
              "localisation.mae_m")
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
    return lines + stop_all_rows(exp, records)


def _fmt_s(v: float) -> str:
    return "--" if math.isnan(v) else ("inf" if math.isinf(v) else f"{v:.0f}")


def survival(exp: Experiment, records: Sequence[Record]) -> dict[str, stats.Survival]:
    """Kaplan-Meier of the time to STOP_ALL per condition, censored at each run's end.

    The horizon of the restricted mean is the shortest of the conditions' longest runs
    (normally ``run.duration_s``), so every condition's curve is known up to it; a
    condition whose every run stopped has a curve at 0 after its last stop and sets no
    limit (then the horizon is the longest run of all).
    """
    per = {}
    for c in exp.conditions:
        ok = _ok(records, c.label)
        stop = [number(r, "time_to_stop_all_s") for r in ok]
        per[c.label] = ([s if not math.isnan(s) else number(r, "sim_time_s")
                         for s, r in zip(stop, ok, strict=True)],
                        [not math.isnan(s) for s in stop])
    longest = [max((t for t in times if not math.isnan(t)), default=math.nan)
               for times, _ in per.values() if times]
    limits = [max((t for t, e in zip(times, ev, strict=True) if not math.isnan(t)),
                  default=math.nan) for times, ev in per.values() if times and not all(ev)]
    horizon = min((e for e in limits if not math.isnan(e)),
                  default=max((e for e in longest if not math.isnan(e)), default=math.nan))
    return {label: stats.kaplan_meier(times, events, horizon)
            for label, (times, events) in per.items()}


def stop_all_rows(exp: Experiment, records: Sequence[Record]) -> list[str]:
    """Time to STOP_ALL as censored data: KM median [95 % CI] and restricted mean rows."""
    km = survival(exp, records)
    has_paper = {c.label for c in exp.conditions if exp.paper.get(c.label)}
    med, rmst = ["Time to STOP_ALL (s), Kaplan-Meier median [95 % CI]"], [""]
    horizon = next((k.horizon for k in km.values() if not math.isnan(k.horizon)), math.nan)
    rmst[0] = f"Time to STOP_ALL (s), restricted mean to {_fmt_s(horizon)} s"
    for c in exp.conditions:
        k = km[c.label]
        if k.n == 0:
            med.append("--")
            rmst.append("--")
        else:
            med.append(("not reached" if math.isnan(k.median) else _fmt_s(k.median))
                       + (f" [{_fmt_s(k.lo)}, {_fmt_s(k.hi)}]" if k.events else ""))
            rmst.append(_fmt_s(k.rmst))
        if c.label in has_paper:
            p = exp.paper[c.label].get("time_to_stop_all_s")
            med.append("--" if p is None else f"{p:.0f}")
            rmst.append("--")
    return ["| " + " | ".join(med) + " |", "| " + " | ".join(rmst) + " |"]


def verdict_lines(verdicts: Sequence[Verdict]) -> list[str]:
    """Markdown for each hypothesis: held / not held / undecided, then per test the test,
    statistic, p raw and Holm-adjusted, effect size and number of pairs."""
    out = []
    for v in verdicts:
        word = {True: "**held**", False: "**not held**", None: "**undecided** (too few runs)"}
        out += [f"- **{v.name}** {word[v.held]}: {v.claim}", f"  - test: {v.method}"]
        out += [f"  - {label}: {describe(t)}" for label, t in v.tests]
    return out


def _maps(record: Record) -> dict[str, np.ndarray] | None:
    path = Path(str(record.get("run_dir", ""))) / "maps.npz"
    if not path.exists():
        return None
    with np.load(path) as m:
        return {k: m[k] for k in ("C", "mask") if k in m.files}


CLOUD_AT_S = 120.0  # s ; default time of the particle-cloud figures of a localisation study:
# well inside every default-preset mission (the first STOP_ALL comes after about 130 s)
LOCALISATION_KEYS = ("run.localisation", "agent.pf.", "world.sensors.gps")  # key prefixes


def localisation_study(exp: Experiment) -> bool:
    """True for the localisation study and for sweeps of its settings (PF, GPS, mode): their
    reports get the MAE-versus-success section and the particle clouds at a fixed time."""
    return exp.name == "localisation" or any(
        k.startswith(LOCALISATION_KEYS) for k, _ in exp.grid)


def _stop_s(r: Record) -> float:
    return number(r, "time_to_stop_all_s") if r.get("stop_reason") == "all_hotspots" \
        else math.nan


def success_series(exp: Experiment, records: Sequence[Record]) -> list[figures.SuccessSeries]:
    """Per condition, its completed runs' MAE, hotspots, recall, STOP_ALL time and end."""
    out = []
    for c in exp.conditions:
        ok = _ok(records, c.label)
        out.append(figures.SuccessSeries(
            c.label, *(np.array([f(r) for r in ok], dtype=float).reshape(-1) for f in (
                lambda r: number(r, "localisation.mae_m"), lambda r: number(r, "hotspots_found"),
                lambda r: number(r, "metrics.blob_recall"), _stop_s,
                lambda r: number(r, "sim_time_s")))))
    return out


SUCCESS_ROWS = (Row("localisation.mae_m", "MAE (m)", 1, 3),
                Row("localisation.max_m", "Max error (m)", 1, 3),
                Row("hotspots_found", "Hotspots validated", 1, 2),
                Row("metrics.blob_recall", "Blob recall (%)", 100))


def success_lines(exp: Experiment, records: Sequence[Record]) -> list[str]:
    """Localisation error against mission success: per condition mean [95 % CI] of MAE,
    max error, hotspots and recall and the STOP_ALL count; then, over every run with a
    team MAE, Spearman's rho of the MAE with each success measure (descriptive: outside
    the hypotheses' Holm family). Empty when no run has a MAE."""
    series = success_series(exp, records)
    if not any(np.isfinite(s.mae_m).any() for s in series):
        return []
    lines = ["## Localisation error and mission success", "",
             "| Condition | Runs with a MAE | " + " | ".join(r.label for r in SUCCESS_ROWS)
             + " | STOP_ALL reached |", "|" + "---|" * (len(SUCCESS_ROWS) + 3)]
    for c in exp.conditions:
        ok = _ok(records, c.label)
        has = sum(math.isfinite(number(r, "localisation.mae_m")) for r in ok)
        stops = sum(r.get("stop_reason") == "all_hotspots" for r in ok)
        lines.append(f"| {c.label} | {has}/{len(ok)} | " + " | ".join(
            cell([number(r, row.key) for r in ok], row) for row in SUCCESS_ROWS)
            + f" | {stops}/{len(ok)} |")
    x = np.concatenate([s.mae_m for s in series])
    keep = np.isfinite(x)
    measures = (("hotspots validated", np.concatenate([s.hotspots for s in series])),
                ("blob recall", np.concatenate([s.recall for s in series])),
                ("STOP_ALL reached (1/0)",
                 np.concatenate([np.isfinite(s.stop_s).astype(float) for s in series])))
    lines += ["", f"Across the {int(keep.sum())} runs with a team MAE (conditions pooled; "
              "runs without an estimate, PF-off, have none), Spearman's rank correlation of "
              "the MAE with each success measure (two-sided; descriptive, not one of the "
              "hypotheses' tests):", ""]
    for name, y in measures:
        t = stats.spearman(x[keep].tolist(), y[keep].tolist())
        lines.append(f"- {name}: " + ("undefined (a constant or fewer than 3 runs)"
                                      if math.isnan(t.p) else
                                      f"rho = {t.statistic:.2f}, p = {t.p:.3g}"))
    return [*lines, ""]


def _has_particles(run_dir: Path) -> bool:
    """True when the run folder's particles.npz holds at least one snapshot (PF modes)."""
    path = run_dir / "particles.npz"
    if not (path.exists() and (run_dir / "results.json").exists()):
        return False
    try:
        with np.load(path) as data:
            return bool(data["robot"].size)
    except (OSError, KeyError, ValueError):
        return False


def cloud_figures(exp: Experiment, records: Sequence[Record], out: Path,
                  t_s: float) -> list[Path]:
    """Paper Fig. 5 at mission time ``t_s``: for each condition whose runs carry particles,
    one run's clouds (the smallest seed that every such condition completed), and all of
    them side by side. Runs whose folders are gone (a committed report) are skipped."""
    from rant.analysis.rundata import load_run

    seeds: dict[str, dict[int, Path]] = {}  # condition -> seed -> run folder with particles
    for c in exp.conditions:
        for r in _ok(records, c.label):
            d = Path(str(r.get("run_dir", "")))
            if _has_particles(d):
                seeds.setdefault(c.label, {})[int(r["seed"])] = d
    if not seeds:
        return []
    common = set.intersection(*(set(v) for v in seeds.values()))
    made, panels = [], []
    tag = f"{t_s:g}".replace(".", "_")
    for c in exp.conditions:
        if c.label not in seeds:
            continue
        seed = min(common or seeds[c.label])
        run = load_run(seeds[c.label][seed])
        tick = figures.cloud_tick(run, t_s)
        if tick is None:
            continue
        at = tick * run.period_s
        ended = number(run.results, "sim_time_s")
        late = " (the run ended before t)" if ended < t_s else ""
        label = f"{c.label}, seed {seed}"
        made.append(figures.particles(run, out / f"particles_at_{tag}s_{c.slug}.png", tick,
                                      f"{exp.name}: {label}, snapshot at {at:.1f} s for "
                                      f"t = {t_s:g} s{late}"))
        panels.append((label + late, run, tick))
    if panels:
        made.append(figures.cloud_comparison(panels, out / f"particle_clouds_at_{tag}s.png"))
    return made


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


def at_tables(exp: Experiment, records: Sequence[Record],
              timelines: Mapping[tuple[str, int], Mapping[str, np.ndarray]],
              at: Sequence[float]) -> list[str]:
    """Per mission time of ``at``: every timeline metric per condition, mean [95 % CI]."""
    runs = tl.by_condition(timelines, [c.label for c in exp.conditions], records)
    cols = set().union(*(r.keys() for rs in runs.values() for r in rs))
    rows = [row for row in ROWS if row.key in cols]
    lines: list[str] = []
    for t in at:
        lines += [f"### At {t:g} s of mission time", "",
                  "| Metric | " + " | ".join(c.label for c in exp.conditions) + " |",
                  "|" + "---|" * (len(exp.conditions) + 1)]
        for row in rows:
            lines.append(f"| {row.label} | " + " | ".join(
                cell(tl.at_values(runs[c.label], row.key, t), row)
                for c in exp.conditions) + " |")
        lines.append("| Runs with a timeline (of them ended before t) | " + " | ".join(
            f"{len(runs[c.label])} ({tl.ended_by(runs[c.label], t)})"
            for c in exp.conditions) + " |")
        lines.append("")
    return lines


def timeline_figures(exp: Experiment, records: Sequence[Record],
                     timelines: Mapping[tuple[str, int], Mapping[str, np.ndarray]],
                     out: Path, at: Sequence[float]) -> list[Path]:
    """Metric-versus-time curves per condition with 95 % bands (one PNG per metric)."""
    from rant.analysis.timeline_figures import metric_curves

    runs = tl.by_condition(timelines, [c.label for c in exp.conditions], records)
    made = []
    for key in CURVE_ROWS:
        row = next(r for r in ROWS if r.key == key)
        path = metric_curves(row.label, key, runs, out / f"timeline_{key.split('.')[-1]}.png",
                             row.scale, at)
        if path is not None:
            made.append(path)
    return made


def write_report(exp: Experiment, records: Sequence[Record], out: Path,
                 seeds: Sequence[int], plots: bool = True, analysis: Analysis | None = None,
                 at: Sequence[float] = (), cloud_at: float | None = None) -> Path:
    """Write ``out/report.md`` (and ``out/figures/*.png`` when ``plots``); returns its path.

    ``analysis`` holds the levels and margin of the tests (default: the config defaults);
    ``at`` the mission times (s) at which every metric is also tabulated, from the runs'
    timelines (collected into ``out/timelines.csv``). ``cloud_at`` is the mission time (s)
    of the particle-cloud figures (default :data:`CLOUD_AT_S` for a localisation study,
    none for the others); a localisation study also gets its MAE-versus-success section.
    """
    an = analysis or Analysis.from_config()
    sizes = [int(c.value) for c in exp.conditions] if exp.name == "team-size" else []
    verdicts = evaluate(exp.name, records, sizes, an)
    failed = [r for r in records if r["status"] != "ok"]
    tl.collect(records, out)
    timelines = tl.load(out)
    made = make_figures(exp, records, out / "figures") if plots else []
    if plots and timelines:
        made += timeline_figures(exp, records, timelines, out / "figures", at)
    loc = localisation_study(exp)
    success = success_lines(exp, records) if loc else []
    if plots and success:
        made.append(figures.mae_vs_success(success_series(exp, records),
                                           out / "figures" / "mae_vs_success.png"))
    if cloud_at is None and loc:
        cloud_at = CLOUD_AT_S
    if plots and cloud_at is not None:
        made += cloud_figures(exp, records, out / "figures", cloud_at)
    fixed = (["Every cell also sets: " + ", ".join(f"`{t}`" for t in exp.base) + ".", ""]
             if exp.grid and exp.base else [])
    lines = [f"# Experiment {exp.name}", "", exp.description + ".", "", *fixed,
             f"{len(records)} runs: {len(exp.conditions)} conditions x {len(seeds)} seeds "
             f"({', '.join(map(str, seeds))}); {len(failed)} failed. Cells: mean "
             "[95 % confidence interval, Student t] over the runs that completed; 'paper' is "
             "the paper's single run where it reports one. Time to STOP_ALL is censored at "
             "the end of the runs that never reached it (Kaplan-Meier).", "",
             "## At the end of each run (STOP_ALL or time limit)", "",
             *table(exp, records), ""]
    if at:
        lines += ["## At fixed mission times", "",
                  "From each run's metrics_timeline.csv: the last map snapshot at or before "
                  "t; a run that ended before t counts with its end state." if timelines else
                  "No run of this experiment left a metrics timeline (maps_timeline.npz).", ""]
        if timelines:
            lines += at_tables(exp, records, timelines, at)
    lines += success
    if verdicts:
        n_tests = sum(len(v.tests) for v in verdicts)
        lines += [f"## Hypotheses (alpha = {an.alpha:g} family-wise: Holm over the {n_tests} "
                  "tests of this report; paired by seed)", "", *verdict_lines(verdicts), ""]
    else:
        why = ("A sweep is descriptive: it tests no hypothesis (compare its cells in the "
               "tables and curves)." if exp.grid else
               "This experiment is descriptive: the paper states no hypothesis for it."
               if exp.name == "weather" else "Not enough conditions to test the hypotheses.")
        lines += ["## Hypotheses", "", why, ""]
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
