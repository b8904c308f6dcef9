"""A bad environment gives one clear line before any child starts, and nothing is lost
(issue 16): an unwritable or full run folder, a taken port, a run id a live run on the same
network uses, a config of a newer schema; a run folder that stops taking writes mid-run;
late returns (a stale supervisor steps aside, a stale world leaves a finished folder alone).

Tests run as root in CI, where ``chmod`` stops nobody: an unwritable folder is made with a
parent that is a regular file, a full or read-only disk with a small tmpfs (skipped where
this user may not mount) or with the OSError injected at the probe. Pauses are SIGSTOP /
SIGCONT of real processes, never sleeps in the code under test.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from runtime_helpers import (
    ROOT,
    Observer,
    finish,
    free_port_pair,
    observed_launch,
    pause,
    pid_alive,
    pids,
    results,
)

from rant.core.config import (
    CONFIG_SCHEMA_VERSION,
    ConfigError,
    config_from_toml,
    load_config,
    override,
)
from rant.launch import preflight
from rant.launch.preflight import BadEnvironmentError, check_run_folder, check_run_id
from rant.net.lifecycle import sealed_since
from rant.net.topology import bind_error

LAUNCH = [sys.executable, str(ROOT / "launch.py"), "--quiet", "--robots", "1",
          "--duration", "1"]


def _refused(out: Path, *args: str) -> str:
    """Run ``launch.py`` expecting a refusal: exit 2, one line on stderr (returned), and no
    child started (no pids.json, no logs)."""
    proc = subprocess.run([*LAUNCH, "--out", str(out), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("launch.py: error: "), proc.stderr
    assert not (out / "pids.json").exists() and not (out / "logs").exists()
    return lines[0]


@contextlib.contextmanager
def tmpfs(where: Path, *options: str) -> Iterator[Path]:
    """A small tmpfs mounted at ``where`` (skip the test where this user may not mount)."""
    where.mkdir(parents=True, exist_ok=True)
    opts = ",".join(["size=256k", *options])
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                          capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def _fill(folder: Path) -> None:
    """Write zeros into ``folder`` until its file system is full."""
    with open(folder / "filler", "wb") as fh, contextlib.suppress(OSError):
        while True:
            fh.write(bytes(65536))
            fh.flush()


# ------------------------------------------------------------------------- run folder


def test_a_run_folder_under_a_file_is_refused_before_any_child(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("not a folder")
    out = tmp_path / "a-file" / "run"
    line = _refused(out)
    assert f"run folder {out} cannot be created" in line
    assert "a part of its path is a file" in line and "--out DIR" in line


def test_a_full_disk_at_the_probe_is_refused(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """ENOSPC injected at the probe's write: the line says the disk is full and how to
    mend it; the probe file does not stay behind."""

    def full(fd: int, data: Any) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(preflight.os, "write", full)
    with pytest.raises(BadEnvironmentError, match="the disk is full") as err:
        check_run_folder(tmp_path / "run")
    assert "free some space or pick a folder on another disk" in str(err.value)
    assert "\n" not in str(err.value)
    assert list((tmp_path / "run").iterdir()) == []


def test_a_really_full_disk_is_refused_before_any_child(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "mnt") as mnt:
        _fill(mnt)
        line = _refused(mnt / "run")
        assert "cannot be written: the disk is full" in line


def test_a_read_only_disk_is_refused_before_any_child(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "mnt", "ro") as mnt:
        line = _refused(mnt / "run")
        assert "read-only file system" in line


def test_results_go_to_the_fallback_folder_named_when_the_run_folder_refuses(
        tmp_path: Path) -> None:
    spare = tmp_path / "spare"
    cfg = load_config(overrides=[override("run.fallback_out", str(spare)), "run.run_id=fb"])
    gone = tmp_path / "run"
    gone.write_text("the folder was replaced by a file")  # writes under it fail: ENOTDIR
    where = preflight.save_results(cfg, gone, {"results.json": {"ticks": 3}})
    assert where == spare / "fb"
    assert json.loads((where / "results.json").read_text()) == {"ticks": 3}
    assert str(gone) in (where / "README").read_text()
    ok = tmp_path / "ok"
    ok.mkdir()
    assert preflight.save_results(cfg, ok, {"results.json": {}}) is None
    assert sorted(p.name for p in ok.iterdir()) == ["results.json"]  # no .tmp left


# ------------------------------------------------------------------------------ ports


@pytest.mark.parametrize("which", ["world", "supervisor"])
def test_a_taken_listen_port_is_refused_before_any_child(tmp_path: Path, which: str) -> None:
    """Port P (the world's) or P + 1 (the supervisor's) held by another socket.

    P comes from a pair found free a moment ago (as the launcher finds its own), so the
    port the test leaves free is free: with any port bound by the OS, P - 1 could be
    another test's socket, and the launcher then rightly names P - 1 instead.
    """
    listen = free_port_pair()
    port = listen if which == "world" else listen + 1
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", port))
        holder.listen(1)
        out = tmp_path / "run"
        line = _refused(out, "--listen", f"tcp/127.0.0.1:{listen}")
    assert f"{port} on 127.0.0.1 is already in use" in line
    assert ("supervisor's port" in line) == (which == "supervisor")
    assert "leave --listen out" in line
    assert not out.exists()  # refused before the folder was made


def test_bind_error_tells_free_from_taken() -> None:
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        taken = holder.getsockname()[1]
        exc = bind_error(f"tcp/127.0.0.1:{taken}")
        assert exc is not None and exc.errno == errno.EADDRINUSE
    assert bind_error(f"tcp/127.0.0.1:{taken}") is None  # closed: free again
    assert bind_error("unixsock-stream//tmp/x.sock") is None  # not checked


# ----------------------------------------------------------------------------- schema


def test_a_config_of_a_newer_schema_is_refused_naming_the_version_read(tmp_path: Path) -> None:
    newer = tmp_path / "newer.toml"
    newer.write_text(f"schema_version = {CONFIG_SCHEMA_VERSION + 1}\n[run]\nrenamed = 1\n")
    proc = subprocess.run([*LAUNCH, "--out", str(tmp_path / "run"), "--config", str(newer)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith(f"launch.py: error: {newer}: written for config schema_version "
                           f"{CONFIG_SCHEMA_VERSION + 1}")
    assert f"this rant reads schema_version {CONFIG_SCHEMA_VERSION} and older" in line
    assert not (tmp_path / "run").exists()


def test_the_config_schema_version_defaults_and_is_checked(tmp_path: Path) -> None:
    """A file without the key is schema 1 (files from before it); a newer one is refused
    from every source (a file, --set, the TOML an agent fetched from a newer world)."""
    old = tmp_path / "old.toml"
    old.write_text("[run]\nrobots = 2\n")
    assert load_config(old).schema_version == 1
    newer = CONFIG_SCHEMA_VERSION + 1
    with pytest.raises(ConfigError, match=f"schema_version {newer}, but this rant reads"):
        load_config(overrides=[f"schema_version={newer}"])
    with pytest.raises(ConfigError, match="the run's config: written for config schema"):
        config_from_toml(f"schema_version = {newer}\n")
    with pytest.raises(ConfigError, match="'schema_version' must be between 1"):
        load_config(overrides=["schema_version=0"])
    assert "schema_version = 1" in load_config().to_toml()


# ------------------------------------------------------------------- late returns: units


def test_a_supervisor_steps_aside_only_after_a_gap_and_a_newer_generation(
        tmp_path: Path) -> None:
    from supervisor.generation import StaleGuard, SupersededError, claim, current

    assert current(tmp_path) == 0
    assert claim(tmp_path) == 1
    guard = StaleGuard(tmp_path, 1, stall_timeout_s=30.0)
    guard.step()  # no gap, still the run's
    assert claim(tmp_path) == 2  # a replacement claimed the run
    guard.step()  # no gap: the file is not read (a live process cannot have been replaced)
    assert guard.superseded()
    guard.seen -= 16.0  # as if the process had been stopped for 16 s (> half the timeout)
    with pytest.raises(SupersededError, match=r"generation 1 .* generation 2: stepping aside"):
        guard.step()
    fresh = StaleGuard(tmp_path, 2, stall_timeout_s=30.0)
    fresh.seen -= 100.0
    fresh.step()  # the newest one goes on after any gap


def test_a_folder_finished_after_a_process_started_is_sealed_to_it(tmp_path: Path) -> None:
    born = time.time()
    assert not sealed_since(tmp_path, born)
    (tmp_path / "results.json").write_text("{}")
    assert sealed_since(tmp_path, born)
    os.utime(tmp_path / "results.json", (born - 60, born - 60))  # an earlier run's results
    assert not sealed_since(tmp_path, born)


# -------------------------------------------------------------------------------- slow


@pytest.mark.slow
def test_a_run_id_in_use_by_a_live_run_on_the_network_is_refused(tmp_path: Path) -> None:
    """A second launch that reaches a live run (here its world's listener) with the same
    run id is refused before any child, naming the id and how to pick another; another id
    on the same network is fine."""
    first = tmp_path / "first"
    with observed_launch(first, "dup", 1, "--duration", "600") as (obs, proc):
        try:
            obs.wait_tick(1, timeout=120)
            world = json.loads((first / "endpoints.json").read_text())["world"]
            line = _refused(tmp_path / "second", "--run-id", "dup", "--connect", world)
            assert "run id 'dup' is already in use by a live run reachable at" in line
            assert "--run-id ID" in line and "world/0" in line
            assert not (tmp_path / "second").exists()
            cfg = load_config(overrides=["run.run_id=other"])
            check_run_id(cfg, [world])  # no live run of that id: no error
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            finish(proc, timeout=120)


@pytest.mark.slow
def test_a_run_folder_that_fills_mid_run_sends_results_to_the_named_fallback(
        tmp_path: Path) -> None:
    """The disk under the run folder fills at tick 50: processes fail to write, the run
    ends, and results.json goes to the fallback folder the error line names."""
    spare = tmp_path / "spare"
    with tmpfs(tmp_path / "mnt") as mnt:
        subprocess.run(["mount", "-o", "remount,size=16m", str(mnt)], check=True)
        obs = Observer("midfull", 2)
        log = open(tmp_path / "launch.log", "wb")  # noqa: SIM115 - the child owns it
        proc = subprocess.Popen(
            [*LAUNCH[:3], "--robots", "2", "--duration", "60", "--run-id", "midfull", "--out",
             str(mnt / "run"), "--connect", obs.endpoint, "--set",
             override("run.fallback_out", str(spare))],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            obs.wait_tick(50, timeout=120)
            _fill(mnt)
            code = finish(proc, timeout=180)
        finally:
            obs.close()
    text = (tmp_path / "launch.log").read_text().strip().splitlines()
    assert code == 1
    fallback = spare / "midfull" / "results.json"
    assert text[-1].startswith("launch.py: error: ")
    assert f"results written to {fallback} instead" in text[-1]
    res = json.loads(fallback.read_text())
    assert res["stop_reason"] == "interrupted" and res["error"]


def _one_robot_folder(tmp_path: Path, run_id: str, *overrides: str) -> tuple[Path, Observer]:
    """A run folder with a one-robot config for processes started by hand, and an observer
    of run ``run_id`` for them to dial."""
    out = tmp_path / "run"
    out.mkdir()
    cfg = load_config(overrides=[override("run.out", str(out)), f"run.run_id={run_id}",
                                 "run.robots=1", *overrides])
    (out / "config.toml").write_text(cfg.to_toml())
    return out, Observer(run_id, 1)


@pytest.mark.slow
def test_a_stale_world_leaves_a_finished_run_folder_alone(tmp_path: Path) -> None:
    """A world paused (SIGSTOP) while its run is finished without it (the launcher wrote
    results.json), then resumed (SIGCONT) and stopped: it writes nothing into the folder."""
    out, obs = _one_robot_folder(tmp_path, "staleworld")
    log = open(tmp_path / "world.log", "wb")  # noqa: SIM115 - the child owns it
    world = subprocess.Popen([sys.executable, "-m", "world", "--config", str(out / "config.toml"),
                              "--connect", obs.endpoint], cwd=ROOT, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)
    try:
        obs.wait_alive("world/0", True, timeout=120)
        pause(world.pid)
        (out / "results.json").write_text('{"stop_reason": "time_limit"}')
        before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
        os.kill(world.pid, signal.SIGTERM)  # pending until it resumes
        os.kill(world.pid, signal.SIGCONT)
        assert world.wait(timeout=60) == 130
    finally:
        obs.close()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(world.pid, signal.SIGKILL)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert "stale, writing nothing" in (tmp_path / "world.log").read_text()


def test_the_world_journal_is_whole_before_its_token_goes_out(tmp_path: Path) -> None:
    """Once a watcher sees the world alive it may judge the folder (stale or not, going or
    not) by its files, so the world's truth journal and its header exist by then: the stale
    world above once wrote the header after its resume (CI, stop 22)."""
    from rant.net.transport import Node, make_config
    from rant.testing.doubles import KinematicSim
    from world.journal import JOURNAL
    from world.process import WorldProcess

    cfg = load_config(overrides=["run.robots=2", "run.run_id=jtoken"])
    seen: list[int] = []
    with Node(make_config(cfg.transport, [], [], "world")) as node:
        declare = node.declare_alive

        def watched(key: str) -> None:
            seen.append((tmp_path / JOURNAL).stat().st_size)
            declare(key)

        node.declare_alive = watched  # type: ignore[method-assign]
        world = WorldProcess(cfg, node, KinematicSim(cfg), tmp_path)
        world.gate.close()
        world.ticker.truth.abandon()
    assert seen == [8]


def test_the_supervisor_journal_exists_before_its_token_goes_out(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The supervisor opens its journal (a fresh run's truncates) before its token: one
    paused right after its token can be replaced while silent (supervisor restart), and
    must not truncate the replacement's journal when it resumes."""
    from rant.core.config import override
    from rant.net.transport import Node
    from supervisor import process as sp
    from supervisor.checkpoint import JOURNAL

    cfg = load_config(overrides=[override("run.out", str(tmp_path)), "run.robots=1",
                                 "run.run_id=suptoken", "clock.startup_timeout_s=0"])
    seen: list[bool] = []
    declare = Node.declare_alive

    def watched(self: Node, key: str) -> None:
        seen.append((tmp_path / JOURNAL).exists())
        declare(self, key)

    monkeypatch.setattr(Node, "declare_alive", watched)
    assert sp.main(cfg) == 4  # no world came: it timed out, after its token went out
    assert seen == [True]


SIGNAL_AT_TOKEN = """
import os, signal, sys
from rant.core.config import config_from_toml
from rant.net.flags import add_common_args
from rant.net.lifecycle import install_signal_handlers
import world.process as wp

built = wp.WorldProcess.__init__
def build_then_signal(self, *args):  # the launcher's SIGTERM lands just after the token
    built(self, *args)
    os.kill(os.getpid(), signal.SIGTERM)
wp.WorldProcess.__init__ = build_then_signal
install_signal_handlers()
cfg = config_from_toml(open(sys.argv[1]).read())
sys.exit(wp.main(cfg, connect=[sys.argv[2]]))
"""


def test_a_signal_as_the_world_declares_itself_stops_it_cleanly(tmp_path: Path) -> None:
    """SIGTERM arriving while the world is still being built (its liveliness token just
    out) is held until its loop's ``try``: exit 130 with its outputs written, not a death
    by SIGINT (-2) with none; the window the stale-world test above once hit under load."""
    out, obs = _one_robot_folder(tmp_path, "signaltoken", "faults.stop_linger_s=0")
    try:
        proc = subprocess.run([sys.executable, "-c", SIGNAL_AT_TOKEN, str(out / "config.toml"),
                               obs.endpoint], cwd=ROOT, capture_output=True, text=True,
                              timeout=120)
    finally:
        obs.close()
    assert proc.returncode == 130, proc.stderr
    stats = json.loads((out / "proc" / "world.json").read_text())
    assert stats["stop_reason"] == "interrupted" and stats["ticks"] == 0


SIGNAL_WHILE_WRITING = """
import os, signal, sys
from rant.core.config import config_from_toml
from rant.net.lifecycle import install_signal_handlers
import rant.net.lifecycle as lc
import supervisor.process as sp
import supervisor.referee as ref

saved, sealed = ref.Referee.save, lc.sealed_since
def save_under_a_second_signal(self, out):  # the launcher's SIGTERM lands mid-write
    os.kill(os.getpid(), signal.SIGTERM)
    saved(self, out)
def seal_check_under_a_second_signal(out, born):  # ... or as it checks the folder first
    os.kill(os.getpid(), signal.SIGTERM)
    return sealed(out, born)
if sys.argv[3] == "write":
    ref.Referee.save = save_under_a_second_signal
else:
    lc.sealed_since = seal_check_under_a_second_signal  # what lc.left_stale calls
install_signal_handlers()
cfg = config_from_toml(open(sys.argv[1]).read())
sys.exit(sp.main(cfg, connect=[sys.argv[2]]))
"""


@pytest.mark.parametrize("where", ["write", "seal check"])
def test_a_signal_while_the_supervisor_writes_its_outputs_does_not_cut_them(
        tmp_path: Path, where: str) -> None:
    """Stopped (SIGTERM) and then signalled again while it writes maps.npz, or while it
    checks the folder just before (the world's death test once lost every output so, 1 run
    in 10 beside a CPU hog), as when the world dies and the launcher stops everyone at
    once: the files come out whole."""
    import numpy as np

    out, obs = _one_robot_folder(tmp_path, "signalwrite")
    try:
        sup = subprocess.Popen([sys.executable, "-c", SIGNAL_WHILE_WRITING,
                                str(out / "config.toml"), obs.endpoint, where], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        obs.wait_alive("supervisor/0", True, timeout=120)
        sup.send_signal(signal.SIGTERM)
        log, _ = sup.communicate(timeout=120)
    finally:
        obs.close()
    assert sup.returncode == 130, log
    with np.load(out / "maps.npz") as maps:  # whole: every array reads (zip CRCs hold)
        assert {"R", "P", "V", "B", "C", "blob_mask"} <= set(maps.files), log
        assert all(maps[name].size for name in maps.files)
    assert json.loads((out / "proc" / "supervisor.json").read_text())["role"] == "supervisor"


FAULT_KEYS = ("wall_time_s", "supervisor_restarts", "supervisor_events", "supervisor_resumed",
              "git_commit", "rant_version")  # as tests/test_faults.py: the fault's record
STALL_S = 2.0  # s (wall) ; faults.stall_timeout_s of the stale-supervisor runs: a short wait
DURATION_S = 12.0  # s (simulated) ; 375 ticks
AT_TICK = 100  # the fault comes once the world reports this tick


def _generation(out: Path) -> int:
    from supervisor.generation import current

    return current(out)


def _supervisor_run(out: Path, run_id: str, fault: str) -> dict[str, Any]:
    """A 3-robot run whose supervisor is, at tick :data:`AT_TICK`, killed (``kill``) or
    paused until its replacement has started, then resumed (``pause``)."""
    with observed_launch(out, run_id, 3, "--duration", str(DURATION_S), "--seed", "5",
                         "--set", f"faults.stall_timeout_s={STALL_S}") as (obs, proc):
        obs.wait_tick(AT_TICK, timeout=120)
        old = pids(out)["supervisor"]
        if fault == "kill":
            os.kill(old, signal.SIGKILL)
        else:
            pause(old)
            try:  # the launcher sees its token go and starts a replacement beside it,
                # which claims generation 2 (files have no event: look every 0.2 s)
                end = time.monotonic() + 90
                while _generation(out) < 2:
                    assert time.monotonic() < end, "no replacement claimed the run in 90 s"
                    with contextlib.suppress(TimeoutError):  # take messages meanwhile
                        obs.wait_tick(1 << 30, timeout=0.2)
                assert pids(out)["supervisor-stale-1"] == old
            finally:
                os.kill(old, signal.SIGCONT)
        assert finish(proc, timeout=180) == 0
        if fault == "pause":
            assert not pid_alive(old)
    return results(out)


@pytest.mark.slow
def test_a_stale_supervisor_steps_aside_for_its_replacement(tmp_path: Path) -> None:
    """Paused past the stall timeout, the supervisor is replaced while it lives; resumed,
    it finds the newer generation, writes and publishes nothing and exits (5). The run is
    the one where it simply died (SIGKILL at the same tick)."""
    died = _supervisor_run(tmp_path / "died", "sv-died", "kill")
    stale = _supervisor_run(tmp_path / "stale", "sv-stale", "pause")
    log = (tmp_path / "stale" / "logs" / "supervisor.log").read_text()
    assert "stepping aside" in log
    (restart,) = stale["supervisor_restarts"]
    assert restart["exit_code"] is None and restart["cause"].startswith("silent past")
    assert stale["supervisor_resumed"] is not None
    assert (tmp_path / "stale" / "supervisor_generation").read_text().strip() == "2"
    assert stale["stop_reason"] == died["stop_reason"] == "time_limit"
    assert stale["ticks"] == died["ticks"] == round(DURATION_S / 0.032)
    assert stale["robots_lost"] == died["robots_lost"] == []
    lost = (stale["messages"]["lost_in_transit"], died["messages"]["lost_in_transit"])
    if lost == (0, 0):
        for key in FAULT_KEYS:
            stale.pop(key), died.pop(key)
        assert stale == died
    else:  # radio sent to the dead or paused process: the only thing either may lose
        assert stale["metrics"]["samples"] >= died["metrics"]["samples"] - sum(lost)
