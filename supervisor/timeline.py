"""The shared maps over time: a snapshot every ``supervisor.snapshot_period_s`` sim seconds.

Each snapshot is also published on ``supervisor/maps`` (MapsSnapshot) for live viewers.
Snapshots are copies taken after a tick is closed (its SUPERVISOR_DONE is out), so they
sit outside the tick's critical path and change no result. At the end (and after the last
tick) they are written to ``maps_timeline.npz``: ``tick`` (K,), ``sim_time_s`` (K,), and
``P V B C`` plus ``visits`` (= C, visit counts) and ``covered`` (= V, the covered mask),
each (K, n, n); the last snapshot is the run's end state, equal to ``maps.npz``.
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

TIMELINE = "maps_timeline.npz"
MAPS = ("P", "V", "B", "C")


class MapTimeline:
    """Snapshots of the judge's maps at fixed sim-time intervals."""

    def __init__(self, cfg: Config, node: Node, keys: Keys) -> None:
        self.period_s = cfg.clock.period_s
        self.every = max(1, round(cfg.supervisor.snapshot_period_s / cfg.clock.period_s))
        self.cells = cfg.supervisor.grid_cells
        self.ticks: list[int] = []
        self.maps: dict[str, list[np.ndarray]] = {k: [] for k in MAPS}
        # Live viewers get each snapshot too (never counted: no digest, no result sees it).
        self.pub = node.publisher(keys.maps())

    def after_tick(self, tick: int, judge: Judge) -> None:
        """``tick`` ticks are done: snapshot the maps if a period has passed."""
        if tick % self.every == 0:
            self._take(tick, judge)

    def _take(self, tick: int, judge: Judge) -> None:
        state = judge.maps_state()
        self.ticks.append(tick)
        for k in MAPS:
            self.maps[k].append(np.array(state[k], copy=True))
        put(self.pub, "", MapsSnapshot.of(tick, tick * self.period_s, {
            **state, "visits": state["C"], "covered": state["V"]}))

    def state(self) -> dict[str, Any]:
        """Plain arrays, for the supervisor's checkpoint (dtypes as the maps': P float64,
        V and B bool, C int64)."""
        empty = {"P": np.float64, "V": np.bool_, "B": np.bool_, "C": np.int64}
        return {"ticks": np.asarray(self.ticks, dtype=np.int64),
                **{k: np.stack(v) if v else np.zeros((0, self.cells, self.cells), empty[k])
                   for k, v in self.maps.items()}}

    def restore(self, state: dict[str, Any]) -> None:
        """Take back the snapshots of a checkpoint."""
        self.ticks = [int(t) for t in state["ticks"]]
        self.maps = {k: list(np.asarray(state[k])) for k in MAPS}

    def save(self, out: Path, tick: int, judge: Judge) -> Path:
        """Write ``maps_timeline.npz``, ending with the state after ``tick`` ticks."""
        while self.ticks and self.ticks[-1] > tick:  # a replay may have run ahead
            self.ticks.pop()
            for v in self.maps.values():
                v.pop()
        if not self.ticks or self.ticks[-1] != tick:
            self._take(tick, judge)
        arrays: dict[str, Any] = {k: np.stack(v) for k, v in self.maps.items()}
        ticks = np.asarray(self.ticks, dtype=np.int64)
        tmp = out / (TIMELINE + ".tmp.npz")
        np.savez_compressed(tmp, tick=ticks, sim_time_s=ticks * self.period_s, **arrays,
                            visits=arrays["C"], covered=arrays["V"])
        tmp.replace(out / TIMELINE)
        return out / TIMELINE
