"""The launcher's failure paths (rant/launch/launcher.py) with real child processes: a
child that fails to start, and the supervisor restart limit."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from runtime_helpers import finish, observed_launch, pid_alive, pids, results

from rant.core.config import load_config
from rant.launch.launcher import LaunchError, launch, resolve

pytestmark = pytest.mark.slow


def test_a_child_that_fails_to_start_raises_launch_error_naming_it(tmp_path: Path) -> None:
    """Agent 0 cannot open its session (its Zenoh file is missing): launch() raises
    LaunchError naming agent-0 and its log, still writes results.json, and leaves no child
    running."""
    zconf = tmp_path / "zenoh"
    zconf.mkdir()
    for role in ("world", "supervisor", "observer", "agent-1"):  # not agent-0
        (zconf / f"{role}.json5").write_text("{}")
    out = tmp_path / "run"
    cfg = resolve(load_config(overrides=[
        "run.robots=2", 'run.run_id="nostart"', f'run.out="{out}"', "run.duration_s=600.0",
        f'transport.zenoh_config="{zconf}/{{role}}.json5"']))
    with pytest.raises(LaunchError, match=r"agent-0 failed to start \(exit code 1\)") as exc:
        launch(cfg, quiet=True)
    assert str(out / "logs" / "agent-0.log") in str(exc.value)
    assert "No such file" in (out / "logs" / "agent-0.log").read_text()  # says why
    res = results(out)
    assert res["stop_reason"] == "interrupted" and "agent-0" in res["error"]
    children = pids(out)
    assert set(children) == {"world", "supervisor", "agent-0", "agent-1"}
    assert not [n for n, pid in children.items() if pid_alive(pid)]


@pytest.mark.parametrize("limit", [0, 1])
def test_the_supervisor_restart_limit_is_honoured(tmp_path: Path, limit: int) -> None:
    """With faults.supervisor_restarts = L the launcher restarts a killed supervisor L
    times; the next death ends the run with an error naming the supervisor."""
    with observed_launch(tmp_path, f"svlimit{limit}", 1, "--duration", "600", "--set",
                         f"faults.supervisor_restarts={limit}") as (obs, proc):
        obs.wait_tick(30, timeout=60)
        killed = []
        for k in range(limit + 1):
            if k:
                obs.wait_alive("supervisor/0", True, timeout=60)  # the restarted one
            killed.append(pids(tmp_path)["supervisor"])
            os.kill(killed[-1], signal.SIGKILL)
            obs.wait_alive("supervisor/0", False, timeout=30)
        code = finish(proc, timeout=60)
        children = pids(tmp_path)
    assert code == 1
    assert len(set(killed)) == limit + 1  # every kill hit a new incarnation
    res = results(tmp_path)
    assert "supervisor died (exit code -9)" in res["error"]
    assert res["stop_reason"] == "interrupted"
    assert [r["exit_code"] for r in res["supervisor_restarts"]] == [-9] * limit
    assert "supervisor died" in (tmp_path / "launch.log").read_text()
    assert not [n for n, pid in children.items() if pid_alive(pid)]
    assert json.loads((tmp_path / "proc" / "world.json").read_text())["stop_reason"] == (
        "interrupted")


def test_a_child_exit_wakes_the_watch_loop_at_once(tmp_path: Path) -> None:
    """ring_on_exit puts an EXITED item into the watcher's inbox when the child ends (the
    loop then looks at once, not a launcher_poll_s later): none while it runs."""
    import queue
    import subprocess
    import sys
    import types

    from rant.launch.launcher import EXITED, Child, ring_on_exit

    node = types.SimpleNamespace(inbox=queue.Queue())
    proc = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                            stdin=subprocess.PIPE)
    ring_on_exit(Child("world", proc, tmp_path / "log"), node)
    with pytest.raises(queue.Empty):
        node.inbox.get(timeout=0.3)  # it runs: nothing rings
    assert proc.stdin is not None
    proc.stdin.close()  # now it ends
    item = node.inbox.get(timeout=30)
    assert (item.topic, item.key) == (EXITED, "world")
    assert proc.wait(timeout=30) == 0
