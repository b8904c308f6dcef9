"""CPU seconds of this process's threads, by kind: where a tick's CPU goes besides Python.

A process of the runtime has its Python main thread, Zenoh's runtime pools (threads named
``rx-N``, ``tx-N``, ``net-N``, ``acc-N``, ``app-N``) and threads named after the process
(zenoh-python's callback threads, Python's own threads). ``resource.getrusage`` gives the
process's sum only. Linux lists the threads in ``/proc/self/task`` (names in ``comm``) and
gives each its own CPU clock, the one ``pthread_getcpuclockid`` returns: clock id
``(~tid << 3) | 6`` (per thread, scheduler time, nanoseconds; ``stat``'s user and system
ticks are 10 ms coarse, which over a 1,000-tick run and 50 threads is half a millisecond a
tick). Elsewhere there is no ``/proc`` and every reading is empty.
"""

from __future__ import annotations

import os
import time

ZENOH_POOLS = ("rx", "tx", "net", "acc", "app")  # zenoh-runtime's thread names, "rx-0"...
KINDS = ("main", "zenoh", "other")


def _cpu_clock(tid: int) -> int:
    """Linux's CPU clock id of thread ``tid`` of this process (``CPUCLOCK_PERTHREAD`` with
    ``CPUCLOCK_SCHED``), as glibc's ``pthread_getcpuclockid`` makes it."""
    return (~tid << 3) | 6


def kind_of(name: str, tid: int, pid: int) -> str:
    """``main`` (the thread the process began with), ``zenoh`` (a Zenoh pool) or ``other``."""
    if tid == pid:
        return "main"
    pool, dash, number = name.partition("-")
    return "zenoh" if dash and pool in ZENOH_POOLS and number.isdigit() else "other"


def threads() -> dict[int, tuple[str, float]]:
    """Each live thread's kind and CPU seconds so far; {} without /proc."""
    pid = os.getpid()
    out: dict[int, tuple[str, float]] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for entry in tids:
        tid = int(entry)
        try:
            with open(f"/proc/{pid}/task/{tid}/comm") as f:
                name = f.read().rstrip("\n")
            cpu = time.clock_gettime(_cpu_clock(tid))
        except OSError:
            continue  # the thread ended meanwhile
        out[tid] = (kind_of(name, tid, pid), cpu)
    return out


def since(mark: dict[int, tuple[str, float]]) -> dict[str, float]:
    """CPU seconds by kind used since ``mark`` (a :func:`threads` reading) by the threads
    alive now; a thread born after the mark counts whole. Threads that ended in between are
    missing: the process's own total (``resource``) still holds them."""
    used = dict.fromkeys(KINDS, 0.0)
    for tid, (kind, cpu) in threads().items():
        before = mark.get(tid)
        used[kind] += cpu - (before[1] if before is not None and before[0] == kind else 0.0)
    return used
