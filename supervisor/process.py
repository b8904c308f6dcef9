"""The supervisor process: holds the field and the shared maps, answers the radio.

Tick ``t``: learn the live set from TICK(t); wait for every live agent's WHEEL_CMD(t, n_up)
and exactly ``n_up`` radio messages from each; handle them in canonical order (robot id,
then sequence number) so the result never depends on arrival order; offer the replies to
the lossy radio; publish SUPERVISOR_DONE(t) with how many went to each robot.
"""

from __future__ import annotations

import json
import logging
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rant.core.config import Config
from rant.core.keys import Keys
from rant.core.messages import (
    Codec,
    EnvState,
    Hello,
    RadioUp,
    Ready,
    Stop,
    SupervisorDone,
    TickStart,
    WheelCmd,
)
from rant.core.rng import stream
from rant.net.lifecycle import begin_loop, run_dir, run_id
from rant.net.radio import Counters, Radio, counted, put, write_stats
from rant.net.transport import Deadline, Inbound, Node, make_config
from supervisor.checkpoint import (
    KIND_CMD,
    KIND_DONE,
    KIND_TICK,
    KIND_UP,
    Journal,
    Recovered,
    recover,
    save_snapshot,
)

log = logging.getLogger("rant.supervisor")


class Judge(Protocol):
    """What the supervisor loop needs of the referee (supervisor.referee.Referee has it)."""

    stop_reason: str
    hotspots_found: int

    def handle(self, tick: int, msgs: list[Any], live: list[int]) -> list[Any]: ...
    def end_tick(self, tick: int) -> None: ...


class WorldGoneError(RuntimeError):
    """The world's liveliness token vanished: there is no clock any more."""


def env_state(cfg: Config) -> EnvState:
    """The environment state message of the run's weather."""
    w = cfg.active_weather
    return EnvState(weather=cfg.run.weather, speed_factor=w.speed_factor,
                    slip_sigma=w.slip_sigma, motion_noise_factor=w.motion_noise_factor,
                    sample_period_s=w.sample_period_s, gradient_gain=w.gradient_gain,
                    radio_loss=w.radio_loss)


def write_environment_state(cfg: Config, out: Path) -> None:
    """``environment_state.json`` in the run folder (paper II-C)."""
    import msgspec

    data = msgspec.to_builtins(env_state(cfg))
    tmp = out / "environment_state.json.tmp"
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    tmp.replace(out / "environment_state.json")


class SupervisorProcess:
    """State and steps of the supervisor's loop."""

    def __init__(self, cfg: Config, node: Node, judge: Judge) -> None:
        self.cfg = cfg
        self.node = node
        self.judge = judge
        self.n = cfg.run.robots
        self.keys = k = Keys(run_id(cfg))
        self.codec = Codec(self.n)
        self.counters = Counters()
        self.radio = Radio(cfg.active_weather.radio_loss,
                           stream(cfg.run.seed, "supervisor", 0, "radio"), self.counters)
        self.env = env_state(cfg)
        self.tick = 0
        self.ticks_done = 0
        self.stop: Stop | None = None
        self.world_alive = True
        self.dead: set[int] = set()
        self.starts: dict[int, TickStart] = {}
        self.done: dict[int, dict[int, WheelCmd]] = defaultdict(dict)
        self.up: dict[int, dict[int, list[Any]]] = defaultdict(lambda: defaultdict(list))
        self.run_dir = run_dir(cfg)
        self.journal: Journal | None = None
        self.checkpoint_every = max(1, round(cfg.faults.checkpoint_period_s / cfg.clock.period_s))
        self.resumed: dict[str, int] | None = None
        self.judge_s = 0.0  # wall seconds inside the referee, for the benchmarks
        self.agents_seen: set[int] = set()  # agents whose liveliness token we see
        self.rejoin_expect: set[int] = set()  # after --resume: agents of the last tick
        self.rejoin_wait: Deadline | None = None
        self.pub_down = [node.publisher(k.radio_down(r)) for r in range(self.n)]
        self.pub_done = node.publisher(k.supervisor_done(), express=True)
        self.pub_hello = node.publisher(k.hello("supervisor"))
        self.pub_ready = node.publisher(k.ready("supervisor"))
        self.pub_env = node.publisher(k.env())
        node.subscribe(k.tick(), "tick")
        node.subscribe(k.cmd("*"), "done")  # an agent's wheel command ends its tick
        node.subscribe(k.host_cmd("*"), "hostdone")  # the same, bundled by an agent host
        node.subscribe(k.radio_up("*"), "up")
        node.subscribe(k.stop(), "stop")
        node.watch_alive(f"{k.root}/alive/**")
        node.subscribe(k.hello("world"), "hello")
        node.declare_alive(k.alive("supervisor"))

    def _accept(self, kind: int, payload: bytes, sender: int | None) -> None:
        """Buffer a clock or radio payload of a tick to come, journaling what is kept."""
        if kind == KIND_UP:
            msg = self.codec.decode(RadioUp, payload, sender)
            if msg is None or msg.tick < self.tick:  # type: ignore[attr-defined]
                return
            self.up[msg.tick][msg.robot].append(msg)  # type: ignore[attr-defined]
        elif kind == KIND_CMD:
            msg = self.codec.decode(WheelCmd, payload, sender)
            if not isinstance(msg, WheelCmd) or msg.tick < self.tick:
                return
            if msg.robot in self.done[msg.tick]:
                return  # the world re-sends commands after a supervisor restart
            self.done[msg.tick][msg.robot] = msg
        else:
            msg = self.codec.decode(TickStart, payload)
            if not isinstance(msg, TickStart) or msg.tick < self.tick or msg.tick in self.starts:
                return
            self.starts[msg.tick] = msg
        if self.journal is not None:
            self.journal.add(kind, payload)

    def _handle(self, item: Inbound) -> None:
        topic = item.topic
        if topic == "up":
            self._accept(KIND_UP, item.payload, self.keys.robot_of(item.key))
        elif topic == "done":
            self._accept(KIND_CMD, item.payload, self.keys.robot_of(item.key))
        elif topic == "hostdone":
            # Each item is validated as a WHEEL_CMD; which robots a host carries is the
            # world's to check (hosting is off with --secure, where keys are per robot).
            for payload in self.codec.unbundle(item.payload):
                self._accept(KIND_CMD, payload, None)
        elif topic == "tick":
            self._accept(KIND_TICK, item.payload, None)
        elif topic == "hello":
            if isinstance(self.codec.decode(Hello, item.payload), Hello):
                put(self.pub_env, "", self.env)
                put(self.pub_hello, "", Hello(role="supervisor", robots=self.n))
                if self._links_up():
                    put(self.pub_ready, "", Ready(role="supervisor", id=0))
        elif topic == "stop":
            msg = self.codec.decode(Stop, item.payload)
            if isinstance(msg, Stop):
                self.stop = msg
        elif topic == "alive":
            parts = item.key.split("/")
            role, ident = parts[-2], parts[-1]
            if role == "agent" and ident.isdigit():
                (self.dead.add if not item.alive else self.dead.discard)(int(ident))
                (self.agents_seen.add if item.alive else self.agents_seen.discard)(int(ident))
            elif role == "world" and not item.alive:
                self.world_alive = False

    def _wait(self, done: Callable[[], bool], timeout: float | None) -> bool:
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

    def _hello_until_first_tick(self) -> bool:
        """Announce env and hello until the world starts tick 0 (agents wait for both)."""
        deadline = Deadline(self.cfg.clock.startup_timeout_s)
        while not self.starts:
            if self.stop is not None:
                return False
            if deadline.expired():
                raise TimeoutError("the world never started within the startup timeout")
            put(self.pub_env, "", self.env)
            put(self.pub_hello, "", Hello(role="supervisor", robots=self.n))
            end = Deadline(self.cfg.clock.hello_period_s)
            while not end.expired() and not self.starts:
                item = self.node.next(end.left())
                if item is not None:
                    self._handle(item)
        self.tick = max(self.tick, min(self.starts))
        return True

    def step_tick(self) -> bool:
        """Handle one tick; False when the run is over."""
        t = self.tick
        if not self._wait(lambda: t in self.starts, None):
            return False
        live = [r for r in self.starts[t].live if r not in self.dead]
        if any(k > t for k in self.starts):
            # The world starts t+1 only after our done(t): a previous incarnation finished t
            # and died before journaling it. Redo t silently from the journal's messages.
            self._finish(t, live, publish=False)
            return True

        def complete() -> bool:
            done = self.done.get(t, {})
            up = self.up.get(t, {})
            return all(r in self.dead or (r in done and len(up.get(r, ())) >= done[r].n_up)
                       for r in live)

        if not self._wait(lambda: all(r in self.done.get(t, {}) or r in self.dead
                                      for r in live), None):
            return False
        if not self._wait(complete, self.cfg.clock.message_timeout_s):
            if self.stop is not None:
                return False
            for r in live:
                d = self.done[t].get(r)
                if d is not None:
                    missing = d.n_up - len(self.up.get(t, {}).get(r, ()))
                    self.counters.lost_in_transit += max(0, missing)
        self._finish(t, [r for r in live if r not in self.dead], publish=True)
        return True

    def _finish(self, t: int, live: list[int], publish: bool) -> None:
        """Judge tick ``t``'s messages, answer them, close the tick (``publish`` False: replay)."""
        c0 = time.perf_counter()
        up = self.up.pop(t, {})
        msgs = [m for r in sorted(up) for m in sorted(up[r], key=lambda m: m.seq)]
        replies = self.judge.handle(t, msgs, live)
        self.judge.end_tick(t)
        self.judge_s += time.perf_counter() - c0
        n_down = [0] * self.n
        for reply in replies:
            r = reply.robot
            pub = self.pub_down[r] if publish else None
            if self.radio.send(pub, self.keys.radio_down(r), reply):
                n_down[r] += 1
        stop = self.judge.stop_reason
        done = SupervisorDone(tick=t, n_down=n_down, stop=stop,  # type: ignore[arg-type]
                              hotspots=self.judge.hotspots_found)
        payload = counted(self.keys.supervisor_done(), done, self.counters)
        if publish:
            self.pub_done.put(payload)
        self.starts.pop(t, None)
        self.done.pop(t, None)
        self.tick = t + 1
        self.ticks_done = t + 1
        if self.journal is not None:  # None while replaying: those records exist already
            self.journal.add(KIND_DONE, np.asarray(live, "<i4").tobytes(), t)
            if self.tick % self.checkpoint_every == 0:
                save_snapshot(self.run_dir, self.snapshot())
                self.journal.restart()

    def _links_up(self) -> bool:
        """After a restart, READY waits until the agents of the last tick are linked to us
        (their tokens seen), so the world's resync does not outrun their links; a robot
        that is gone for good only delays it by ``clock.message_timeout_s``."""
        if self.rejoin_wait is None:
            return True
        if self.rejoin_expect <= self.agents_seen or self.rejoin_wait.expired():
            self.rejoin_wait = None
            return True
        return False

    def snapshot(self) -> dict[str, Any]:
        """Everything a restarted supervisor needs to carry on from the next tick, as plain
        data (no objects: supervisor.checkpoint stores it without pickle)."""
        return {"tick": self.tick, "judge": self.judge.state(),
                "counters": dict(vars(self.counters)),
                "radio_rng": dict(self.radio.rng.bit_generator.state),
                "invalid": self.codec.invalid}

    def resume(self, rec: Recovered) -> None:
        """Restore the last snapshot, then replay the journal through the same code."""
        if rec.state is not None:
            st = rec.state  # checked by supervisor.checkpoint.load_snapshot
            rec.restore_judge(self.judge)  # the judge checks its own part
            self.tick = self.ticks_done = st["tick"]
            self.counters = Counters(**st["counters"])
            self.radio.counters = self.counters
            self.radio.rng.bit_generator.state = st["radio_rng"]
            self.codec.invalid = st["invalid"]
        journal, self.journal = self.journal, None  # records are journaled already
        replayed = 0
        for kind, tick, payload in rec.records:
            if kind == KIND_DONE:
                if tick == self.tick:
                    self._finish(tick, np.frombuffer(payload, "<i4").tolist(), publish=False)
                    replayed += 1
            else:
                self._accept(kind, payload, None)
        self.journal = journal
        last = max(self.starts) if self.starts else None
        if last is not None:
            self.rejoin_expect = set(self.starts[last].live)
            self.rejoin_wait = Deadline(self.cfg.clock.message_timeout_s)
        self.resumed = {"from_tick": rec.state["tick"] if rec.state else 0,
                        "replayed_ticks": replayed, "resumed_at_tick": self.tick}
        log.warning("resumed at tick %d (%d ticks replayed from the journal)", self.tick,
                    replayed)

    def run(self) -> None:
        """Join, then handle ticks until STOP."""
        if not self._hello_until_first_tick():
            return
        begin_loop()
        while self.step_tick():
            pass

    def stats(self) -> dict[str, object]:
        """The supervisor's facts of the run."""
        return {"role": "supervisor", "ticks": self.ticks_done, **self.counters.as_dict(),
                "invalid": self.codec.invalid, "hotspots": self.judge.hotspots_found,
                "stop_reason": self.judge.stop_reason, "resumed": self.resumed,
                "judge_s": self.judge_s, "inbox_max": self.node.max_backlog}


def main(cfg: Config, listen: Sequence[str] = (), connect: Sequence[str] = (),
         judge_factory: Callable[[Config], Judge] | None = None, resume: bool = False) -> int:
    """Run the supervisor for one mission; returns a process exit code.

    ``resume``: carry on a run in progress from the checkpoint in its run folder.
    """
    out = run_dir(cfg)
    write_environment_state(cfg, out)
    if judge_factory is None:
        from supervisor.referee import Referee

        def judge_factory(c: Config) -> Judge:
            return Referee(c, c.run.seed)

    judge = judge_factory(cfg)
    code = 0
    t0 = time.monotonic()
    with Node(make_config(cfg.transport, listen, connect, "supervisor")) as node:
        proc = SupervisorProcess(cfg, node, judge)
        if resume:
            proc.resume(recover(out))
        proc.journal = Journal(out, append=resume)
        try:
            proc.run()
        except KeyboardInterrupt:
            code = 130
        except (WorldGoneError, TimeoutError) as exc:
            log.error("supervisor: %s", exc)
            code = 4
        finally:
            proc.journal.close()
            save = getattr(proc.judge, "save", None)
            if save is not None:
                save(out)
            write_stats(out / "proc" / "supervisor.json",
                        {**proc.stats(), "wall_time_s": time.monotonic() - t0})
    return code
