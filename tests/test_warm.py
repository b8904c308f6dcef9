"""The sweep's fork server (rant.experiments.warm) and the forked mission
(rant.launch.forkspawn): same results as fresh interpreters, the same isolation (a crash,
a hang, a dead server, a vanished client), and no fork once a Zenoh runtime runs."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from runtime_helpers import ROOT, pid_alive

from rant.experiments import RunSpec, SubprocessExecutor, WarmExecutor, grid, run_specs
from rant.experiments.runner import RunError
from rant.experiments.warm import Server

TESTS = Path(__file__).parent
MACHINE_KEYS = ("wall_time_s",)  # results.json's one fact of the machine, not of the seed


@pytest.fixture
def tests_on_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Workers (and the servers that fork them) import the fake missions from tests/."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")]))


def _comparable(res: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in res.items() if k not in MACHINE_KEYS}


@pytest.mark.slow
def test_a_warm_run_equals_a_cold_one_and_its_mission_is_forked(tmp_path: Path) -> None:
    """Real one-process missions (4 robots, rain, 30 % radio loss), two seeds in a row on
    one server: results.json equal to the cold worker's, bit for bit but for the machine's
    facts, and the mission child forked (runtime.json) where the cold one was exec'd."""
    over = ("run.robots=4", "run.duration_s=12", 'run.weather="rain"',
            "weather.rain.radio_loss=0.3", 'run.deployment="one-process"')
    specs = [RunSpec("warm", "c", 0, s, f"s{s}", (f"run.seed={s}", *over)) for s in (5, 6)]
    results: dict[str, list[dict[str, Any]]] = {}
    for label, ex in (("cold", SubprocessExecutor(timeout_s=300, tag="same")),
                      ("warm", WarmExecutor(timeout_s=300, tag="same"))):
        try:
            results[label] = [ex(spec, tmp_path / label / spec.name) for spec in specs]
        finally:
            getattr(ex, "close", lambda: None)()
        for spec in specs:
            facts = json.loads((tmp_path / label / spec.name / "runtime.json").read_text())
            assert facts["started"] == {"mission": "fork" if label == "warm" else "exec"}
    for cold, warm in zip(results["cold"], results["warm"], strict=True):
        assert warm["digests"] and warm["stop_reason"] == "time_limit"
        assert _comparable(warm) == _comparable(cold)
    assert results["warm"][0] != results["warm"][1]  # two seeds, two missions


def test_warm_runs_isolate_crashes_and_hangs(tmp_path: Path, tests_on_path: None) -> None:
    """As the cold runner: an exception, a hard exit and a hang (killed at the timeout) fail
    their own run only, and the server that ran them serves the next run."""
    specs = grid("coordination", [1, 2, 3, 4])[:4]
    ex = WarmExecutor(run_fn="fake_missions:run", timeout_s=30.0)
    try:
        records = run_specs(specs, tmp_path, ex, jobs=2, progress=None)
        by_seed = {r["seed"]: r for r in records}
        assert by_seed[1]["status"] == "ok" and by_seed[1]["metrics.f1"] == pytest.approx(0.27)
        assert "simulated world crash" in by_seed[2]["error"]
        assert "exit code 3" in by_seed[3]["error"]
        assert "timeout" in by_seed[4]["error"]
        servers = {s.proc.pid for s in ex._idle}
        again = run_specs(grid("coordination", [1])[:1], tmp_path / "again", ex, jobs=1,
                          progress=None)
        assert again[0]["status"] == "ok"
        assert {s.proc.pid for s in ex._idle} <= servers  # an old server ran it
    finally:
        ex.close()


def _wait_gone(pid: int, timeout: float) -> None:
    """Wait for ``pid`` to end (its pidfd turns readable; any process, not only a child)."""
    try:
        pidfd = os.pidfd_open(pid)
    except ProcessLookupError:
        return  # gone already
    try:
        ended = select.select([pidfd], [], [], timeout)[0]
    finally:
        os.close(pidfd)
    assert ended or not pid_alive(pid), f"process {pid} still runs after {timeout} s"


def _hang_job(tmp_path: Path, server: Server) -> tuple[Path, Path]:
    cfg = tmp_path / "run"
    cfg.mkdir()
    job = tmp_path / "job.json"
    job.write_text(json.dumps({"run_fn": "fake_missions:run", "config": None, "preset": None,
                               "parent_pid": server.proc.pid, "result": str(tmp_path / "r.json"),
                               "overrides": ["run.seed=4", f'run.out="{cfg}"']}))
    return job, tmp_path / "worker.log"


def test_a_dead_server_fails_its_run_and_its_worker_stops(tmp_path: Path,
                                                          tests_on_path: None) -> None:
    """SIGKILL the server under a hanging worker: the client's wait fails with the server's
    death (not a hang), the orphaned worker stops itself (its parent is gone), and the
    executor starts a new server for the next run."""
    server = Server()
    job, log = _hang_job(tmp_path, server)
    worker = server.start(job, log)
    os.kill(server.proc.pid, signal.SIGKILL)
    with pytest.raises(Exception, match="fork server"):
        server.wait(60)
    _wait_gone(worker, 30)
    server.close()
    ex = WarmExecutor(run_fn="fake_missions:run", timeout_s=30.0)
    try:
        spec = grid("coordination", [1])[0]
        ex._idle.append(server)  # dead: the executor must not use it
        assert ex(spec, tmp_path / "next")["metrics"]["f1"] == pytest.approx(0.27)
    finally:
        ex.close()


def test_a_vanished_client_stops_the_running_worker(tmp_path: Path,
                                                    tests_on_path: None) -> None:
    """The client's end of the pipe closes (the sweep was SIGKILLed): the server stops the
    worker's group at once and exits, so no orphaned run holds the machine."""
    server = Server()
    job, log = _hang_job(tmp_path, server)
    worker = server.start(job, log)
    assert server.proc.stdin is not None
    server.proc.stdin.close()
    _wait_gone(worker, 30)
    assert server.proc.wait(timeout=30) == 0


def test_a_bad_request_is_answered_not_obeyed() -> None:
    server = Server()
    try:
        assert server.proc.stdin is not None
        server.proc.stdin.write(b"RUN something\n")
        with pytest.raises(Exception, match="ERROR bad request"):
            server._line("PID", 30)
    finally:
        server.close()


FORK_AFTER_ZENOH = """
import os, sys
import rant.launch.oneprocess
from rant.launch import forkspawn
forkspawn.enable()
assert not forkspawn.zenoh_running()
import zenoh
session = zenoh.open(zenoh.Config.from_json5('{"scouting":{"multicast":{"enabled":false}}}'))
assert forkspawn.zenoh_running()
with open(os.devnull, "wb") as log:
    assert forkspawn.fork_module("rant.launch.oneprocess", ["--help"], log, {}) is None
session.close()
print("refused")
"""


def test_no_fork_once_a_zenoh_runtime_runs() -> None:
    """Zenoh's runtime threads would be missing in a forked child: a process that opened a
    session (even one closed since) starts fresh interpreters instead."""
    proc = subprocess.run([sys.executable, "-c", FORK_AFTER_ZENOH], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "refused"


def test_the_timeout_kills_a_warm_run_and_says_so(tmp_path: Path, tests_on_path: None) -> None:
    spec = grid("coordination", [4])[0]  # seed 4 hangs
    ex = WarmExecutor(run_fn="fake_missions:run", timeout_s=3.0)
    try:
        with pytest.raises(RunError, match="timeout after 3 s"):
            ex(spec, tmp_path / "hang")
    finally:
        ex.close()


CTRL_C_SWEEP = """
import sys
from pathlib import Path
from rant.experiments import WarmExecutor, grid, run_specs
ex = WarmExecutor(run_fn="fake_missions:hang_when_ready", timeout_s=600.0)
try:
    run_specs(grid("coordination", [4]), Path(sys.argv[1]), ex, jobs=2, progress=None)
finally:
    ex.close()
print("returned")
"""


def test_ctrl_c_on_a_warm_sweep_stops_every_run_and_server(tmp_path: Path,
                                                          tests_on_path: None) -> None:
    """SIGINT to a sweep whose two runs hang: it returns, and every process it had started
    (the servers, the workers they forked) is gone, none left holding the machine."""
    import psutil

    fifo = tmp_path / "ready"
    os.mkfifo(fifo)
    ready = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)  # read-write: no EOF between writers
    sweep = subprocess.Popen([sys.executable, "-c", CTRL_C_SWEEP, str(tmp_path / "sweep")],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, env={**os.environ, "RANT_TEST_READY": str(fifo)})
    said = b""
    try:
        while said.count(b"\n") < 2:  # each hanging run says so once it runs
            assert select.select([ready], [], [], 120)[0], f"runs ready: {said!r}"
            said += os.read(ready, 64)
    finally:
        os.close(ready)
    family = psutil.Process(sweep.pid).children(recursive=True)
    assert len(family) == 4, family  # 2 servers, the 2 workers they forked
    sweep.send_signal(signal.SIGINT)
    out, _ = sweep.communicate(timeout=120)
    assert "interrupted" in out and "returned" in out, out
    for p in family:
        _wait_gone(p.pid, 30)


def test_a_server_that_cannot_start_says_why(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """A broken environment (a module shadowing numba, which the server preloads) fails
    with the server's own last error line, not a bare end of its pipe."""
    (tmp_path / "numba.py").write_text("raise ImportError('numba is broken here')\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    with pytest.raises(Exception, match=r"fork server exited 1 .*numba is broken here"):
        Server()


def test_the_server_warms_up_what_every_run_would_redo() -> None:
    """After ``warm_up`` the filter's compiled steps are decided, the version and commit
    are cached and the heap is frozen, so a forked run inherits them instead of paying
    for them again (in a child interpreter: freezing this one's heap would outlive the
    test)."""
    probe = (
        "import gc\n"
        "from rant.experiments.warm import PRELOAD, warm_up\n"
        "import importlib\n"
        "for m in PRELOAD: importlib.import_module(m)\n"
        "from agent import pf\n"
        "from rant import provenance\n"
        "assert not pf._KERNEL and gc.get_freeze_count() == 0\n"
        "warm_up()\n"
        "print(len(pf._KERNEL), provenance.version.cache_info().currsize,\n"
        "      provenance.git_commit.cache_info().currsize, gc.get_freeze_count() > 10000)\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=ROOT, timeout=120, check=True)
    assert out.stdout.split() == ["1", "1", "1", "True"]
