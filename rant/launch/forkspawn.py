"""Start a one-process mission by forking a warm process instead of a fresh interpreter.

A mission child started as ``python -m rant.launch.oneprocess`` spends about 1.3 s (quiet
machine, 2-4 s beside a sweep) importing numpy, numba, scipy's BLAS, pymunk and Zenoh and
loading the cached ray kernel before its first tick: a quarter of a sweep run's wall time.
A process that has imported all that already (the sweep's fork server,
:mod:`rant.experiments.warm`) forks the child instead, which then runs the module's
``cli`` as the fresh interpreter would: own session, output to its log, its own signal
handlers, exit code as its status. Results are the same bits (tested).

Forking is only safe before this process has a Zenoh runtime: Zenoh's Rust runtime keeps
its thread pools for the life of the process, and a forked child would find pools whose
threads do not exist in it. So :func:`fork_module` forks only when :func:`enable` was
called, the module is one of :data:`FORKABLE` and already imported, and no Zenoh runtime
thread runs here; otherwise it returns None and the caller starts a fresh interpreter.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

FORKABLE = ("rant.launch.oneprocess",)  # modules whose ``cli(argv)`` a fork may run
ZENOH_THREAD = re.compile(r"^(acc|app|net|rx|tx)-\d+$")  # Zenoh runtime pools' thread names
WAIT_STEP_S = 0.005  # s (wall): how often a timed wait looks at a forked child again

_enabled: list[bool] = []


def enable() -> None:
    """Let :func:`fork_module` fork from this process (a warm server calls it once)."""
    if not _enabled:
        _enabled.append(True)


def enabled() -> bool:
    """True once :func:`enable` was called in this process (or the process it forked from)."""
    return bool(_enabled)


def zenoh_running() -> bool:
    """True if a Zenoh runtime thread runs in this process (a session was ever opened)."""
    for task in Path("/proc/self/task").iterdir():
        with contextlib.suppress(OSError):  # a thread that ended meanwhile
            if ZENOH_THREAD.match((task / "comm").read_text().strip()):
                return True
    return False


class ForkedProcess:
    """A forked child with the part of :class:`subprocess.Popen` the launcher uses."""

    def __init__(self, pid: int, args: Sequence[str]) -> None:
        self.pid, self.args = pid, list(args)
        self.returncode: int | None = None

    def poll(self) -> int | None:
        """The exit code once the child has ended (reaped here), else None."""
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere: it is gone, its status with it
                self.returncode = -1
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the child to end; :class:`subprocess.TimeoutExpired` after ``timeout``."""
        if timeout is None:
            while self.returncode is None:
                try:
                    _, status = os.waitpid(self.pid, 0)
                    self.returncode = os.waitstatus_to_exitcode(status)
                except ChildProcessError:
                    self.returncode = -1
            return self.returncode
        end = time.monotonic() + timeout
        while (code := self.poll()) is None:  # waitpid has no timeout: look in short steps,
            if time.monotonic() >= end:       # as Popen.wait(timeout) does
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(WAIT_STEP_S)
        return code


def fork_module(module: str, argv: Sequence[str], log: IO[bytes],
                env: Mapping[str, str]) -> ForkedProcess | None:
    """Fork a child that runs ``module.cli(argv)`` in a session of its own, stdout and
    stderr to ``log``, with ``env`` added to its environment; None if forking is not safe
    here (see the module's docstring), and the caller starts a fresh interpreter."""
    if not enabled() or module not in FORKABLE or module not in sys.modules or zenoh_running():
        return None
    cli = importlib.import_module(module).cli
    for stream in (sys.stdout, sys.stderr):  # nothing buffered here is written twice
        stream.flush()
    r, w = os.pipe()
    pid = os.fork()
    if pid:  # as Popen(start_new_session=True), return once the child leads its own group:
        os.close(w)  # a stop sent to the group before that would find none
        os.read(r, 1)
        os.close(r)
        return ForkedProcess(pid, [sys.executable, "-m", module, *argv])
    code = 1
    try:  # the child: from here on it never returns into the caller's stack
        os.close(r)
        os.setsid()
        os.write(w, b".")
        os.close(w)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        os.environ.update(env)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # as a fresh interpreter has them;
        signal.signal(signal.SIGINT, signal.default_int_handler)  # cli installs its own
        sys.argv = [module, *argv]
        code = cli(list(argv))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # reported in the log, as a fresh interpreter would
        traceback.print_exc()
        code = 130 if isinstance(sys.exc_info()[1], KeyboardInterrupt) else 1
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)
