"""``python -m agent --robot-id K``: run one robot's agent process of a RANT mission.

Runs unchanged on another host: ``--connect tcp/HOST:PORT`` to the world's endpoint.
"""

from __future__ import annotations

import argparse
import logging
import sys

from rant.cli import add_common_args, load_or_exit, overrides_from_args
from rant.lifecycle import install_signal_handlers


def cli(argv: list[str] | None = None) -> int:
    """Parse flags, load config, run :func:`agent.process.main`."""
    parser = argparse.ArgumentParser(prog="python -m agent", description=__doc__)
    parser.add_argument("--robot-id", type=int, required=True, help="this robot's id, 0..N-1")
    add_common_args(parser)
    args = parser.parse_args(argv)
    cfg = load_or_exit(args.config, [*overrides_from_args(args), *args.set], parser.prog)
    if not 0 <= args.robot_id < cfg.run.robots:
        parser.error(f"--robot-id {args.robot_id} is outside 0..{cfg.run.robots - 1} "
                     f"(run.robots = {cfg.run.robots})")
    logging.basicConfig(level=logging.INFO, format=f"agent {args.robot_id}: %(message)s")
    install_signal_handlers()
    from agent.process import main

    return main(cfg, args.robot_id, listen=args.listen, connect=args.connect)


if __name__ == "__main__":
    sys.exit(cli())
