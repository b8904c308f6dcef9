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


def run_with_timeline(cfg: Any, quiet: bool = True) -> dict[str, Any]:
    """A synthetic run folder with maps_timeline.npz, evaluated like a real run (so it has
    metrics_timeline.csv and its results match its maps)."""
    from rant.analysis.evaluate import evaluate_run

    out = Path(cfg.run.out)
    write_run(out, cfg.run.robots, cfg.run.seed, ticks=60, timeline_period=20)
    res = results_dict(cfg.run.robots, cfg.run.seed)
    res.update(evaluate_run(out))
    return res


def hang_when_ready(cfg: Any, quiet: bool = True) -> dict[str, Any]:
    """Say the run is going (a line into the FIFO ``RANT_TEST_READY`` names), then hang
    until the runner stops it: a test waits on the line, not on a guess of the time."""
    with open(os.environ["RANT_TEST_READY"], "w") as fifo:
        fifo.write(f"{cfg.run.seed}\n")
    threading.Event().wait()
    raise AssertionError("unreachable")
