"""The launcher's watch on a supervisor that is alive but silent (issue 16).

Past ``faults.stall_timeout_s`` a silent supervisor is handled as dead by the world; the
launcher replaces it while it still lives (``rant.launch.launcher._watch``), and the old
process steps aside if it ever resumes (``supervisor.generation``). This module decides
when: the supervisor's liveliness token gone, its process still there and stopped.
"""

from __future__ import annotations

import time
from pathlib import Path


def stopped(pid: int) -> bool:
    """True if process ``pid`` is stopped (SIGSTOP, a debugger: state T or t in /proc).

    A token that goes while its process lives is one whose Zenoh threads stopped too: a
    process hung in Python keeps its links (Zenoh's own threads send the keep-alives), so
    a stopped process is the one that matters. Asking also rules out a token event that
    was another process's: every supervisor holds the same key, and a stale one that
    relinks and leaves sends a DELETE its running replacement must not be blamed for.
    Without /proc (not Linux) the token alone decides.
    """
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] in ("T", "t")
    except FileNotFoundError:
        return not Path("/proc/self/stat").exists()
    except (OSError, IndexError):
        return False


class Silence:
    """The launcher's view of the supervisor's liveliness token: gone, and for how long.

    A token that goes while its process lives on for ``faults.kill_grace_s`` more is a
    silent process (paused, hung), not one that is ending; after the run's STOP a token
    going is the supervisor's clean exit and never counts. Only a token seen since the
    current supervisor was started can go (a dead predecessor's late DELETE is not its).
    """

    def __init__(self, grace_s: float) -> None:
        self.grace_s = grace_s
        self.gone_at: float | None = None
        self.seen = False
        self.stopping = False

    def on(self, topic: str, alive: bool) -> None:
        """A token change (``alive``) or the run's STOP (``stop``)."""
        if topic == "stop":
            self.stopping = True
        elif alive:
            self.seen, self.gone_at = True, None
        elif self.seen and self.gone_at is None:
            self.gone_at = time.monotonic()

    def past(self) -> bool:
        """True once the token has been gone ``grace_s`` with no STOP."""
        return (not self.stopping and self.gone_at is not None
                and time.monotonic() - self.gone_at >= self.grace_s)

    def clear(self) -> None:
        """A new supervisor was started: wait for its token anew."""
        self.gone_at, self.seen = None, False
