"""Read a .rrd back with rerun's own reader, for the recording tests (post hoc and live)."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rerun.chunk import RrdReader


@dataclass
class Entity:
    """What one entity path holds across its chunks."""

    static: bool = False
    archetypes: set[str] = field(default_factory=set)
    rows: int = 0
    ticks: list[int] = field(default_factory=list)
    sim_time_s: list[float] = field(default_factory=list)
    columns: dict[str, list[Any]] = field(default_factory=dict)  # "Arch:field" -> values
    column_ticks: dict[str, list[int | None]] = field(default_factory=dict)

    def at(self, column: str, tick: int) -> Any:
        """The value of ``column`` logged at ``tick`` (the last one if logged twice)."""
        hits = [v for v, t in zip(self.columns[column], self.column_ticks[column], strict=True)
                if t == tick]
        assert hits, f"nothing in {column} at tick {tick}"
        return hits[-1]


def read(path: Path) -> tuple[dict[str, Entity], list[str]]:
    """Entity path -> :class:`Entity` of the one recording in ``path``; and the display
    names of the views of its blueprint."""
    reader = RrdReader(path)
    (entry,) = reader.recordings()
    assert entry.application_id == "rant"
    out: dict[str, Entity] = {}
    for chunk in reader.stream(store=entry).to_chunks():
        batch = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, Entity())
        ent.static |= chunk.is_static
        ent.rows += chunk.num_rows
        names = batch.schema.names
        ticks = batch.column("tick").to_pylist() if "tick" in names else [None] * batch.num_rows
        if "tick" in names:
            ent.ticks += ticks
            ent.sim_time_s += [d.total_seconds() for d in batch.column("sim_time").to_pylist()]
        for name in names:
            if ":" in name and not name.startswith("rerun."):
                ent.archetypes.add(name.split(":")[0])
                ent.columns.setdefault(name, []).extend(batch.column(name).to_pylist())
                ent.column_ticks.setdefault(name, []).extend(ticks)
    views: list[str] = []
    for bp in reader.blueprints():
        for chunk in reader.stream(store=bp).to_chunks():
            batch = chunk.to_record_batch()
            for name in batch.schema.names:
                if name.endswith("display_name"):
                    views += [v[0] for v in batch.column(name).to_pylist() if v]
    return out, views


def verify(path: Path, config_home: Path) -> subprocess.CompletedProcess[str]:
    """``rerun rrd verify PATH`` with analytics kept off (a fresh XDG config folder)."""
    env = {**os.environ, "XDG_CONFIG_HOME": str(config_home), "RERUN_ANALYTICS": "0"}
    return subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)],
                          capture_output=True, text=True, env=env, timeout=120)
