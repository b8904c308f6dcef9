"""Faults the runtime survives: agents killed and restarted, the world dying."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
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
    # The run must outlast the new agent's start-up even on a loaded machine (an
    # interpreter's start took longer than the rest of a 60 s run there, twice on
    # 2026-12-17). Holding the world with SIGSTOP while the agent started made that sure,
    # but an agent that dials a stopped world can fail to link to it for the rest of the
    # run (seen twice in 21 runs: "world HELLO not heard" for 60 s). So the run is long
    # instead: 300 s simulated, with STOP_ALL out of reach, about 10 s of wall after the kill
    # on a quiet machine and proportionally more on a loaded one (the run slows with it).
    with observed_launch(tmp_path, "rejoin1", 3, "--duration", "300", "--set",
                         "supervisor.hotspots_to_stop=1000") as (obs, proc):
        obs.wait_tick(150, timeout=60)
        children = pids(tmp_path)
        os.kill(children["agent-1"], signal.SIGKILL)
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


FAULT_KEYS = ("wall_time_s", "supervisor_restarts", "supervisor_events", "supervisor_resumed",
              "git_commit", "rant_version")  # the last two: provenance, not results


def _telemetry_before(run: Path, tick: int) -> dict[str, np.ndarray]:
    """The supervisor's telemetry rows of ticks before ``tick``."""
    with np.load(run / "telemetry.npz") as z:
        keep = z["tick"] < tick
        return {k: z[k][keep] for k in ("robot", "tick", "x", "y", "theta", "mode", "neff")}


def test_killed_supervisor_resumes_from_checkpoint_without_losing_samples(tmp_path: Path) -> None:
    from rant.analysis.mission import run_mission
    from rant.core.config import load_config
    from rant.launch.launcher import resolve

    common = ("run.robots=3", "run.duration_s=40.0", "run.seed=4", "faults.checkpoint_period_s=2.0")
    cfg = resolve(load_config(overrides=[f'run.out="{tmp_path / "ref"}"', *common]))
    every = round(cfg.faults.checkpoint_period_s / cfg.clock.period_s)  # ticks per snapshot
    ref = run_mission(cfg, quiet=True)  # the reference: the same run without a fault
    run = tmp_path / "fault"
    with observed_launch(run, "svkill1", 3, "--duration", "40", "--seed", "4", "--set",
                         "faults.checkpoint_period_s=2.0") as (obs, proc):
        obs.wait_tick(400, timeout=60)  # past the first checkpoints (every 62 ticks)
        os.kill(pids(run)["supervisor"], signal.SIGKILL)
        assert finish(proc, timeout=120) == 0
    res = results(run)
    assert res["stop_reason"] in ("time_limit", "all_hotspots")
    assert len(res["supervisor_restarts"]) == 1
    (lost, rejoined) = res["supervisor_events"]
    assert (lost["event"], rejoined["event"]) == ("lost", "rejoined")
    lost_at = lost["tick"]
    assert lost_at >= 400
    assert rejoined["tick"] == lost_at  # without a supervisor the world cannot move on
    # Resumed from the last snapshot, the journal replayed tick by tick up to where the
    # dead process was: the tick the world waited on, or the one before it when the dead
    # process had answered that one but not journaled it.
    resumed = res["supervisor_resumed"]
    assert resumed["from_tick"] > 0 and resumed["from_tick"] % every == 0
    assert 0 <= resumed["replayed_ticks"] < every
    assert resumed["resumed_at_tick"] == resumed["from_tick"] + resumed["replayed_ticks"]
    assert lost_at - 1 <= resumed["resumed_at_tick"] <= lost_at
    # The run is the reference run up to the kill: trajectories agree until then, and
    # what the supervisor had received by then survived the crash exactly.
    with np.load(run / "trajectories_true.npz") as a, \
            np.load(tmp_path / "ref" / "trajectories_true.npz") as b:
        assert np.array_equal(a["x"][:, :lost_at], b["x"][:, :lost_at])
    before, ref_before = _telemetry_before(run, lost_at - 1), _telemetry_before(
        tmp_path / "ref", lost_at - 1)
    assert before["tick"].size > 0
    for k, v in ref_before.items():
        assert np.array_equal(before[k], v), k
    assert ref["ticks"] == res["ticks"]
    # Radio-up messages sent while no supervisor could hear them are the only ones that
    # can be lost (docs/runtime.md); only the supervisor counts them.
    in_outage = res["messages"]["lost_in_transit"]
    per = res["messages"]["per_process"]
    assert per["supervisor"]["lost_in_transit"] == in_outage
    assert all(p["lost_in_transit"] == 0 for n, p in per.items() if n != "supervisor")
    assert res["metrics"]["samples"] >= ref["metrics"]["samples"] - in_outage
    if in_outage == 0:
        # Nothing lost: the restart is invisible, results.json equals the reference's in
        # every key but those that record the fault (every digest, map and sample).
        for key in FAULT_KEYS:
            res.pop(key), ref.pop(key)
        assert res == ref
