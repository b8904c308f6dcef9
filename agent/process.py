"""The agent process: one robot's mind, seeing only its own body link and the radio.

Tick ``t``: wait for SENSORS(t) from the world, then for exactly ``n_down`` radio messages
the supervisor sent in ``t-1`` (counted, so nothing is acted on before it is all here);
step the brain; offer its radio messages to the lossy radio; publish WHEEL_CMD(t) to the
world and supervisor (it carries n_up, the count of radio messages sent in t).
Subscriptions are this robot's own keys only: never truth, never the field.
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from rant.config import Config
from rant.keys import Keys
from rant.lifecycle import run_dir, run_id
from rant.messages import (
    Codec,
    EnvState,
    Hello,
    RadioDown,
    Ready,
    Sensors,
    Stop,
    WheelCmd,
)
from rant.radio import Counters, Radio, put, write_stats
from rant.rng import stream
from rant.transport import Deadline, Inbound, Node, make_config

log = logging.getLogger("rant.agent")


class Mind(Protocol):
    """What the agent loop needs of a robot's mind (agent.brain.Brain implements it)."""

    def step(self, sensors: Sensors, radio_in: list[Any], env: EnvState | None) -> Any: ...


class WorldGoneError(RuntimeError):
    """The world's liveliness token vanished: there is no clock any more."""


class AgentProcess:
    """State and steps of one agent's loop."""

    def __init__(self, cfg: Config, robot: int, node: Node, mind: Mind) -> None:
        if not 0 <= robot < cfg.run.robots:
            raise ValueError(f"robot id {robot} outside 0..{cfg.run.robots - 1}")
        self.cfg = cfg
        self.robot = robot
        self.node = node
        self.mind = mind
        self.keys = k = Keys(run_id(cfg))
        self.codec = Codec(cfg.run.robots)
        self.counters = Counters()
        self.radio = Radio(cfg.active_weather.radio_loss,
                           stream(cfg.run.seed, "agent", robot, "radio"), self.counters)
        self.env: EnvState | None = None
        self.heard_world = False
        self.heard_supervisor = False
        self.stop: Stop | None = None
        self.world_alive = True
        self.ticks = 0
        self.first_tick: int | None = None
        self.handled = 0  # ticks handled, each exactly once and in order by construction
        self.duplicate_ticks = 0
        self.down: dict[int, list[Any]] = defaultdict(list)
        self.pending_sensors: dict[int, Sensors] = {}
        self.pub_cmd = node.publisher(k.cmd(robot), express=True)
        self.pub_up = node.publisher(k.radio_up(robot))
        self.pub_ready = node.publisher(k.ready("agent", robot))
        # Declaration order matters: data keys first, hellos last, so hearing a hello
        # implies the data subscriptions were announced before it on the same link.
        node.subscribe(k.sensors(robot), "sensors")
        node.subscribe(k.radio_down(robot), "down")
        node.subscribe(k.stop(), "stop")
        node.subscribe(k.env(), "env")
        node.watch_alive(k.alive("world"))
        node.subscribe(f"{k.root}/clock/hello/*", "hello")
        node.declare_alive(k.alive("agent", robot))

    def _handle(self, item: Inbound) -> None:
        topic = item.topic
        if topic == "sensors":
            msg = self.codec.decode(Sensors, item.payload, self.robot)
            if isinstance(msg, Sensors):
                if msg.tick < self.ticks or msg.tick in self.pending_sensors:
                    self.duplicate_ticks += 1  # the world never sends a tick twice
                else:
                    self.pending_sensors[msg.tick] = msg
        elif topic == "down":
            msg = self.codec.decode(RadioDown, item.payload, self.robot)
            if msg is not None and msg.tick >= self.ticks - 1:  # type: ignore[attr-defined]
                self.down[msg.tick].append(msg)  # type: ignore[attr-defined]
        elif topic == "hello":
            msg = self.codec.decode(Hello, item.payload)
            if isinstance(msg, Hello):
                if msg.role == "world":
                    self.heard_world = True
                else:
                    self.heard_supervisor = True
                if self.heard_world and self.heard_supervisor and self.env is not None:
                    put(self.pub_ready, "", Ready(role="agent", id=self.robot))
        elif topic == "env":
            msg = self.codec.decode(EnvState, item.payload)
            if isinstance(msg, EnvState):
                self.env = msg
        elif topic == "stop":
            msg = self.codec.decode(Stop, item.payload)
            if isinstance(msg, Stop):
                self.stop = msg
        elif topic == "alive" and not item.alive:
            self.world_alive = False

    def _wait(self, done: Callable[[], bool], timeout: float | None) -> bool:
        """Handle inbound samples until ``done()`` or timeout; False on timeout."""
        deadline = Deadline(timeout) if timeout is not None else None
        while not done():
            if self.stop is not None:
                return False
            if not self.world_alive:
                raise WorldGoneError("world disappeared")
            wait = 0.5 if deadline is None else min(0.5, deadline.left())
            item = self.node.next(wait)
            if item is not None:
                self._handle(item)
            elif deadline is not None and deadline.expired():
                return done()
        return True

    def step_tick(self) -> bool:
        """Run one tick; False when the run is over."""
        t = self.ticks
        if not self._wait(lambda: t in self.pending_sensors, None):
            return False
        sensors = self.pending_sensors.pop(t)
        if sensors.n_down and not self._wait(
                lambda: len(self.down.get(t - 1, ())) >= sensors.n_down,
                self.cfg.clock.message_timeout_s):
            if self.stop is not None:
                return False
            missing = sensors.n_down - len(self.down.get(t - 1, ()))
            self.counters.lost_in_transit += missing
            log.warning("robot %d tick %d: %d radio messages never arrived",
                        self.robot, t, missing)
        radio_in = self.down.pop(t - 1, [])
        out = self.mind.step(sensors, radio_in, self.env)
        n_up = 0
        for msg in out.radio_out:
            n_up += self.radio.send(self.pub_up, self.keys.radio_up(self.robot), msg)
        put(self.pub_cmd, self.keys.cmd(self.robot),
            WheelCmd(tick=t, robot=self.robot, left=float(out.left), right=float(out.right),
                     n_up=n_up), self.counters)
        self.ticks = t + 1
        self.handled += 1
        return True

    def run(self) -> None:
        """Join the run, then tick until STOP."""
        if not self._wait(lambda: bool(self.pending_sensors), self.cfg.clock.startup_timeout_s):
            if self.stop is None:
                raise TimeoutError("no tick from the world within the startup timeout")
            return
        # A robot (re)joining a run in progress starts at the world's current tick.
        self.ticks = min(self.pending_sensors)
        self.first_tick = self.ticks
        while self.step_tick():
            pass

    def stats(self) -> dict[str, object]:
        """The agent's facts of the run."""
        return {"role": "agent", "robot": self.robot, "ticks": self.ticks,
                "first_tick": self.first_tick, "ticks_handled": self.handled,
                "duplicate_ticks": self.duplicate_ticks,
                **self.counters.as_dict(), "invalid": self.codec.invalid}


def main(cfg: Config, robot: int, listen: Sequence[str] = (), connect: Sequence[str] = (),
         mind_factory: Callable[[Config, int], Mind] | None = None) -> int:
    """Run agent ``robot`` for one mission; returns a process exit code."""
    out = run_dir(cfg)
    if mind_factory is None:
        from agent.brain import Brain

        def mind_factory(c: Config, r: int) -> Mind:
            return Brain(c, r, c.run.seed)

    mind = mind_factory(cfg, robot)
    code = 0
    t0 = time.monotonic()
    with Node(make_config(cfg.transport, listen, connect)) as node:
        proc = AgentProcess(cfg, robot, node, mind)
        try:
            proc.run()
        except KeyboardInterrupt:
            code = 130
        except WorldGoneError as exc:
            log.error("robot %d: %s", robot, exc)
            code = 4
        except TimeoutError as exc:
            log.error("robot %d: %s", robot, exc)
            code = 3
        finally:
            save = getattr(mind, "save", None)
            if save is not None:
                save(out / f"agent_{robot}")
            write_stats(out / "proc" / f"agent-{robot}.json",
                        {**proc.stats(), "wall_time_s": time.monotonic() - t0})
    return code
