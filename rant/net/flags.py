"""Command-line plumbing shared by every process: standard Zenoh flags and config loading.

Every process has the shape of the zenoh-python examples: ``main(cfg, ...)`` plus a thin
parser with ``--mode --connect --listen --config``. Bad arguments exit with code 2 and a
message saying what is wrong and how to mend it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rant.core.config import Config, ConfigError, load_config, override


def add_common_args(parser: argparse.ArgumentParser) -> None:
    """Flags every RANT process accepts."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="TOML file laid over the defaults (rant/core/default.toml)")
    parser.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                        help="override one parameter, e.g. --set agent.pf.alpha=0.95")
    parser.add_argument("--mode", choices=["peer", "client"], default=None,
                        help="Zenoh session mode (default from config: peer)")
    parser.add_argument("--connect", metavar="ENDPOINT", action="append", default=[],
                        help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--listen", metavar="ENDPOINT", action="append", default=[],
                        help="Zenoh endpoint to listen on")
    parser.add_argument("--zenoh-config", metavar="FILE", default=None,
                        help="json5 Zenoh config (TLS, authentication, access control)")
    parser.add_argument("--run-id", default=None, help="run id shared by every process")
    parser.add_argument("--seed", type=int, default=None, help="run seed")
    parser.add_argument("--out", default=None, help="run folder")


def overrides_from_args(args: argparse.Namespace) -> list[str]:
    """The ``--set`` style overrides implied by the common flags."""
    flags = {"mode": "transport.mode", "zenoh_config": "transport.zenoh_config",
             "run_id": "run.run_id", "seed": "run.seed", "out": "run.out"}
    return [override(key, getattr(args, flag)) for flag, key in flags.items()
            if getattr(args, flag) is not None]


def load_or_exit(path: str | None, overrides: Sequence[str], prog: str) -> Config:
    """Load the config; on a bad key or value print the reason and exit with code 2."""
    try:
        return load_config(path, overrides)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        print(f"{prog}: see rant/core/default.toml for every key, its unit and default",
              file=sys.stderr)
        raise SystemExit(2) from exc
