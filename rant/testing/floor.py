"""The compute floor: the real world sim, minds and referee of a run, stepped in one thread.

No transport, no processes, no clock: :class:`Floor` calls ``world.sim.WorldSim``, one
``agent.brain.Brain`` per robot and ``supervisor.referee.Referee`` in the order the
lockstep runtime runs them, so its cost per tick is what the simulation itself costs and
``runtime ms per tick / floor ms per tick`` is the runtime's overhead (issue 13).

Tick ``t``, as ``world/process.py``, ``agent/process.py`` and ``supervisor/process.py`` do it:

1. the world's SENSORS(t) of every live robot (sensed at the end of ``t - 1``, or now for
   ``t = 0``), carrying ``n_down``, the replies the radio let through to that robot in
   ``t - 1``;
2. each mind steps on its SENSORS(t), the radio-down messages of ``t - 1`` and the
   weather state; its radio-up messages are offered to its own lossy radio
   (``stream(seed, "agent", robot, "radio")``, one draw per message); WHEEL_CMD(t);
3. the world applies the commands in robot order, steps the physics and senses ``t + 1``;
4. the referee handles the messages that got through, in canonical order (robot, then
   seq), ends the tick; its replies go through the supervisor's radio
   (``stream(seed, "supervisor", 0, "radio")``) and reach the minds in ``t + 1``;
5. the run stops when the referee says so or at ``run.duration_s``, as the world does.

With ``digests=True`` every message the runtime would publish is also encoded and folded
into a per-process digest exactly as the processes do (``rant.net.radio.Counters``), so a
floor run can be compared with a multi-process run message for message; it costs the
encoding, so the timing of the floor is taken with ``digests=False``.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.brain import Brain
from rant.core.config import Config
from rant.core.keys import Keys
from rant.core.messages import Sensors, SupervisorDone, TickCommands, WheelCmd
from rant.core.rng import stream
from rant.net.lifecycle import begin_loop, run_id
from rant.net.radio import Counters, Radio, counted
from supervisor.process import env_state
from supervisor.referee import Referee
from world.sim import WorldSim


def maps_digest(P: np.ndarray, V: np.ndarray, B: np.ndarray, C: np.ndarray) -> str:
    """Hex digest of the supervisor's shared maps (as saved in ``maps.npz``), for comparing runs."""
    h = hashlib.blake2b(digest_size=16)
    for a in (P, V, B, C):
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@dataclass
class FloorResult:
    """What a floor run did and what each part of it cost (wall seconds of the loop)."""

    robots: int
    ticks: int
    period_s: float
    stop_reason: str
    wall_s: float  # the whole tick loop
    world_s: float  # sensing, building SENSORS, applying commands, physics
    minds_s: float  # inside Brain.step, all robots
    referee_s: float  # Referee.handle and end_tick
    hotspots_found: int
    samples: int  # confirmed samples, the sum of the visit counts C
    maps_digest: str
    counts: dict[str, int]  # the referee's message counts (hotspots.json "counts")
    messages: dict[str, dict[str, Any]] = field(default_factory=dict)  # as results.json's

    @property
    def ms_per_tick(self) -> float:
        """Wall milliseconds per tick of the whole loop."""
        return 1e3 * self.wall_s / max(1, self.ticks)

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated seconds per wall second."""
        return self.ticks * self.period_s / self.wall_s if self.wall_s > 0 else float("inf")

    def split_ms(self) -> dict[str, float]:
        """Milliseconds per tick of world, minds (all robots), referee and the rest."""
        per = 1e3 / max(1, self.ticks)
        rest = self.wall_s - self.world_s - self.minds_s - self.referee_s
        return {"world": self.world_s * per, "minds": self.minds_s * per,
                "referee": self.referee_s * per, "other": rest * per,
                "mind_per_robot_us": 1e3 * self.minds_s * per / max(1, self.robots)}


class Floor:
    """World, minds and referee of one run, stepped tick by tick in the runtime's order."""

    def __init__(self, cfg: Config, digests: bool = False) -> None:
        seed = cfg.run.seed
        self.cfg = cfg
        self.n = n = cfg.run.robots
        self.digests = digests
        self.keys = Keys(run_id(cfg))
        self.sim = WorldSim(cfg, seed)
        self.minds = [Brain(cfg, r, seed) for r in range(n)]
        self.referee = Referee(cfg, seed)
        self.env = env_state(cfg)  # what every agent holds before it is admitted
        loss = cfg.active_weather.radio_loss
        self.world_counters = Counters()
        self.agent_counters = [Counters() for _ in range(n)]
        self.supervisor_counters = Counters()
        self.agent_radio = [Radio(loss, stream(seed, "agent", r, "radio"), self.agent_counters[r])
                            for r in range(n)]
        self.supervisor_radio = Radio(loss, stream(seed, "supervisor", 0, "radio"),
                                      self.supervisor_counters)
        self.total_ticks = max(1, round(cfg.run.duration_s / cfg.clock.period_s))
        self.oracle = cfg.run.localisation == "truth"
        self.tick = 0
        self.stop_reason = ""
        self.live = list(range(n))  # nobody dies on the floor
        self.n_down = [0] * n
        self.down: list[list[Any]] = [[] for _ in range(n)]  # sent to each robot in t - 1
        self.readings = self.sim.sense(0)
        self.wall_s = self.world_s = self.minds_s = self.referee_s = 0.0

    def _offer(self, radio: Radio, key: str, msg: object) -> bool:
        """The lossy radio's decision for one message: one draw, as ``Radio.send`` makes it."""
        if self.digests:
            return radio.send(None, key, msg)
        radio.counters.sent += 1
        if radio.rng.random() < radio.loss:
            radio.counters.dropped += 1
            return False
        return True

    def _sensors(self, t: int) -> list[Sensors]:
        """SENSORS(t) of every live robot, as the world builds them."""
        out = []
        for r in self.live:
            rd = self.readings[r]
            gps = None if rd.gps is None else [float(rd.gps[0]), float(rd.gps[1])]
            truth = [float(v) for v in self.sim.true_pose(r)] if self.oracle else None
            msg = Sensors(tick=t, robot=r, enc_l=float(rd.enc_l), enc_r=float(rd.enc_r),
                          compass=float(rd.compass), ir=rd.ir.tolist(), n_down=self.n_down[r],
                          gps=gps, truth=truth)
            if self.digests:
                counted(self.keys.sensors(r), msg, self.world_counters)
            out.append(msg)
        return out

    def step(self) -> None:
        """One tick of the whole run."""
        t, live, keys, perf = self.tick, self.live, self.keys, time.perf_counter
        c0 = perf()
        sensors = self._sensors(t)
        c1 = perf()
        up: list[Any] = []
        cmds, relayed = [], []
        minds_s = 0.0
        for r, s in zip(live, sensors, strict=True):
            m0 = perf()
            out = self.minds[r].step(s, self.down[r], self.env)
            minds_s += perf() - m0
            n_up = 0
            for msg in out.radio_out:
                if self._offer(self.agent_radio[r], keys.radio_up(r), msg):
                    up.append(msg)
                    n_up += 1
            cmd = WheelCmd(tick=t, robot=r, left=float(out.left), right=float(out.right),
                           n_up=n_up)
            if self.digests:
                relayed.append(counted(keys.cmd(r), cmd, self.agent_counters[r]))
            cmds.append(cmd)
        c2 = perf()
        if self.digests:  # the world relays the commands, as sent, in its TICK
            counted(keys.tick(), TickCommands(tick=t, live=live, cmds=relayed),
                    self.world_counters)
        for cmd in cmds:  # already in robot order
            self.sim.set_wheels(cmd.robot, cmd.left, cmd.right)
        self.sim.step()
        self.readings = self.sim.sense(t + 1)
        c3 = perf()
        # Canonical order: robot id, then seq (each robot's messages are in seq order).
        up.sort(key=lambda m: (m.robot, m.seq))
        replies = self.referee.handle(t, up, live)
        self.referee.end_tick(t)
        c4 = perf()
        self.n_down = [0] * self.n
        self.down = [[] for _ in range(self.n)]
        for reply in replies:
            r = reply.robot
            if self._offer(self.supervisor_radio, keys.radio_down(r), reply):
                self.n_down[r] += 1
                self.down[r].append(reply)
        stop = self.referee.stop_reason
        if self.digests:
            done = SupervisorDone(tick=t, n_down=self.n_down, stop=stop,  # type: ignore[arg-type]
                                  hotspots=self.referee.hotspots_found)
            counted(keys.supervisor_done(), done, self.supervisor_counters)
        # Building messages and the radio draws count as the rest of the loop.
        self.world_s += (c1 - c0) + (c3 - c2)
        self.minds_s += minds_s
        self.referee_s += c4 - c3
        self.tick = t + 1
        if stop:
            self.stop_reason = stop
        elif self.tick >= self.total_ticks:
            self.stop_reason = "time_limit"

    def messages(self) -> dict[str, dict[str, Any]]:
        """Per-process sent, dropped and (with ``digests``) digest, keyed as results.json."""
        procs = {"world": self.world_counters, "supervisor": self.supervisor_counters,
                 **{f"agent-{r}": c for r, c in enumerate(self.agent_counters)}}
        keep = ("sent", "dropped", "digest") if self.digests else ("sent", "dropped")
        return {name: {k: v for k, v in c.as_dict().items() if k in keep}
                for name, c in procs.items()}

    def run(self, ticks: int | None = None) -> FloorResult:
        """Step until the run's stop condition, or until tick ``ticks``; the run so far."""
        limit = self.total_ticks if ticks is None else min(ticks, self.total_ticks)
        begin_loop()  # as every process does when its loop starts (start-up heap frozen)
        t0 = time.perf_counter()
        while not self.stop_reason and self.tick < limit:
            self.step()
        self.wall_s += time.perf_counter() - t0
        ref = self.referee
        mp = ref.maps
        return FloorResult(
            robots=self.n, ticks=self.tick, period_s=self.cfg.clock.period_s,
            stop_reason=self.stop_reason or "tick_limit", wall_s=self.wall_s, world_s=self.world_s,
            minds_s=self.minds_s, referee_s=self.referee_s,
            hotspots_found=ref.hotspots_found, samples=mp.samples,
            maps_digest=maps_digest(mp.P, mp.V, mp.B, mp.C), counts=dict(ref.counts),
            messages=self.messages())


def run_floor(cfg: Config, ticks: int | None = None, digests: bool = False) -> FloorResult:
    """Run ``cfg``'s mission on the floor (at most ``ticks`` ticks); see :class:`Floor`."""
    return Floor(cfg, digests).run(ticks)
