"""``python -m agent --robot-id K``: run one robot's agent process of a RANT mission.

Runs unchanged on another host: ``--connect tcp/HOST:PORT`` to the world's endpoint.
``--robot-id`` may be repeated to host several robots in one process (sweeps).
"""

from __future__ import annotations

import argparse
import logging
import sys

from rant.net.flags import add_common_args, load_or_exit, overrides_from_args
from rant.net.lifecycle import install_signal_handlers


def cli(argv: list[str] | None = None) -> int:
    """Parse flags, load config, run :func:`agent.process.main`."""
    parser = argparse.ArgumentParser(prog="python -m agent", description=__doc__)
    parser.add_argument("--robot-id", type=int, action="append", required=True,
                        help="this robot's id, 0..N-1 (repeat to host several robots)")
    add_common_args(parser)
    args = parser.parse_args(argv)
    cfg = load_or_exit(args.config, [*overrides_from_args(args), *args.set], parser.prog)
    for rid in args.robot_id:
        if not 0 <= rid < cfg.run.robots:
            parser.error(f"--robot-id {rid} is outside 0..{cfg.run.robots - 1} "
                         f"(run.robots = {cfg.run.robots})")
    if len(set(args.robot_id)) != len(args.robot_id):
        parser.error("--robot-id given twice for the same robot")
    ids = ",".join(map(str, args.robot_id))
    logging.basicConfig(level=logging.INFO, format=f"agent {ids}: %(message)s")
    install_signal_handlers()
    from agent.process import main

    return main(cfg, args.robot_id, listen=args.listen, connect=args.connect)


if __name__ == "__main__":
    sys.exit(cli())
