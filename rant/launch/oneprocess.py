"""The one-process deployment: world, supervisor and every agent host in one OS process.

All roles share one Zenoh session, so every message still crosses Zenoh on the same keys
and in the same encoding, by local routing, with no sockets between roles; the launcher's
observer and agents on other hosts may still connect to its listener. One thread steps
the roles' reactors (``handle``, ``advance``, ``idle``) in tick order -- world, agents,
supervisor -- polling each role's Zenoh FIFO channels (a put from the same session is in the
channel when the put returns; a Python callback would run later on a Zenoh thread), instead
of one thread per role, which under the GIL cost what the sockets saved
(DESIGN section 8). Each role keeps its own inbox, counters, streams and digest, so the
results equal the multi-process runtime's for the same config and seed (tested).

``python -m rant.launch.oneprocess --config RUN/config.toml --listen ENDPOINT``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence

import zenoh

from agent.process import AgentHost, default_mind
from agent.process import finish as finish_agents
from rant.core.config import Config
from rant.net.flags import add_common_args, load_or_exit, overrides_from_args
from rant.net.lifecycle import SignalHold, WorldGoneError, install_signal_handlers, run_dir
from rant.net.livestats import LiveStats, live_stats
from rant.net.reactor import Reactor
from rant.net.transport import Node, make_config
from supervisor.environment import write_environment_state
from supervisor.process import SupervisorProcess, default_judge
from supervisor.process import finish as finish_supervisor
from world.admission import StartupError
from world.process import OVER, WorldProcess, default_sim, record_outputs
from world.process import finish as finish_world
from world.supervisor_link import SupervisorLostError

log = logging.getLogger("rant.oneprocess")


def step_all(roles: Sequence[Reactor]) -> bool:
    """One pass in tick order: each role takes its samples and moves on; True if any did."""
    moved = False
    for role in roles:
        items = role.node.drain()
        for item in items:
            role.handle(item)
        while role.advance():
            moved = True
        moved = moved or bool(items)
    return moved


def drive(world: WorldProcess, roles: Sequence[Reactor], idle_s: float,
          live: LiveStats | None = None) -> str:
    """Step every role, in the order of ``roles``, until the world's run is over; returns
    the stop reason.

    Within a tick every put is local and lands in its subscriber's channel at once, so the
    loop only sleeps (``idle_s``) while nothing can move: joining, or a remote peer.
    ``live`` (``clock.live_stats_s``) gets a look after every pass.
    """
    once = list(dict.fromkeys(roles))  # a role may take two turns a pass, but one idle
    while world.phase != OVER:
        moved = step_all(roles)
        for role in once:
            role.idle(not moved)
        if not moved:
            time.sleep(min(idle_s, *(role.wait_s() for role in once)))
        if live is not None:
            live.poll(time.monotonic())
    return world.stop_reason


def main(cfg: Config, listen: Sequence[str] = (), connect: Sequence[str] = ()) -> int:
    """Run a whole mission in this process; returns an exit code like the world's."""
    out, t0, code = run_dir(cfg), time.monotonic(), 0
    write_environment_state(cfg, out)
    per = cfg.run.agents_per_process
    groups = [list(range(a, min(a + per, cfg.run.robots))) for a in range(0, cfg.run.robots, per)]
    sim, judge = default_sim(cfg), default_judge(cfg)
    minds = {r: default_mind(cfg, r) for r in range(cfg.run.robots)}
    with zenoh.open(make_config(cfg.transport, listen, connect, "world",
                                cfg.faults.stall_timeout_s)) as session:
        nodes = [Node(session=session, poll=True, poll_step_s=cfg.clock.one_process_idle_s)
                 for _ in range(2 + len(groups))]
        world = WorldProcess(cfg, nodes[0], sim, out)
        # No supervisor checkpoint (journal, snapshots): it exists so that a supervisor
        # restarted with --resume carries on, and here the supervisor shares the process
        # with the world, so nothing outlives it to resume. The world's truth journal stays
        # (a killed mission's trajectories are recovered from it). About 4 % of the tick.
        sup = SupervisorProcess(cfg, nodes[1], judge)
        hosts = [AgentHost(cfg, g, n, {r: minds[r] for r in g})
                 for g, n in zip(groups, nodes[2:], strict=True)]
        try:
            live = live_stats(cfg.clock.live_stats_s, out, "mission", {
                "world": world.node, "supervisor": sup.node,
                **{f"agent-{g[0]}": h.node for g, h in zip(groups, hosts, strict=True)}},
                lambda: world.ticker.tick)
            # The order a tick flows in, so that it takes one pass of step_all: world
            # (SENSORS) -> agents (commands, radio) -> world (TICK relaying the commands,
            # physics) -> supervisor (its DONE) -> world. The world takes its turn twice;
            # with one turn a tick took two passes (the second found inboxes empty). Results
            # do not depend on the order (tests/test_oneprocess.py).
            reason = drive(world, [world, *hosts, world, sup], cfg.clock.one_process_idle_s,
                           live)
            world.announce_stop(reason)
        except (KeyboardInterrupt, StartupError, SupervisorLostError, WorldGoneError,
                TimeoutError) as exc:
            code = 130 if isinstance(exc, KeyboardInterrupt) else 3
            if code != 130:
                log.error("%s", exc)
            world.announce_stop("interrupted")
        finally:
            with SignalHold():  # a stop now would cut the files being written
                step_all([sup, *hosts])  # they take the STOP
                wall = time.monotonic() - t0
                finish_world(world, out, wall)
                finish_supervisor(sup, out, wall)
                for host in hosts:
                    finish_agents(host, minds, out, wall)
                # Every agent wrote into this very folder: nothing to collect over Zenoh.
                world.outputs.note_local(range(cfg.run.robots))
                record_outputs(world, out)
            for node in nodes:
                node.close()
    return code


def cli(argv: list[str] | None = None) -> int:
    """Parse the standard process flags, load config, run :func:`main`."""
    parser = argparse.ArgumentParser(prog="python -m rant.launch.oneprocess",
                                     description=__doc__.splitlines()[0])
    add_common_args(parser)
    args = parser.parse_args(argv)
    cfg = load_or_exit(args.config, [*overrides_from_args(args), *args.set], parser.prog)
    # force: a mission forked from a warm process (rant.launch.forkspawn) has its handlers
    logging.basicConfig(level=logging.INFO, format="mission: %(message)s", force=True)
    install_signal_handlers()
    return main(cfg, listen=args.listen, connect=args.connect)


if __name__ == "__main__":
    sys.exit(cli())
