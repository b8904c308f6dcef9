"""The world process: owns the simulation clock and drives the lockstep barrier.

Tick ``t``: publish TICK(t, live) to the supervisor and one SENSORS(t) packet to each live
agent (carrying how many radio messages the supervisor sent it in ``t-1``); wait for every
live agent's WHEEL_CMD(t) and the supervisor's SUPERVISOR_DONE(t); apply, step, repeat.
The tick only advances on messages, never on a guess; a robot whose liveliness token
disappears is dropped from the barrier at once and its body stays as an obstacle.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rant.core import bundle
from rant.core.config import Config
from rant.core.keys import Keys
from rant.core.messages import (
    Codec,
    Hello,
    Progress,
    Ready,
    Sensors,
    Stop,
    SupervisorDone,
    TickStart,
    Truth,
    WheelCmd,
)
from rant.net.lifecycle import begin_loop, run_dir, run_id
from rant.net.radio import Counters, counted, put, write_stats
from rant.net.transport import Deadline, Inbound, Node, make_config
from world.journal import JOURNAL, TruthJournal, write_npz

log = logging.getLogger("rant.world")


class Sim(Protocol):
    """What the world loop needs of a simulation (world.sim.WorldSim implements it)."""

    def set_wheels(self, robot: int, left: float, right: float) -> None: ...
    def step(self) -> None: ...
    def sense(self, tick: int) -> list[Any]: ...
    def true_pose(self, robot: int) -> tuple[float, float, float]: ...
    def disable(self, robot: int) -> None: ...
    def enable(self, robot: int) -> None: ...


REJOIN_HELLO_PERIOD_S = 0.5  # s (wall): hello during the run, for processes that rejoin
STOP_LINGER_S = 5.0  # s (wall): after STOP, how long the world waits for the others to leave


class TickTiming:
    """Wall time of each phase of every tick, for the benchmarks (not for control)."""

    PHASES = ("sense", "publish", "barrier", "step")

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = {p: [] for p in self.PHASES}

    def add(self, **phases: float) -> None:
        """Record one tick's phase durations (seconds)."""
        for name, value in phases.items():
            self.samples[name].append(value)

    def summary(self) -> dict[str, dict[str, float]]:
        """Median, p99 and mean of each phase in milliseconds."""
        out = {}
        for name, vals in self.samples.items():
            if vals:
                a = np.asarray(vals) * 1e3
                out[name] = {"median_ms": float(np.median(a)), "p99_ms":
                             float(np.percentile(a, 99)), "mean_ms": float(a.mean())}
        return out


class StartupError(RuntimeError):
    """Not every process joined within the startup timeout."""


class WorldProcess:
    """State and steps of the world's loop; ``run`` does the whole run."""

    def __init__(self, cfg: Config, node: Node, sim: Sim) -> None:
        self.cfg = cfg
        self.node = node
        self.sim = sim
        self.keys = Keys(run_id(cfg))
        self.n = cfg.run.robots
        self.codec = Codec(self.n)
        self.counters = Counters()
        self.total_ticks = max(1, round(cfg.run.duration_s / cfg.clock.period_s))
        self.live: set[int] = set()
        self.ever_joined: set[int] = set()
        self.pending_join: set[int] = set()
        self.lost: list[dict[str, int]] = []
        self.joined: list[dict[str, int]] = []
        self.supervisor_ready = False
        self.supervisor_alive = True
        self.n_down = [0] * self.n
        self.hotspots = 0
        self.tick = 0
        self.stop_reason = ""
        k = self.keys
        self.pub_tick = node.publisher(k.tick(), express=True)
        self.pub_sensors = [node.publisher(k.sensors(r), express=True) for r in range(self.n)]
        # Robots hosted several to a process get their body link bundled (rant.core.bundle).
        self.host_of: dict[int, int] = {}
        self.pub_host_sensors: dict[int, Any] = {}
        self.pub_truth = node.publisher(k.truth())
        self.pub_hello = node.publisher(k.hello("world"))
        self.pub_stop = node.publisher(k.stop(), express=True)
        self.pub_progress = node.publisher(k.progress())
        self.timing = TickTiming()
        self.need_resync = False
        self.stopping = False
        self.peers: set[str] = set()  # liveliness tokens seen alive, "role/id"
        self.next_hello = 0.0
        self.resync_tick = -1
        self.supervisor_deadline: Deadline | None = None
        self.supervisor_events: list[dict[str, Any]] = []
        # The world re-sends agents' commands to a restarted supervisor on their own keys.
        self.pub_cmd_copy = [node.publisher(k.cmd(r), remote_only=True) for r in range(self.n)]
        self.journal: TruthJournal | None = None
        self.readings: list[Any] | None = None  # sensed ahead, while the supervisor works
        self.loop_started: float | None = None
        self.truth = np.full((3, self.n, self.total_ticks), np.nan)
        node.subscribe(k.cmd("*"), "cmd")
        node.subscribe(k.host_cmd("*"), "hcmd")
        node.subscribe(k.supervisor_done(), "sdone")
        node.subscribe(f"{k.root}/clock/ready/**", "ready")
        node.watch_alive(f"{k.root}/alive/**")
        node.declare_alive(k.alive("world"))

    # ------------------------------------------------------------------ join

    def join(self) -> None:
        """Say hello until the supervisor and every robot answered, or fail on timeout."""
        deadline = Deadline(self.cfg.clock.startup_timeout_s)
        hello = Hello(role="world", robots=self.n)
        next_hello = 0.0
        while not (self.supervisor_ready and len(self.pending_join) == self.n):
            if deadline.expired():
                missing = sorted(set(range(self.n)) - self.pending_join)
                who = (["supervisor"] if not self.supervisor_ready else []) + [
                    f"agent {r}" for r in missing]
                raise StartupError(f"not joined within {self.cfg.clock.startup_timeout_s} s: "
                                   + ", ".join(who))
            now = time.monotonic()
            if now >= next_hello:
                put(self.pub_hello, "", hello)
                next_hello = now + self.cfg.clock.hello_period_s
            item = self.node.next(min(self.cfg.clock.hello_period_s, deadline.left()))
            if item is not None:
                self._handle(item, None)
        self._admit()

    def _admit(self) -> None:
        for r in sorted(self.pending_join):
            if r in self.ever_joined:
                self.sim.enable(r)  # a restarted or reconnected robot drives on
                log.warning("robot %d rejoined at tick %d", r, self.tick)
            self.live.add(r)
            self.ever_joined.add(r)
            self.joined.append({"robot": r, "tick": self.tick})
        self.pending_join.clear()

    # ------------------------------------------------------------------ ticks

    def _handle(self, item: Inbound, waiting: dict[str, Any] | None) -> None:
        """Route one inbound sample; ``waiting`` collects this tick's barrier messages."""
        if item.topic == "cmd":
            msg = self.codec.decode(WheelCmd, item.payload, self.keys.robot_of(item.key))
            self._on_cmd(msg, item.payload, waiting)
        elif item.topic == "hcmd":
            host = self.keys.robot_of(item.key)
            for payload in self.codec.unbundle(item.payload):
                msg = self.codec.decode(WheelCmd, payload)
                if isinstance(msg, WheelCmd) and self.host_of.get(msg.robot, -1) != host:
                    self.codec.invalid += 1  # not a robot of that host: refused as forged
                    continue
                self._on_cmd(msg, payload, waiting)
        elif item.topic == "sdone":
            msg = self.codec.decode(SupervisorDone, item.payload)
            if isinstance(msg, SupervisorDone) and waiting is not None and msg.tick == self.tick:
                waiting["sdone"] = msg
        elif item.topic == "ready":
            msg = self.codec.decode(Ready, item.payload)
            if isinstance(msg, Ready):
                if msg.role == "supervisor":
                    self.supervisor_ready = True
                    if self.need_resync and waiting is not None:
                        self._resync(waiting)
                elif msg.id not in self.live:
                    self.pending_join.add(msg.id)
                    if msg.host >= 0:
                        self.host_of[msg.id] = msg.host
                    else:
                        self.host_of.pop(msg.id, None)
        elif item.topic == "alive":
            self._liveliness(item)

    def _on_cmd(self, msg: object, payload: bytes, waiting: dict[str, Any] | None) -> None:
        """Keep a valid WHEEL_CMD of this tick from a live robot (``payload``: its bytes)."""
        if (isinstance(msg, WheelCmd) and waiting is not None and msg.tick == self.tick
                and msg.robot in self.live):
            waiting["cmd"][msg.robot] = msg
            waiting["raw"][msg.robot] = payload
            if self.resync_tick == self.tick:  # a new supervisor may have missed it
                self.pub_cmd_copy[msg.robot].put(payload)

    def _liveliness(self, item: Inbound) -> None:
        parts = item.key.split("/")
        if len(parts) < 2:
            return
        role, ident = parts[-2], parts[-1]
        (self.peers.add if item.alive else self.peers.discard)(f"{role}/{ident}")
        if self.stopping:
            return  # leaving after STOP is the normal end, not a loss
        if role == "agent" and ident.isdigit() and not item.alive:
            r = int(ident)
            self.pending_join.discard(r)
            if r in self.live:
                self.live.discard(r)
                self.sim.disable(r)
                self.lost.append({"robot": r, "tick": self.tick})
                log.warning("robot %d lost at tick %d", r, self.tick)
        elif role == "supervisor":
            self.supervisor_alive = item.alive
            if not item.alive and self.loop_started is not None:
                self.need_resync = True
                self.supervisor_events.append({"event": "lost", "tick": self.tick})
                self.supervisor_deadline = Deadline(
                    self.cfg.faults.supervisor_restart_timeout_s)
                log.warning("supervisor lost at tick %d; waiting for a restart", self.tick)

    def _resync(self, waiting: dict[str, Any]) -> None:
        """A restarted supervisor is up: give it this tick's start and the commands so far."""
        t = self.tick
        self.need_resync = False
        self.resync_tick = t
        self.supervisor_events.append({"event": "rejoined", "tick": t})
        log.warning("supervisor rejoined at tick %d", t)
        self._resend(waiting)

    def _resend(self, waiting: dict[str, Any]) -> None:
        """Re-send this tick's start and the commands so far (idempotent at the supervisor)."""
        put(self.pub_tick, "", TickStart(tick=self.tick, live=sorted(self.live)))
        for r, payload in sorted(waiting["raw"].items()):
            self.pub_cmd_copy[r].put(payload)

    def step_tick(self) -> None:
        """Run one full tick of the barrier."""
        t = self.tick
        c0 = time.perf_counter()
        readings = self.readings if self.readings is not None else self.sim.sense(t)
        self.readings = None
        c1 = time.perf_counter()
        live = sorted(self.live)
        put(self.pub_tick, self.keys.tick(), TickStart(tick=t, live=live), self.counters)
        truth_due = t % self.cfg.world.truth_period_ticks == 0
        poses = [self.sim.true_pose(r) for r in live]
        for r, pose in zip(live, poses, strict=True):  # dead robots stay NaN
            self.truth[:, r, t] = pose
        if self.journal is not None:
            self.journal.append(t, self.truth[:, :, t])
        if truth_due:
            put(self.pub_truth, "", Truth(tick=t, robots=live, x=[p[0] for p in poses],
                                          y=[p[1] for p in poses],
                                          theta=[p[2] for p in poses]))
        self._publish_sensors(t, live, readings, poses)
        c2 = time.perf_counter()
        waiting: dict[str, Any] = {"cmd": {}, "raw": {}, "sdone": None}
        self._wait(waiting, lambda: all(r in waiting["cmd"] for r in self.live), t)
        c3 = time.perf_counter()
        for r in sorted(waiting["cmd"]):
            cmd = waiting["cmd"][r]
            self.sim.set_wheels(r, cmd.left, cmd.right)
        # Physics and the next tick's sensing overlap with the supervisor's work on t: they
        # depend only on the commands, and SENSORS(t+1) is not sent before its done(t).
        self.sim.step()
        c4 = time.perf_counter()
        self.readings = self.sim.sense(t + 1)
        c5 = time.perf_counter()
        self._wait(waiting, lambda: waiting["sdone"] is not None, t)
        c6 = time.perf_counter()
        sdone: SupervisorDone = waiting["sdone"]
        self.n_down = list(sdone.n_down)
        self.hotspots = sdone.hotspots
        self.timing.add(sense=(c1 - c0) + (c5 - c4), publish=c2 - c1,
                        barrier=(c3 - c2) + (c6 - c5), step=c4 - c3)
        self.tick = t + 1
        if sdone.stop:
            self.stop_reason = sdone.stop
        elif self.tick >= self.total_ticks:
            self.stop_reason = "time_limit"
        if self.pending_join:
            self._admit()

    def _publish_sensors(self, t: int, live: list[int], readings: list[Any],
                         poses: list[tuple[float, float, float]]) -> None:
        """SENSORS(t) of every live robot: on its own key, or bundled for its host.

        ``poses`` are the live robots' true poses, sent only in ``truth`` localisation.
        """
        oracle = self.cfg.run.localisation == "truth"
        bundles: dict[int, list[bytes]] = {}
        for r, true_pose in zip(live, poses, strict=True):
            rd = readings[r]
            gps = None if rd.gps is None else [float(rd.gps[0]), float(rd.gps[1])]
            pose = true_pose if oracle else None
            msg = Sensors(tick=t, robot=r, enc_l=float(rd.enc_l), enc_r=float(rd.enc_r),
                          compass=float(rd.compass), ir=rd.ir.tolist(),
                          n_down=self.n_down[r], gps=gps,
                          truth=None if pose is None else [float(v) for v in pose])
            # Digest as if sent on the robot's own key: results do not see the bundling.
            payload = counted(self.keys.sensors(r), msg, self.counters)
            host = self.host_of.get(r, -1)
            if host < 0:
                self.pub_sensors[r].put(payload)
            else:
                bundles.setdefault(host, []).append(payload)
        for host, payloads in bundles.items():
            pub = self.pub_host_sensors.get(host)
            if pub is None:
                pub = self.pub_host_sensors[host] = self.node.publisher(
                    self.keys.host_sensors(host), express=True)
            pub.put(bundle.pack(payloads))

    def _hello_now_and_then(self, now: float) -> None:
        """Hello during the run too, so a restarted process can join a run in progress."""
        if now >= self.next_hello:
            put(self.pub_hello, "", Hello(role="world", robots=self.n))
            self.next_hello = now + REJOIN_HELLO_PERIOD_S

    def _wait(self, waiting: dict[str, Any], complete: Callable[[], bool], t: int) -> None:
        """Handle inbound samples until ``complete()``; warn while it stalls."""
        stall = Deadline(self.cfg.clock.message_timeout_s)
        while not complete():
            if not self.supervisor_alive or self.need_resync:
                self._hello_now_and_then(time.monotonic())
            item = self.node.next(REJOIN_HELLO_PERIOD_S if self.need_resync else 1.0)
            if item is not None:
                self._handle(item, waiting)
            elif stall.expired():
                missing = [r for r in self.live if r not in waiting["cmd"]]
                log.warning("tick %d: still waiting for robots %s, supervisor done=%s",
                            t, missing, waiting["sdone"] is not None)
                stall = Deadline(self.cfg.clock.message_timeout_s)
                if self.supervisor_events and self.supervisor_alive and waiting["sdone"] is None:
                    # After a supervisor restart a stalled tick is re-sent: the new one may
                    # have subscribed after it went out.
                    self.resync_tick = t
                    self._resend(waiting)
            if (not self.supervisor_alive and waiting["sdone"] is None
                    and self.supervisor_deadline is not None
                    and self.supervisor_deadline.expired()):
                raise SupervisorLostError(
                    f"supervisor lost at tick {t} and not back within "
                    f"{self.cfg.faults.supervisor_restart_timeout_s} s")

    def run(self, on_tick: Callable[[int], None] | None = None) -> str:
        """Join, then tick until a stop condition; returns the stop reason."""
        self.join()
        t0 = self.loop_started = time.monotonic()
        begin_loop()
        next_progress = 0.0
        realtime = self.cfg.clock.mode == "realtime"
        pace = self.cfg.clock.period_s / self.cfg.clock.realtime_factor
        while not self.stop_reason:
            self.step_tick()
            now = time.monotonic()
            self._hello_now_and_then(now)
            if now >= next_progress:
                put(self.pub_progress, "", Progress(tick=self.tick, total=self.total_ticks,
                                                    live=len(self.live),
                                                    hotspots=self.hotspots))
                next_progress = now + 0.25
            if on_tick is not None:
                on_tick(self.tick)
            if realtime:
                delay = t0 + self.tick * pace - time.monotonic()
                if delay > 0:
                    time.sleep(delay)  # pacing to the wall clock is the point of realtime mode
        return self.stop_reason

    def announce_stop(self, reason: str) -> None:
        """Tell every process the run is over."""
        self.stop_reason = reason
        self.stopping = True
        put(self.pub_stop, "", Stop(tick=self.tick, reason=reason))  # type: ignore[arg-type]

    def linger(self, timeout: float) -> None:
        """Stay until every other process has left (their tokens gone), so none of them
        mistakes this process's exit for a crash; give up after ``timeout`` seconds."""
        deadline = Deadline(timeout)
        while any(p.split("/")[0] in ("agent", "supervisor") for p in self.peers):
            item = self.node.next(deadline.left())
            if item is None:
                return
            if item.topic == "alive":
                self._liveliness(item)

    def save(self, out: Path, wall_time_s: float) -> None:
        """Write true trajectories and the world's facts of the run."""
        ticks = self.tick
        write_npz(out, {"ticks": np.arange(ticks), "x": self.truth[0, :, :ticks],
                        "y": self.truth[1, :, :ticks], "theta": self.truth[2, :, :ticks]})
        if self.journal is not None:
            self.journal.close()
            self.journal.path.unlink(missing_ok=True)
        obstacles = getattr(self.sim, "obstacles", [])
        write_stats(out / "proc" / "world.json", {
            "role": "world", "ticks": ticks, "sim_time_s": ticks * self.cfg.clock.period_s,
            "stop_reason": self.stop_reason, "robots_lost": self.lost, "robots_joined":
            self.joined, "wall_time_s": wall_time_s, "hotspots": self.hotspots,
            "obstacles": [list(o) for o in obstacles], **self.counters.as_dict(),
            "supervisor_events": self.supervisor_events,
            "inbox_max": self.node.max_backlog,
            # Robots whose body link went bundled, by host: {lowest id: [robots]}.
            "bundled_hosts": {str(h): sorted(r for r, g in self.host_of.items() if g == h)
                              for h in sorted(set(self.host_of.values()))},
            "invalid": self.codec.invalid, "timing": self.timing.summary(),
            "loop_wall_s": (time.monotonic() - self.loop_started) if self.loop_started else 0.0,
        })


class SupervisorLostError(RuntimeError):
    """The supervisor's liveliness token vanished mid-run."""


def main(cfg: Config, listen: Sequence[str] = (), connect: Sequence[str] = (),
         sim_factory: Callable[[Config], Sim] | None = None) -> int:
    """Run the world for one mission; returns a process exit code."""
    out = run_dir(cfg)
    if sim_factory is None:
        from world.sim import WorldSim

        def sim_factory(c: Config) -> Sim:
            return WorldSim(c, c.run.seed)

    sim = sim_factory(cfg)
    t0 = time.monotonic()
    with Node(make_config(cfg.transport, listen, connect, "world")) as node:
        proc = WorldProcess(cfg, node, sim)
        proc.journal = TruthJournal(out / JOURNAL, cfg.run.robots)
        code = 0
        try:
            reason = proc.run()
            proc.announce_stop(reason)
        except KeyboardInterrupt:
            proc.announce_stop("interrupted")
            code = 130
        except StartupError as exc:
            log.error("%s", exc)
            proc.announce_stop("interrupted")
            code = 3
        except SupervisorLostError as exc:
            log.error("%s", exc)
            proc.announce_stop("interrupted")
            code = 4
        finally:
            proc.save(out, time.monotonic() - t0)
            proc.stopping = True
            proc.linger(STOP_LINGER_S)
    return code
