"""The supervisor process: holds the field and the shared maps, answers the radio.

Tick ``t``: learn the live set and every live agent's WHEEL_CMD(t, n_up) from the world's
TICK(t), which relays them once all are in; wait for exactly ``n_up`` radio messages from
each; handle them in canonical order (robot id, then sequence number) so the result never
depends on arrival order; offer the replies to the lossy radio; publish SUPERVISOR_DONE(t)
with how many went to each robot. The shell is a reactor (``handle``, ``advance``,
``idle``) so one thread can also step it beside the other roles (rant.launch.oneprocess).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from rant.core.config import Config
from rant.core.contract import Judge
from rant.core.keys import Keys
from rant.core.messages import Codec, Hello, Resync, Stop, SupervisorDone
from rant.core.rng import stream
from rant.net.lifecycle import (
    SignalHold,
    WorldGoneError,
    begin_loop,
    left_stale,
    run_dir,
    run_id,
)
from rant.net.livestats import live_stats
from rant.net.radio import Counters, Radio, counted, write_stats
from rant.net.reactor import serve
from rant.net.roster import Roster
from rant.net.transport import Deadline, Inbound, Node, make_config
from supervisor import recovery
from supervisor.checkpoint import (
    KIND_DONE,
    KIND_TICK,
    KIND_UP,
    Journal,
    recover,
    save_snapshot,
)
from supervisor.environment import env_state, write_environment_state
from supervisor.generation import (
    EXIT_SUPERSEDED,
    StaleGuard,
    SupersededError,
    claim,
    wait_for_listeners,
)
from supervisor.handshake import Handshake
from supervisor.inbox import TickInbox
from supervisor.timeline import MapTimeline

log = logging.getLogger("rant.supervisor")
HELLO, RUN, OVER = range(3)  # phases of the supervisor's reactor
TOPICS = {"up": KIND_UP, "tick": KIND_TICK}


class SupervisorProcess:
    """The supervisor's loop as a reactor: ``handle`` inbound samples, ``advance`` ticks."""

    def __init__(self, cfg: Config, node: Node, judge: Judge) -> None:
        self.cfg, self.node, self.judge, self.n = cfg, node, judge, cfg.run.robots
        self.keys = k = Keys(run_id(cfg))
        self.codec, self.counters, self.roster = Codec(self.n), Counters(), Roster()
        self.inbox = TickInbox(self.codec)
        self.radio = Radio(cfg.active_weather.radio_loss,
                           stream(cfg.run.seed, "supervisor", 0, "radio"), self.counters)
        self.env, self.run_dir = env_state(cfg), run_dir(cfg)
        # Telemetry and map snapshots go to files of the run folder as they come, so a long
        # run's memory and checkpoints stay flat (supervisor.spill).
        self.timeline = MapTimeline(cfg, node, k, spill=self.run_dir)
        spill = getattr(judge, "spill_to", None)
        if spill is not None:
            spill(self.run_dir)
        self.phase, self.tick, self.ticks_done, self.judge_s = HELLO, 0, 0, 0.0
        self.stop: Stop | None = None
        self.world_alive = True
        self.resumed: dict[str, int] | None = None
        self.radio_wait: Deadline | None = None
        self.last_done: tuple[int, bytes] | None = None  # the last finished tick's done
        # Set by main: after a gap, is this still the run's supervisor? (None: no check,
        # as in the one-process deployment, where no one can replace a role.)
        self.guard: StaleGuard | None = None
        self.checkpoint_every = max(1, round(cfg.faults.checkpoint_period_s / cfg.clock.period_s))
        self.handshake = Handshake(cfg, node, k, self.env)
        self.pub_down = [node.publisher(k.radio_down(r)) for r in range(self.n)]
        self.pub_done = node.publisher(k.supervisor_done(), express=True)
        # The agents' wheel commands, which end their ticks, come relayed in the world's
        # TICK: one message a tick, not one per robot (rant.core.messages.TickCommands).
        for key, topic in ((k.tick(), "tick"), (k.resync(), "resync"), (k.radio_up("*"), "up"),
                           (k.stop(), "stop")):
            node.subscribe(key, topic)
        node.watch_alive(k.alive_any())
        node.subscribe(k.hello("world"), "hello")
        node.declare_alive(k.alive("supervisor"))

    def awake(self) -> None:
        """Before acting on anything: step aside (SupersededError) if, while this process
        was silent, a newer supervisor took over (supervisor.generation)."""
        if self.guard is not None:
            self.guard.step()

    def handle(self, item: Inbound) -> None:
        """Route one inbound sample into the inbox, the roster or the handshake."""
        self.awake()
        if item.topic in TOPICS:
            sender = self.keys.robot_of(item.key) if item.topic != "tick" else None
            self.inbox.accept(TOPICS[item.topic], item.payload, sender)
        elif item.topic == "resync":
            self.answer_again(self.inbox.accept_resync(item.payload))
        elif item.topic == "hello" and isinstance(self.codec.decode(Hello, item.payload), Hello):
            self.handshake.on_world_hello(self.roster.tokens)
        elif item.topic == "stop":
            msg = self.codec.decode(Stop, item.payload)
            self.stop = msg if isinstance(msg, Stop) else self.stop
        elif item.topic == "alive":
            role, ident = self.keys.parse_alive(item.key) or ("", "")
            if role == "agent" and ident.isdigit():
                self.roster.on_token(int(ident), item.alive, self.tick)
                if not item.alive and (b := self.inbox.barriers.by_tick.get(self.tick)):
                    b.drop(int(ident))
            elif role == "world" and not item.alive:
                self.world_alive = False

    def advance(self) -> bool:
        """Handle the next tick if its messages are all here; True if something moved."""
        self.awake()
        if self.inbox.journal is not None:
            self.inbox.journal.flush()  # journaled before anything here uses it
        started = self.inbox.barriers.started()
        if self.stop is not None or self.phase == OVER:
            self.phase = OVER
            return False
        if self.phase == HELLO:
            if not started:
                return False
            self.tick, self.phase = max(self.tick, started[0]), RUN
            begin_loop()
            return True
        t, b = self.tick, self.inbox.barriers.by_tick.get(self.tick)
        if b is None or b.expected is None:
            return False
        if self.radio_wait is None:  # first sight of the tick: robots already gone leave it
            for r in self.roster.gone:
                b.drop(r)
        if started[-1] > t:
            # The world starts t+1 only after our done(t): a previous incarnation finished t
            # and died before journaling it. Redo t silently from the journal's messages.
            self.finish(t, sorted(b.expected), publish=False)
            return True
        self.radio_wait = self.radio_wait or Deadline(self.radio_wait_s(t))
        if not b.commands_in() or (not b.radio_in() and not self.radio_wait.expired()):
            return False
        self.counters.lost_in_transit += sum(b.radio_missing().values())
        self.finish(t, sorted(b.expected), publish=True)
        return True

    def answer_again(self, msg: Resync | None) -> None:
        """The world resyncs a tick this supervisor (or the one it resumed) finished: its
        done went out on a link that had closed (a stall past the timeout) and never came.
        Publish it again; its radio-down messages are not repeated (an agent may hold them),
        so an agent missing them counts them lost after ``faults.stall_timeout_s``."""
        if (msg is not None and self.last_done is not None
                and msg.tick == self.last_done[0] < self.inbox.barriers.floor):
            self.pub_done.put(self.last_done[1])

    def radio_wait_s(self, t: int) -> float:
        """How long tick ``t`` waits for counted radio-up messages before counting them lost.

        A live sender may be stalled: ``faults.stall_timeout_s``. The tick a resumed
        supervisor takes over may count messages the agents sent to the dead process,
        which never come: ``clock.message_timeout_s``.
        """
        if self.resumed is not None and t <= self.resumed["resumed_at_tick"] + 1:
            return self.cfg.clock.message_timeout_s
        return self.cfg.faults.stall_timeout_s

    def finish(self, t: int, live: list[int], publish: bool) -> None:
        """Judge tick ``t``'s messages, answer them, close the tick (``publish`` False: replay)."""
        c0, b = time.perf_counter(), self.inbox.barriers.close(t)
        replies = self.judge.handle(t, b.radio_in_order(), live)
        self.judge.end_tick(t)
        self.judge_s += time.perf_counter() - c0
        n_down = [0] * self.n
        for reply in replies:
            r = reply.robot
            n_down[r] += self.radio.send(self.pub_down[r] if publish else None,
                                         self.keys.radio_down(r), reply)
        done = SupervisorDone(tick=t, n_down=n_down, stop=self.judge.stop_reason,  # type: ignore[arg-type]
                              hotspots=self.judge.hotspots_found)
        payload = counted(self.keys.supervisor_done(), done, self.counters)
        self.last_done = (t, payload)
        self.awake()  # a pause inside the judge: nothing of this tick goes out or to disk
        if publish:
            self.pub_done.put(payload)
        self.tick = self.ticks_done = t + 1
        self.radio_wait = None
        self.timeline.after_tick(self.tick, self.judge)
        if self.inbox.journal is not None:  # None while replaying: those records exist already
            self.awake()
            self.inbox.journal.add(KIND_DONE, np.asarray(live, "<i4").tobytes(), t)
            self.inbox.journal.flush()
            if self.tick % self.checkpoint_every == 0:
                save_snapshot(self.run_dir, recovery.snapshot(self))
                self.inbox.journal.restart()

    def idle(self, timed_out: bool) -> None:
        """Timers: hellos until the first tick, the startup timeout, the world's loss."""
        self.awake()
        if self.phase == HELLO and self.stop is None:
            self.handshake.until_first_tick()
        elif self.phase == RUN and self.stop is None and not self.world_alive:
            raise WorldGoneError("world disappeared")

    def wait_s(self) -> float:
        """How long the shell may block for the next sample before the timers need it."""
        if self.phase == HELLO:
            return self.handshake.wait_s()
        return min(self.cfg.clock.poll_s, self.radio_wait.left() if self.radio_wait else 1e9)

    def run(self) -> None:
        """Join, then handle ticks until STOP."""
        serve(self, lambda: self.phase == OVER, live_stats(
            self.cfg.clock.live_stats_s, self.run_dir, "supervisor",
            {"supervisor": self.node}, lambda: self.tick))


def stats(proc: SupervisorProcess) -> dict[str, object]:
    """The supervisor's facts of the run (``proc/supervisor.json``)."""
    return {"role": "supervisor", "ticks": proc.ticks_done, **proc.counters.as_dict(),
            "invalid": proc.codec.invalid, "hotspots": proc.judge.hotspots_found,
            "stop_reason": proc.judge.stop_reason, "resumed": proc.resumed,
            "judge_s": proc.judge_s, "inbox_max": proc.node.max_backlog}


def default_judge(cfg: Config) -> Judge:
    """The real referee of the run (field, maps, hotspots)."""
    from supervisor.referee import Referee

    return Referee(cfg, cfg.run.seed)


def main(cfg: Config, listen: Sequence[str] = (), connect: Sequence[str] = (),
         judge_factory: Callable[[Config], Judge] | None = None, resume: bool = False) -> int:
    """Run the supervisor for one mission; returns a process exit code.

    ``resume``: carry on a run in progress from the checkpoint in its run folder, once the
    supervisor it replaces has let go of the listen port (supervisor.generation). Exit
    code 5: superseded by a newer supervisor while this one was silent; it wrote nothing.
    """
    out, code, t0, born = run_dir(cfg), 0, time.monotonic(), time.time()
    generation = claim(out)  # from here on an older supervisor steps aside when it resumes
    if resume:
        try:
            wait_for_listeners(listen, cfg.faults.supervisor_restart_timeout_s,
                               cfg.clock.launcher_poll_s)
        except TimeoutError as exc:
            log.error("supervisor: %s", exc)
            return 3
        except KeyboardInterrupt:  # the run ended while this one waited: nothing to write
            return 130
    write_environment_state(cfg, out)
    judge = (judge_factory or default_judge)(cfg)
    with Node(make_config(cfg.transport, listen, connect, "supervisor",
                          cfg.faults.stall_timeout_s)) as node, SignalHold() as hold:
        # The journal opens (a fresh run's truncates) before the token goes out: a
        # supervisor paused after its token may be replaced while it is silent, and on
        # resuming it must not truncate its replacement's journal.
        journal = Journal(out, append=resume)
        proc = SupervisorProcess(cfg, node, judge)  # token out in here: signals held
        if resume:
            recovery.resume(proc, recover(out))  # replays with no journal: records exist
        proc.inbox.journal = journal
        proc.guard = StaleGuard(out, generation, cfg.faults.stall_timeout_s)
        try:
            hold.release()
            proc.run()
        except KeyboardInterrupt:
            code = 130
        except (WorldGoneError, TimeoutError) as exc:
            log.error("supervisor: %s", exc)
            code = 4
        except SupersededError as exc:
            log.warning("%s", exc)
            code = EXIT_SUPERSEDED
        finally:
            # Signals held from here to the last file: a stop now (the launcher's, once the
            # world is gone) raised in the checks below once and the outputs were never
            # written (tests/test_faults.py's world death, 1 run in 10 beside a CPU hog).
            with SignalHold():
                if proc.guard.superseded():  # its outputs are the newer supervisor's
                    code = EXIT_SUPERSEDED
                    proc.inbox.journal.close()
                elif left_stale(out, born, log, "supervisor"):  # finished while it was silent
                    proc.inbox.journal.close()
                else:
                    finish(proc, out, time.monotonic() - t0)
    return code


def finish(proc: SupervisorProcess, out: Path, wall_time_s: float) -> None:
    """Write the supervisor's outputs: maps, telemetry, hotspots, timeline, its stats."""
    if proc.inbox.journal is not None:
        proc.inbox.journal.close()
    proc.judge.save(out)
    proc.timeline.save(out, proc.tick, proc.judge)
    write_stats(out / "proc" / "supervisor.json", {**stats(proc), "wall_time_s": wall_time_s})
