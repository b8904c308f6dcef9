"""Stand-ins for rant.analysis.mission.run_mission, imported by experiment workers in tests."""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

from synthetic_run import results_dict, write_run


def run(cfg: Any, quiet: bool = True) -> dict[str, Any]:
    """Write a synthetic run folder; seed 2 raises, seed 3 dies hard, seed 4 hangs."""
    if cfg.run.seed == 2:
        raise RuntimeError("simulated world crash")
    if cfg.run.seed == 3:
        os._exit(3)
    if cfg.run.seed == 4:
        threading.Event().wait()  # hangs until the runner's timeout kills the group
    res = results_dict(cfg.run.robots, cfg.run.seed)
    write_run(Path(cfg.run.out), cfg.run.robots, cfg.run.seed, ticks=50, results=res)
    return res
