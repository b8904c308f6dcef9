"""A fork server for sweep runs: one warm process per job slot forks each run's worker.

A sweep run started as a fresh ``python -m rant.experiments.worker`` pays two interpreter
start-ups before its first tick: the worker's (config, launcher, evaluator: about 0.45 s)
and its mission child's (numpy, numba, scipy's BLAS, pymunk, Zenoh, the ray kernel: about
1.3 s), doubled on a loaded machine. ``python -m rant.experiments.warm`` imports all of it
once, opens no Zenoh session, and then forks a worker per job; the worker's launcher forks
the one-process mission from itself in turn (:mod:`rant.launch.forkspawn`), before it opens
its own session. Each run is still its own process group, killed whole on a timeout, and
its results are the same bits as a cold start's (tested).

Protocol on the server's stdin and stdout, one line each: the client writes
``JOB <job.json> <worker.log>``; the server answers ``PID <pid>`` once the worker runs and
``EXIT <pid> <code>`` when it has ended (code as :attr:`subprocess.Popen.returncode`). The
server ends when its stdin closes; if that happens while a worker runs (the client died),
it stops the worker's group first.
"""

from __future__ import annotations

import contextlib
import gc
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rant.launch import forkspawn

PRELOAD = ("rant.experiments.worker", "rant.analysis.mission", "rant.analysis.evaluate",
           "rant.launch.oneprocess", "world.sim", "agent.brain", "supervisor.process")
WATCH_S = 1.0  # s (wall): the longest the server waits on a worker before it looks again
KILL_GRACE_S = 20.0  # s (wall) a timed-out worker gets to stop its mission before SIGKILL


def warm_possible() -> bool:
    """True where a fork server can work: a POSIX system with ``fork`` and pidfds (Linux)."""
    return hasattr(os, "fork") and hasattr(os, "pidfd_open")


class WarmError(RuntimeError):
    """The fork server died or answered out of protocol."""


def _fork_worker(job: str, log_path: str) -> int:
    """Fork the worker of ``job`` (:func:`rant.launch.forkspawn.fork_session`: own session,
    output to ``log_path``); its pid."""
    from rant.experiments import worker

    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        return forkspawn.fork_session(lambda: worker.main([job]), fd,
                                      ["rant.experiments.worker", job])
    finally:
        os.close(fd)


def _wait_worker(pid: int) -> int:
    """Wait for worker ``pid``; stop its group if the client goes away meanwhile.

    Waits on the worker's pidfd (readable once it has ended) and the client's stdin
    together, so the end of a run is seen at once, not at the next look."""
    client_gone = False
    pidfd = os.pidfd_open(pid)
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return os.waitstatus_to_exitcode(status)
            ready, _, _ = select.select([pidfd] if client_gone else [pidfd, sys.stdin],
                                        [], [], WATCH_S)
            if sys.stdin in ready and not os.read(sys.stdin.fileno(), 1 << 16):
                client_gone = True  # EOF: nobody collects this run; stop it
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(pid, signal.SIGTERM)
    finally:
        os.close(pidfd)


def warm_up() -> None:
    """Do here, once, what every forked run would otherwise do again for itself.

    Load and check the particle filter's compiled steps (numba's cache and the bit-for-bit
    agreement test, about 0.1 s of CPU a run), read the package version and the commit
    (package metadata and two git calls), and freeze the preloaded heap, so that a run's
    first full collection (:func:`rant.net.lifecycle.begin_loop`) skips it and its pages
    stay shared. A forked run's CPU outside its tick loop fell from 0.43 to 0.24 s
    (docs/performance.md, "The fork server warms up").
    """
    from agent.pf import load_compiled_steps
    from rant import provenance

    load_compiled_steps()
    provenance.version()
    provenance.git_commit()  # the code this server runs is the checkout's as of now
    gc.collect()
    gc.freeze()


def serve() -> int:
    """Preload, then fork a worker per ``JOB`` line until stdin closes."""
    import importlib

    for module in PRELOAD:
        importlib.import_module(module)
    warm_up()
    forkspawn.enable()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the client's Ctrl-C is the client's
    out = sys.stdout
    out.write("READY\n")
    out.flush()
    for line in sys.stdin:
        verb, _, rest = line.strip().partition(" ")
        job, _, log_path = rest.partition(" ")
        if verb != "JOB" or not job or not log_path:
            out.write(f"ERROR bad request {line.strip()[:80]!r}\n")
            out.flush()
            continue
        pid = _fork_worker(job, log_path)
        out.write(f"PID {pid}\n")
        out.flush()
        code = _wait_worker(pid)
        out.write(f"EXIT {pid} {code}\n")
        out.flush()
    return 0


class Server:
    """The client's handle on one fork server (one job slot): start it, run jobs on it."""

    def __init__(self) -> None:
        self._err = tempfile.TemporaryFile()  # noqa: SIM115 - closed by close(); its errors
        self.proc = subprocess.Popen([sys.executable, "-m", "rant.experiments.warm"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._err, start_new_session=True,
                                     bufsize=0)
        self.worker: int | None = None  # the pid of the worker running now
        self._buf = b""  # read from the server, not yet a whole line (no buffered reader:
        self._line("READY", None)  # select() must see what is still to come)

    def _line(self, verb: str, timeout: float | None) -> list[str]:
        """The server's next line, which must start with ``verb``; its other words."""
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        end = None if timeout is None else time.monotonic() + timeout
        while b"\n" not in self._buf:
            left = None if end is None else max(0.0, end - time.monotonic())
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                raise TimeoutError(verb)
            chunk = os.read(fd, 4096)
            if not chunk:
                break  # EOF: the server is gone
            self._buf += chunk
        raw, _, self._buf = self._buf.partition(b"\n")
        line = raw.decode(errors="replace")
        words = line.split()
        if not words or words[0] != verb:
            code = self.proc.poll() if words else self._exit_code()
            raise WarmError(f"fork server {'exited ' + str(code) if code is not None else 'said'}"
                            f" {line.strip()[:80]!r} where {verb} was due{self._last_error()}")
        return words[1:]

    def _exit_code(self) -> int | None:
        """The server's exit code once its pipe closed (it exits right after)."""
        try:
            return self.proc.wait(timeout=KILL_GRACE_S)
        except subprocess.TimeoutExpired:
            return None

    def _last_error(self) -> str:
        """``: <its last line on stderr>``, or nothing if it wrote none."""
        self._err.seek(0)
        lines = [ln for ln in self._err.read().decode(errors="replace").splitlines()
                 if ln.strip()]
        return f": {lines[-1].strip()[:300]}" if lines else ""

    def alive(self) -> bool:
        """True while the server process runs."""
        return self.proc.poll() is None

    def start(self, job: Path, log: Path) -> int:
        """Fork the worker of ``job``; its pid."""
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(f"JOB {job} {log}\n".encode())
        except BrokenPipeError:
            raise WarmError(f"fork server exited {self.proc.poll()}") from None
        self.worker = int(self._line("PID", None)[0])
        return self.worker

    def wait(self, timeout: float | None) -> int:
        """The running worker's exit code; TimeoutError after ``timeout`` (still running)."""
        pid, code = self._line("EXIT", timeout)
        assert int(pid) == self.worker, (pid, self.worker)
        self.worker = None
        return int(code)

    def kill(self) -> int:
        """Stop the running worker's group (SIGTERM, then SIGKILL); its exit code."""
        pid = self.worker
        assert pid is not None
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pid, signal.SIGTERM)  # the worker stops its mission's children
        try:
            return self.wait(KILL_GRACE_S)
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pid, signal.SIGKILL)
            return self.wait(None)

    def signal_worker(self, sig: int) -> None:
        """Send ``sig`` to the running worker's group, if one runs."""
        if self.worker is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.worker, sig)

    def close(self) -> None:
        """End the server (its stdin closes; it exits once its worker, if any, has)."""
        with contextlib.suppress(OSError):
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        try:
            self.proc.wait(timeout=KILL_GRACE_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._err.close()


if __name__ == "__main__":
    sys.exit(serve())
