"""The world process: owns the simulation clock and drives the lockstep barrier.

Tick ``t``: publish one SENSORS(t) packet to each live agent (carrying how many radio
messages the supervisor sent it in ``t-1``); wait for every live agent's WHEEL_CMD(t);
relay them to the supervisor in TICK(t, live, cmds); apply, step, sense ``t+1`` while the
supervisor works; wait for its SUPERVISOR_DONE(t); repeat. The tick only advances on
messages, never on a guess; a robot whose liveliness token disappears is dropped from the
barrier at once and its body stays as an obstacle. The shell is a reactor (``handle``,
``advance``, ``idle``) so one thread can also step it beside the other roles
(rant.launch.oneprocess).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import cast

from rant.core.config import Config
from rant.core.contract import Sim
from rant.core.keys import Keys
from rant.core.messages import Codec, Ready, SupervisorDone
from rant.core.messages import WheelCmd as Cmd
from rant.net.barrier import Barrier
from rant.net.lifecycle import SignalHold, begin_loop, left_stale, run_dir, run_id, run_path
from rant.net.livestats import live_stats
from rant.net.radio import Counters, write_stats
from rant.net.reactor import serve
from rant.net.roster import Roster
from rant.net.transport import Deadline, Inbound, Node, make_config
from world.admission import Admission, StartupError
from world.announce import Announcer
from world.outputs import OutputsDesk
from world.supervisor_link import SupervisorLostError, SupervisorWatch
from world.ticker import Ticker

log = logging.getLogger("rant.world")
JOIN, START, CMDS, DONE, OVER = range(5)  # phases of the world's reactor


class WorldProcess:
    """The world's loop as a reactor: ``handle`` inbound samples, ``advance`` the tick."""

    def __init__(self, cfg: Config, node: Node, sim: Sim, journal_dir: Path | None = None) -> None:
        self.cfg, self.node, self.sim, self.n = cfg, node, sim, cfg.run.robots
        self.keys = k = Keys(run_id(cfg))
        self.codec, self.counters, self.roster = Codec(self.n), Counters(), Roster()
        self.ticker = Ticker(cfg, node, k, sim, self.counters)
        self.sup = SupervisorWatch(cfg, node.publisher(k.resync(), express=True))
        self.phase, self.barrier, self.stop_reason = JOIN, Barrier(0, set()), ""
        self.say = Announcer(cfg, node, k)
        self.gate = Admission(cfg, node, k, self.say.digest)  # config served, READYs checked
        self.outputs = OutputsDesk(cfg, node, k, run_path(cfg))  # agents' outputs, at the end
        self.stats: dict[str, object] = {}  # proc/world.json as finish() wrote it
        self.peers: set[str] = set()  # liveliness tokens seen alive, "role/id"
        self.stopping, self.loop_started = False, cast(float | None, None)
        self.joining, self.stall = Deadline(cfg.clock.startup_timeout_s), Deadline(0.0)
        for key, topic in ((k.cmd("*"), "cmd"), (k.host_cmd("*"), "hcmd"),
                           (k.supervisor_done(), "sdone"), (k.ready_all(), "ready")):
            node.subscribe(key, topic)
        node.watch_alive(k.alive_any())
        if journal_dir is not None:  # before the token: once a watcher sees the world alive,
            self.ticker.truth.open_journal(journal_dir, self.n)  # it writes no file until a tick
        node.declare_alive(k.alive("world"))

    def handle(self, item: Inbound) -> None:
        """Route one inbound sample into the roster, the barrier or the supervisor watch."""
        if item.topic == "cmd":
            sender = self.keys.robot_of(item.key)
            self._on_cmd(self.codec.decode(Cmd, item.payload, sender), item.payload)
        elif item.topic == "hcmd":
            host = self.keys.robot_of(item.key)
            if host is None or host < 0:
                self.codec.invalid += 1  # a host key naming no robot carries no commands
                return
            for payload in self.codec.unbundle(item.payload):
                msg = self.codec.decode(Cmd, payload)
                if isinstance(msg, Cmd) and self.roster.host_of.get(msg.robot, -1) != host:
                    self.codec.invalid += 1  # not a robot of that host: refused as forged
                else:
                    self._on_cmd(msg, payload)
        elif item.topic == "sdone":
            msg = self.codec.decode(SupervisorDone, item.payload)
            if isinstance(msg, SupervisorDone) and self.phase in (CMDS, DONE):
                self.barrier.on_done(msg)
        elif item.topic == "ready":
            msg = self.codec.decode(Ready, item.payload)
            if isinstance(msg, Ready) and not self.gate.admits(msg):
                pass  # a config that is not the run's: never admitted (logged once)
            elif isinstance(msg, Ready) and msg.role == "supervisor":
                self.sup.on_ready(self.barrier if self.phase in (CMDS, DONE) else None)
            elif isinstance(msg, Ready):
                self.roster.on_ready(msg.id, msg.host)
        elif item.topic == "alive":
            self._on_token(item)

    def _on_cmd(self, msg: object, payload: bytes) -> None:
        if isinstance(msg, Cmd) and self.phase in (CMDS, DONE) and self.barrier.on_cmd(
                msg, payload):
            self.sup.on_cmd(self.barrier)

    def _on_token(self, item: Inbound) -> None:
        parsed = self.keys.parse_alive(item.key)
        if parsed is None:
            return
        role, ident = parsed
        (self.peers.add if item.alive else self.peers.discard)(f"{role}/{ident}")
        if self.stopping:
            return  # leaving after STOP is the normal end, not a loss
        if role == "agent" and ident.isdigit() and self.roster.on_token(
                int(ident), item.alive, self.ticker.tick):
            self.sim.disable(int(ident))
            self.barrier.drop(int(ident))
            log.warning("robot %s lost at tick %d", ident, self.ticker.tick)
        elif role == "supervisor":
            self.sup.on_token(item.alive, self.ticker.tick, self.loop_started is not None)

    def advance(self) -> bool:
        """Move the tick on as far as the messages in hand allow; True if it moved."""
        if self.phase == JOIN and self.sup.ready and self.roster.all_pending(self.n):
            self._admit()
            self.loop_started, self.phase = time.monotonic(), START
            begin_loop()
        elif self.phase == START and self.ticker.pace_s(self.loop_started) <= 0.0:
            self.barrier = self.ticker.start(sorted(self.roster.live), self.roster.host_of)
            self.phase, self.stall = CMDS, Deadline(self.cfg.clock.message_timeout_s)
            if self.sup.need_resync and self.sup.ready:
                self.sup.on_ready(self.barrier)
        elif self.phase == CMDS and self.barrier.commands_in():
            self.ticker.step(self.barrier)
            self.phase, self.stall = DONE, Deadline(self.cfg.clock.message_timeout_s)
        elif self.phase == DONE and self.barrier.done is not None:
            self.stop_reason = self.ticker.end(self.barrier.done)
            if self.roster.pending:
                self._admit()
            now = time.monotonic()
            self.say.hello(now, tick=self.ticker.tick)
            self.say.progress(now, self.ticker.tick, self.ticker.total_ticks, len(self.roster.live),
                              self.ticker.hotspots)
            self.phase = OVER if self.stop_reason else START
        else:
            return False
        return True

    def _admit(self) -> None:
        for r in self.roster.admit(self.ticker.tick):
            self.sim.enable(r)  # a restarted or reconnected robot drives on
            log.warning("robot %d rejoined at tick %d", r, self.ticker.tick)

    def idle(self, timed_out: bool) -> None:
        """Timers: join hellos and timeout, stall warnings, the supervisor's restart wait."""
        self.gate.serve()
        self.outputs.look()
        if self.phase == JOIN:
            if self.joining.expired():
                raise self.gate.startup_error(self.n, self.roster.pending, self.sup.ready)
            self.say.hello(time.monotonic())
        elif self.phase in (CMDS, DONE):
            if not self.sup.alive or self.sup.need_resync:
                self.say.hello(time.monotonic(), tick=self.ticker.tick)
            if timed_out and self.stall.expired():
                log.warning("tick %d: still waiting for robots %s, supervisor done=%s",
                            self.barrier.tick, self.barrier.waiting_for(),
                            self.barrier.done is not None)
                self.stall = Deadline(self.cfg.clock.message_timeout_s)
                self.sup.stalled(self.barrier)
            self.sup.check(self.barrier)

    def wait_s(self) -> float:
        """How long the shell may block for the next sample before the timers need it."""
        clock = self.cfg.clock
        if self.phase == JOIN:
            return min(clock.hello_period_s, self.joining.left())
        if self.phase == START:
            return max(0.0, self.ticker.pace_s(self.loop_started))
        return clock.rejoin_hello_period_s if self.sup.need_resync else clock.world_poll_s

    def run(self) -> str:
        """Join, then tick until a stop condition; returns the stop reason."""
        serve(self, lambda: self.phase == OVER, live_stats(
            self.cfg.clock.live_stats_s, run_dir(self.cfg), "world", {"world": self.node},
            lambda: self.ticker.tick))
        return self.stop_reason

    def agents_alive(self) -> set[int]:
        """Robots whose agent's liveliness token is up now."""
        return {int(i) for p in self.peers for role, _, i in [p.partition("/")]
                if role == "agent" and i.isdigit()}

    def announce_stop(self, reason: str) -> None:
        """Tell every process the run is over."""
        self.stop_reason, self.stopping, self.phase = reason, True, OVER
        self.say.stop(self.ticker.tick, reason)


def main(cfg: Config, listen: Sequence[str] = (), connect: Sequence[str] = (),
         sim_factory: Callable[[Config], Sim] | None = None) -> int:
    """Run the world for one mission; returns a process exit code."""
    out, t0, born = run_dir(cfg), time.monotonic(), time.time()
    sim = (sim_factory or default_sim)(cfg)
    with Node(make_config(cfg.transport, listen, connect, "world",
                          cfg.faults.stall_timeout_s)) as node, SignalHold() as hold:
        proc = WorldProcess(cfg, node, sim, out)  # its liveliness token goes out in here:
        code = 0                                  # a signal is held until the try below
        try:
            hold.release()
            proc.announce_stop(proc.run())
        except (KeyboardInterrupt, StartupError, SupervisorLostError) as exc:
            code = {KeyboardInterrupt: 130, StartupError: 3}.get(type(exc), 4)
            if code != 130:
                log.error("%s", exc)
            proc.announce_stop("interrupted")
        finally:
            with SignalHold():  # from the check to the last file: a stop now would cut them
                stale = left_stale(out, born, log, "world")  # resumed after the run ended
                if stale:
                    proc.ticker.truth.abandon()
                else:
                    finish(proc, out, time.monotonic() - t0)
            if not stale:  # the wait below may be cut
                try:
                    linger(proc, cfg.faults.stop_linger_s)
                except KeyboardInterrupt:
                    proc.outputs.interrupted = True  # stopped while it waited: say so per robot
                    code = code or 130
                finally:
                    with SignalHold():
                        record_outputs(proc, out)
    return code


def default_sim(cfg: Config) -> Sim:
    """The real simulation of the run (pymunk arena, bodies, sensors)."""
    from world.sim import WorldSim

    return WorldSim(cfg, cfg.run.seed)


def finish(proc: WorldProcess, out: Path, wall_time_s: float) -> None:
    """Write the world's outputs: true trajectories and ``proc/world.json``."""
    proc.stopping = True
    tk = proc.ticker
    tk.truth.save(out, tk.tick)
    proc.stats = {
        "role": "world", "ticks": tk.tick, "sim_time_s": tk.tick * proc.cfg.clock.period_s,
        "stop_reason": proc.stop_reason, "robots_lost": proc.roster.lost,
        "robots_joined": proc.roster.joined, "wall_time_s": wall_time_s,
        "hotspots": tk.hotspots, "obstacles": [list(o) for o in proc.sim.obstacles],
        **proc.counters.as_dict(), "supervisor_events": proc.sup.events,
        "inbox_max": proc.node.max_backlog, "bundled_hosts": proc.roster.bundled_hosts(),
        "invalid": proc.codec.invalid, "timing": tk.timing.summary(),
        "loop_wall_s": (time.monotonic() - proc.loop_started) if proc.loop_started else 0.0,
        "startup": proc.gate.startup,
    }
    write_stats(out / "proc" / "world.json", proc.stats)
    proc.gate.close()


def record_outputs(proc: WorldProcess, out: Path) -> None:
    """Add what came of every agent's outputs to ``proc/world.json`` (``agent_outputs``),
    once the world has stopped waiting for them, and stop serving."""
    account = proc.outputs.account(proc.roster, proc.agents_alive(), proc.ticker.tick)
    write_stats(out / "proc" / "world.json", {**proc.stats, "agent_outputs": account})
    proc.outputs.close()


def linger(proc: WorldProcess, timeout: float) -> None:
    """Stay until every other process has left (their tokens gone), so none of them
    mistakes the world's exit for a crash, giving up after ``timeout`` seconds; and
    meanwhile until every agent still alive has delivered its outputs, giving up on them
    after ``faults.outputs_timeout_s`` (world.outputs, rant.net.outputs)."""
    proc.outputs.stop_at = time.monotonic()
    tokens = Deadline(timeout)
    outputs = Deadline(proc.cfg.faults.outputs_timeout_s)
    poll_s = proc.cfg.clock.outputs_poll_s
    while True:
        proc.outputs.serve()  # before looking at tokens: a last chunk may be waiting
        owed = [] if outputs.expired() else proc.outputs.owed(proc.agents_alive())
        others = any(p.split("/")[0] in ("agent", "supervisor") for p in proc.peers)
        if not owed and (not others or tokens.expired()):
            return
        # Queries land in a FIFO channel with no wake-up: look every poll_s while some are
        # owed; otherwise only tokens are awaited, on the inbox.
        item = proc.node.next(min(poll_s, outputs.left()) if owed else tokens.left())
        if item is not None and item.topic == "alive":
            proc.handle(item)
