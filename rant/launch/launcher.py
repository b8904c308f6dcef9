"""Start a mission's processes, watch them, stop them, write ``results.json``.

World, supervisor and N agents each run as their own OS process in their own process
group. The launcher shows progress from the world's PROGRESS messages, stops every child
on completion, Ctrl-C or SIGTERM (world first, so everyone writes outputs; then a kill of
each group so no orphan survives), and always writes ``results.json``.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from rant.core.config import Config, override
from rant.core.files import write_json_atomic
from rant.launch.forkspawn import ForkedProcess, fork_module
from rant.launch.results import (
    Evaluator,
    assemble_results,
    print_summary,
    runtime_facts,
)
from rant.launch.silence import Silence, stopped
from rant.net.topology import Topology
from rant.net.transport import free_tcp_endpoint

Process = subprocess.Popen[bytes] | ForkedProcess  # a child: a fresh interpreter or a fork
CHILD_ENV = {"RUST_LOG": "error"}  # added to every child's environment
PORT_PAIR_TRIES = 50  # draws of a free port whose successor is free too, before giving up


class LaunchError(RuntimeError):
    """A child process failed to start or the run could not be set up."""


def resolve(cfg: Config, radio_loss: float | None = None) -> Config:
    """Fill run id and run folder, and apply a radio-loss override to the chosen weather."""
    from rant.core.config import with_overrides

    run_id = cfg.run.run_id or f"{time.strftime('%Y%m%d-%H%M%S')}-s{cfg.run.seed}-p{os.getpid()}"
    out = Path(cfg.run.out or Path("runs") / run_id).resolve()
    extra = [override("run.run_id", run_id), override("run.out", str(out))]
    if radio_loss is not None:
        extra.append(override(f"weather.{cfg.run.weather}.radio_loss", radio_loss))
    return with_overrides(cfg, extra)


@dataclass
class Child:
    """One spawned process."""

    name: str
    proc: Process
    log: Path
    started: str = "exec"  # "fork" (of this warm process) or "exec" (a fresh interpreter)

    def alive(self) -> bool:
        """True while the process runs."""
        return self.proc.poll() is None

    def signal_group(self, sig: int) -> None:
        """Send ``sig`` to the child's whole process group."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, sig)


@dataclass
class Mission:
    """The children of one run and how to stop them."""

    cfg: Config
    out: Path
    children: list[Child] = field(default_factory=list)
    supervisor_flags: list[str] = field(default_factory=list)
    supervisor_restarts: list[dict[str, Any]] = field(default_factory=list)
    started: bool = False  # the world's first PROGRESS was heard: the run is going
    agent_hint: str = ""  # how to start the agents by hand (--no-agents), for start errors

    def spawn(self, name: str, module: str, extra: Sequence[str], again: bool = False) -> Child:
        """Start ``python -m module`` in its own session, output to logs/<name>.log: a fork
        of this process where that is safe and it is warm (:mod:`rant.launch.forkspawn`),
        else a fresh interpreter.

        ``again`` replaces a dead child of that name and appends to its log.
        """
        logs = self.out / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        log = logs / f"{name}.log"
        if again:
            self.children = [c for c in self.children if c.name != name]
        argv = ["--config", str(self.out / "config.toml"), *extra]
        with open(log, "ab" if again else "wb") as fh:
            proc: Process | None = fork_module(module, argv, fh, CHILD_ENV)  # a warm process
            if proc is None:
                proc = subprocess.Popen(
                    [sys.executable, "-m", module, *argv], stdout=fh, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL, start_new_session=True,
                    env={**os.environ, **CHILD_ENV})
        child = Child(name, proc, log, "fork" if isinstance(proc, ForkedProcess) else "exec")
        self.children.append(child)
        try:
            write_json_atomic(self.out / "pids.json", {c.name: c.proc.pid for c in self.children})
        except OSError as exc:  # mid-run (a restart): the run ends, its results go elsewhere
            raise LaunchError(f"{name} started, but the run folder {self.out} refused "
                              f"pids.json ({exc.strerror or exc})") from None
        return child

    def get(self, name: str) -> Child | None:
        """The child called ``name``."""
        return next((c for c in self.children if c.name == name), None)

    def stop_all(self) -> None:
        """World first (it announces STOP), then every group; kill what is left.

        Children get ``faults.stop_grace_s`` to write their outputs, then a SIGTERM of
        their group and ``faults.kill_grace_s`` more before SIGKILL.
        """
        grace, kill_grace = self.cfg.faults.stop_grace_s, self.cfg.faults.kill_grace_s
        world = self.get("world") or self.get("mission")
        if world is not None and world.alive():
            world.signal_group(signal.SIGTERM)
        elif world is not None:
            # No world, no STOP: tell the others now instead of letting agents wait for
            # a reconnection that will never come.
            for c in self.children:
                if c is not world and c.alive():
                    c.signal_group(signal.SIGTERM)
        end = time.monotonic() + grace
        for c in self.children:
            c_left = max(0.0, end - time.monotonic())
            try:
                c.proc.wait(timeout=c_left)
            except subprocess.TimeoutExpired:
                c.signal_group(signal.SIGTERM)
        for c in self.children:
            try:
                c.proc.wait(timeout=kill_grace)
            except subprocess.TimeoutExpired:
                c.signal_group(signal.SIGKILL)
                c.proc.wait()
        for c in self.children:  # any grandchild left in a group dies with it
            c.signal_group(signal.SIGKILL)


PIPE_PERIOD_S = 5.0  # s (wall): default line period in a pipe (config: clock.progress_line_s)


class _Lines:
    """A stream for tqdm that turns its in-place redraws into whole lines (pipes, logs)."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream

    def write(self, text: str) -> None:
        """Write each redraw of the bar as one line."""
        for part in text.replace("\r", "\n").split("\n"):
            if part.strip():
                self.stream.write(part.rstrip() + "\n")

    def flush(self) -> None:
        """Flush the underlying stream."""
        self.stream.flush()


def _terminal(stream: TextIO) -> bool:
    """True for a terminal with a width (a pty of 0 columns gets the pipe's lines)."""
    try:
        return stream.isatty() and os.get_terminal_size(stream.fileno()).columns > 0
    except (OSError, ValueError, AttributeError):
        return False


class Progress:
    """Mission progress on ``stream`` with tqdm: a bar redrawn in place on a terminal, a
    plain line every :data:`PIPE_PERIOD_S` in a pipe.

    The bar starts at the world's first PROGRESS message, so its rate (tqdm's smoothed
    ticks per second, shown as x real time) and ETA come from the ticks the run is
    making, not from the processes' start-up.
    """

    def __init__(self, stream: TextIO, quiet: bool, period_s: float = PIPE_PERIOD_S) -> None:
        """``period_s``: wall seconds between lines when ``stream`` is not a terminal (the
        launcher passes ``clock.progress_line_s``)."""
        self.stream = stream
        self.quiet = quiet
        self.period_s = period_s
        self.tty = _terminal(stream)
        self.t0 = time.monotonic()
        self.bar: Any = None

    def _open(self, tick: int, total: int, period: float) -> Any:
        from tqdm import tqdm

        where = "{l_bar}{bar}|" if self.tty else "{desc}: {percentage:3.0f}%"
        return tqdm(total=total * period, initial=tick * period, unit="sim s",
                    desc="mission", file=self.stream if self.tty else _Lines(self.stream),
                    mininterval=0.1 if self.tty else self.period_s, dynamic_ncols=self.tty,
                    bar_format=where + " {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}"
                                       "{postfix}]")

    def show(self, tick: int, total: int, live: int, hotspots: int, period: float) -> None:
        """Report the world's latest progress."""
        if self.quiet:
            return
        if self.bar is None:
            self.bar = self._open(tick, total, period)
            self.last_tick = tick
        rate = self.bar.format_dict.get("rate")  # sim seconds per wall second, smoothed
        speed = f"{rate:.1f}x real time, " if rate else ""
        self.bar.set_postfix_str(f"{speed}robots {live}, hotspots {hotspots}", refresh=False)
        self.bar.update((tick - self.last_tick) * period)
        self.last_tick = tick

    def end(self) -> None:
        """Finish the bar (its last line stays)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


EXITED = "exited"  # the inbox topic of a child's exit (ring_on_exit)


def ring_on_exit(child: Child, node: Any) -> None:
    """Put an ``EXITED`` item into ``node``'s inbox the moment ``child`` ends, so a loop
    waiting on the node sees the exit at once instead of at its next poll
    (``clock.launcher_poll_s``: 0.1 s late on average, for every run of a sweep)."""
    from rant.net.transport import Inbound

    try:
        pidfd = os.pidfd_open(child.proc.pid)
    except (OSError, AttributeError):  # already reaped, or no pidfds here: the poll finds it
        return

    def wait() -> None:
        try:
            select.select([pidfd], [], [])
            node.inbox.put(Inbound(EXITED, child.name, b""))
        finally:
            os.close(pidfd)

    threading.Thread(target=wait, name=f"rant-exit-{child.name}", daemon=True).start()


def _watch(mission: Mission, cfg: Config, topo: Topology, progress: Progress) -> None:
    """Wait for the world to finish, showing progress; raise if a core child dies badly."""
    from rant.core.keys import Keys
    from rant.core.messages import Codec
    from rant.core.messages import Progress as ProgressMsg
    from rant.net.lifecycle import run_id
    from rant.net.transport import Node, make_config
    from world.journal import has_ticks

    keys = Keys(run_id(cfg))
    codec = Codec(cfg.run.robots)
    world = mission.get("world") or mission.get("mission")
    supervisor = mission.get("supervisor") or world
    assert world is not None and supervisor is not None
    # Processes deployment: also link to the supervisor, to see its token go while its
    # process lives on (paused past the stall timeout: replaced, see Silence).
    dial = [topo.world_local] + ([topo.supervisor_local] if supervisor is not world else [])
    with Node(make_config(cfg.transport, [], dial, "observer",
                          cfg.faults.stall_timeout_s)) as node:
        node.subscribe(keys.progress(), "progress")
        node.subscribe(keys.stop(), "stop")
        node.watch_alive(keys.alive("supervisor"))
        for c in mission.children:
            ring_on_exit(c, node)
        silence = Silence(cfg.faults.kill_grace_s)
        started = False
        restarts = 0
        while world.alive():
            item = node.next(cfg.clock.launcher_poll_s)
            if item is not None and item.topic == EXITED:
                # A child ended: the checks below look at once, not a poll later. Whether
                # the run is going is then read off the world's journal too: the first
                # PROGRESS can be lost while this watcher's link comes up, and the next
                # comes clock.progress_period_s later, after such a death.
                started = mission.started = started or has_ticks(mission.out)
            elif item is not None and item.topic in ("alive", "stop"):
                silence.on(item.topic, item.alive)
            elif item is not None:
                msg = codec.decode(ProgressMsg, item.payload)
                if isinstance(msg, ProgressMsg):
                    started = mission.started = True
                    progress.show(msg.tick, msg.total, msg.live, msg.hotspots,
                                  cfg.clock.period_s)
            if not started:
                # An error exit (bad config, import error, timeout) before the first tick is
                # a failed start. Death by a signal is a fault the run itself survives.
                for c in mission.children:
                    code = c.proc.poll()
                    if code is not None and code > 0 and c.name != "observer":
                        if code in (3, 4) and c is not world and world.alive():
                            # Everyone times out together: the world's account names who
                            # was missing, so give it the time it takes to write it.
                            with contextlib.suppress(subprocess.TimeoutExpired):
                                world.proc.wait(timeout=cfg.faults.stop_grace_s)
                            if world.proc.returncode == 3:
                                c = world
                        raise LaunchError(start_failure(mission, c))
            if supervisor is not world and supervisor.proc.poll() not in (None, 0):
                # The policy is about the role, not the exit path: a supervisor that ends
                # for any reason but a clean stop (exit 0 after STOP) while the world runs
                # is restarted with --resume, whether it was killed, crashed, or left on
                # purpose (world gone after a stall: 4; a stray SIGTERM: 130).
                code = supervisor.proc.returncode or 0  # ended: poll() above set it
                if code == 4:
                    # It lost the world: a world that is ending (its session closed) exits
                    # within moments, a stalled one does not. Give it kill_grace_s.
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        world.proc.wait(timeout=cfg.faults.kill_grace_s)
                if not world.alive():
                    break
                if not started or restarts >= cfg.faults.supervisor_restarts:
                    raise LaunchError(f"supervisor died (exit code {code}); see {supervisor.log}")
                restarts += 1
                mission.supervisor_restarts.append({
                    "exit_code": code, "wall_s": round(time.monotonic() - progress.t0, 3),
                    "cause": exit_cause(code, supervisor.log)})
                silence.clear()
                supervisor = mission.spawn("supervisor", "supervisor",
                                           [*mission.supervisor_flags, "--resume"], again=True)
                ring_on_exit(supervisor, node)
            elif (supervisor is not world and started and silence.past()
                  and supervisor.alive() and world.alive() and stopped(supervisor.proc.pid)):
                # Stopped and silent past faults.stall_timeout_s (its token went, its process
                # did not): replace it now. The old one stays a child (stop_all ends it) and
                # steps aside by itself if it resumes (supervisor.generation).
                if restarts >= cfg.faults.supervisor_restarts:
                    raise LaunchError("supervisor silent past faults.stall_timeout_s and no "
                                      f"restarts left; see {supervisor.log}")
                restarts += 1
                silence.clear()
                supervisor.name = f"supervisor-stale-{restarts}"
                mission.supervisor_restarts.append({
                    "exit_code": None, "wall_s": round(time.monotonic() - progress.t0, 3),
                    "cause": "silent past faults.stall_timeout_s (its process stopped): "
                             "replaced while it lives; it steps aside if it resumes"})
                supervisor = mission.spawn("supervisor", "supervisor",
                                           [*mission.supervisor_flags, "--resume"], again=True)
                ring_on_exit(supervisor, node)
        code = world.proc.returncode
        if code not in (0, 130) and not started:
            raise LaunchError(start_failure(mission, world))
        if code not in (0, 130):
            raise LaunchError(f"world exited with code {code}; see {world.log}")


# What the process shells' exit codes mean (rant.net.flags, each process's main).
EXIT_MEANING = {1: "crashed (uncaught error)", 2: "stopped on a config or argument error",
                3: "timed out joining",
                4: "lost the world (its token went: gone, or silent past faults.stall_timeout_s)",
                5: "stepped aside for a newer supervisor (superseded while silent)",
                130: "interrupted (SIGTERM or SIGINT)"}


def last_error(log: Path, lines: int = 40) -> str:
    """The last line of a child's log that says error (else its last line), trimmed."""
    try:
        tail = log.read_text(errors="replace").splitlines()[-lines:]
    except OSError:
        return ""
    tail = [t.strip() for t in tail if t.strip()]
    said = [t for t in tail if "error" in t.lower()]
    return (said or tail or [""])[-1][:400]


def start_failure(mission: Mission, child: Child) -> str:
    """Why the run did not start, naming the role that is missing or failed and why.

    The world's start-up timeout names every process that did not join (from the facts
    it writes into ``proc/world.json``); any other child is named with its exit code and
    the last error line of its log.
    """
    code = child.proc.returncode
    if child.name in ("world", "mission") and code == 3:
        facts = _world_startup(mission.out)
        if facts:
            return _missing(mission, facts, child)
    why = last_error(child.log)
    what = EXIT_MEANING.get(code or 0)
    return (f"{child.name} failed to start (exit code {code})"
            + (f", {what}" if what else "") + (f": {why}" if why else "")
            + f"; see {child.log}")


def _ticked(out: Path) -> bool:
    """True if the world wrote that it ran at least one tick (``proc/world.json``)."""
    try:
        return int(json.loads((out / "proc" / "world.json").read_text()).get("ticks", 0)) > 0
    except (OSError, ValueError, TypeError, AttributeError):
        return False


def _world_startup(out: Path) -> dict[str, Any]:
    try:
        data = json.loads((out / "proc" / "world.json").read_text())
    except (OSError, ValueError):
        return {}
    facts = data.get("startup") if isinstance(data, dict) else None
    return facts if isinstance(facts, dict) else {}


def _missing(mission: Mission, facts: dict[str, Any], world: Child) -> str:
    """"no agent joined within 60 s: agent 0, 1 missing; start them with ..." and so on."""
    limit = facts.get("timeout_s", mission.cfg.clock.startup_timeout_s)
    missing = list(facts.get("agents_missing", []))
    parts = []
    if not facts.get("supervisor_ready", True):
        sup = mission.get("supervisor")
        why = last_error(sup.log) if sup is not None else ""
        parts.append(f"the supervisor never joined within {limit:g} s"
                     + (f" ({why})" if why else "")
                     + (f"; see {sup.log}" if sup is not None else ""))
    if missing:
        head = ("no agent joined" if len(missing) == mission.cfg.run.robots
                else "not every agent joined")
        where = (f"start them with: {mission.agent_hint}" if mission.agent_hint
                 else f"see {mission.out / 'logs'}/agent-*.log")
        parts.append(f"{head} within {limit:g} s: agent {', '.join(map(str, missing))} "
                     f"missing; {where}")
    refused = facts.get("refused") or {}
    if refused:
        parts.append("refused for a config that is not the run's (their logs name the "
                     f"differing keys): {', '.join(sorted(refused))}")
    return "; ".join(parts) or f"not every process joined; see {world.log}"


def free_endpoint_pair(proto: str = "tcp", host: str = "127.0.0.1") -> str:
    """``proto/host:P`` with ports P and P+1 free a moment ago (world, supervisor: the
    layout :meth:`rant.net.topology.Topology.from_listen` makes)."""
    import socket

    for _ in range(PORT_PAIR_TRIES):
        with socket.socket() as a, socket.socket() as b:
            a.bind((host, 0))
            port = a.getsockname()[1]
            try:
                b.bind((host, port + 1))
            except OSError:
                continue
            return f"{proto}/{host}:{port}"
    raise LaunchError(f"no two adjacent free ports on {host}")


def agent_command(cfg: Config, topo: Topology) -> str:
    """The command that starts agent K on any host: endpoints only, the config comes from
    the world (``rant/<run>/config``); with a credential set, the agent's own file."""
    from rant.net.transport import zenoh_config_path

    words = ["python -m agent --robot-id K", "--connect", topo.world, "--connect",
             topo.supervisor]
    if cfg.transport.zenoh_config:
        words += ["--zenoh-config", zenoh_config_path(cfg.transport, "agent-K")]
    return " ".join(words)


def exit_cause(code: int, log: Path) -> str:
    """Why a child ended, in words: its signal, or its exit code's meaning and, for an
    error exit, the last error line of its log (where each process writes its reason)."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    cause = EXIT_MEANING.get(code, f"exit code {code}")
    why = last_error(log) if code in (1, 3, 4) else ""
    return cause + (f": {why}" if why else "")


def spawn_observer(mission: Mission, listeners: Sequence[str], extra_connect: Sequence[str],
                   viewer: Sequence[str]) -> list[str]:
    """Start the live observer (``rant.analysis.live`` with sink flags ``viewer``) dialling
    ``listeners``; returns the flags an agent adds to dial it in turn.

    Agents must link to it themselves: peers do not route for each other, and an agent's
    radio goes to the supervisor only. It listens on a loopback port (in endpoints.json), is
    in no handshake and publishes nothing, so nothing waits for it once the run is going.
    Before that, the launcher gives it up to ``clock.startup_timeout_s`` to open its
    listener (a dead observer ends the wait), so it hears the run from its first tick.
    """
    import socket

    observer = free_tcp_endpoint()
    path = mission.out / "endpoints.json"
    known = json.loads(path.read_text()) if path.exists() else {}
    write_json_atomic(path, {**known, "observer": observer})
    dial = [a for ep in listeners for a in ("--connect", ep)]
    child = mission.spawn("observer", "rant.analysis.live",
                          ["--listen", observer, *dial, *extra_connect, *viewer])
    host, port = observer.split("/", 1)[1].rsplit(":", 1)
    end = time.monotonic() + mission.cfg.clock.startup_timeout_s
    while child.alive() and time.monotonic() < end:
        with socket.socket() as probe:  # a port has no event to wait on: poll it
            if probe.connect_ex((host, int(port))) == 0:
                break
        time.sleep(mission.cfg.clock.launcher_poll_s)
    return ["--connect", observer]


def _spawn_processes(mission: Mission, cfg: Config, topo: Topology,
                     extra_connect: list[str], no_agents: bool, stream: TextIO,
                     viewer: Sequence[str] | None = None) -> None:
    """The paper's runtime: world, supervisor and agent hosts as OS processes of their own."""
    mission.spawn("world", "world", ["--listen", topo.world, *extra_connect])
    mission.supervisor_flags = ["--listen", topo.supervisor, "--connect", topo.world_local,
                                *extra_connect]
    mission.spawn("supervisor", "supervisor", mission.supervisor_flags)
    to_observer = [] if viewer is None else spawn_observer(  # before the agents dial it
        mission, [topo.world_local, topo.supervisor_local], extra_connect, viewer)
    agent_flags = ["--connect", topo.world_local, "--connect", topo.supervisor_local,
                   *extra_connect, *to_observer]
    if no_agents:
        mission.agent_hint = agent_command(cfg, topo)
        stream.write("world and supervisor are up; start each agent K (on any host, with"
                     f" HOST for 0.0.0.0) with:\n  {mission.agent_hint}\n"
                     "(it fetches the run's config from the world; where several runs share "
                     f"the network add --run-id {cfg.run.run_id})\n")
        stream.flush()
    else:
        per = cfg.run.agents_per_process
        for first in range(0, cfg.run.robots, per):
            ids = list(range(first, min(first + per, cfg.run.robots)))
            name = f"agent-{first}" if per == 1 else f"agents-{ids[0]}-{ids[-1]}"
            id_flags = [a for r in ids for a in ("--robot-id", str(r))]
            mission.spawn(name, "agent", [*id_flags, *agent_flags])


def launch(cfg: Config, *, evaluate: Evaluator | None = None, quiet: bool = False,
           no_agents: bool = False, world_listen: str | None = None,
           connect: Sequence[str] = (), stream: TextIO | None = None,
           viewer: Sequence[str] | None = None) -> dict[str, Any]:
    """Run one mission in its deployment's processes; returns the results dict (also on disk).

    ``cfg`` must be resolved (:func:`resolve`). ``evaluate`` turns the run folder into the
    ``metrics`` and ``localisation`` blocks (the analysis layer's evaluator; None leaves
    them empty). ``viewer``: the sink flags of a live observer (``rant.analysis.live``,
    e.g. ``["--spawn"]``), one more child, started before the agents (they dial it); nothing
    waits for it, and its death never ends the run. Raises :class:`LaunchError` if a child
    fails to start; ``KeyboardInterrupt`` is handled: children stopped, results written.
    """
    from rant.launch.preflight import preflight, save_results

    stream = stream or sys.stderr
    out = Path(cfg.run.out)
    preflight(cfg, world_listen, connect)  # BadEnvironmentError before any child starts
    (out / "config.toml").write_text(cfg.to_toml())
    topo = (Topology.from_listen(world_listen) if world_listen
            else Topology(free_tcp_endpoint(), free_tcp_endpoint()))
    write_json_atomic(out / "endpoints.json", {"world": topo.world,
                                               "supervisor": topo.supervisor})
    mission = Mission(cfg, out)
    extra_connect = [a for c in connect for a in ("--connect", c)]
    t0 = time.monotonic()
    interrupted = False
    error: str | None = None
    progress = Progress(stream, quiet, cfg.clock.progress_line_s)
    try:
        if cfg.run.deployment == "one-process":
            # Every role in one child on one session (rant.launch.oneprocess): the observer
            # and agents elsewhere still reach it on the world's listener.
            to_observer = [] if viewer is None else spawn_observer(
                mission, [topo.world_local], extra_connect, viewer)
            mission.spawn("mission", "rant.launch.oneprocess",
                          ["--listen", topo.world, *extra_connect, *to_observer])
        else:
            _spawn_processes(mission, cfg, topo, extra_connect, no_agents, stream, viewer)
        _watch(mission, cfg, topo, progress)
    except KeyboardInterrupt:
        interrupted = True
    except LaunchError as exc:
        error = str(exc)
    finally:
        progress.end()
        mission.stop_all()
    wall = time.monotonic() - t0
    from world.journal import recover

    try:
        if recover(out):
            error = error or "world died: true trajectories recovered from its journal"
    except OSError as exc:  # the run folder stopped taking writes: results still go out
        error = error or f"world died: its journal could not be rebuilt in {out} ({exc})"
    # A run that never started has nothing to evaluate: no "evaluation failed" after the
    # start-up error that says what went wrong.
    results = assemble_results(cfg, out, wall, interrupted=interrupted, error=error,
                               evaluate=evaluate if mission.started or _ticked(out) else None,
                               supervisor_restarts=mission.supervisor_restarts)
    spare = save_results(cfg, out, {"results.json": results,
                                    "runtime.json": {**runtime_facts(out), "started": {
                                        c.name: c.started for c in mission.children}}})
    if spare is not None:  # the run folder refused them: the error says where they are
        error = (f"{error}; " if error else "") + (
            f"the run folder {out} stopped taking writes: results written to "
            f"{spare / 'results.json'} instead")
    if error is not None:
        raise LaunchError(error)
    if not quiet:
        print_summary(results, out, stream)
    return results
