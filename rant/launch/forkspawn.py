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
import select
import signal
import subprocess
import sys
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO

FORKABLE = ("rant.launch.oneprocess",)  # modules whose ``cli(argv)`` a fork may run
ZENOH_THREAD = re.compile(r"^(acc|app|net|rx|tx)-\d+$")  # Zenoh runtime pools' thread names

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
        if self.poll() is None:
            try:
                pidfd = os.pidfd_open(self.pid)
            except ProcessLookupError:  # reaped elsewhere meanwhile
                return self.poll() or -1
            try:  # readable once the child has ended
                if not select.select([pidfd], [], [], timeout)[0]:
                    raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            finally:
                os.close(pidfd)
        code = self.poll()
        assert code is not None
        return code


def fork_session(run: Callable[[], int], out_fd: int, argv: Sequence[str],
                 env: Mapping[str, str] | None = None) -> int:
    """Fork a child that runs ``run()`` as a fresh interpreter running ``argv`` would: in a
    session of its own, stdin from /dev/null, stdout and stderr to ``out_fd``, ``env``
    added to its environment, the default signal handlers, ``run()``'s result (or the
    uncaught exception's: printed, 1; 130 for Ctrl-C) as its exit code. Returns the pid
    once the child leads its own process group, as ``Popen(start_new_session=True)``
    does: a stop sent to the group sooner would find none. The child never returns."""
    for stream in (sys.stdout, sys.stderr):  # nothing buffered here is written twice
        stream.flush()
    r, w = os.pipe()
    pid = os.fork()
    if pid:
        os.close(w)
        os.read(r, 1)  # its setsid is done (or it died: EOF)
        os.close(r)
        return pid
    code = 1
    try:
        os.close(r)
        os.setsid()
        os.write(w, b".")
        os.close(w)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out_fd, 1)
        os.dup2(out_fd, 2)
        os.environ.update(env or {})
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # as a fresh interpreter has them;
        signal.signal(signal.SIGINT, signal.default_int_handler)  # run() installs its own
        sys.argv = list(argv)
        code = run()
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


def fork_module(module: str, argv: Sequence[str], log: IO[bytes],
                env: Mapping[str, str]) -> ForkedProcess | None:
    """Fork a child that runs ``module.cli(argv)`` (:func:`fork_session`), output to
    ``log``; None if forking is not safe here (see the module's docstring), and the caller
    starts a fresh interpreter."""
    if not enabled() or module not in FORKABLE or module not in sys.modules or zenoh_running():
        return None
    cli = importlib.import_module(module).cli
    pid = fork_session(lambda: cli(list(argv)), log.fileno(), [module, *argv], env)
    return ForkedProcess(pid, [sys.executable, "-m", module, *argv])
