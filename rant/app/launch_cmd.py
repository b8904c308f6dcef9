"""``launch.py``'s command line (also ``rant run``): flags onto config, one mission, figures.

The mission itself is :func:`rant.analysis.mission.run_mission`; this module only parses,
checks and reports. Bad arguments exit with code 2 and say what to change, naming the flag
that was typed (``--robots 600``), not the config key behind it. ``rant.run`` (the Python
API) builds its config with the same :data:`FLAGS` and :func:`mission_config`.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rant.app.cli import HelpFormatter, add_version, config_help, label_sets, load_or_error
from rant.core.config import Config, available_presets, load_config, override
from rant.launch.launcher import LaunchError, resolve
from rant.launch.preflight import BadEnvironmentError
from rant.net.lifecycle import install_signal_handlers
from rant.net.topology import Topology

# Launcher flag (argparse dest) -> the config key it sets.
FLAGS = {"robots": "run.robots", "weather": "run.weather", "seed": "run.seed",
         "duration": "run.duration_s", "out": "run.out", "run_id": "run.run_id",
         "clock": "clock.mode", "localisation": "run.localisation",
         "coordination": "run.coordination", "deployment": "run.deployment"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The launcher's flags (``launch.py`` and ``rant run``); each maps onto a config key."""
    p.add_argument("--robots", type=int, metavar="N", help=config_help("team size", "run.robots"))
    p.add_argument("--weather", choices=["clear", "fog", "rain"],
                   help=config_help("weather", "run.weather"))
    p.add_argument("--seed", type=int, help=config_help("run seed", "run.seed"))
    p.add_argument("--duration", type=float, metavar="SIM_SECONDS",
                   help=config_help("time limit in simulated seconds", "run.duration_s", "s"))
    p.add_argument("--out", metavar="DIR", help="run folder (run.out; default runs/<run_id>/)")
    p.add_argument("--run-id", help="key prefix rant/<run_id>/ (run.run_id; default generated)")
    p.add_argument("--listen", metavar="ENDPOINT",
                   help="world's Zenoh listen endpoint, e.g. tcp/0.0.0.0:7447 for agents on "
                        "other hosts; the supervisor listens on the same host at port+1 "
                        "(default: two free loopback ports)")
    p.add_argument("--connect", metavar="ENDPOINT", action="append", default=[],
                   help="extra endpoint every process connects to (e.g. a zenohd router)")
    p.add_argument("--preset", metavar="NAME",
                   help="shipped parameter set laid over the defaults, under --config and "
                        f"--set (available: {', '.join(available_presets()) or 'none'})")
    p.add_argument("--config", metavar="FILE", help="TOML file laid over the defaults")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   help="override any parameter, e.g. --set agent.pf.alpha=0.95 "
                        "(order: defaults < --preset < --config < --set)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="json5 Zenoh config for every process; '{role}' in the path becomes "
                        "world, supervisor, agent-K or observer")
    p.add_argument("--secure", metavar="DIR",
                   help="use DIR/{role}.json5 (credentials, ACL, TLS) as made by "
                        "'python -m rant.security generate'")
    p.add_argument("--radio-loss", type=float, metavar="P",
                   help="radio drop probability for the chosen weather, in [0, 1) (default: "
                        "weather.<weather>.radio_loss, clear 0.0, fog 0.05, rain 0.3)")
    p.add_argument("--clock", choices=["lockstep", "realtime"],
                   help=config_help("clock", "clock.mode"))
    p.add_argument("--deployment", choices=["processes", "one-process"],
                   help=config_help("one OS process per role and agent (the paper's runtime) "
                                    "or every role in one process on one Zenoh session",
                                    "run.deployment"))
    p.add_argument("--localisation", choices=["pf", "none", "odometry", "gps", "truth"],
                   help=config_help("localisation, truth = oracle upper bound",
                                    "run.localisation"))
    p.add_argument("--coordination", choices=["on", "off"],
                   help=config_help("BLOCK and pheromone penalty", "run.coordination"))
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


def build_parser(prog: str = "launch.py") -> argparse.ArgumentParser:
    """The launcher's parser."""
    p = argparse.ArgumentParser(prog=prog, description="Run one RANT mission.",
                                formatter_class=HelpFormatter)
    add_version(p)
    add_arguments(p)
    return p


def flag_overrides(values: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Overrides for the :data:`FLAGS` given in ``values``, each with the flag as typed."""
    out = []
    for flag, key in FLAGS.items():
        value = values.get(flag)
        if value in (None, ""):
            continue
        typed = value
        if flag == "coordination" and isinstance(value, str):
            value = value == "on"
        elif flag == "coordination":
            typed = "on" if value else "off"
        out.append((override(key, value), f"--{flag.replace('_', '-')} {typed}"))
    return out


def labelled_overrides(args: argparse.Namespace) -> list[tuple[str, str]]:
    """Config overrides implied by the launcher flags (then ``--set`` ones), labelled."""
    out = flag_overrides(vars(args))
    if args.zenoh_config:
        out.append((override("transport.zenoh_config", str(Path(args.zenoh_config).resolve())),
                    f"--zenoh-config {args.zenoh_config}"))
    if args.secure:
        out.append((override("transport.zenoh_config",
                             str(Path(args.secure).resolve() / "{role}.json5")),
                    f"--secure {args.secure}"))
        # credentials and ACL are per robot
        out.append(("run.agents_per_process=1", f"--secure {args.secure}"))
    return [*out, *label_sets(args.set)]


def live_viewer(args: argparse.Namespace) -> tuple[list[str] | None, bool]:
    """The live observer's sink flags (None: no observer), and whether to fall back to a
    post-hoc ``RUN/run.rrd`` because ``--viewer`` found no display (it says so)."""
    # Imported where used: rant.analysis.recording loads rerun and matplotlib (about 1 s of
    # a launch's start-up), which a run without a viewer never needs.
    if args.serve:
        from rant.analysis.live import web_url

        grpc = args.serve_port + 1
        print(f"launch.py: web viewer at {web_url(args.serve_host, args.serve_port, grpc)}",
              file=sys.stderr)
        return ["--serve", "--serve-host", args.serve_host, "--web-port",
                str(args.serve_port), "--grpc-port", str(grpc)], False
    if not args.viewer:
        return None, False
    from rant.analysis.recording import has_display

    if not has_display():
        where = str(Path(args.out) / "run.rrd") if args.out else "RUN/run.rrd"
        print(f"launch.py: no display for the rerun viewer: writing the recording to {where} "
              f"instead (open it with `rerun {where}` where there is a screen, or use --serve)",
              file=sys.stderr)
        return None, True
    return ["--spawn"], False


def overrides_from(args: argparse.Namespace) -> list[str]:
    """Config overrides implied by the launcher flags (then ``--set`` ones)."""
    return [text for text, _ in labelled_overrides(args)]


def mission_config(config: str | Path | None, overrides: Sequence[str],
                   preset: str | None = None, radio_loss: float | None = None) -> Config:
    """The resolved config of one mission (run id and folder filled), as ``launch.py`` makes
    it; :class:`rant.core.config.ConfigError` on a bad key or value."""
    return resolve(load_config(config, overrides, preset=preset), radio_loss)


def check(args: argparse.Namespace, parser: argparse.ArgumentParser) -> Config:
    """Check the flags and resolve the config; exits 2 with what to change."""
    if args.radio_loss is not None and not 0.0 <= args.radio_loss < 1.0:
        parser.error(f"--radio-loss {args.radio_loss}: must be in [0, 1)")
    if args.robots is not None and args.robots < 1:
        parser.error(f"--robots {args.robots}: must be at least 1")
    if args.secure and args.zenoh_config:
        parser.error("--secure and --zenoh-config both set the Zenoh config: give one")
    if args.secure and not (Path(args.secure) / "world.json5").is_file():
        parser.error(f"--secure {args.secure}: no world.json5 there; make the folder with "
                     "'python -m rant.security generate --robots N --out DIR'")
    if args.secure:
        secure_listen(args, parser)
    if args.listen:
        try:
            Topology.from_listen(args.listen)
        except ValueError as exc:
            parser.error(f"--listen {args.listen}: {exc}")
    cfg = load_or_error(parser, args.config, labelled_overrides(args), args.preset)
    return resolve(cfg, args.radio_loss)


def secure_listen(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Under ``--secure DIR`` with a TLS set (its ``manifest.json`` says so), listen on TLS:
    two free loopback ports unless ``--listen`` says where, and a ``tcp/`` one is refused
    (every role of a TLS set speaks TLS only)."""
    import json

    from rant.launch.launcher import free_endpoint_pair

    path = Path(args.secure) / "manifest.json"
    try:
        tls = bool(json.loads(path.read_text()).get("tls"))
    except (OSError, ValueError, AttributeError) as exc:
        parser.error(f"--secure {args.secure}: cannot read {path} ({exc}); make the folder "
                     "with 'python -m rant.security generate --robots N --out DIR'")
    proto = (args.listen or "").partition("/")[0]
    if tls and args.listen and proto != "tls":
        parser.error(f"--listen {args.listen}: the set in {args.secure} is TLS (every role "
                     "speaks TLS only): use tls/HOST:PORT, or leave --listen out")
    if not tls and proto == "tls":
        parser.error(f"--listen {args.listen}: the set in {args.secure} has no TLS "
                     "certificates: use tcp/HOST:PORT, or make it with generate --tls")
    if tls and not args.listen:
        args.listen = free_endpoint_pair("tls")


def run_parsed(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Run the mission ``args`` describe; the process exit code."""
    from rant.launch.preflight import preflight

    cfg = check(args, parser)
    try:  # before the analysis imports (seconds): a bad environment is said at once
        preflight(cfg, args.listen, args.connect)
    except BadEnvironmentError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    from rant.analysis.mission import run_mission

    viewer, fallback = live_viewer(args)
    install_signal_handlers((signal.SIGTERM,))  # SIGTERM stops the mission as Ctrl-C does
    try:
        results = run_mission(cfg, quiet=args.quiet, no_agents=args.no_agents,
                              world_listen=args.listen, connect=args.connect, viewer=viewer)
    except BadEnvironmentError as exc:  # found before any child started: one line, exit 2
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except LaunchError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1
    out = Path(cfg.run.out)
    rrd = args.rrd or (str(out / "run.rrd") if fallback else None)
    if args.plots or rrd:
        from rant.analysis.outputs import write_extras

        write_extras(out, plots=args.plots, rrd=rrd, viewer=False)
    return 130 if results.get("stop_reason") == "interrupted" else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry of ``launch.py``."""
    parser = build_parser()
    return run_parsed(parser.parse_args(argv), parser)
