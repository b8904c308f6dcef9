"""The ``rant`` console script: ``rant experiment NAME``, ``rant experiment sweep --grid
FILE.toml``, ``rant report DIR``, ``rant run`` (the same as ``launch.py``) and ``rant config
show``.

Bad arguments print a message and exit with code 2; a finished experiment exits 0 even if
some runs failed (they are in runs.csv and report.md), 1 if every run failed.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rant.app.cli import HelpFormatter, add_version, label_sets, load_or_error, name_flags
from rant.core.config import ConfigError, available_presets, load_config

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

    p = argparse.ArgumentParser(prog="rant", description="RANT: one mission, the paper's "
                                "studies over seeds, their reports, the resolved config.",
                                formatter_class=HelpFormatter)
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("experiment", help="run one of the paper's studies over seeds",
                       formatter_class=HelpFormatter)
    e.add_argument("name", choices=(*NAMES, "sweep"),
                   help="a named study, or 'sweep' for a factorial grid (--grid)")
    e.add_argument("--grid", type=Path, default=None, metavar="FILE.toml",
                   help="sweep only: a [grid] table of dotted config keys to value lists")
    e.add_argument("--at", type=_times, default=[], metavar="T1,T2",
                   help="also report every metric at these mission times (s)")
    e.add_argument("--cloud-at", type=_positive(float), default=None, metavar="T",
                   help="mission time (s) of the particle-cloud figures (paper Fig. 5); "
                        "default 120 for localisation studies, none for the others")
    e.add_argument("--seeds", type=_positive(int), default=5, help="seeds per condition")
    e.add_argument("--first-seed", type=int, default=1, help="seeds are first..first+K-1")
    e.add_argument("--jobs", type=_positive(int), default=max(1, (os.cpu_count() or 2) // 2),
                   help="runs in parallel (each is several processes)")
    e.add_argument("--duration", type=_positive(float), default=None,
                   help="simulated seconds per run (run.duration_s; default 600 s)")
    e.add_argument("--out", type=Path, default=None,
                   help="output folder (default experiments/NAME)")
    e.add_argument("--robots-list", type=_int_list, default=None,
                   help="team sizes for team-size (default 1,3,5)")
    e.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="config override for every run")
    e.add_argument("--config", default=None, help="base TOML config for every run")
    e.add_argument("--timeout", type=_positive(float), default=None,
                   help="wall seconds before a run is killed (default 3 x duration + 120)")
    e.add_argument("--in-process", action="store_true",
                   help="run serially in this process (debugging; no isolation)")
    e.add_argument("--cold-start", action="store_true",
                   help="start every run as fresh interpreters instead of forking it from a "
                        "warm server per job (rant.experiments.warm; same results, about "
                        "1.5 s more a run)")
    e.add_argument("--no-plots", action="store_true", help="skip the figures")
    e.add_argument("--retry-failed", action="store_true",
                   help="keep the runs OUT/runs.csv has as ok; run only failed or missing ones")
    _add_preset_and_cluster(e)
    r = sub.add_parser("report", help="rebuild report.md and figures from an experiment folder",
                       formatter_class=HelpFormatter)
    r.add_argument("out", type=Path, help="the folder 'rant experiment' wrote (runs.csv)")
    r.add_argument("--no-plots", action="store_true", help="skip the figures")
    r.add_argument("--at", type=_times, default=None, metavar="T1,T2",
                   help="mission times (s) for the at-time tables (default: the experiment's)")
    r.add_argument("--cloud-at", type=_positive(float), default=None, metavar="T",
                   help="mission time (s) of the particle-cloud figures (default: the "
                        "experiment's)")
    _add_run_and_config(sub)
    return p


def _add_preset_and_cluster(e: argparse.ArgumentParser) -> None:
    e.add_argument("--preset", metavar="NAME",
                   help="shipped parameter set under --config and --set for every run "
                        f"(available: {', '.join(available_presets()) or 'none'})")
    e.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run each run as a task on this Dask distributed scheduler's workers "
                        "(their own hosts) instead of here; --jobs is then the cluster's")


def _add_run_and_config(sub: argparse._SubParsersAction) -> None:
    from rant.app.launch_cmd import add_arguments

    run = sub.add_parser("run", help="run one mission (the same as launch.py)",
                         description="Run one RANT mission.", formatter_class=HelpFormatter)
    add_arguments(run)
    c = sub.add_parser("config", help="the resolved configuration",
                       formatter_class=HelpFormatter)
    csub = c.add_subparsers(dest="config_command", required=True)
    show = csub.add_parser("show", help="print the resolved config as TOML (loadable with "
                           "--config)", formatter_class=HelpFormatter)
    show.add_argument("--preset", metavar="NAME", help="shipped parameter set (available: "
                      f"{', '.join(available_presets()) or 'none'})")
    show.add_argument("--config", metavar="FILE", help="TOML file laid over the defaults")
    show.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                      help="override one parameter (order: defaults < --preset < --config "
                           "< --set)")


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
    from rant.experiments import (
        InProcessExecutor,
        SubprocessExecutor,
        WarmExecutor,
        grid,
        run_experiment,
    )
    from rant.experiments.hypotheses import Analysis
    from rant.experiments.warm import warm_possible

    if args.first_seed < 0:
        p.error("--first-seed must be >= 0")
    if args.robots_list and args.name != "team-size":
        p.error("--robots-list applies to team-size only")
    study = _study(args, p)
    if args.scheduler and args.in_process:
        p.error("--scheduler and --in-process: give one")
    labelled = label_sets(args.overrides)
    if args.duration is not None:
        labelled.append((f"run.duration_s={args.duration}", f"--duration {args.duration}"))
    overrides = [t for t, _ in labelled]
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    try:
        specs = grid(study, seeds, overrides, args.robots_list)
        # fail now, not in every run
        cfg = load_config(args.config, specs[0].overrides, preset=args.preset)
        for s in specs[1:]:
            load_config(args.config, s.overrides, preset=args.preset)
        analysis = Analysis.from_config(load_config(args.config, overrides, preset=args.preset))
    except (ConfigError, ValueError) as exc:
        p.error(name_flags(str(exc), labelled))
    timeout = args.timeout or 3 * cfg.run.duration_s + 120
    label = study if isinstance(study, str) else study.name
    out = args.out or Path("experiments") / label
    jobs = 1 if args.in_process else args.jobs
    if args.scheduler:
        from rant.experiments.cluster import ClusterError, DaskExecutor

        try:
            execute = DaskExecutor(args.scheduler, config=args.config, preset=args.preset,
                                   timeout_s=timeout)
        except ClusterError as exc:
            p.error(f"--scheduler {args.scheduler}: {exc}")
        jobs = len(specs)  # every run is submitted; the cluster's workers pace them
        where = f"the Dask cluster at {args.scheduler} ({execute.slots()} slots)"
    else:
        cold = args.cold_start or not warm_possible()
        execute = (InProcessExecutor(config=args.config, preset=args.preset) if args.in_process
                   else (SubprocessExecutor if cold else WarmExecutor)(
                       config=args.config, timeout_s=timeout, preset=args.preset))
        where = f"{jobs} at a time"
    print(f"rant: {label}: {len(specs)} runs, {where}, into {out}", file=sys.stderr)
    try:
        records, report = run_experiment(study, seeds, out, jobs, overrides,
                                         args.robots_list, execute, plots=not args.no_plots,
                                         retry_failed=args.retry_failed, analysis=analysis,
                                         at=args.at, preset=args.preset,
                                         cloud_at=args.cloud_at)
    finally:
        close = getattr(execute, "close", None)
        if close is not None:
            close()
    ok = sum(r["status"] == "ok" for r in records)
    print(f"rant: {ok}/{len(specs)} runs ok; report {report}", file=sys.stderr)
    return 0 if ok else 1


def _report(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    from rant.experiments.definitions import experiment, sweep
    from rant.experiments.hypotheses import Analysis
    from rant.experiments.records import experiment_meta, read_csv
    from rant.experiments.report import write_report

    csv_path = args.out / "runs.csv"
    if not csv_path.exists():
        p.error(f"{args.out} holds no runs.csv: give the folder 'rant experiment' wrote")
    try:  # committed result folders have no experiment.json: read the facts off runs.csv
        meta = experiment_meta(args.out)
        exp = (sweep(meta["grid"], meta["experiment"], meta.get("description") or "",
                     meta.get("fixed") or [])
               if meta.get("grid") else experiment(meta["experiment"], meta.get("robots")))
    except (ValueError, KeyError) as exc:
        p.error(f"{args.out}: {exc}")
    analysis = Analysis(**meta["analysis"]) if meta.get("analysis") else None
    at = (meta.get("at") or []) if args.at is None else args.at
    cloud_at = meta.get("cloud_at") if args.cloud_at is None else args.cloud_at
    print(write_report(exp, read_csv(csv_path), args.out, meta["seeds"], not args.no_plots,
                       analysis, at, cloud_at))
    return 0


def _config_show(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    cfg = load_or_error(p, args.config, label_sets(args.set), args.preset)
    sys.stdout.write(cfg.to_toml())
    return 0


def _subparser(p: argparse.ArgumentParser, *names: str) -> argparse.ArgumentParser:
    """The subcommand parser at ``names`` (so its errors print its own usage)."""
    for name in names:
        action = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        p = action.choices[name]
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rant`` console script; returns the exit code."""
    p = parser()
    args = p.parse_args(argv)
    if args.command == "experiment":
        return _experiment(args, _subparser(p, "experiment"))
    if args.command == "run":
        from rant.app.launch_cmd import run_parsed

        return run_parsed(args, _subparser(p, "run"))
    if args.command == "config":
        return _config_show(args, _subparser(p, "config", "show"))
    return _report(args, _subparser(p, "report"))


