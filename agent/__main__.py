"""``python -m agent --robot-id K``: run one robot's agent process of a RANT mission.

Runs unchanged on another host: ``--connect tcp/HOST:PORT`` to the world's and the
supervisor's endpoints. Without ``--config`` the agent asks the world for the run's config
over Zenoh (``rant/<run>/config``; ``--run-id`` picks a run when several share a network),
so nothing needs copying. ``--robot-id`` may be repeated to host several robots in one
process (sweeps).
"""

from __future__ import annotations

import argparse
import logging
import sys

from rant.core.config import Config, ConfigError, config_from_toml
from rant.net.flags import add_common_args, load_or_exit, overrides_from_args
from rant.net.lifecycle import install_signal_handlers


def fetch_or_exit(args: argparse.Namespace, overrides: list[str], prog: str) -> Config:
    """The run's config from the world (rant.net.runconfig), with the command line's
    overrides on top; exits 2 (several runs, bad config) or 3 (no run answered)."""
    import zenoh

    from rant.net.runconfig import NoRunError, SeveralRunsError, fetch
    from rant.net.transport import make_config

    local = load_or_exit(None, overrides, prog)  # transport and patience of this process
    role = f"agent-{args.robot_id[0]}"
    try:
        with zenoh.open(make_config(local.transport, args.listen, args.connect, role)) as s:
            run = fetch(s, args.run_id, args.connect, local.clock.startup_timeout_s,
                        local.clock.config_query_s, local.clock.join_notice_s, sys.stderr)
    except SeveralRunsError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from exc
    except NoRunError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(3) from exc
    except KeyboardInterrupt as exc:
        raise SystemExit(130) from exc
    try:
        cfg = config_from_toml(run.toml, overrides, f"run {run.run_id}'s config (from the world)")
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from exc
    print(f"{prog}: joining run {run.run_id} ({cfg.run.robots} robots, seed {cfg.run.seed}, "
          f"outputs under {cfg.run.out or 'runs/' + run.run_id}, then handed to the world's "
          "run folder)", file=sys.stderr)
    return cfg


def cli(argv: list[str] | None = None) -> int:
    """Parse flags, load (or fetch) the config, run :func:`agent.process.main`."""
    parser = argparse.ArgumentParser(prog="python -m agent", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot-id", type=int, action="append", required=True,
                        help="this robot's id, 0..N-1 (repeat to host several robots)")
    add_common_args(parser)
    args = parser.parse_args(argv)
    overrides = [*overrides_from_args(args), *args.set]
    install_signal_handlers()
    if args.config is None and args.connect:
        cfg = fetch_or_exit(args, overrides, parser.prog)
    else:
        cfg = load_or_exit(args.config, overrides, parser.prog)
    for rid in args.robot_id:
        if not 0 <= rid < cfg.run.robots:
            parser.error(f"--robot-id {rid} is outside 0..{cfg.run.robots - 1} "
                         f"(run.robots = {cfg.run.robots})")
    if len(set(args.robot_id)) != len(args.robot_id):
        parser.error("--robot-id given twice for the same robot")
    if args.config is None and not args.connect and not args.listen:
        parser.error("without --config, give the run's endpoints with --connect (as "
                     "'launch.py --no-agents' prints them), e.g. --connect tcp/HOST:7447 "
                     "--connect tcp/HOST:7448; the agent then fetches the run's config")
    ids = ",".join(map(str, args.robot_id))
    logging.basicConfig(level=logging.INFO, format=f"agent {ids}: %(message)s")
    from agent.process import main

    return main(cfg, args.robot_id, listen=args.listen, connect=args.connect)


if __name__ == "__main__":
    sys.exit(cli())
