"""``python -m supervisor``: run the supervisor process of a RANT mission."""

from __future__ import annotations

import argparse
import logging
import sys

from rant.net.flags import add_common_args, load_or_exit, overrides_from_args
from rant.net.lifecycle import install_signal_handlers


def cli(argv: list[str] | None = None) -> int:
    """Parse flags, load config, run :func:`supervisor.process.main`."""
    parser = argparse.ArgumentParser(prog="python -m supervisor", description=__doc__)
    add_common_args(parser)
    parser.add_argument("--resume", action="store_true",
                        help="rejoin a run in progress from the checkpoint in its run folder")
    args = parser.parse_args(argv)
    cfg = load_or_exit(args.config, [*overrides_from_args(args), *args.set], parser.prog)
    logging.basicConfig(level=logging.INFO, format="supervisor: %(message)s")
    install_signal_handlers()
    from supervisor.process import main

    return main(cfg, listen=args.listen, connect=args.connect, resume=args.resume)


if __name__ == "__main__":
    sys.exit(cli())
