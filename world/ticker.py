"""One world tick's work: sense, publish, apply the commands, step, close the tick.

The world process's shell (world.process) decides *when* (the barrier's messages); the
ticker does *what*: SENSORS(t) out, truth recorded, then, once every command is in, TICK(t)
relaying them to the supervisor, physics stepped with them and SENSORS(t+1) sensed ahead
while the supervisor works on ``t``, and the supervisor's done folded in (radio counts for
the next packets, hotspots, stop reason).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from rant.core.config import Config
from rant.core.contract import SensorReading, Sim
from rant.core.keys import Keys
from rant.core.messages import SupervisorDone, TickCommands
from rant.net.barrier import Barrier
from rant.net.radio import Counters, put
from rant.net.transport import Node
from world.bodylink import SensorLink
from world.timing import TickTiming
from world.truth import TruthRecorder


class Ticker:
    """The world's tick counter and the work of each tick."""

    def __init__(self, cfg: Config, node: Node, keys: Keys, sim: Sim,
                 counters: Counters) -> None:
        self.sim = sim
        self.keys = keys
        self.counters = counters
        self.total_ticks = max(1, round(cfg.run.duration_s / cfg.clock.period_s))
        self.tick = 0
        self.pace = (cfg.clock.period_s / cfg.clock.realtime_factor
                     if cfg.clock.mode == "realtime" else 0.0)  # wall s per tick, 0: lockstep
        self.hotspots = 0
        self.n_down = [0] * cfg.run.robots
        # Sensed ahead, while the supervisor works on the tick.
        self.readings: Sequence[SensorReading] | None = None
        self.pub_tick = node.publisher(keys.tick(), express=True)
        self.link = SensorLink(cfg, node, keys, counters)
        self.truth = TruthRecorder(cfg, node, keys.truth(), self.total_ticks)
        self.timing = TickTiming()
        self.marks: list[float] = []

    def pace_s(self, loop_started: float | None) -> float:
        """Wall seconds before tick ``tick`` may start (realtime mode; 0 in lockstep)."""
        if not self.pace or loop_started is None:
            return 0.0
        return loop_started + self.tick * self.pace - time.monotonic()

    def start(self, live: list[int], host_of: dict[int, int]) -> Barrier:
        """Publish SENSORS(t) of the ``live`` robots; the tick's barrier."""
        t, c0 = self.tick, time.perf_counter()
        readings = self.readings if self.readings is not None else self.sim.sense(t)
        c1 = time.perf_counter()
        poses = [self.sim.true_pose(r) for r in live]
        self.truth.record(t, live, poses)
        self.link.publish(t, live, readings, self.n_down, poses, host_of)
        self.readings = None
        self.marks = [c0, c1, time.perf_counter()]
        return Barrier(t, set(live))

    def step(self, barrier: Barrier) -> None:
        """Relay the tick's commands to the supervisor (TICK), apply them and step; sense
        t+1 (sent only after done(t)). The relay goes first, so the referee works on ``t``
        while the physics steps."""
        c3 = time.perf_counter()
        live = sorted(barrier.expected or ())
        put(self.pub_tick, self.keys.tick(), TickCommands(
            tick=barrier.tick, live=live, cmds=[barrier.raw[r] for r in live]), self.counters)
        c3b = time.perf_counter()
        for r, cmd in sorted(barrier.cmds.items()):
            self.sim.set_wheels(r, cmd.left, cmd.right)
        self.sim.step()
        c4 = time.perf_counter()
        self.readings = self.sim.sense(self.tick + 1)
        self.marks += [c3, c3b, c4, time.perf_counter()]

    def end(self, done: SupervisorDone) -> str:
        """Fold in the supervisor's done(t) and move to t+1; the stop reason, if any."""
        c0, c1, c2, c3, c3b, c4, c5 = self.marks
        c6 = time.perf_counter()
        self.n_down, self.hotspots = list(done.n_down), done.hotspots
        self.timing.add(sense=(c1 - c0) + (c5 - c4), publish=(c2 - c1) + (c3b - c3),
                        barrier=(c3 - c2) + (c6 - c5), step=c4 - c3b)
        self.tick += 1
        if done.stop:
            return done.stop
        return "time_limit" if self.tick >= self.total_ticks else ""
