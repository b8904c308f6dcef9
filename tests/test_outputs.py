"""Issue 17 item 3: agents' outputs reach the launching host's run folder over Zenoh.

Fast tests run the world's collector (rant.net.outputs.Collector) and an agent's send over
real loopback Zenoh sessions in this process: chunking, the same-folder case, refusals,
the ACL of ``--secure``. Slow ones run whole missions: an agent started from another
folder with ``--connect`` alone and its own ``--out``, and an agent killed mid-run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import zenoh
from runtime_helpers import ROOT, finish, free_port_pair, launch, observed_launch, pids, results

from rant.core.config import TransportSection, load_config
from rant.core.files import npz_bytes
from rant.core.keys import Keys
from rant.core.messages import OutputsChunk, encode
from rant.launch.results import agent_outputs
from rant.launch.schema import Results
from rant.net.outputs import Collector, collect, owned, pack, send, unpack
from rant.net.roster import Roster
from rant.net.transport import free_tcp_endpoint, make_config

K = Keys("out17")

# --- the pieces ------------------------------------------------------------------------------


@pytest.mark.parametrize("path,ok", [
    ("proc/agent-3.json", True), ("agent_3/belief_robot3.npz", True),
    ("agent_3/sub/x.bin", True), ("proc/agent-4.json", False), ("agent_4/x", False),
    ("agent_3/../agent_4/x", False), ("agent_3/./x", False), ("/etc/passwd", False),
    ("agent_3/.hidden", False), ("agent_3", False), ("agent_3/", False),
    ("results.json", False), ("agent_3/a/b/c/d/e", False)])
def test_a_robot_may_write_only_its_own_files(path: str, ok: bool) -> None:
    assert owned(path, 3) == ok


def test_npz_bytes_depend_on_the_arrays_alone_and_load_back() -> None:
    arrays = {"counts": np.arange(12).reshape(3, 4), "origin_m": np.array([np.nan, 1.5])}
    first = npz_bytes(arrays)
    assert npz_bytes({k: v.copy() for k, v in arrays.items()}) == first
    with np.load(__import__("io").BytesIO(first)) as z:
        assert (z["counts"] == arrays["counts"]).all() and np.isnan(z["origin_m"][0])
    assert npz_bytes({**arrays, "counts": arrays["counts"] + 1}) != first


def test_a_bundle_unpacks_to_its_files_and_junk_is_refused() -> None:
    b = pack(0, [("proc/agent-0.json", b"{}"), ("agent_0/a.npz", b"\x00" * 10)])
    assert unpack(b.blob) == [("agent_0/a.npz", b"\x00" * 10), ("proc/agent-0.json", b"{}")]
    assert [f.path for f in b.files] == ["agent_0/a.npz", "proc/agent-0.json"]
    assert unpack(b"\xc1") is None and unpack(encode(b.chunk(0, 4))) is None
    assert b.chunks(4) == -(-len(b.blob) // 4) and pack(0, []).chunks(4) == 1


# --- collector and sender over loopback sessions ----------------------------------------------


def write_outputs(folder: Path, robot: int, size: int = 50_000, seed: int = 0) -> None:
    """What an agent writes at the end: a belief npz and its stats file."""
    rng = np.random.default_rng(seed)
    (folder / f"agent_{robot}").mkdir(parents=True, exist_ok=True)
    (folder / "proc").mkdir(parents=True, exist_ok=True)
    (folder / f"agent_{robot}" / f"belief_robot{robot}.npz").write_bytes(
        npz_bytes({"means": rng.random(size // 8)}, compress=False))
    (folder / "proc" / f"agent-{robot}.json").write_text(json.dumps({"robot": robot}))


@contextmanager
def world(run: Path, robots: int = 2, max_bytes: int = 2**30, secure: Path | None = None,
          router: str | None = None) -> Iterator[tuple[str, Collector]]:
    """A world session listening on loopback (or dialling ``router``) with the collector
    served on a thread (the world's idle)."""
    endpoint = router or free_tcp_endpoint()
    tr = transport(secure)
    listen, connect = ([], [endpoint]) if router else ([endpoint], [])
    with zenoh.open(make_config(tr, listen, connect, "world")) as session:
        col = Collector(session, K, robots, run, max_bytes)
        done = threading.Event()

        def pump() -> None:
            while not done.is_set():
                col.serve()
                done.wait(0.002)

        t = threading.Thread(target=pump, daemon=True)
        t.start()
        try:
            yield endpoint, col
        finally:
            done.set()
            t.join(5)
            col.close()


def transport(secure: Path | None) -> TransportSection:
    extra = [f'transport.zenoh_config="{secure}/{{role}}.json5"'] if secure else []
    return load_config(overrides=extra).transport


def agent(endpoint: str, robot: int = 0, secure: Path | None = None,
          mode: str = "peer") -> zenoh.Session:
    tr = replace(transport(secure), mode=mode)
    return zenoh.open(make_config(tr, [], [endpoint], f"agent-{robot}"))


def files_of(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_outputs_from_another_folder_arrive_whole_in_many_chunks(tmp_path: Path) -> None:
    run, elsewhere = tmp_path / "run", tmp_path / "host-b"
    write_outputs(elsewhere, 1)
    bundle = collect(elsewhere, 1)
    with world(run) as (ep, col), agent(ep, 1) as s:
        assert send(s, K, bundle, 4096, 2.0, 30.0) == ("stored", "")
        assert col.settled[1]["status"] == "received"
        assert col.settled[1]["chunks"] == bundle.chunks(4096) > 10
        assert files_of(run) == files_of(elsewhere)  # byte-equal, nothing else written
        stamp = {p: (run / p).stat().st_mtime_ns for p in files_of(run)}
        # Asked again (our answer lost, or a retry): answered, nothing rewritten.
        assert send(s, K, bundle, 4096, 2.0, 30.0) == ("stored", "")
        assert {p: (run / p).stat().st_mtime_ns for p in files_of(run)} == stamp


def test_an_agent_that_wrote_into_the_run_folder_itself_sends_nothing(tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_outputs(run, 0)
    before = {p: ((run / p).stat().st_ino, (run / p).stat().st_mtime_ns) for p in files_of(run)}
    with world(run) as (ep, col), agent(ep) as s:
        assert send(s, K, collect(run, 0), 4096, 2.0, 30.0)[0] == "present"
    assert col.settled[0]["status"] == "local" and not col.transfers
    after = {p: ((run / p).stat().st_ino, (run / p).stat().st_mtime_ns) for p in files_of(run)}
    assert after == before  # the same files, not written again (no .tmp either)


def test_a_stale_file_of_an_earlier_run_is_replaced(tmp_path: Path) -> None:
    run, elsewhere = tmp_path / "run", tmp_path / "host-b"
    write_outputs(run, 0, seed=1)  # a former run into the same --out
    write_outputs(elsewhere, 0, seed=2)
    with world(run) as (ep, _), agent(ep) as s:
        assert send(s, K, collect(elsewhere, 0), 8192, 2.0, 30.0)[0] == "stored"
    assert files_of(run) == files_of(elsewhere)


def test_foreign_paths_too_much_data_and_a_bad_digest_are_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with world(run, max_bytes=10_000) as (ep, col), agent(ep) as s:
        status, why = send(s, K, pack(0, [("agent_1/x.npz", b"x")]), 4096, 2.0, 30.0)
        assert status == "refused" and "agent_1/x.npz" in why
        assert send(s, K, pack(0, [("../../etc/x", b"x")]), 4096, 2.0, 30.0)[0] == "refused"
        status, why = send(s, K, pack(0, [("agent_0/big", b"x" * 20_000)]), 4096, 2.0, 30.0)
        assert status == "refused" and "outputs_max_bytes" in why
        assert col.settled[0]["status"] == "refused"
        # a corrupted chunk: the bundle's SHA-256 does not match the offer
        good = pack(0, [("agent_0/a", b"a" * 3000)])
        bad = type(good)(0, good.files, b"\xff" + good.blob[1:], good.digest)
        status, why = send(s, K, bad, 4096, 2.0, 30.0)
        assert status == "refused" and "SHA-256" in why
    assert not run.exists() or not any(run.rglob("*"))  # nothing written for any of them


def test_a_query_for_another_robot_is_unanswered_and_a_lost_world_ends_the_wait(
        tmp_path: Path) -> None:
    run = tmp_path / "run"
    with world(run) as (ep, col), agent(ep) as s:
        b = pack(1, [("agent_1/a", b"1")])
        s.get(K.outputs(0), payload=encode(b.offer(4096)), timeout=1.0)  # warm the link
        replies = list(s.get(K.outputs(0), payload=encode(b.offer(4096)), timeout=1.0))
        assert [r for r in replies if r.ok is not None] == []  # robot 1's offer on key 0
        assert col.invalid >= 1 and 1 not in col.settled
        assert not [r for r in s.get(K.outputs(0), payload=b"\xc1", timeout=1.0) if r.ok]
        stray = OutputsChunk(robot=0, digest=b.digest, index=0, data=b"")
        replies = list(s.get(K.outputs(0), payload=encode(stray), timeout=1.0))
        assert [r.ok is not None for r in replies] == [True]  # answered: refused, not offered
    nowhere = free_tcp_endpoint()
    with agent(nowhere) as s:
        assert send(s, K, b, 4096, 0.2, 30.0, give_up=lambda: "the world has left") == (
            "failed", "the world has left")
        status, why = send(s, K, b, 4096, 0.2, 0.6)
        assert status == "failed" and "did not answer within 0.6 s" in why


def test_under_secure_an_agent_may_hand_in_its_own_outputs_and_no_other(tmp_path: Path) -> None:
    from rant.security.generate import main as generate

    secure = tmp_path / "secure"
    assert generate(["generate", "--robots", "2", "--out", str(secure)]) == 0
    run, elsewhere = tmp_path / "run", tmp_path / "host-b"
    write_outputs(elsewhere, 0)
    write_outputs(elsewhere, 1)
    with world(run, secure=secure) as (ep, col), agent(ep, 0, secure) as s:
        assert send(s, K, collect(elsewhere, 0), 8192, 2.0, 30.0)[0] == "stored"
        # agent-0's credentials offering robot 1's outputs on robot 1's key: denied by the
        # world's ACL (its query never reaches the queryable), so no answer ever comes
        assert send(s, K, collect(elsewhere, 1), 8192, 0.5, 2.0)[0] == "failed"
    assert set(col.settled) == {0} and col.invalid == 0
    assert (run / "agent_0").is_dir() and not (run / "agent_1").exists()


def test_the_generated_router_carries_outputs_and_holds_each_agent_to_its_own(
        tmp_path: Path) -> None:
    """router.json5 opened as a router session here (no zenohd binary on this machine): the
    world (a peer) and agent-0 (a client) dial it only; robot 0's outputs go through, an
    offer of robot 1's by agent-0 is refused by the router's own ACL."""
    from rant.security.generate import main as generate

    secure = tmp_path / "secure"
    assert generate(["generate", "--robots", "2", "--out", str(secure)]) == 0
    port = free_port_pair()
    conf = json.loads((secure / "router.json5").read_text())
    conf["listen"]["endpoints"] = [f"tcp/127.0.0.1:{port}"]
    (tmp_path / "router.json5").write_text(json.dumps(conf))
    run, elsewhere = tmp_path / "run", tmp_path / "host-b"
    write_outputs(elsewhere, 0)
    write_outputs(elsewhere, 1)
    ep = f"tcp/127.0.0.1:{port}"
    with zenoh.open(zenoh.Config.from_file(str(tmp_path / "router.json5"))), \
            world(run, secure=secure, router=ep) as (_, col), \
            agent(ep, 0, secure, mode="client") as s:
        assert send(s, K, collect(elsewhere, 0), 8192, 2.0, 30.0)[0] == "stored"
        assert send(s, K, collect(elsewhere, 1), 8192, 0.5, 2.0)[0] == "failed"
    assert set(col.settled) == {0} and col.invalid == 0
    assert files_of(run) == {p: d for p, d in files_of(elsewhere).items() if "1" not in p}


# --- the account in results.json ------------------------------------------------------------


def test_results_say_whose_outputs_are_missing_and_why(tmp_path: Path) -> None:
    write_outputs(tmp_path, 0)
    write_outputs(tmp_path, 2)
    told = {"0": {"status": "received", "chunks": 3}, "1": {"status": "missing",
            "reason": "agent 1's process was lost at tick 40 and never came back"},
            "2": {"status": "local"}}
    block = agent_outputs(tmp_path, 4, {"agent_outputs": told})
    assert block == {"complete": False, "local": [2], "received": [0], "missing": [
        {"robot": 1, "reason": told["1"]["reason"]},
        {"robot": 3, "reason": block["missing"][1]["reason"]}]}
    assert "no account" in block["missing"][1]["reason"]
    res = Results.from_dict({"schema_version": 2, "agent_outputs": block})
    assert res.agent_outputs is not None and res.agent_outputs.missing[0].robot == 1
    assert Results.from_dict({"schema_version": 1}).agent_outputs is None  # older files
    assert agent_outputs(tmp_path, 1, {})["complete"]  # in the folder: no account needed


def test_the_worlds_account_gives_each_reason() -> None:
    from world.outputs import OutputsDesk

    class Desk(OutputsDesk):
        def __init__(self) -> None:  # the account only, no session
            self.robots, self.timeout_s, self.interrupted, self.stop_at = 4, 30.0, False, 10.0
            self.collector = type("C", (), {"settled": {0: {"status": "received"}},
                                            "settled_at": {0: 10.25}, "transfers": {}})()
            self.out = Path("/nonexistent")

    roster = Roster()
    roster.on_ready(0), roster.on_ready(1), roster.on_ready(2)
    roster.admit(0)
    roster.on_token(1, False, 40)
    desk = Desk()
    acc = desk.account(roster, alive={2}, tick=100)
    assert acc["0"] == {"status": "received", "after_stop_s": 0.25}
    assert "lost at tick 40" in acc["1"]["reason"]
    assert "faults.outputs_timeout_s = 30 s" in acc["2"]["reason"]
    assert "never joined" in acc["3"]["reason"]
    desk.interrupted = True
    assert "world was stopped" in desk.account(roster, {2}, 100)["2"]["reason"]


# --- whole missions -------------------------------------------------------------------------


def _agent(robot: int, port: int, cwd: Path, *extra: str) -> subprocess.Popen[str]:
    """``python -m agent`` from ``cwd`` (no config there), dialling the run's two ports."""
    return subprocess.Popen(
        [sys.executable, "-m", "agent", "--robot-id", str(robot),
         "--connect", f"tcp/127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{port + 1}",
         *extra], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "RUST_LOG": "error"})


TICKS = 150  # 4.8 s of simulated time: trajectories and belief grids with content


def _mind_files(run: Path, robot: int) -> dict[str, bytes]:
    return files_of(run / f"agent_{robot}")


@pytest.mark.slow
def test_an_agent_on_another_host_sends_its_outputs_into_the_run_folder(tmp_path: Path) -> None:
    """Agent 0 runs from another folder with no config and its own --out (another host's
    disk), agent 1 from there too but writing into the run folder (the same host): the run
    folder ends up with both, agent 0's byte-equal to its own copy and to what a
    launcher-spawned agent writes for the same seed."""
    port, run, host_b = free_port_pair(), tmp_path / "run", tmp_path / "host-b"
    (host_b / "disk").mkdir(parents=True)
    args = ("--robots", "2", "--duration", str(TICKS * 0.032), "--seed", "5")
    proc = launch(run, "--no-agents", "--listen", f"tcp/127.0.0.1:{port}", "--run-id",
                  "far17", *args)
    try:
        agents = [_agent(0, port, host_b, "--out", str(host_b / "disk")),
                  _agent(1, port, host_b)]
        logs = [a.communicate(timeout=180)[0] for a in agents]
        assert [a.returncode for a in agents] == [0, 0], logs
        assert finish(proc, timeout=120) == 0, (run / "launch.log").read_text()
    finally:
        if proc.poll() is None:
            finish(proc, timeout=60)
    assert "outputs sent to the run's folder" in logs[0], logs[0]
    assert "outputs already in the run's folder" in logs[1], logs[1]
    res = results(run)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == TICKS
    assert res["agent_outputs"] == {"complete": True, "local": [1], "received": [0],
                                    "missing": []}
    disk = host_b / "disk"
    assert _mind_files(run, 0) and _mind_files(run, 0) == _mind_files(disk, 0)
    assert (run / "proc" / "agent-0.json").read_bytes() == (
        disk / "proc" / "agent-0.json").read_bytes()
    assert not (disk / "agent_1").exists() and not list(host_b.glob("runs/*"))
    world = json.loads((run / "proc" / "world.json").read_text())
    assert world["agent_outputs"]["0"]["status"] == "received"
    assert res["localisation"]["per_robot"]["0"]["samples"] > 0  # the evaluator read them
    # The same seed with the launcher's own agents: the same bytes.
    local = tmp_path / "local"
    assert finish(launch(local, "--run-id", "near17", *args), timeout=180) == 0, (
        local / "launch.log").read_text()
    for r in (0, 1):
        assert _mind_files(local, r) == _mind_files(run, r), r
    assert results(local)["agent_outputs"]["local"] == [0, 1]


@pytest.mark.slow
def test_an_agent_killed_before_the_end_is_named_missing_with_the_reason(
        tmp_path: Path) -> None:
    total = 400
    with observed_launch(tmp_path, "kill17", 2, "--duration", str(total * 0.032)) as (
            obs, proc):
        obs.wait_tick(30, timeout=90)
        os.kill(pids(tmp_path)["agent-1"], signal.SIGKILL)
        obs.wait_alive("agent/1", False, timeout=30)
        code = finish(proc, timeout=180)
    assert code == 0, (tmp_path / "launch.log").read_text()
    res = results(tmp_path)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == total
    lost = res["robots_lost"]
    assert [x["robot"] for x in lost] == [1]
    out = res["agent_outputs"]
    assert out["complete"] is False and out["local"] == [0] and out["received"] == []
    assert out["missing"] == [{"robot": 1, "reason": (
        f"agent 1's process was lost at tick {lost[0]['tick']} and never came back "
        "(killed, crashed, or cut off): its outputs went with it")}]
