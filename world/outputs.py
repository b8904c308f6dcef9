"""The agents' outputs at the end of the run: collected into the world's run folder, and an
account of whose never came and why (``agent_outputs`` in ``proc/world.json``, which
``results.json`` reports).

The world serves ``outputs/*`` all run long (an agent that ends early sends then); after
STOP it keeps serving while any agent that is still alive owes its outputs, at most
``faults.outputs_timeout_s`` (the protocol: rant.net.outputs). A robot whose process is
gone without having sent them is not waited for: its outputs went with it.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

from rant.core.config import Config
from rant.core.keys import Keys
from rant.net.outputs import Collector
from rant.net.roster import Roster
from rant.net.transport import Node


class OutputsDesk:
    """The world's collector of its agents' outputs, and the account it gives of them."""

    def __init__(self, cfg: Config, node: Node, keys: Keys, out: Path) -> None:
        self.robots = cfg.run.robots
        self.timeout_s = cfg.faults.outputs_timeout_s
        self.out = out
        self.collector = Collector(node.session, keys, self.robots, out,
                                   cfg.transport.outputs_max_bytes)
        self.interrupted = False  # the world was stopped while it still waited
        self.poll_s = cfg.clock.outputs_poll_s
        self.next_look = 0.0
        self.stop_at: float | None = None  # time.monotonic() the world began to wait (STOP)

    def serve(self) -> None:
        """Answer the offers and chunks waiting now (polled from the world's timers)."""
        self.collector.serve()

    def look(self) -> None:
        """:meth:`serve` at most every ``clock.outputs_poll_s``: the world's idle runs after
        every sample, and an empty channel costs 2 us a look (measured), for offers that
        come once per agent, mostly after STOP."""
        now = time.monotonic()
        if now >= self.next_look:
            self.next_look = now + self.poll_s
            self.collector.serve()

    def owed(self, alive: set[int]) -> list[int]:
        """Robots whose process is alive and whose outputs have not come yet."""
        return sorted(r for r in alive if r not in self.collector.settled
                      and 0 <= r < self.robots)

    def note_local(self, robots: Iterable[int]) -> None:
        """Robots that wrote into this very folder from this process (one-process
        deployment): theirs are in the folder if their stats file is."""
        for r in robots:
            if r not in self.collector.settled and (
                    self.out / "proc" / f"agent-{r}.json").is_file():
                self.collector.settled[r] = {"status": "local"}

    def account(self, roster: Roster, alive: set[int], tick: int) -> dict[str, dict[str, object]]:
        """Robot id (text) -> what came of its outputs: ``received`` (over Zenoh, written
        here), ``local`` (already here), or ``missing`` with the reason in words."""
        lost_at = {e["robot"]: e["tick"] for e in roster.lost}
        out: dict[str, dict[str, object]] = {}
        for r in range(self.robots):
            done = self.collector.settled.get(r)
            if done is not None and done.get("status") != "refused":
                out[str(r)] = dict(done)
                at = self.collector.settled_at.get(r)
                if at is not None and self.stop_at is not None:
                    out[str(r)]["after_stop_s"] = round(at - self.stop_at, 4)  # wall, < 0: mid-run
                continue
            out[str(r)] = {"status": "missing", "reason": self._why(
                r, done, roster, alive, lost_at.get(r), tick)}
        return out

    def _why(self, r: int, done: dict[str, object] | None, roster: Roster, alive: set[int],
             lost_tick: int | None, tick: int) -> str:
        t = self.collector.transfers.get(r)
        partway = (f" ({len(t.parts)} of {t.offer.chunks} chunks had come)" if t is not None
                   else "")
        if done is not None:
            return f"refused by the world: {done.get('reason')}"
        if r not in roster.ever_joined:
            return f"agent {r} never joined the run"
        if r in alive:
            if self.interrupted:
                return (f"the world was stopped while it waited for agent {r}'s outputs"
                        f"{partway}")
            return (f"agent {r} was still running but its outputs did not come within "
                    f"faults.outputs_timeout_s = {self.timeout_s:g} s of STOP{partway} "
                    "(stalled, or its link too slow: raise faults.outputs_timeout_s)")
        if t is not None:
            return f"agent {r}'s process ended during the transfer{partway}"
        if r not in roster.live and lost_tick is not None:
            return (f"agent {r}'s process was lost at tick {lost_tick} and never came back "
                    "(killed, crashed, or cut off): its outputs went with it")
        return (f"agent {r}'s process ended at tick {tick} without sending its outputs "
                "(killed, or it could not reach the world)")

    def close(self) -> None:
        """Stop serving."""
        self.collector.close()
