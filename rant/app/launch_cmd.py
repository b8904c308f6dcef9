"""``launch.py``'s command line: flags onto config, one mission, optional figures.

The mission itself is :func:`rant.analysis.mission.run_mission`; this module only parses,
checks and reports. Bad arguments exit with code 2 and say what to change.
"""

from __future__ import annotations

import argparse
import signal
import sys
import types
from collections.abc import Sequence
from pathlib import Path

from rant.analysis.mission import run_mission
from rant.core.config import override
from rant.launch.launcher import LaunchError, resolve
from rant.net.flags import load_or_exit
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
    p.add_argument("--localisation", choices=["pf", "none", "odometry", "gps", "truth"],
                   help="run.localisation (truth = oracle upper bound)")
    p.add_argument("--coordination", choices=["on", "off"], help="run.coordination")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   help="override any parameter, e.g. --set agent.pf.alpha=0.95")
    p.add_argument("--no-agents", action="store_true",
                   help="start only world and supervisor; agents join with python -m agent")
    p.add_argument("--plots", action="store_true", help="write PNG figures into the run folder")
    p.add_argument("--rrd", metavar="PATH", help="write a rerun recording of the run (after it)")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--viewer", action="store_true",
                      help="stream the run live to the native rerun viewer (no display: "
                           "writes RUN/run.rrd instead)")
    live.add_argument("--serve", action="store_true",
                      help="stream the run live to a web viewer (for a headless machine)")
    p.add_argument("--serve-host", default="127.0.0.1", metavar="ADDR",
                   help="address the web viewer binds (default 127.0.0.1; 0.0.0.0 for every "
                        "interface)")
    p.add_argument("--serve-port", type=int, default=9090, metavar="PORT",
                   help="web viewer's page port (default 9090); its data port is PORT+1")
    p.add_argument("--quiet", action="store_true", help="no progress line, no summary")
    return p


def live_viewer(args: argparse.Namespace) -> tuple[list[str] | None, bool]:
    """The live observer's sink flags (None: no observer), and whether to fall back to a
    post-hoc ``RUN/run.rrd`` because ``--viewer`` found no display (it says so)."""
    from rant.analysis.live import web_url
    from rant.analysis.recording import has_display

    if args.serve:
        grpc = args.serve_port + 1
        print(f"launch.py: web viewer at {web_url(args.serve_host, args.serve_port, grpc)}",
              file=sys.stderr)
        return ["--serve", "--serve-host", args.serve_host, "--web-port",
                str(args.serve_port), "--grpc-port", str(grpc)], False
    if args.viewer and not has_display():
        where = str(Path(args.out) / "run.rrd") if args.out else "RUN/run.rrd"
        print(f"launch.py: no display for the rerun viewer: writing the recording to {where} "
              f"instead (open it with `rerun {where}` where there is a screen, or use --serve)",
              file=sys.stderr)
        return None, True
    return (["--spawn"] if args.viewer else None), False


def overrides_from(args: argparse.Namespace) -> list[str]:
    """Config overrides implied by the launcher flags (then ``--set`` ones)."""
    flags = {"robots": "run.robots", "weather": "run.weather", "seed": "run.seed",
             "duration": "run.duration_s", "out": "run.out", "run_id": "run.run_id",
             "clock": "clock.mode", "localisation": "run.localisation"}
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



def _interrupt_on_sigterm() -> None:
    def handler(signum: int, frame: types.FrameType | None) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)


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
    viewer, fallback = live_viewer(args)
    cfg = resolve(load_or_exit(args.config, overrides_from(args), parser.prog), args.radio_loss)
    _interrupt_on_sigterm()
    try:
        results = run_mission(cfg, quiet=args.quiet, no_agents=args.no_agents,
                              world_listen=args.listen, connect=args.connect, viewer=viewer)
    except LaunchError as exc:
        print(f"launch.py: error: {exc}", file=sys.stderr)
        return 1
    out = Path(cfg.run.out)
    rrd = args.rrd or (str(out / "run.rrd") if fallback else None)
    if args.plots or rrd:
        from rant.analysis.outputs import write_extras

        write_extras(out, plots=args.plots, rrd=rrd, viewer=False)
    return 130 if results.get("stop_reason") == "interrupted" else 0
