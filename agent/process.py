"""The agent process: robots' minds, each seeing only its own body link and the radio.

Tick ``t`` of one robot: wait for SENSORS(t) from the world, then for exactly ``n_down``
radio messages the supervisor sent it in ``t-1`` (counted, so nothing is acted on before
it is all here); step the brain; offer its radio messages to the lossy radio; publish
WHEEL_CMD(t) to world and supervisor (it carries n_up, the count of radio messages sent
in t). Subscriptions are the robot's own keys only: never truth, never the field.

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
from rant.core.config import Config
from rant.core.contract import Mind
from rant.core.keys import Keys
from rant.core.messages import Codec, EnvState, Hello, Ready, Sensors, Stop
from rant.net.lifecycle import WorldGoneError, run_dir, run_id
from rant.net.radio import put, write_stats
from rant.net.transport import Deadline, Inbound, Node, make_config

log = logging.getLogger("rant.agent")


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
        self.world_alive = True
        self.world_lost: Deadline | None = None
        self.need_ready = True  # answer hellos with READY until the world admits us
        self.next_ready = 0.0
        self.startup = Deadline(cfg.clock.startup_timeout_s)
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
                if msg.role == "world":
                    self.heard_world = True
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
                                                      host=self.host))
        elif topic == "env":
            msg = self.codec.decode(EnvState, item.payload)
            if isinstance(msg, EnvState):
                self.env = msg
        elif topic == "stop":
            msg = self.codec.decode(Stop, item.payload)
            if isinstance(msg, Stop):
                self.stop = msg
        elif topic == "alive":
            self.world_alive = item.alive
            if item.alive:
                self.world_lost = None
            elif self.world_lost is None:
                self.need_ready = True  # the world will have dropped us: ask to rejoin
                # Gone for good, or we are cut off: wait for the link to come back.
                self.world_lost = Deadline(self.cfg.faults.reconnect_timeout_s)
                log.warning("lost the world; waiting up to %.0f s for it to come back",
                            self.cfg.faults.reconnect_timeout_s)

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
        """Timers: the world's loss past ``faults.reconnect_timeout_s``, the startup timeout."""
        if self.world_lost is not None and self.world_lost.expired():
            raise WorldGoneError("world disappeared")
        if (timed_out and all(c.ticks is None for c in self.cores.values())
                and self.startup.expired()):
            raise TimeoutError("no tick from the world within the startup timeout")

    @property
    def finished(self) -> bool:
        """STOP heard: the run is over."""
        return self.stop is not None

    def wait_s(self) -> float:
        """How long the shell may block for the next sample."""
        return self.cfg.clock.poll_s

    def run(self) -> None:
        """Join the run, then step every core whenever its tick is complete, until STOP."""
        while self.stop is None:
            item = self.node.next(self.wait_s())
            if item is not None:
                self.handle(item)
                for more in self.node.drain():
                    self.handle(more)
            self.advance()
            self.idle(item is None)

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
    out = run_dir(cfg)
    minds = {r: (mind_factory or default_mind)(cfg, r) for r in robots}
    code = 0
    t0 = time.monotonic()
    name = ",".join(map(str, robots))
    with Node(make_config(cfg.transport, listen, connect, f"agent-{robots[0]}",
                          cfg.faults.stall_timeout_s)) as node:
        host = AgentHost(cfg, robots, node, minds)
        try:
            host.run()
        except KeyboardInterrupt:
            code = 130
        except WorldGoneError as exc:
            log.error("robot %s: %s", name, exc)
            code = 4
        except TimeoutError as exc:
            log.error("robot %s: %s", name, exc)
            code = 3
        finally:
            finish(host, minds, out, time.monotonic() - t0)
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
