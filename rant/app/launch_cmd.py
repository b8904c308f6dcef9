"""``launch.py``'s command line: flags onto config, one mission, optional figures.

The mission itself is :func:`rant.analysis.mission.run_mission`; this module only parses,
checks and reports. Bad arguments exit with code 2 and say what to change.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from rant.analysis.mission import run_mission
from rant.core.config import override
from rant.launch.launcher import LaunchError, resolve
from rant.net.flags import load_or_exit
from rant.net.lifecycle import install_signal_handlers
from rant.net.topology import Topology


def build_parser() -> argparse.ArgumentParser:
    """The launcher's flags; every value maps onto a config key."""
    p = argparse.ArgumentParser(prog="launch.py", description="Run one RANT mission.")
    p.add_argument("--robots", type=int, help="team size N (run.robots)")
    p.add_argument("--weather", choices=["clear", "fog", "rain"], help="run.weather")
    p.add_argument("--seed", type=int, help="run seed (run.seed)")
    p.add_argument("--duration", type=float, metavar="SIM_SECONDS",
                   help="time limit in simulated seconds (run.duration_s)")
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/<run_id>/)")
    p.add_argument("--run-id", help="key prefix rant/<run_id>/ (default: generated)")
    p.add_argument("--listen", metavar="ENDPOINT",
                   help="world's Zenoh listen endpoint, e.g. tcp/0.0.0.0:7447 for agents on "
                        "other hosts; the supervisor listens on the same host at port+1 "
                        "(default: two free loopback ports)")
    p.add_argument("--connect", metavar="ENDPOINT", action="append", default=[],
                   help="extra endpoint every process connects to (e.g. a zenohd router)")
    p.add_argument("--config", metavar="FILE", help="TOML file laid over the defaults")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="json5 Zenoh config for every process; '{role}' in the path becomes "
                        "world, supervisor, agent-K or observer")
    p.add_argument("--secure", metavar="DIR",
                   help="use DIR/{role}.json5 (credentials, ACL, TLS) as made by "
                        "'python -m rant.security generate'")
    p.add_argument("--radio-loss", type=float, metavar="P",
                   help="radio drop probability for the chosen weather, in [0, 1)")
    p.add_argument("--clock", choices=["lockstep", "realtime"], help="clock.mode")
    p.add_argument("--deployment", choices=["processes", "one-process"],
                   help="run.deployment: one OS process per role and agent (the paper's "
                        "runtime, default) or every role in one process on one Zenoh session")
    p.add_argument("--localisation", choices=["pf", "none", "odometry", "gps", "truth"],
                   help="run.localisation (truth = oracle upper bound)")
    p.add_argument("--coordination", choices=["on", "off"], help="run.coordination")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   help="override any parameter, e.g. --set agent.pf.alpha=0.95")
    p.add_argument("--no-agents", action="store_true",
                   help="start only world and supervisor; agents join with python -m agent")
    p.add_argument("--plots", action="store_true", help="write PNG figures into the run folder")
    p.add_argument("--rrd", metavar="PATH", help="write a rerun recording of the run")
    p.add_argument("--viewer", action="store_true", help="open the rerun viewer afterwards")
    p.add_argument("--quiet", action="store_true", help="no progress line, no summary")
    return p


def overrides_from(args: argparse.Namespace) -> list[str]:
    """Config overrides implied by the launcher flags (then ``--set`` ones)."""
    flags = {"robots": "run.robots", "weather": "run.weather", "seed": "run.seed",
             "duration": "run.duration_s", "out": "run.out", "run_id": "run.run_id",
             "clock": "clock.mode", "localisation": "run.localisation",
             "deployment": "run.deployment"}
    out = [override(key, getattr(args, flag)) for flag, key in flags.items()
           if getattr(args, flag) not in (None, "")]
    if args.coordination:
        out.append(override("run.coordination", args.coordination == "on"))
    if args.zenoh_config:
        out.append(override("transport.zenoh_config", str(Path(args.zenoh_config).resolve())))
    if args.secure:
        out.append(override("transport.zenoh_config",
                            str(Path(args.secure).resolve() / "{role}.json5")))
        out.append("run.agents_per_process=1")  # credentials and ACL are per robot
    return [*out, *args.set]


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry of ``launch.py``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.radio_loss is not None and not 0.0 <= args.radio_loss < 1.0:
        parser.error(f"--radio-loss must be in [0, 1), got {args.radio_loss}")
    if args.robots is not None and args.robots < 1:
        parser.error(f"--robots must be at least 1, got {args.robots}")
    if args.secure and args.zenoh_config:
        parser.error("--secure and --zenoh-config both set the Zenoh config: give one")
    if args.secure and not (Path(args.secure) / "world.json5").is_file():
        parser.error(f"--secure {args.secure}: no world.json5 there; make the folder with "
                     "'python -m rant.security generate --robots N --out DIR'")
    if args.listen:
        try:
            Topology.from_listen(args.listen)
        except ValueError as exc:
            parser.error(str(exc))
    cfg = resolve(load_or_exit(args.config, overrides_from(args), parser.prog), args.radio_loss)
    install_signal_handlers((signal.SIGTERM,))  # SIGTERM stops the mission as Ctrl-C does
    try:
        results = run_mission(cfg, quiet=args.quiet, no_agents=args.no_agents,
                              world_listen=args.listen, connect=args.connect)
    except LaunchError as exc:
        print(f"launch.py: error: {exc}", file=sys.stderr)
        return 1
    out = Path(cfg.run.out)
    if args.plots or args.rrd or args.viewer:
        from rant.analysis.outputs import write_extras

        write_extras(out, plots=args.plots, rrd=args.rrd, viewer=args.viewer)
    return 130 if results.get("stop_reason") == "interrupted" else 0
