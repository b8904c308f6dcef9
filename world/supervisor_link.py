"""The world's watch on the supervisor: loss, the wait for a restart, and the resync.

When the supervisor's liveliness token goes mid-run the world keeps its tick open and
waits up to ``faults.supervisor_restart_timeout_s`` for a new one. When the new one says
READY, the world sends it a RESYNC on the world's own key: the tick in progress, its live
set and the agents' commands of it so far (and again whenever another command of that tick
comes), so the agents' keys keep their single writer.
"""

from __future__ import annotations

import logging
from typing import Any

from rant.core.config import Config
from rant.core.messages import Resync
from rant.net.barrier import Barrier
from rant.net.radio import put
from rant.net.transport import Deadline

log = logging.getLogger("rant.world")


class SupervisorLostError(RuntimeError):
    """The supervisor's liveliness token vanished mid-run and no new one came in time."""


class SupervisorWatch:
    """What the world knows of the supervisor and what it owes a restarted one."""

    def __init__(self, cfg: Config, pub_resync: Any) -> None:
        self.timeout_s = cfg.faults.supervisor_restart_timeout_s
        self.pub = pub_resync
        self.ready = False
        self.alive = True
        self.need_resync = False
        self.resync_tick = -1
        self.deadline: Deadline | None = None
        self.events: list[dict[str, Any]] = []

    def on_token(self, alive: bool, tick: int, running: bool) -> None:
        """The supervisor's liveliness changed; mid-run a loss opens the wait for a restart."""
        self.alive = alive
        if not alive and running:
            self.need_resync = True
            self.events.append({"event": "lost", "tick": tick})
            self.deadline = Deadline(self.timeout_s)
            log.warning("supervisor lost at tick %d; waiting for a restart", tick)

    def on_ready(self, barrier: Barrier | None) -> None:
        """The supervisor said READY; a restarted one gets the tick in progress."""
        self.ready = True
        if self.need_resync and barrier is not None:
            self.need_resync = False
            self.events.append({"event": "rejoined", "tick": barrier.tick})
            log.warning("supervisor rejoined at tick %d", barrier.tick)
            self.resend(barrier)

    def on_cmd(self, barrier: Barrier) -> None:
        """A command of the tick came in: a new supervisor may have missed it."""
        if self.resync_tick == barrier.tick:
            self.resend(barrier)

    def resend(self, barrier: Barrier) -> None:
        """RESYNC the tick in progress (idempotent at the supervisor)."""
        self.resync_tick = barrier.tick
        put(self.pub, "", Resync(tick=barrier.tick, live=sorted(barrier.expected or ()),
                                 cmds=[barrier.raw[r] for r in sorted(barrier.raw)]))

    def stalled(self, barrier: Barrier) -> None:
        """The tick stalled: after a restart, re-send it (the new supervisor may have
        subscribed after it went out)."""
        if self.events and self.alive and barrier.done is None:
            self.resend(barrier)

    def check(self, barrier: Barrier) -> None:
        """Raise if the supervisor is gone and did not come back within the timeout."""
        if (not self.alive and barrier.done is None and self.deadline is not None
                and self.deadline.expired()):
            raise SupervisorLostError(f"supervisor lost at tick {barrier.tick} and not back "
                                      f"within {self.timeout_s} s")
