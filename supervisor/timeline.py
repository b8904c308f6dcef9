"""The shared maps over time: a snapshot every ``supervisor.snapshot_period_s`` sim seconds.

Each snapshot is also published on ``supervisor/maps`` (MapsSnapshot) for live viewers.
Snapshots are copies taken after a tick is closed (its SUPERVISOR_DONE is out), so they
sit outside the tick's critical path and change no result. At the end (and after the last
tick) they are written to ``maps_timeline.npz``: ``tick`` (K,), ``sim_time_s`` (K,), and
``P V B C`` plus ``visits`` (= C, visit counts) and ``covered`` (= V, the covered mask),
each (K, n, n); the last snapshot is the run's end state, equal to ``maps.npz``.

In the supervisor process the snapshots go to ``maps_timeline.bin`` in the run folder as
they are taken (supervisor.spill: a long run's snapshots would otherwise grow its memory,
45 KB each at 50 x 50 cells, and every checkpoint), and a checkpoint keeps their ticks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rant.core.config import Config
from rant.core.contract import Judge
from rant.core.keys import Keys
from rant.core.messages import MapsSnapshot
from rant.net.radio import put
from rant.net.transport import Node
from supervisor.spill import RecordLog

TIMELINE = "maps_timeline.npz"
MAPS_LOG = "maps_timeline.bin"  # the snapshots while the run goes on (supervisor.spill)
MAPS = ("P", "V", "B", "C")
DTYPES = {"P": "<f8", "V": "?", "B": "?", "C": "<i8"}  # the maps' own (supervisor.maps)


class MapTimeline:
    """Snapshots of the judge's maps at fixed sim-time intervals."""

    def __init__(self, cfg: Config, node: Node, keys: Keys, spill: Path | None = None) -> None:
        """``spill``: the run folder for the snapshots' file; None keeps them in memory."""
        self.period_s = cfg.clock.period_s
        self.every = max(1, round(cfg.supervisor.snapshot_period_s / cfg.clock.period_s))
        self.cells = c = cfg.supervisor.grid_cells
        self.ticks: list[int] = []
        self.spill = spill
        self.log = RecordLog(spill / MAPS_LOG if spill else None,
                             np.dtype([(k, DTYPES[k], (c, c)) for k in MAPS]))
        # Live viewers get each snapshot too (never counted: no digest, no result sees it).
        self.pub = node.publisher(keys.maps())

    def after_tick(self, tick: int, judge: Judge) -> None:
        """``tick`` ticks are done: snapshot the maps if a period has passed."""
        if tick % self.every == 0:
            self._take(tick, judge)

    def _take(self, tick: int, judge: Judge) -> None:
        state = judge.maps_state()
        self.ticks.append(tick)
        rec = np.zeros(1, dtype=self.log.dtype)
        for k in MAPS:
            rec[k][0] = state[k]
        self.log.append(rec)
        put(self.pub, "", MapsSnapshot.of(tick, tick * self.period_s, {
            **state, "visits": state["C"], "covered": state["V"]}))

    def maps(self) -> dict[str, np.ndarray]:
        """Every snapshot so far, (K, n, n) per map (dtypes as the maps': P float64, V and B
        bool, C int64)."""
        recs = self.log.array()
        return {k: np.ascontiguousarray(recs[k]) for k in MAPS}

    def state(self) -> dict[str, Any]:
        """Plain arrays, for the supervisor's checkpoint: the ticks, and the maps unless
        they are in the run folder's file (then its first len(ticks) records are theirs)."""
        ticks = np.asarray(self.ticks, dtype=np.int64)
        if self.spill is not None:
            self.log.count()  # flushed: the file holds what the checkpoint counts
            return {"ticks": ticks}
        return {"ticks": ticks, **self.maps()}

    def restore(self, state: dict[str, Any]) -> None:
        """Take back the snapshots of a checkpoint (StateError if the file lacks some)."""
        ticks = [int(t) for t in state["ticks"]]
        if "P" in state:
            recs = np.zeros(len(ticks), dtype=self.log.dtype)
            for k in MAPS:
                recs[k] = np.asarray(state[k])
            if self.log.spilled:
                self.log = RecordLog(self.log.path, self.log.dtype)  # emptied at append
            else:
                self.log = RecordLog(None, self.log.dtype)
            self.log.append(recs)
        else:
            self.log.truncate(len(ticks))
        self.ticks = ticks

    def save(self, out: Path, tick: int, judge: Judge) -> Path:
        """Write ``maps_timeline.npz``, ending with the state after ``tick`` ticks."""
        while self.ticks and self.ticks[-1] > tick:  # a replay may have run ahead
            self.ticks.pop()
            self.log.truncate(len(self.ticks))
        if not self.ticks or self.ticks[-1] != tick:
            self._take(tick, judge)
        arrays: dict[str, Any] = self.maps()
        ticks = np.asarray(self.ticks, dtype=np.int64)
        tmp = out / (TIMELINE + ".tmp.npz")
        np.savez_compressed(tmp, tick=ticks, sim_time_s=ticks * self.period_s, **arrays,
                            visits=arrays["C"], covered=arrays["V"])
        tmp.replace(out / TIMELINE)
        return out / TIMELINE
