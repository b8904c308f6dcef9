"""Live statistics for long runs: a process's tick and inbox depth over time, off the tick.

With ``clock.live_stats_s`` > 0 (wall seconds; 0, the default, is off) each process
appends one JSON line to ``RUN/live/<name>.jsonl`` that often: the wall time (epoch s, so
lines of several processes line up), its tick, and for each role it carries (one, or all
of them in the one-process deployment) the deepest inbox seen since the line before
(``Node.window_backlog``, then reset) and over the run (``Node.max_backlog``).
``benchmarks/soak.py`` reads these beside each process's RSS.

Nothing here touches a message, a random stream or a digest, and the loop pays one clock
read a pass only when it is on, so results are the same either way (tested). The
end-of-run ``proc/*.json`` stays the one record of the run; this file only shows its way.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from rant.net.transport import Node


class LiveStats:
    """Appends a line of tick and inbox depths every ``period_s`` wall seconds."""

    def __init__(self, path: Path, period_s: float, nodes: Mapping[str, Node],
                 tick: Callable[[], int]) -> None:
        """``nodes``: role name -> its Node; ``tick``: the process's current tick."""
        self.path, self.period_s, self.nodes, self.tick = path, period_s, dict(nodes), tick
        path.parent.mkdir(parents=True, exist_ok=True)
        self.due = 0.0  # time.monotonic() of the next line: the first pass writes one

    def poll(self, now: float) -> None:
        """Write a line if its period has passed (``now``: time.monotonic())."""
        if now >= self.due:
            self.write()
            self.due = now + self.period_s

    def write(self) -> None:
        """One line now: wall time, tick, each role's inbox depth since the last line."""
        line = {"wall": round(time.time(), 3), "tick": self.tick(),
                "inbox": {n: node.window_backlog for n, node in self.nodes.items()},
                "inbox_max": {n: node.max_backlog for n, node in self.nodes.items()}}
        for node in self.nodes.values():
            node.window_backlog = 0
        with self.path.open("a") as f:
            f.write(json.dumps(line) + "\n")


def live_stats(period_s: float, out: Path, name: str, nodes: Mapping[str, Node],
               tick: Callable[[], int]) -> LiveStats | None:
    """A :class:`LiveStats` writing ``out/live/<name>.jsonl``, or None when ``period_s``
    is 0 (off)."""
    if period_s <= 0:
        return None
    return LiveStats(out / "live" / f"{name}.jsonl", period_s, nodes, tick)
