"""The ``rant`` console script: ``rant experiment NAME`` and ``rant report DIR``.

Bad arguments print a message and exit with code 2; a finished experiment exits 0 even if
some runs failed (they are in runs.csv and report.md), 1 if every run failed.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from rant.core.config import ConfigError, load_config


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of "
                                         "integers") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"'{text}': need one or more positive integers")
    return values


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
    e.add_argument("name", choices=NAMES)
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
    return p


def _experiment(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    from rant.experiments import InProcessExecutor, SubprocessExecutor, grid, run_experiment

    if args.first_seed < 0:
        p.error("--first-seed must be >= 0")
    if args.robots_list and args.name != "team-size":
        p.error("--robots-list applies to team-size only")
    overrides = list(args.overrides)
    if args.duration is not None:
        overrides.append(f"run.duration_s={args.duration}")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    try:
        specs = grid(args.name, seeds, overrides, args.robots_list)
        cfg = load_config(args.config, specs[0].overrides)  # fail now, not in every run
        for s in specs[1:]:
            load_config(args.config, s.overrides)
    except (ConfigError, ValueError) as exc:
        p.error(str(exc))
    timeout = args.timeout or 3 * cfg.run.duration_s + 120
    out = args.out or Path("experiments") / args.name
    execute = (InProcessExecutor(config=args.config) if args.in_process
               else SubprocessExecutor(config=args.config, timeout_s=timeout))
    jobs = 1 if args.in_process else args.jobs
    print(f"rant: {args.name}: {len(specs)} runs, {jobs} at a time, into {out}",
          file=sys.stderr)
    records, report = run_experiment(args.name, seeds, out, jobs, overrides,
                                     args.robots_list, execute, plots=not args.no_plots,
                                     retry_failed=args.retry_failed)
    ok = sum(r["status"] == "ok" for r in records)
    print(f"rant: {ok}/{len(specs)} runs ok; report {report}", file=sys.stderr)
    return 0 if ok else 1


def _report(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    from rant.experiments.definitions import experiment
    from rant.experiments.records import experiment_meta, read_csv
    from rant.experiments.report import write_report

    csv_path = args.out / "runs.csv"
    if not csv_path.exists():
        p.error(f"{args.out} holds no runs.csv: give the folder 'rant experiment' wrote")
    try:  # committed result folders have no experiment.json: read the facts off runs.csv
        meta = experiment_meta(args.out)
        exp = experiment(meta["experiment"], meta.get("robots"))
    except (ValueError, KeyError) as exc:
        p.error(f"{args.out}: {exc}")
    print(write_report(exp, read_csv(csv_path), args.out, meta["seeds"], not args.no_plots))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rant`` console script; returns the exit code."""
    p = parser()
    args = p.parse_args(argv)
    if args.command == "experiment":
        return _experiment(args, p)
    return _report(args, p)


