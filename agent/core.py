"""One robot's side of the clock: its inputs buffered by tick, its mind stepped when the
tick is complete (SENSORS(t) and exactly ``n_down`` radio messages of ``t-1``), its outputs
offered to the lossy radio and its WHEEL_CMD(t) published (or bundled by its host).
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from typing import Any

from rant.core.config import Config
from rant.core.contract import Mind
from rant.core.keys import Keys
from rant.core.messages import Codec, EnvState, RadioDown, Sensors, WheelCmd
from rant.core.rng import stream
from rant.net.lifecycle import begin_loop, run_id
from rant.net.radio import Counters, Radio, counted
from rant.net.transport import Deadline, Node

log = logging.getLogger("rant.agent")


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
            self.overdue = Deadline(self.counted_wait_s())
        if self.overdue.expired():
            missing = sensors.n_down - len(self.down.get(self.ticks - 1, ()))
            self.counters.lost_in_transit += missing
            log.warning("robot %d tick %d: %d radio messages never arrived",
                        self.robot, self.ticks, missing)
            self.overdue = None
            return True
        return False

    def counted_wait_s(self) -> float:
        """How long to wait for counted radio-down messages before counting them lost: the
        supervisor may be stalled (paused, swapped out), so ``faults.stall_timeout_s``.

        Not shortened when the supervisor's token goes: a second liveliness subscriber
        in the agent (on the supervisor's token) made a restarted agent's rejoin fail in
        3 of 5 runs of tests/test_faults.py (cause not found), so messages a dead
        supervisor never sent cost the full timeout.
        """
        return self.cfg.faults.stall_timeout_s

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
