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
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from rant.core import bundle
from rant.core.config import Config
from rant.core.keys import Keys
from rant.core.messages import Codec, EnvState, Hello, RadioDown, Ready, Sensors, Stop, WheelCmd
from rant.core.rng import stream
from rant.net.lifecycle import begin_loop, run_dir, run_id
from rant.net.radio import Counters, Radio, counted, put, write_stats
from rant.net.transport import Deadline, Inbound, Node, make_config

log = logging.getLogger("rant.agent")

READY_REPEAT_S = 0.5  # s (wall): a waiting agent repeats READY at most this often


class Mind(Protocol):
    """What the agent loop needs of a robot's mind (agent.brain.Brain implements it)."""

    def step(self, sensors: Sensors, radio_in: list[Any], env: EnvState | None) -> Any: ...


class WorldGoneError(RuntimeError):
    """The world's liveliness token vanished: there is no clock any more."""


class AgentCore:
    """One robot's side of the clock: buffers its inputs, steps its mind when t is complete."""

    def __init__(self, cfg: Config, robot: int, node: Node, mind: Mind, codec: Codec,
                 outbox: list[bytes] | None = None) -> None:
        """``outbox``: where a host that bundles its robots' commands collects them."""
        if not 0 <= robot < cfg.run.robots:
            raise ValueError(f"robot id {robot} outside 0..{cfg.run.robots - 1}")
        self.cfg = cfg
        self.robot = robot
        self.mind = mind
        self.codec = codec
        self.keys = k = Keys(run_id(cfg))
        self.counters = Counters()
        self.invalid = 0
        self.radio = Radio(cfg.active_weather.radio_loss,
                           stream(cfg.run.seed, "agent", robot, "radio"), self.counters)
        self.ticks: int | None = None  # next tick to handle; None until the first packet
        self.first_tick: int | None = None
        self.handled = 0  # ticks handled, each exactly once and in order by construction
        self.duplicate_ticks = 0
        self.skipped = 0  # ticks the world ran without us (partition or rejoin)
        self.mind_s = 0.0  # wall seconds inside the mind's step, for the benchmarks
        self.down: dict[int, list[Any]] = defaultdict(list)
        self.pending: dict[int, Sensors] = {}
        self.overdue: Deadline | None = None  # set while waiting for counted radio messages
        self.key_cmd = k.cmd(robot)
        self.key_up = k.radio_up(robot)
        self.outbox = outbox
        self.pub_cmd = node.publisher(self.key_cmd, express=True) if outbox is None else None
        self.pub_up = node.publisher(self.key_up)
        self.pub_ready = node.publisher(k.ready("agent", robot))

    def _decode(self, tp: object, payload: bytes) -> Any:
        before = self.codec.invalid
        msg = self.codec.decode(tp, payload, self.robot)
        self.invalid += self.codec.invalid - before
        return msg

    def accept_sensors(self, payload: bytes) -> None:
        """Buffer a SENSORS packet (the world never sends a tick twice: count if it did)."""
        msg = self._decode(Sensors, payload)
        if isinstance(msg, Sensors):
            self.accept_sensors_msg(msg)

    def accept_sensors_msg(self, msg: Sensors) -> None:
        """Buffer a decoded SENSORS packet of this robot."""
        if (self.ticks is not None and msg.tick < self.ticks) or msg.tick in self.pending:
            self.duplicate_ticks += 1
        else:
            self.pending[msg.tick] = msg

    def accept_down(self, payload: bytes) -> None:
        """Buffer a radio-down message by the tick the supervisor sent it in."""
        msg = self._decode(RadioDown, payload)
        if msg is not None and (self.ticks is None or msg.tick >= self.ticks - 1):
            self.down[msg.tick].append(msg)

    def ready(self) -> bool:
        """True when tick ``ticks`` can be stepped: its packet and every counted message."""
        if self.ticks is None:
            if not self.pending:
                return False
            # A robot (re)joining a run in progress starts at the world's current tick.
            self.ticks = self.first_tick = min(self.pending)
        sensors = self.pending.get(self.ticks)
        if sensors is None:
            if self.pending and min(self.pending) > self.ticks:
                # The world's packets arrive in order, so a later tick here means ours were
                # never sent: we were cut off and the world dropped and re-admitted us.
                self.skipped += min(self.pending) - self.ticks
                self.ticks = min(self.pending)
                return self.ready()
            return False
        if len(self.down.get(self.ticks - 1, ())) >= sensors.n_down:
            self.overdue = None
            return True
        if self.overdue is None:
            self.overdue = Deadline(self.cfg.clock.message_timeout_s)
        if self.overdue.expired():
            missing = sensors.n_down - len(self.down.get(self.ticks - 1, ()))
            self.counters.lost_in_transit += missing
            log.warning("robot %d tick %d: %d radio messages never arrived",
                        self.robot, self.ticks, missing)
            self.overdue = None
            return True
        return False

    def step(self, env: EnvState | None) -> None:
        """Step the mind on the complete tick and publish its outputs."""
        assert self.ticks is not None
        t = self.ticks
        sensors = self.pending.pop(t)
        begin_loop()
        c0 = time.perf_counter()
        out = self.mind.step(sensors, self.down.pop(t - 1, []), env)
        self.mind_s += time.perf_counter() - c0
        n_up = 0
        for msg in out.radio_out:
            n_up += self.radio.send(self.pub_up, self.key_up, msg)
        cmd = WheelCmd(tick=t, robot=self.robot, left=float(out.left),
                       right=float(out.right), n_up=n_up)
        payload = counted(self.key_cmd, cmd, self.counters)  # as if on its own key, bundled or not
        if self.outbox is None:
            self.pub_cmd.put(payload)  # type: ignore[union-attr]
        else:
            self.outbox.append(payload)
        self.ticks = t + 1
        self.handled += 1

    def stats(self) -> dict[str, object]:
        """The robot's facts of the run."""
        return {"role": "agent", "robot": self.robot, "ticks": self.ticks or 0,
                "first_tick": self.first_tick, "ticks_handled": self.handled,
                "duplicate_ticks": self.duplicate_ticks, "ticks_skipped": self.skipped,
                "mind_s": self.mind_s,
                **self.counters.as_dict(), "invalid": self.invalid}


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

    def _handle(self, item: Inbound) -> None:
        topic, _, robot = item.topic.partition("/")
        if topic == "sensors":
            self.cores[int(robot)].accept_sensors(item.payload)
            self.need_ready = False  # admitted: answering every hello would only load the world
        elif topic == "hsensors":
            for payload in self.codec.unbundle(item.payload):
                msg = self.codec.decode(Sensors, payload)
                core = self.cores.get(msg.robot) if isinstance(msg, Sensors) else None
                if core is None:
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
                    self.next_ready = now + READY_REPEAT_S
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

    def run(self) -> None:
        """Join the run, then step every core whenever its tick is complete, until STOP."""
        startup = Deadline(self.cfg.clock.startup_timeout_s)
        cores = list(self.cores.values())
        while self.stop is None:
            if self.world_lost is not None and self.world_lost.expired():
                raise WorldGoneError("world disappeared")
            item = self.node.next(0.5)
            if item is None:
                if all(c.ticks is None for c in cores) and startup.expired():
                    raise TimeoutError("no tick from the world within the startup timeout")
            else:
                self._handle(item)
                for more in self.node.drain():
                    self._handle(more)
            for core in cores:
                while core.ready():
                    core.step(self.env)
            if self.outbox:
                self.pub_host_cmd.put(bundle.pack(self.outbox))  # type: ignore[union-attr]
                self.outbox.clear()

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
    if mind_factory is None:
        from agent.brain import Brain

        def mind_factory(c: Config, r: int) -> Mind:
            return Brain(c, r, c.run.seed)

    minds = {r: mind_factory(cfg, r) for r in robots}
    code = 0
    t0 = time.monotonic()
    name = ",".join(map(str, robots))
    with Node(make_config(cfg.transport, listen, connect, f"agent-{robots[0]}")) as node:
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
            wall = time.monotonic() - t0
            for r, stats in host.stats().items():
                save = getattr(minds[r], "save", None)
                if save is not None:
                    save(out / f"agent_{r}")
                write_stats(out / "proc" / f"agent-{r}.json",
                            {**stats, "wall_time_s": wall, "hosted_with": robots,
                             "inbox_max": node.max_backlog})
    return code
