"""Which supervisor is the run's: a generation number in the run folder (issue 16).

A supervisor paused past ``faults.stall_timeout_s`` is handled as dead and replaced (the
launcher starts one with ``--resume`` while the old process is still paused). When the
old one resumes it must step aside: not publish, not journal, not snapshot, not write its
outputs. Every supervisor claims the next generation when it starts
(``RUN/supervisor_generation``, written atomically); a process that finds a higher
number there than its own has been superseded.

Reading a file on every message would cost a system call a sample, so the check runs only
after a gap: only a process whose own clock jumped (it was stopped, swapped out, starved)
can have been replaced, because replacement needs silence of at least
``faults.stall_timeout_s``. :class:`StaleGuard` is asked at every step (each sample, each
tick, each write); it looks at the file only when more than half the stall timeout went
by since the last step. The replacement waits for the old process's listener to close
before it loads the checkpoint (``wait_for_listeners``), so the state it resumes from is
the last the old process wrote.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path

from rant.core.files import write_atomic
from rant.net.topology import bind_error

log = logging.getLogger("rant.supervisor")
FILE = "supervisor_generation"
EXIT_SUPERSEDED = 5  # exit code of a supervisor that stepped aside for a newer one


class SupersededError(RuntimeError):
    """A newer supervisor has taken over the run: this one must step aside."""


def current(run_dir: Path) -> int:
    """The generation in ``run_dir`` (0: none claimed yet, or an unreadable file)."""
    try:
        return int((run_dir / FILE).read_text().strip() or 0)
    except (OSError, ValueError):
        return 0


def claim(run_dir: Path) -> int:
    """Claim the next generation for this process (one supervisor starts at a time)."""
    generation = current(run_dir) + 1
    write_atomic(run_dir / FILE, f"{generation}\n")
    return generation


class StaleGuard:
    """Says whether this process is still the run's supervisor, cheaply (see the module)."""

    def __init__(self, run_dir: Path, generation: int, stall_timeout_s: float) -> None:
        self.run_dir, self.generation = run_dir, generation
        self.gap_s = stall_timeout_s / 2  # less than any silence that gets a process replaced
        self.seen = time.monotonic()

    def superseded(self) -> bool:
        """True if a newer supervisor has claimed the run (reads the file)."""
        return current(self.run_dir) > self.generation

    def step(self) -> None:
        """Note a step; after a gap, raise :class:`SupersededError` if replaced meanwhile."""
        now = time.monotonic()
        gap, self.seen = now - self.seen, now
        if gap > self.gap_s and self.superseded():
            raise SupersededError(
                f"generation {self.generation} was silent {gap:.1f} s and the run now has "
                f"supervisor generation {current(self.run_dir)}: stepping aside")


def wait_for_listeners(listen: Sequence[str], timeout_s: float, poll_s: float) -> None:
    """Block until every ``listen`` endpoint can be bound: the supervisor this one replaces
    may still hold the port, paused, until it resumes and steps aside. A port has no event
    to wait on, so it is polled every ``poll_s``; TimeoutError after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    said = False
    while busy := [ep for ep in listen if bind_error(ep) is not None]:
        if time.monotonic() >= end:
            raise TimeoutError(f"{', '.join(busy)} still taken after {timeout_s:g} s (the "
                               "supervisor replaced never stepped aside); the world gives up")
        if not said:
            log.warning("waiting for %s (held by the supervisor this one replaces, which "
                        "steps aside when it resumes)", ", ".join(busy))
            said = True
        time.sleep(poll_s)
