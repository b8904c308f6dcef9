"""The one-process deployment: every role on one Zenoh session, stepped by one thread.

Its results must equal the paper's multi-process runtime for the same config and seed,
radio loss included: the same keys, messages, streams and digests, only no sockets.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rant.analysis.mission import run_mission
from rant.core.config import load_config
from rant.launch.launcher import resolve

COMMON = ("run.robots=4", "run.duration_s=30.0", "run.seed=5", 'run.weather="rain"',
          "weather.rain.radio_loss=0.4")


def _run(out: Path, *extra: str) -> dict:
    cfg = resolve(load_config(overrides=[f'run.out="{out}"', *COMMON, *extra]))
    return run_mission(cfg, quiet=True)


@pytest.mark.slow
def test_one_process_equals_processes_in_rain_with_radio_loss(tmp_path: Path) -> None:
    procs = _run(tmp_path / "procs")
    one = _run(tmp_path / "one", 'run.deployment="one-process"')
    hosted = _run(tmp_path / "hosted", 'run.deployment="one-process"',
                  "run.agents_per_process=2")
    assert procs["stop_reason"] == "time_limit" and procs["ticks"] == 938
    assert procs["messages"]["dropped"] > 0  # the radio really lost messages
    for other in (one, hosted):
        for key in ("metrics", "localisation", "hotspots_found", "ticks", "robots_lost"):
            assert other[key] == procs[key], key
        assert other["messages"] == procs["messages"]
        assert other["digests"] == procs["digests"]
    # One child ran the whole mission: no world, supervisor or agent process of its own.
    assert not (tmp_path / "one" / "logs" / "world.log").exists()
    assert (tmp_path / "one" / "logs" / "mission.log").exists()
