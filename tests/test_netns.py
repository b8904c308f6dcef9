"""Agents on other "hosts": network namespaces joined to the world by veth pairs.

World and supervisor run in the root namespace (``launch.py --no-agents --listen
tcp/0.0.0.0:PORT``); each agent runs in a namespace of its own (``ip netns exec``) and
reaches them only through its veth link, the way a robot on another machine would. Loss
and delay go on those links with ``tc netem`` where the kernel has it; where it has no
qdiscs (this project's machines), the same impairment is made in user space: each link is
a pair of TUN devices joined by ``tests/tun_link.py``, which drops and delays IP packets.
Needs root and iproute2 (CI has both); otherwise skipped. Everything made here is removed
afterwards.
"""

from __future__ import annotations

import json
import os
import re
import selectors
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from runtime_helpers import ROOT, free_port_pair, results

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root"),
    pytest.mark.skipif(not (shutil.which("ip") and shutil.which("tc")),
                       reason="iproute2 ('ip' and 'tc') is not installed"),
]

ROBOTS = 2


def sh(*cmd: str, ns: str | None = None, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run an iproute2 command (inside namespace ``ns`` if given)."""
    full = ["ip", "netns", "exec", ns, *cmd] if ns else list(cmd)
    return subprocess.run(full, capture_output=True, text=True, check=check, timeout=30)


@dataclass
class Link:
    """One agent's namespace and its veth pair: ``host`` end in the root namespace."""

    ns: str
    host: str
    peer: str
    host_ip: str
    ns_ip: str


@pytest.fixture
def lab() -> Iterator[list[Link]]:
    """One namespace per agent, each with a /30 veth link to the root namespace."""
    tag = f"rn{os.getpid() % 100000}"  # unique per test run; interface names <= 15 chars
    octet = 100 + os.getpid() % 150  # 10.<octet>.<i>.0/30, private, chosen per run
    links = [Link(f"{tag}ns{i}", f"{tag}h{i}", f"{tag}p{i}", f"10.{octet}.{i}.1",
                  f"10.{octet}.{i}.2") for i in range(ROBOTS)]
    try:
        for ln in links:
            sh("ip", "netns", "add", ln.ns)
            sh("ip", "link", "add", ln.host, "type", "veth", "peer", "name", ln.peer)
            sh("ip", "link", "set", ln.peer, "netns", ln.ns)
            sh("ip", "addr", "add", f"{ln.host_ip}/30", "dev", ln.host)
            sh("ip", "link", "set", ln.host, "up")
            sh("ip", "addr", "add", f"{ln.ns_ip}/30", "dev", ln.peer, ns=ln.ns)
            sh("ip", "link", "set", ln.peer, "up", ns=ln.ns)
            sh("ip", "link", "set", "lo", "up", ns=ln.ns)
        yield links
    finally:
        for ln in links:
            sh("ip", "link", "del", ln.host, check=False)
            sh("ip", "netns", "del", ln.ns, check=False)


def netem(links: list[Link], loss_pct: float, delay_ms: int) -> str | None:
    """Loss and delay on both directions of every link; the kernel's refusal, if any."""
    for ln in links:
        spec = ["root", "netem", "loss", f"{loss_pct}%", "delay", f"{delay_ms}ms"]
        for res in (sh("tc", "qdisc", "add", "dev", ln.host, *spec, check=False),
                    sh("tc", "qdisc", "add", "dev", ln.peer, *spec, ns=ln.ns, check=False)):
            if res.returncode != 0:
                return res.stderr.strip()
    return None


def wait_line(proc: subprocess.Popen[bytes], pattern: str, timeout: float) -> re.Match[str]:
    """The first line of ``proc``'s stderr matching ``pattern`` (fail after ``timeout``)."""
    assert proc.stderr is not None
    fd = proc.stderr.fileno()
    sel = selectors.DefaultSelector()
    sel.register(fd, selectors.EVENT_READ)
    text = ""
    while sel.select(timeout):
        chunk = os.read(fd, 4096)  # raw reads: a buffered reader would hide lines from select
        if not chunk:
            break
        text += chunk.decode(errors="replace")
        m = re.search(pattern, text)
        if m:
            return m
    raise TimeoutError(f"no line matching {pattern!r} within {timeout} s: {text}")


def run_remote_mission(links: list[Link], out: Path, args: list[str],
                       during: Callable[[], None] | None = None) -> dict:
    """World + supervisor here, agent K in namespace K; ``during`` runs once all agents
    are started (fault injection); the results of the run."""
    port = free_port_pair("0.0.0.0")
    launch = subprocess.Popen(
        [sys.executable, str(ROOT / "launch.py"), "--no-agents", "--listen",
         f"tcp/0.0.0.0:{port}", "--robots", str(ROBOTS), "--out", str(out), "--quiet",
         *args], cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
        start_new_session=True)
    agents: list[subprocess.Popen[bytes]] = []
    try:
        # The printed command has endpoints only: each agent fetches the run's config from
        # the world over its veth link (rant.net.runconfig).
        wait_line(launch, r"python -m agent --robot-id K --connect", 30.0)
        for k, ln in enumerate(links):
            log = open(out / f"agent-{k}-netns.log", "wb")  # noqa: SIM115 - closed below
            agents.append(subprocess.Popen(
                ["ip", "netns", "exec", ln.ns, sys.executable, "-m", "agent", "--robot-id",
                 str(k), "--connect", f"tcp/{ln.host_ip}:{port}",
                 "--connect", f"tcp/{ln.host_ip}:{port + 1}"], cwd=ROOT, stdout=log,
                stderr=subprocess.STDOUT, env={**os.environ, "RUST_LOG": "error"}))
            log.close()
        if during is not None:
            during()
        assert launch.wait(timeout=120) == 0, (out / "logs" / "world.log").read_text()
        for a in agents:
            assert a.wait(timeout=60) == 0
    finally:
        for p in [launch, *agents]:
            if p.poll() is None:
                if p is launch:
                    os.killpg(p.pid, signal.SIGKILL)
                else:
                    p.kill()
                p.wait()
        if launch.stderr is not None:
            launch.stderr.close()
    return results(out)


def mission_args(ticks: int) -> list[str]:
    """A rain mission of ``ticks`` ticks with a run id of its own."""
    return ["--duration", str(ticks * 0.032), "--weather", "rain", "--run-id",
            f"netns{os.getpid()}"]


def check(res: dict, ticks: int) -> None:
    """A complete, sane run: everyone joined at tick 0, radio drops, no transport loss."""
    assert res["stop_reason"] == "time_limit" and res["ticks"] == ticks
    assert sorted(j["robot"] for j in res["robots_joined"]) == list(range(ROBOTS))
    assert res["robots_lost"] == []
    assert res["messages"]["dropped"] > 0  # rain's radio loss, decided by our seeded radio
    assert res["messages"]["lost_in_transit"] == 0  # TCP delivered every counted message
    per = res["messages"]["per_process"]
    assert set(per) == {"world", "supervisor", *(f"agent-{k}" for k in range(ROBOTS))}


def test_agents_in_other_namespaces_join_over_veth(lab: list[Link], tmp_path: Path) -> None:
    for ln in lab:  # the namespaces really are separate: no route but the veth
        assert ln.ns_ip in sh("ip", "-4", "addr", "show", ns=ln.ns).stdout
        assert ln.ns_ip not in sh("ip", "-4", "addr", "show").stdout
    res = run_remote_mission(lab, tmp_path, mission_args(250))
    check(res, 250)


@contextmanager
def tun_lab(loss: float, delay_ms: float) -> Iterator[tuple[list[Link], list[dict]]]:
    """Like ``lab``, but each link is two TUN devices joined by a lossy, delayed copier.

    Yields the links and, once the block has ended, each copier's packet counts.
    """
    tag = f"rt{os.getpid() % 100000}"
    octet = 100 + (os.getpid() + 77) % 150
    links = [Link(f"{tag}ns{i}", f"{tag}h{i}", f"{tag}p{i}", f"10.{octet}.{i}.1",
                  f"10.{octet}.{i}.2") for i in range(ROBOTS)]
    copiers: list[subprocess.Popen[bytes]] = []
    counts: list[dict] = []
    try:
        for i, ln in enumerate(links):
            sh("ip", "netns", "add", ln.ns)
            sh("ip", "link", "set", "lo", "up", ns=ln.ns)
            proc = subprocess.Popen(
                [sys.executable, str(ROOT / "tests" / "tun_link.py"), "--ns", ln.ns,
                 "--host-dev", ln.host, "--peer-dev", ln.peer, "--loss", str(loss),
                 "--delay-ms", str(delay_ms), "--seed", str(i)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            copiers.append(proc)
            assert proc.stdout is not None and proc.stderr is not None
            assert proc.stdout.readline().strip() == b"ready", proc.stderr.read()
            sh("ip", "addr", "add", ln.host_ip, "peer", ln.ns_ip, "dev", ln.host)
            sh("ip", "link", "set", ln.host, "up")
            sh("ip", "addr", "add", ln.ns_ip, "peer", ln.host_ip, "dev", ln.peer, ns=ln.ns)
            sh("ip", "link", "set", ln.peer, "up", ns=ln.ns)
        yield links, counts
    finally:
        for proc in copiers:
            proc.terminate()
            out, _ = proc.communicate(timeout=10)
            last = out.decode().strip().splitlines()[-1:] if out else []
            if last and last[0].startswith("{"):
                counts.append(json.loads(last[0]))
        for ln in links:
            sh("ip", "netns", "del", ln.ns, check=False)


def test_agents_over_lossy_delayed_links(lab: list[Link], tmp_path: Path) -> None:
    """1 % packet loss and 3 ms delay each way on every agent's link: the run completes,
    and its results are those of the same run over clean links (the radio's drops are the
    seeded model's, whatever the network does)."""
    ticks = 200
    clean = run_remote_mission(lab, tmp_path / "clean", mission_args(ticks))
    check(clean, ticks)
    refused = netem(lab, loss_pct=1.0, delay_ms=3)
    counts: list[dict] = []
    if refused is None:
        lossy = run_remote_mission(lab, tmp_path / "lossy", mission_args(ticks))
    else:  # no qdiscs in this kernel: the same impairment in user space
        if not os.path.exists("/dev/net/tun"):
            pytest.skip(f"no netem qdisc (tc: {refused}) and no /dev/net/tun for tun_link.py")
        with tun_lab(loss=0.01, delay_ms=3.0) as (links, counts):
            lossy = run_remote_mission(links, tmp_path / "lossy", mission_args(ticks))
        assert len(counts) == ROBOTS
        for c in counts:  # packets really crossed the copier, and some were lost
            assert c["host_to_peer"]["forwarded"] > 200 and c["peer_to_host"]["forwarded"] > 200
        assert sum(c[d]["dropped"] for c in counts for d in c) > 0
    check(lossy, ticks)
    for res in (clean, lossy):
        res.pop("wall_time_s")
    assert lossy == clean


def test_agent_partitioned_for_10_s_rejoins_and_catches_up(lab: list[Link],
                                                            tmp_path: Path) -> None:
    """Agent 0's only link goes down for 10 s of wall time in the middle of a realtime run."""
    import json
    import time

    from runtime_helpers import Observer

    run_id = f"part{os.getpid()}"
    obs = Observer(run_id, ROBOTS)

    def partition() -> None:
        obs.wait_tick(150, timeout=60)  # about 2.4 s of wall time into the run
        sh("ip", "link", "set", lab[0].host, "down")
        time.sleep(10.0)  # sleep-ok: the fault itself is a 10 s partition
        sh("ip", "link", "set", lab[0].host, "up")

    try:
        run_remote_mission(lab, tmp_path, [
            "--duration", "60", "--clock", "realtime", "--set", "clock.realtime_factor=2.0",
            # A partition longer than the stall timeout is a loss (shorter ones are waited
            # for, tests/test_stalls.py): 3 s, so the 10 s partition is one.
            "--set", "faults.stall_timeout_s=3.0",
            "--run-id", run_id, "--connect", obs.endpoint], during=partition)
    finally:
        obs.close()
    res = results(tmp_path)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == round(60 / 0.032)
    lost = [x for x in res["robots_lost"] if x["robot"] == 0]
    back = [x["tick"] for x in res["robots_joined"] if x["robot"] == 0]
    assert len(lost) == 1 and lost[0]["tick"] >= 150
    assert len(back) == 2 and back[1] > lost[0]["tick"]
    # The partition lasted 10 s of wall time = 20 s of sim time at factor 2 (625 ticks),
    # less the lease (4 s for a 3 s stall timeout) during which the world still waited.
    assert back[1] - lost[0]["tick"] > 300
    st = json.loads((tmp_path / "proc" / "agent-0.json").read_text())
    assert st["ticks_skipped"] > 300  # it caught up with the world's clock
    assert st["ticks"] == res["ticks"]
    assert [x["robot"] for x in res["robots_lost"]] == [0]  # robot 1 never noticed
