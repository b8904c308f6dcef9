"""The ``rant`` console script: ``rant experiment NAME``, ``rant experiment sweep --grid
FILE.toml`` and ``rant report DIR``.

Bad arguments print a message and exit with code 2; a finished experiment exits 0 even if
some runs failed (they are in runs.csv and report.md), 1 if every run failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rant.core.config import ConfigError, load_config

if TYPE_CHECKING:
    from rant.experiments.definitions import Experiment


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of "
                                         "integers") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"'{text}': need one or more positive integers")
    return values


def _times(text: str) -> list[float]:
    """``--at 120,240``: positive mission times in seconds."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of "
                                         "seconds") from None
    if not values or any(not v > 0 or v == float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"'{text}': need one or more positive times (s)")
    return sorted(set(values))


def _positive(kind: type) -> object:
    def parse(text: str) -> object:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a {kind.__name__}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"'{text}' must be positive")
        return value
    return parse


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``rant``."""
    from rant.experiments.definitions import NAMES

    p = argparse.ArgumentParser(prog="rant", description="RANT experiments over seeds.")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("experiment", help="run one of the paper's studies over seeds")
    e.add_argument("name", choices=(*NAMES, "sweep"),
                   help="a named study, or 'sweep' for a factorial grid (--grid)")
    e.add_argument("--grid", type=Path, default=None, metavar="FILE.toml",
                   help="sweep only: a [grid] table of dotted config keys to value lists")
    e.add_argument("--at", type=_times, default=[], metavar="T1,T2",
                   help="also report every metric at these mission times (s)")
    e.add_argument("--seeds", type=_positive(int), default=5, help="seeds per condition")
    e.add_argument("--first-seed", type=int, default=1, help="seeds are first..first+K-1")
    e.add_argument("--jobs", type=_positive(int), default=max(1, (os.cpu_count() or 2) // 2),
                   help="runs in parallel (each is several processes)")
    e.add_argument("--duration", type=_positive(float), default=None,
                   help="simulated seconds per run (run.duration_s)")
    e.add_argument("--out", type=Path, default=None, help="output folder")
    e.add_argument("--robots-list", type=_int_list, default=None,
                   help="team sizes for team-size, e.g. 1,3,5")
    e.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="config override for every run")
    e.add_argument("--config", default=None, help="base TOML config for every run")
    e.add_argument("--timeout", type=_positive(float), default=None,
                   help="wall seconds before a run is killed (default 3 x duration + 120)")
    e.add_argument("--in-process", action="store_true",
                   help="run serially in this process (debugging; no isolation)")
    e.add_argument("--no-plots", action="store_true", help="skip the figures")
    e.add_argument("--retry-failed", action="store_true",
                   help="keep the runs OUT/runs.csv has as ok; run only failed or missing ones")
    r = sub.add_parser("report", help="rebuild report.md and figures from an experiment folder")
    r.add_argument("out", type=Path)
    r.add_argument("--no-plots", action="store_true")
    r.add_argument("--at", type=_times, default=None, metavar="T1,T2",
                   help="mission times (s) for the at-time tables (default: the experiment's)")
    return p


def _study(args: argparse.Namespace, p: argparse.ArgumentParser) -> Experiment | str:
    """The named study, or the sweep of ``--grid`` (a bad grid exits 2 naming the key)."""
    from rant.experiments.definitions import GridError, load_grid

    if args.name != "sweep":
        if args.grid is not None:
            p.error("--grid applies to 'experiment sweep' only")
        return str(args.name)
    if args.grid is None:
        p.error("experiment sweep needs --grid FILE.toml")
    try:
        return load_grid(args.grid)
    except GridError as exc:
        p.error(str(exc))
    raise AssertionError("unreachable")  # p.error exits


def _experiment(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    from rant.experiments import InProcessExecutor, SubprocessExecutor, grid, run_experiment
    from rant.experiments.hypotheses import Analysis

    if args.first_seed < 0:
        p.error("--first-seed must be >= 0")
    if args.robots_list and args.name != "team-size":
        p.error("--robots-list applies to team-size only")
    study = _study(args, p)
    overrides = list(args.overrides)
    if args.duration is not None:
        overrides.append(f"run.duration_s={args.duration}")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    try:
        specs = grid(study, seeds, overrides, args.robots_list)
        cfg = load_config(args.config, specs[0].overrides)  # fail now, not in every run
        for s in specs[1:]:
            load_config(args.config, s.overrides)
        analysis = Analysis.from_config(load_config(args.config, overrides))
    except (ConfigError, ValueError) as exc:
        p.error(str(exc))
    timeout = args.timeout or 3 * cfg.run.duration_s + 120
    label = study if isinstance(study, str) else study.name
    out = args.out or Path("experiments") / label
    execute = (InProcessExecutor(config=args.config) if args.in_process
               else SubprocessExecutor(config=args.config, timeout_s=timeout))
    jobs = 1 if args.in_process else args.jobs
    print(f"rant: {label}: {len(specs)} runs, {jobs} at a time, into {out}",
          file=sys.stderr)
    records, report = run_experiment(study, seeds, out, jobs, overrides,
                                     args.robots_list, execute, plots=not args.no_plots,
                                     retry_failed=args.retry_failed, analysis=analysis,
                                     at=args.at)
    ok = sum(r["status"] == "ok" for r in records)
    print(f"rant: {ok}/{len(specs)} runs ok; report {report}", file=sys.stderr)
    return 0 if ok else 1


def _report(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    from rant.experiments.definitions import experiment, sweep
    from rant.experiments.hypotheses import Analysis
    from rant.experiments.records import read_csv
    from rant.experiments.report import write_report

    meta_path, csv_path = args.out / "experiment.json", args.out / "runs.csv"
    if not meta_path.exists() or not csv_path.exists():
        p.error(f"{args.out} holds no experiment.json and runs.csv")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    exp = (sweep(meta["grid"], meta["experiment"], meta.get("description") or "")
           if meta.get("grid") else experiment(meta["experiment"], meta.get("robots")))
    analysis = Analysis(**meta["analysis"]) if meta.get("analysis") else None
    at = meta.get("at") or [] if args.at is None else args.at
    print(write_report(exp, read_csv(csv_path), args.out, meta["seeds"], not args.no_plots,
                       analysis, at))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rant`` console script; returns the exit code."""
    p = parser()
    args = p.parse_args(argv)
    if args.command == "experiment":
        return _experiment(args, p)
    return _report(args, p)


