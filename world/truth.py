"""The world's record of true poses: kept per tick, journaled, published, saved.

Truth goes to the evaluator and the recorder only (``truth/all``), never to agents. The
journal (world.journal) makes a killed world's trajectories recoverable.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rant.core.config import Config
from rant.core.messages import Truth
from rant.net.radio import put
from rant.net.transport import Node
from world.journal import JOURNAL, TruthJournal, write_npz


class TruthRecorder:
    """True poses of every robot at every tick (NaN while a robot is not in the run)."""

    def __init__(self, cfg: Config, node: Node, key: str, total_ticks: int) -> None:
        self.period = cfg.world.truth_period_ticks
        self.poses = np.full((3, cfg.run.robots, total_ticks), np.nan)
        self.pub = node.publisher(key)
        self.listened = node.matching(self.pub)
        self.journal: TruthJournal | None = None

    def open_journal(self, out: Path, robots: int) -> None:
        """Journal every tick to ``out`` so a crash loses nothing."""
        self.journal = TruthJournal(out / JOURNAL, robots)

    def record(self, tick: int, live: list[int], poses: list[tuple[float, float, float]]) -> None:
        """Keep, journal and (every ``truth_period_ticks``) publish the live robots' poses."""
        p = self.poses
        for r, (x, y, theta) in zip(live, poses, strict=True):
            p[0, r, tick] = x  # scalar stores: a tuple into a strided slice costs numpy an
            p[1, r, tick] = y  # array conversion a robot a tick
            p[2, r, tick] = theta
        if self.journal is not None:
            self.journal.append(tick, self.poses[:, :, tick])
        # Only the live viewer listens (rant.analysis.live): with nobody matched, a headless
        # run or a sweep skips building and encoding a message no one would get.
        if tick % self.period == 0 and self.listened.matching:
            put(self.pub, "", Truth(tick=tick, robots=live, x=[p[0] for p in poses],
                                    y=[p[1] for p in poses], theta=[p[2] for p in poses]))

    def save(self, out: Path, ticks: int) -> None:
        """Write ``trajectories_true.npz`` for the ticks run and drop the journal."""
        p = self.poses
        write_npz(out, {"ticks": np.arange(ticks), "x": p[0, :, :ticks],
                        "y": p[1, :, :ticks], "theta": p[2, :, :ticks]})
        if self.journal is not None:
            self.journal.close(cut_tail=False)  # removed next: nothing to tidy
            self.journal.path.unlink(missing_ok=True)

    def abandon(self) -> None:
        """Close the journal and write nothing: the run folder is another's now (a stale
        world resumed after the run was finished, rant.net.lifecycle.sealed_since)."""
        if self.journal is not None:
            self.journal.close(cut_tail=False)  # not even the unwritten tail is cut
            self.journal = None
