"""The agent process: robots' minds, each seeing only its own body link and the radio.

Tick ``t`` of one robot: wait for SENSORS(t) from the world, then for exactly ``n_down``
radio messages the supervisor sent it in ``t-1`` (counted, so nothing is acted on before
it is all here); step the brain; offer its radio messages to the lossy radio; publish
WHEEL_CMD(t) to the world, which relays it to the supervisor (it carries n_up, the count
of radio messages sent in t). Subscriptions are the robot's own keys only: never truth,
never the field.

One process normally hosts one robot (the paper's process-per-robot runtime). A host can
also carry several robots over one session for sweeps (``run.agents_per_process``): each
robot keeps its own mind, radio stream, counters and digest, so results are identical.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from agent.core import AgentCore
from rant.core import bundle
from rant.core.config import Config, ConfigError, config_diff, config_digest, config_from_toml
from rant.core.contract import Mind
from rant.core.keys import Keys
from rant.core.messages import Codec, EnvState, Hello, Ready, Sensors, Stop
from rant.net.lifecycle import SignalHold, WorldGoneError, left_stale, run_dir, run_id
from rant.net.livestats import live_stats
from rant.net.outputs import collect, send
from rant.net.radio import put, write_stats
from rant.net.reactor import serve
from rant.net.runconfig import query_runs
from rant.net.transport import Deadline, Inbound, Node, make_config

log = logging.getLogger("rant.agent")


class ConfigMismatchError(RuntimeError):
    """The world's shared config is not this agent's: joining would break the run."""


class AgentHost:
    """The loop of an agent process: one session, one inbox, one or more robot cores."""

    def __init__(self, cfg: Config, robots: Sequence[int], node: Node,
                 minds: dict[int, Mind]) -> None:
        self.cfg = cfg
        self.node = node
        self.keys = k = Keys(run_id(cfg))
        self.codec = Codec(cfg.run.robots)
        # Several robots in one process: one SENSORS and one WHEEL_CMD sample per tick for
        # all of them, on keys named by the lowest robot id (rant.core.bundle).
        self.host = min(robots) if len(robots) > 1 else -1
        self.outbox: list[bytes] | None = [] if self.host >= 0 else None
        self.pub_host_cmd = (node.publisher(k.host_cmd(self.host), express=True)
                             if self.host >= 0 else None)
        self.cores = {r: AgentCore(cfg, r, node, minds[r], self.codec, self.outbox)
                      for r in robots}
        self.env: EnvState | None = None
        self.heard_world = False
        self.heard_supervisor = False
        self.stop: Stop | None = None
        self.world_lost: Deadline | None = None
        self.token_alive = True
        self.world_zid = ""  # the world's session, as its HELLO names it
        self.world_linked = False  # its link was seen up: from then on it is watched
        self.link_down = False
        self.next_link_check = 0.0
        self.need_ready = True  # answer hellos with READY until the world admits us
        self.next_ready = 0.0
        self.startup = Deadline(cfg.clock.startup_timeout_s)
        self.digest = config_digest(cfg)  # carried by READY; the world's HELLO carries its own
        self.next_notice = time.monotonic() + cfg.clock.join_notice_s
        # Declaration order matters: data keys first, hellos last, so hearing a hello
        # implies the data subscriptions were announced before it on the same link.
        if self.host >= 0:
            node.subscribe(k.host_sensors(self.host), "hsensors")
        for r in robots:
            if self.host < 0:
                node.subscribe(k.sensors(r), f"sensors/{r}")
            node.subscribe(k.radio_down(r), f"down/{r}")
        node.subscribe(k.stop(), "stop")
        node.subscribe(k.env(), "env")
        node.watch_alive(k.alive("world"))
        node.subscribe(f"{k.root}/clock/hello/*", "hello")
        for r in robots:
            node.declare_alive(k.alive("agent", r))

    def _left_behind(self, world_tick: int) -> bool:
        """True if the world's run has passed a tick some robot here has not stepped. In
        lockstep the world cannot start tick t + 1 before every live robot stepped t, so a
        live robot's next tick is never behind the world's; a READY sent while live anyway
        (another clock mode) is ignored by the world."""
        return world_tick >= 0 and any(c.ticks is not None and world_tick > c.ticks
                                       for c in self.cores.values())

    def handle(self, item: Inbound) -> None:
        """Route one inbound sample to its robot's core or the join handshake."""
        topic, _, robot = item.topic.partition("/")
        if topic == "sensors":
            self.cores[int(robot)].accept_sensors(item.payload)
            self.need_ready = False  # admitted: answering every hello would only load the world
        elif topic == "hsensors":
            for payload in self.codec.unbundle(item.payload):
                msg = self.codec.decode(Sensors, payload)
                if not isinstance(msg, Sensors) or (core := self.cores.get(msg.robot)) is None:
                    self.codec.invalid += msg is not None  # a robot this host does not carry
                    continue
                core.accept_sensors_msg(msg)
            self.need_ready = False
        elif topic == "down":
            self.cores[int(robot)].accept_down(item.payload)
        elif topic == "hello":
            msg = self.codec.decode(Hello, item.payload)
            if isinstance(msg, Hello):
                if msg.role == "world" and msg.config != self.digest:
                    raise ConfigMismatchError(self._mismatch())
                if msg.role == "world":
                    self.heard_world = True
                    self.world_zid = msg.zid
                    if not self.need_ready and self._left_behind(msg.tick):
                        # The world is past a tick we have not stepped, so we are not in its
                        # run: a SENSORS sent to this robot's previous process (the world
                        # had not yet seen it go) passed for our admission. Ask to rejoin.
                        log.warning("robot %s: the world is at tick %d without us; asking "
                                    "to rejoin", ",".join(map(str, self.cores)), msg.tick)
                        self.need_ready = True
                else:
                    self.heard_supervisor = True
                now = time.monotonic()
                if (self.need_ready and self.heard_world and self.heard_supervisor
                        and self.env is not None and now >= self.next_ready):
                    # READY is reliable; repeating it faster than this only floods the world
                    # while a hundred agents join.
                    self.next_ready = now + self.cfg.clock.ready_repeat_s
                    for core in self.cores.values():
                        put(core.pub_ready, "", Ready(role="agent", id=core.robot,
                                                      host=self.host, config=self.digest))
        elif topic == "env":
            msg = self.codec.decode(EnvState, item.payload)
            if isinstance(msg, EnvState):
                self.env = msg
        elif topic == "stop":
            msg = self.codec.decode(Stop, item.payload)
            if isinstance(msg, Stop):
                self.stop = msg
        elif topic == "alive":
            self.token_alive = item.alive
            self._world_changed("its token went")

    @property
    def world_alive(self) -> bool:
        """The world's token is there and, once seen up, this process's link to it too."""
        return self.token_alive and not self.link_down

    def _world_changed(self, why: str) -> None:
        """The world is there again, or gone (``why``): then wait for it to come back."""
        if self.world_alive:
            self.world_lost = None
        elif self.world_lost is None:
            self.need_ready = True  # the world will have dropped us: ask to rejoin
            # Gone for good, or we are cut off: wait for the link to come back.
            self.world_lost = Deadline(self.cfg.faults.reconnect_timeout_s)
            log.warning("lost the world (%s); waiting up to %.0f s for it to come back", why,
                        self.cfg.faults.reconnect_timeout_s)

    def check_link(self) -> None:
        """Is this process's own link to the world (the session its HELLO names) up?

        The world's token can also reach us through a third peer, whose copy may outlive
        the world (docs/runtime.md, "A world's token held by a third peer"): then no DELETE
        comes, and the closed link is what tells. Only a link once seen up is watched: with
        a router between the two, or one session for every role, there is none."""
        if not self.world_zid:
            return
        up = self.node.linked_to(self.world_zid)
        self.world_linked = self.world_linked or up
        if self.world_linked and up == self.link_down:
            self.link_down = not up
            self._world_changed("its link closed")

    def _mismatch(self) -> str:
        """Why the world's config digest is not ours, naming the differing keys if the
        world's config can be fetched (``rant/<run>/config``)."""
        runs = query_runs(self.node.session, self.keys.root.split("/", 1)[1],
                          self.cfg.clock.config_query_s)
        theirs = next(iter(runs.values()), None)
        head = f"this agent's config is not the run's ({self.keys.root})"
        if theirs is None:
            return f"{head}: digests differ and the world's config could not be fetched"
        try:
            keys = config_diff(self.cfg, config_from_toml(theirs.toml))
        except ConfigError as exc:
            return f"{head}: the world's config does not load here ({exc})"
        return (f"{head}: differing keys {', '.join(keys)}; start the agent without "
                "--config to use the run's config, or fix those keys")

    def advance(self) -> bool:
        """Step every robot whose tick is complete; True if any did."""
        stepped = False
        for core in self.cores.values():
            while core.ready():
                core.step(self.env)
                stepped = True
        if self.outbox:
            self.pub_host_cmd.put(bundle.pack(self.outbox))  # type: ignore[union-attr]
            self.outbox.clear()
        return stepped

    def idle(self, timed_out: bool) -> None:
        """Timers: the world's link (``clock.link_check_s``), the world's loss past
        ``faults.reconnect_timeout_s``, the startup timeout."""
        now = time.monotonic()
        if now >= self.next_link_check:
            self.next_link_check = now + self.cfg.clock.link_check_s
            self.check_link()
        if self.world_lost is not None and self.world_lost.expired():
            raise WorldGoneError("world disappeared")
        if all(c.ticks is None for c in self.cores.values()):
            if timed_out and self.startup.expired():
                raise TimeoutError(f"no tick from the world within the startup timeout "
                                   f"({self.cfg.clock.startup_timeout_s:g} s): "
                                   f"{self._join_state()}")
            if time.monotonic() >= self.next_notice:
                log.warning("still joining %s: %s", self.keys.root, self._join_state())
                self.next_notice = time.monotonic() + self.cfg.clock.join_notice_s

    def _join_state(self) -> str:
        """What the join has heard so far, for the notices and the timeout."""
        said = "yes" if self.next_ready else "no"
        return (f"world HELLO {'heard' if self.heard_world else 'not heard'}, supervisor "
                f"HELLO {'heard' if self.heard_supervisor else 'not heard'}, ENV "
                f"{'heard' if self.env is not None else 'not heard'}, READY sent {said}, "
                "no SENSORS yet (the world starts when every agent and the supervisor "
                "are in)")

    def wait_s(self) -> float:
        """How long the shell may block for the next sample."""
        return self.cfg.clock.poll_s

    def run(self) -> None:
        """Join the run, then step every core whenever its tick is complete, until STOP."""
        name = f"agent-{min(self.cores)}"
        serve(self, lambda: self.stop is not None, live_stats(
            self.cfg.clock.live_stats_s, run_dir(self.cfg), name, {name: self.node},
            lambda: max((c.ticks or 0) for c in self.cores.values())))

    def stats(self) -> dict[int, dict[str, object]]:
        """Per-robot facts of the run (codec-level invalid input is shared: counted once)."""
        out = {r: c.stats() for r, c in self.cores.items()}
        shared = self.codec.invalid - sum(c.invalid for c in self.cores.values())
        first = min(out)
        out[first]["invalid"] = int(out[first]["invalid"]) + shared  # type: ignore[call-overload]
        return out


def main(cfg: Config, robot: int | Sequence[int], listen: Sequence[str] = (),
         connect: Sequence[str] = (),
         mind_factory: Callable[[Config, int], Mind] | None = None) -> int:
    """Run agent ``robot`` (or several robots in one process); returns an exit code."""
    robots = [robot] if isinstance(robot, int) else list(robot)
    out, born = run_dir(cfg), time.time()
    minds = {r: (mind_factory or default_mind)(cfg, r) for r in robots}
    code = 0
    t0 = time.monotonic()
    name = ",".join(map(str, robots))
    with Node(make_config(cfg.transport, listen, connect, f"agent-{robots[0]}",
                          cfg.faults.stall_timeout_s)) as node, SignalHold() as hold:
        host = AgentHost(cfg, robots, node, minds)  # tokens out in here: signals held
        try:
            hold.release()
            host.run()
        except KeyboardInterrupt:
            code = 130
        except WorldGoneError as exc:
            log.error("robot %s: %s", name, exc)
            code = 4
        except TimeoutError as exc:
            log.error("robot %s: %s", name, exc)
            code = 3
        except ConfigMismatchError as exc:
            log.error("robot %s: error: %s", name, exc)
            code = 2
        finally:
            with SignalHold():  # from the check to the last file: a stop now would cut them
                # resumed after the run was finished without it?
                stale = left_stale(out, born, log, "agent", f"robot {name}: ")
                if not stale and code != 2:  # a refused agent was never in the run
                    finish(host, minds, out, time.monotonic() - t0)
            if code in (0, 130) and not stale:  # the world is there (or may be): the run
                deliver(host, out)              # folder is its
    return code


def default_mind(cfg: Config, robot: int) -> Mind:
    """The real mind of robot ``robot`` (particle filter, FSM, belief grid)."""
    from agent.brain import Brain

    return Brain(cfg, robot, cfg.run.seed)


def finish(host: AgentHost, minds: dict[int, Mind], out: Path, wall_time_s: float) -> None:
    """Write each hosted robot's outputs (belief grid, estimates) and ``proc/agent-K.json``."""
    robots = sorted(host.cores)
    for r, stats in host.stats().items():
        minds[r].save(out / f"agent_{r}")
        write_stats(out / "proc" / f"agent-{r}.json",
                    {**stats, "wall_time_s": wall_time_s, "hosted_with": robots,
                     "inbox_max": host.node.max_backlog})


def deliver(host: AgentHost, out: Path) -> None:
    """Offer each hosted robot's outputs, as written under ``out``, to the world, which
    writes them into the launching host's run folder unless they are there already
    (rant.net.outputs). Gives up when the world's token goes, or after
    ``faults.outputs_timeout_s`` in all; the local copy stays either way."""
    cfg = host.cfg

    def world_gone() -> str | None:
        for item in host.node.drain():
            if item.topic == "alive":
                host.handle(item)
        host.check_link()
        return None if host.world_alive else "the world has left"

    end = time.monotonic() + cfg.faults.outputs_timeout_s
    for r in sorted(host.cores):
        bundle = collect(out, r)
        try:
            status, detail = send(host.node.session, host.keys, bundle,
                                  cfg.transport.outputs_chunk_bytes, cfg.clock.outputs_query_s,
                                  max(0.0, end - time.monotonic()), world_gone)
        except KeyboardInterrupt:
            log.error("robot %d: interrupted while sending its outputs to the world; they "
                      "are in %s", r, out)
            return
        if status == "present":
            log.info("robot %d: outputs already in the run's folder (same host)", r)
        elif status == "stored":
            log.info("robot %d: outputs sent to the run's folder (%d files, %d bytes)", r,
                     len(bundle.files), len(bundle.blob))
        else:
            log.error("robot %d: outputs not delivered to the run's folder (%s: %s); they "
                      "are in %s", r, status, detail, out)
