"""Helpers for tests of the real multi-process runtime: start launch.py, watch a run."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rant.core.config import load_config
from rant.core.keys import Keys
from rant.core.messages import Codec, Progress
from rant.net.transport import Deadline, Node, free_tcp_endpoint, make_config

ROOT = Path(__file__).resolve().parents[1]


class Observer:
    """A test peer every process of a run connects to: sees progress and liveliness."""

    def __init__(self, run_id: str, robots: int) -> None:
        self.endpoint = free_tcp_endpoint()
        self.keys = Keys(run_id)
        self.codec = Codec(robots)
        cfg = load_config()
        self.node = Node(make_config(cfg.transport, [self.endpoint], [],
                                     stall_timeout_s=cfg.faults.stall_timeout_s))
        self.node.subscribe(self.keys.progress(), "progress")
        self.node.watch_alive(self.keys.alive_any())
        self.tick = -1
        self.alive: set[str] = set()

    def close(self) -> None:
        self.node.close()

    def _take(self, item) -> None:
        if item.topic == "progress":
            msg = self.codec.decode(Progress, item.payload)
            if isinstance(msg, Progress):
                self.tick = max(self.tick, msg.tick)
        elif item.topic == "alive" and (token := self.keys.parse_alive(item.key)):
            (self.alive.add if item.alive else self.alive.discard)("/".join(token))

    def wait_alive(self, name: str, alive: bool, timeout: float) -> None:
        """Block until liveliness token ``role/id`` (e.g. ``agent/1``) is (not) alive."""
        deadline = Deadline(timeout)
        while (name in self.alive) != alive:
            item = self.node.next(deadline.left())
            if item is None:
                raise TimeoutError(f"{name} alive={alive} not seen within {timeout} s")
            self._take(item)

    def wait_tick(self, tick: int, timeout: float) -> int:
        """Block until the world reports progress at or beyond ``tick``."""
        deadline = Deadline(timeout)
        while self.tick < tick:
            item = self.node.next(deadline.left())
            if item is None:
                raise TimeoutError(f"no progress to tick {tick} within {timeout} s "
                                   f"(last {self.tick})")
            self._take(item)
        return self.tick


def launch(out: Path, *args: str, connect: str | None = None) -> subprocess.Popen[bytes]:
    """Start ``launch.py`` in its own process group with output in ``out/launch.log``."""
    out.mkdir(parents=True, exist_ok=True)
    extra = ["--connect", connect] if connect else []
    log = open(out / "launch.log", "wb")  # noqa: SIM115 - closed by the OS with the child
    return subprocess.Popen([sys.executable, str(ROOT / "launch.py"), "--out", str(out),
                             "--quiet", *extra, *args], stdout=log, stderr=subprocess.STDOUT,
                            cwd=ROOT, start_new_session=True)


@contextmanager
def observed_launch(out: Path, run_id: str, robots: int,
                    *args: str) -> Iterator[tuple[Observer, subprocess.Popen[bytes]]]:
    """``launch.py`` for run ``run_id`` of ``robots`` robots, with an :class:`Observer` every
    process connects to; the observer closes on leaving, finishing the launcher is the
    caller's (:func:`finish`)."""
    obs = Observer(run_id, robots)
    try:
        yield obs, launch(out, "--robots", str(robots), "--run-id", run_id, *args,
                          connect=obs.endpoint)
    finally:
        obs.close()


def free_port_pair(host: str = "127.0.0.1") -> int:
    """A port P with P and P + 1 both free on ``host`` a moment ago (world, supervisor):
    the launcher's own search (rant.launch.launcher.free_endpoint_pair)."""
    from rant.launch.launcher import free_endpoint_pair

    return int(free_endpoint_pair("tcp", host).rsplit(":", 1)[1])


def finish(proc: subprocess.Popen[bytes], timeout: float) -> int:
    """Wait for the launcher; kill its group and fail if it overruns."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise


def results(out: Path) -> dict[str, Any]:
    """The run's results.json."""
    return json.loads((out / "results.json").read_text())


def pids(out: Path) -> dict[str, int]:
    """Child pids the launcher recorded."""
    return json.loads((out / "pids.json").read_text())


def pause(pid: int, timeout: float = 30.0) -> None:
    """SIGSTOP ``pid`` and return once every thread of it has stopped: ``kill`` returns
    before the stop takes effect, and a process still running for a moment after it may
    write a file the caller believes it can no longer write."""
    os.kill(pid, signal.SIGSTOP)
    end = time.monotonic() + timeout
    while True:
        states = []
        for task in Path(f"/proc/{pid}/task").iterdir():
            with contextlib.suppress(FileNotFoundError):  # a thread that just ended
                states.append((task / "stat").read_text().split(")")[-1].split()[0])
        if states and all(s in "tT" for s in states):
            return
        assert time.monotonic() < end, f"process {pid} did not stop in {timeout} s: {states}"
        time.sleep(0.005)  # sleep-ok: a stop has no event to wait on in a non-child


def pid_alive(pid: int) -> bool:
    """True if a process with ``pid`` exists (zombies of a dead parent are reaped by init)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False
