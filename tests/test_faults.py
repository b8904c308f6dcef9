"""Faults the runtime survives: agents killed and restarted, the world dying."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from runtime_helpers import ROOT, finish, observed_launch, pid_alive, pids, results

pytestmark = pytest.mark.slow


def _start_agent(run: Path, robot: int, observer: str) -> subprocess.Popen[bytes]:
    ep = json.loads((run / "endpoints.json").read_text())
    log = open(run / f"restart-agent-{robot}.log", "wb")  # noqa: SIM115 - child owns it
    return subprocess.Popen(
        [sys.executable, "-m", "agent", "--robot-id", str(robot), "--config",
         str(run / "config.toml"), "--connect", ep["world"], "--connect", ep["supervisor"],
         "--connect", observer],
        cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def test_killed_agent_restarts_and_rejoins(tmp_path: Path) -> None:
    with observed_launch(tmp_path, "rejoin1", 3, "--duration", "60") as (obs, proc):
        obs.wait_tick(150, timeout=60)
        os.kill(pids(tmp_path)["agent-1"], signal.SIGKILL)
        obs.wait_alive("agent/1", False, timeout=30)
        killed_at = obs.tick
        again = _start_agent(tmp_path, 1, obs.endpoint)
        obs.wait_alive("agent/1", True, timeout=60)
        assert finish(proc, timeout=120) == 0
        assert again.wait(timeout=30) == 0
    res = results(tmp_path)
    assert res["stop_reason"] in ("time_limit", "all_hotspots")
    lost = [x for x in res["robots_lost"] if x["robot"] == 1]
    joined = [x["tick"] for x in res["robots_joined"] if x["robot"] == 1]
    assert len(lost) == 1 and lost[0]["tick"] >= 150
    assert joined[0] == 0 and len(joined) == 2 and joined[1] > lost[0]["tick"] >= killed_at - 50
    st = json.loads((tmp_path / "proc" / "agent-1.json").read_text())  # the new incarnation
    assert st["first_tick"] == joined[1]
    assert st["ticks_handled"] == res["ticks"] - joined[1]
    # The restarted filter initialised from GPS and localised again (telemetry after rejoin).
    assert res["localisation"]["per_robot"]["1"]["max_m"] < 0.5


def test_world_dying_ends_the_run_cleanly_with_results(tmp_path: Path) -> None:
    with observed_launch(tmp_path, "wdie1", 3, "--duration", "600") as (obs, proc):
        obs.wait_tick(200, timeout=60)
        children = pids(tmp_path)
        os.kill(children["world"], signal.SIGKILL)
        code = finish(proc, timeout=60)
    assert code == 1
    assert not [n for n, pid in children.items() if pid_alive(pid)]
    res = results(tmp_path)
    assert res["stop_reason"] == "interrupted"
    assert "world" in res["error"]
    # Supervisor and agents wrote their outputs; the world's truth came from its journal.
    assert (tmp_path / "maps.npz").exists() and (tmp_path / "trajectories_true.npz").exists()
    assert res["metrics"]["samples"] > 0
    assert res["localisation"]["mae_m"] is not None


def test_killed_supervisor_resumes_from_checkpoint_without_losing_samples(tmp_path: Path) -> None:
    import numpy as np

    from rant.analysis.mission import run_mission
    from rant.core.config import load_config
    from rant.launch.launcher import resolve

    common = ("run.robots=3", "run.duration_s=40.0", "run.seed=4", "faults.checkpoint_period_s=2.0")
    # The reference: the same run without a fault.
    ref = run_mission(resolve(load_config(overrides=[f'run.out="{tmp_path / "ref"}"', *common])),
                      quiet=True)
    run = tmp_path / "fault"
    with observed_launch(run, "svkill1", 3, "--duration", "40", "--seed", "4", "--set",
                         "faults.checkpoint_period_s=2.0") as (obs, proc):
        obs.wait_tick(400, timeout=60)  # past the first checkpoints (every 62 ticks)
        os.kill(pids(run)["supervisor"], signal.SIGKILL)
        assert finish(proc, timeout=120) == 0
    res = results(run)
    assert res["stop_reason"] in ("time_limit", "all_hotspots")
    assert len(res["supervisor_restarts"]) == 1
    events = [e["event"] for e in res["supervisor_events"]]
    assert events == ["lost", "rejoined"]
    resumed = res["supervisor_resumed"]
    assert resumed["from_tick"] > 0 and resumed["replayed_ticks"] >= 0
    lost_at = res["supervisor_events"][0]["tick"]
    assert lost_at >= 400
    # The run is the reference run up to the kill: trajectories agree until then.
    with np.load(run / "trajectories_true.npz") as a, \
            np.load(tmp_path / "ref" / "trajectories_true.npz") as b:
        assert np.array_equal(a["x"][:, :lost_at], b["x"][:, :lost_at])
    assert ref["ticks"] == res["ticks"]
    # Radio messages sent into the outage are the only ones that can be lost; when none
    # were, the restart is invisible: every sample, every map cell, every digest equal.
    in_outage = res["messages"]["lost_in_transit"]
    assert res["metrics"]["samples"] >= ref["metrics"]["samples"] - in_outage
    if in_outage == 0:
        for key in ("metrics", "localisation", "hotspots_found", "time_to_stop_all_s"):
            assert res[key] == ref[key]
        assert res["digests"]["supervisor"] == ref["digests"]["supervisor"]
