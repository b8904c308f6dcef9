"""Load: a 100-robot run completes and no process's inbox grows without bound.

The lockstep protocol bounds every backlog by itself: no process can run more than one
tick ahead, so an inbox holds at most about one tick of messages. Publishers block
rather than drop (CongestionControl.BLOCK), because every counted message matters.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rant.analysis.mission import run_mission
from rant.core.config import load_config
from rant.launch.launcher import resolve

pytestmark = pytest.mark.slow


def test_hundred_robots_complete_with_bounded_backlog(tmp_path: Path) -> None:
    robots = 100
    cfg = resolve(load_config(overrides=[
        f'run.out="{tmp_path}"', f"run.robots={robots}", "run.duration_s=6.4",
        "run.agents_per_process=10", "clock.startup_timeout_s=300"]))
    res = run_mission(cfg, quiet=True)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == 200
    assert res["robots_lost"] == [] and len(res["robots_joined"]) == robots
    assert res["messages"]["lost_in_transit"] == 0
    facts = json.loads((tmp_path / "runtime.json").read_text())
    # One tick of traffic into the busiest inbox (the world's: a command per robot, plus
    # hellos and liveliness) is the bound; a backlog growing with time would blow past it.
    assert facts["max_inbox_backlog"] <= 3 * robots
