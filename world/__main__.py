"""``python -m world``: run the world process of a RANT mission."""

from __future__ import annotations

import argparse
import logging
import sys

from rant.net.flags import add_common_args, load_or_exit, overrides_from_args
from rant.net.lifecycle import install_signal_handlers


def cli(argv: list[str] | None = None) -> int:
    """Parse flags, load config, run :func:`world.process.main`."""
    parser = argparse.ArgumentParser(prog="python -m world", description=__doc__)
    add_common_args(parser)
    args = parser.parse_args(argv)
    cfg = load_or_exit(args.config, [*overrides_from_args(args), *args.set], parser.prog)
    logging.basicConfig(level=logging.INFO, format="world: %(message)s")
    install_signal_handlers()
    from world.process import main

    return main(cfg, listen=args.listen, connect=args.connect)


if __name__ == "__main__":
    sys.exit(cli())
