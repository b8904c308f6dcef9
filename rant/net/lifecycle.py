"""Process lifecycle: SIGTERM behaves like Ctrl-C so every process writes its outputs; the
tick loop's start (heap frozen, CPU marked); the error of a process that lost its clock."""

from __future__ import annotations

import gc
import logging
import resource
import signal
import threading
import types
from collections.abc import Iterable
from pathlib import Path

from rant.core.config import Config
from rant.net import threadcpu

DEFAULT_RUN_ID = "default"


class WorldGoneError(RuntimeError):
    """The world's liveliness token vanished: there is no clock any more."""


def install_signal_handlers(
        signals: Iterable[signal.Signals] = (signal.SIGTERM, signal.SIGINT)) -> None:
    """Turn ``signals`` (SIGTERM and SIGINT) into KeyboardInterrupt in the main thread.

    Every process and command that must stop cleanly on a signal uses this one handler.
    Commands that pass only SIGTERM leave SIGINT to Python's own handler, which also
    raises KeyboardInterrupt but stays off when the shell started them with SIGINT ignored.
    """

    def handler(signum: int, frame: types.FrameType | None) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    for sig in signals:
        signal.signal(sig, handler)


class SignalHold:
    """Hold SIGTERM and SIGINT while a process sets up, then deliver them where it can stop;
    or while it writes its outputs, where a stop is already under way and would only cut them.

    A process's liveliness token goes out while it is still being built; a signal that
    came then (the launcher stops a run, a paused process resumes) raised in the middle of
    construction, outside the ``try`` that turns it into exit code 130 and writes outputs
    (Python then dies of SIGINT: exit -2). Held, it is recorded instead, and
    :meth:`release`, the first statement inside that ``try``, raises it there. Used as a
    context manager so the handlers come back even if construction fails. Only Python
    handlers are held: an ignored or default disposition is left as it is; off the main
    thread (a role run as a thread) it holds nothing.
    """

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        self.came: list[int] = []
        self._before: dict[int, object] = {}
        if threading.current_thread() is not threading.main_thread():
            return  # a role run as a thread (the in-process harness): signals are not its
        for sig in self.SIGNALS:
            old = signal.getsignal(sig)
            if callable(old):
                self._before[sig] = old
                signal.signal(sig, self._record)

    def __enter__(self) -> SignalHold:
        return self

    def __exit__(self, *exc: object) -> None:
        self._restore()

    def _restore(self) -> None:
        for sig, old in self._before.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        self._before.clear()

    def _record(self, signum: int, frame: types.FrameType | None) -> None:
        self.came.append(signum)

    def release(self) -> None:
        """Put the handlers back; raise KeyboardInterrupt if a held signal came meanwhile."""
        self._restore()
        if self.came:
            raise KeyboardInterrupt(f"signal {self.came[0]} (held during start-up)")


def run_id(cfg: Config) -> str:
    """The run id, or the default one for a process started by hand without one."""
    return cfg.run.run_id or DEFAULT_RUN_ID


def run_path(cfg: Config) -> Path:
    """The run folder's path (not created): ``run.out``, or ``runs/<run id>``."""
    return Path(cfg.run.out) if cfg.run.out else Path("runs") / run_id(cfg)


def run_dir(cfg: Config) -> Path:
    """The run folder (created)."""
    path = run_path(cfg)
    path.mkdir(parents=True, exist_ok=True)
    return path


RESULTS = "results.json"  # the launcher writes it last, once every child it started stopped


def sealed_since(out: Path, born_wall: float) -> bool:
    """True if the run folder ``out`` was finished after ``born_wall`` (``time.time()``
    when this process started): ``results.json`` was written since, so the launcher has
    stopped every child it knew, and a process still running is a stale one (paused past
    every timeout, resumed late). Such a process writes nothing into the finished folder.
    Reusing a folder is safe: an earlier run's results.json is older than the process.
    """
    try:
        return (out / RESULTS).stat().st_mtime >= born_wall
    except OSError:
        return False


def left_stale(out: Path, born_wall: float, log: logging.Logger, who: str,
               prefix: str = "") -> bool:
    """:func:`sealed_since`, and if so the process's warning that it writes nothing there:
    the check every role makes before its outputs (``who``: "world", "agent", ...)."""
    if not sealed_since(out, born_wall):
        return False
    log.warning("%sthe run folder %s was finished while this %s was silent: stale, "
                "writing nothing", prefix, out, who)
    return True


_loop_cpu0: list[float] = []  # CPU seconds when this process's tick loop began, once
_loop_threads0: list[dict[int, tuple[str, float]]] = []  # each thread's CPU then, once


def process_cpu_s() -> float:
    """User plus system CPU seconds this process has used so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def begin_loop() -> None:
    """The tick loop starts (later calls are no-ops): freeze the start-up heap, mark CPU.

    Imports leave 30,000 (agents) to 120,000 (world, with numba) long-lived objects that
    every full garbage collection would scan again; frozen, the collector skips them
    (it cost the world 0.1 ms a tick). Start-up (imports, compiling, joining) costs
    0.5-1.5 s of CPU per process; the CPU mark lets benchmarks leave it out.
    """
    if not _loop_cpu0:
        gc.collect()
        gc.freeze()
        _loop_cpu0.append(process_cpu_s())
        _loop_threads0.append(threadcpu.threads())


def loop_cpu_s() -> float:
    """CPU seconds since :func:`begin_loop` (0 if the loop never began)."""
    return process_cpu_s() - _loop_cpu0[0] if _loop_cpu0 else 0.0


def loop_cpu_by_thread_s() -> dict[str, float]:
    """:func:`loop_cpu_s` by thread kind (:mod:`rant.net.threadcpu`: the Python main
    thread, Zenoh's pools, other threads); {} if the loop never began or without /proc."""
    if not _loop_threads0 or not _loop_threads0[0]:
        return {}
    return threadcpu.since(_loop_threads0[0])
