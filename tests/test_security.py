"""Authentication, access control and TLS made by ``python -m rant.security generate``.

Fast tests open the generated role configs in this process (a listener as the world or the
supervisor, the others connecting); slow ones run whole missions with ``--secure``.
"""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import threading
from collections import Counter
from dataclasses import replace
from pathlib import Path

import psutil
import pytest
import zenoh
from runtime_helpers import ROOT, finish, free_port_pair, launch, pids, results

from rant.core.config import TransportSection, load_config
from rant.core.keys import Keys
from rant.core.messages import Block, Stop, StopAll, encode
from rant.net.transport import Deadline, Node, make_config
from rant.security.generate import main as security_main
from rant.security.generate import roles

JUNK = b"\xc1 not msgpack"  # 0xc1 is never used by msgpack: always invalid


def transport(secure: Path | None) -> TransportSection:
    """Transport settings using ``secure/{role}.json5`` (or no Zenoh config file)."""
    extra = [f'transport.zenoh_config="{secure}/{{role}}.json5"'] if secure else []
    return load_config(overrides=extra).transport


def node(secure: Path | None, role: str, listen: str | None = None,
         connect: tuple[str, ...] = ()) -> Node:
    """A session as ``role`` with the generated credentials, ACL and TLS of ``secure``."""
    return Node(make_config(transport(secure), [listen] if listen else [], connect, role))


def count(n: Node, into: Counter[str], until: dict[str, int], timeout: float,
          pump: list[tuple[zenoh.Publisher, bytes]] = ()) -> Counter[str]:
    """Count inbox samples by topic until ``until``'s counts are met (put ``pump`` meanwhile)."""
    deadline = Deadline(timeout)
    while any(into[t] < c for t, c in until.items()):
        if deadline.expired():
            raise TimeoutError(f"waited {timeout} s for {until}, have {dict(into)}")
        for pub, payload in pump:
            pub.put(payload)
        item = n.next(min(0.05, deadline.left()))
        while item is not None:
            into[item.topic] += 1
            item = n.next(0)
    return into


def _numbered(n: Node, pumps: list[tuple[zenoh.Publisher, bytes]], own_key: str,
              puts: int = 20, timeout: float = 10.0) -> dict[str, list[tuple[str, int]]]:
    """Put numbered payloads on every pump until ``n`` has ``puts`` of them on both its
    "own sensors" and "any sensors" subscriptions, from the first number both had (``n``'s
    two subscriptions reach the publisher's session one after the other), then stop and
    take every sample still on its way: by topic, (key, number) in arrival order. One link
    delivers in order, so once the last put is in on both, nothing more is coming."""
    got: dict[str, list[tuple[str, int]]] = {}
    deadline, seq = Deadline(timeout), 0

    def take(wait: float) -> None:
        item = n.next(wait)
        while item is not None:
            got.setdefault(item.topic, []).append(
                (item.key, int.from_bytes(item.payload[len(JUNK):], "little")))
            item = n.next(0)

    def since_both() -> int:
        own, wild = got.get("own sensors", []), got.get("any sensors", [])
        if not own or not wild:
            return 0
        return seq - max(own[0][1], wild[0][1])

    while since_both() < puts:
        if deadline.expired():
            raise TimeoutError(f"waited {timeout} s for {puts} numbered puts on both, "
                               f"have {({t: len(v) for t, v in got.items()})}")
        for pub, payload in pumps:
            pub.put(payload + seq.to_bytes(4, "little"))
        seq += 1
        take(min(0.05, deadline.left()))
    last = seq - 1
    while not all(got.get(t, [("", -1)])[-1][1] == last for t in ("own sensors", "any sensors")):
        if deadline.expired():
            raise TimeoutError(f"the last put ({last}) did not reach both: {got}")
        take(min(0.05, deadline.left()))
    assert got["own sensors"][-1][0] == own_key
    return got


def generate(out: Path, robots: int = 2, *extra: str) -> Path:
    assert security_main(["generate", "--robots", str(robots), "--out", str(out), *extra]) == 0
    return out


@pytest.fixture(scope="module")
def plain_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generate(tmp_path_factory.mktemp("secure"))


@pytest.fixture(scope="module")
def tls_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generate(tmp_path_factory.mktemp("tls"), 2, "--tls")


# --- the generator ------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    [], ["generate"], ["generate", "--robots", "2"], ["generate", "--out", "x"],
    ["generate", "--robots", "0", "--out", "x"], ["generate", "--robots", "two", "--out", "x"],
    ["generate", "--robots", "2", "--out", "x", "--run-id", "a/b"],
    ["generate", "--robots", "2", "--out", "x", "--days", "0"],
])
def test_bad_arguments_exit_2(argv: list[str], tmp_path: Path,
                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        security_main(argv)
    assert exc.value.code == 2
    assert not (tmp_path / "x").exists()


def test_existing_folder_needs_force_and_cli_runs_as_module(tmp_path: Path) -> None:
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "rant.security", "generate", "--robots", "1", "--out",
           str(out)]
    assert subprocess.run(cmd, cwd=ROOT, capture_output=True).returncode == 0
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 2 and "--force" in again.stderr
    assert subprocess.run([*cmd, "--force"], cwd=ROOT, capture_output=True).returncode == 0


def test_every_role_gets_a_private_config_and_its_own_password(plain_dir: Path) -> None:
    assert roles(2) == ["world", "supervisor", "observer", "agent-0", "agent-1"]
    names = [*roles(2), "router"]  # and a zenohd router's config (router.json5)
    lines = (plain_dir / "credentials.txt").read_text().splitlines()
    users = dict(line.split(":", 1) for line in lines)
    assert sorted(users) == sorted(names)
    assert len(set(users.values())) == len(names)
    assert all(len(p) >= 32 for p in users.values())
    for name in names:
        path = plain_dir / f"{name}.json5"
        assert path.stat().st_mode & 0o077 == 0, f"{path} readable by others"
        conf = json.loads(path.read_text())
        zenoh.Config.from_file(str(path))  # Zenoh accepts it
        auth = conf["transport"]["auth"]["usrpwd"]
        assert (auth["user"], auth["password"]) == (name, users[name])
        if name == "router":  # zenohd listens where agents reach it: the file says so
            assert conf["mode"] == "router" and conf["listen"]["endpoints"] == [
                "tcp/0.0.0.0:7447"]
        else:
            assert conf["listen"]["endpoints"] == []  # nobody listens unless launch says so
        listener = name in ("world", "supervisor", "router")
        assert ("access_control" in conf) == listener
        assert ("dictionary_file" in auth) == listener


def _agent_rules(conf: dict, robot: int) -> list[dict]:
    acl = conf["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    policy = next(p for p in acl["policies"] if p["subjects"] == [f"agent-{robot}"])
    return [r for r in acl["rules"] if r["id"] in policy["rules"]]


@pytest.mark.parametrize("listener", ["world", "supervisor"])
def test_agent_rules_name_only_the_robots_own_keys(plain_dir: Path, listener: str) -> None:
    conf = json.loads((plain_dir / f"{listener}.json5").read_text())
    k = Keys("run")
    for robot in (0, 1):
        other = 1 - robot
        theirs = [k.sensors(other), k.cmd(other), k.radio_up(other), k.radio_down(other),
                  k.ready("agent", other), k.alive("agent", other)]
        for rule in _agent_rules(conf, robot):
            assert rule["permission"] == "allow"
            data_to_agent = rule["flows"] == ["egress"] and rule["messages"] == ["put"]
            for key in rule["key_exprs"]:
                ke = zenoh.KeyExpr(key.replace("rant/*", "rant/run"))
                assert not ke.intersects(zenoh.KeyExpr(f"{k.root}/truth/**")), rule
                if rule["flows"] == ["ingress"] or data_to_agent:
                    assert not any(ke.intersects(zenoh.KeyExpr(t)) for t in theirs), rule
                if rule["flows"] == ["ingress"] and rule["messages"] == ["put"]:
                    assert key.endswith((f"robot/{robot}/cmd", f"radio/up/{robot}",
                                         f"clock/ready/agent/{robot}")), rule


# --- refused and allowed, between sessions of this process ---------------------------------

def test_without_credentials_or_with_a_wrong_password_a_session_never_joins(
        plain_dir: Path, tmp_path: Path) -> None:
    port = free_port_pair()
    ep = f"tcp/127.0.0.1:{port}"
    k = Keys("auth")
    wrong = json.loads((plain_dir / "agent-0.json5").read_text())
    wrong["transport"]["auth"]["usrpwd"]["password"] += "x"
    (tmp_path / "agent-0.json5").write_text(json.dumps(wrong))
    with node(plain_dir, "world", ep) as world, node(plain_dir, "agent-0", None, (ep,)) as probe, \
            node(None, "observer", None, (ep,)) as anon, \
            node(tmp_path, "agent-0", None, (ep,)) as bad:
        for n in (probe, anon, bad):
            n.subscribe(k.sensors(0), "sensors")
            n.subscribe(f"{k.root}/**", "all")
        pub = world.publisher(k.sensors(0))
        got = count(probe, Counter(), {"sensors": 20}, 10.0, [(pub, JUNK)])
        assert got["sensors"] >= 20  # the world published and a rightful session heard it
        for n in (anon, bad):
            assert n.drain() == []
            assert list(n.session.info.peers_zid()) == []
        assert len(list(world.session.info.peers_zid())) == 1  # only the probe got in
        # A session that insists on its link (exit_on_failure) fails to open, with a timeout.
        for conf in (make_config(transport(None), [], [ep]),
                     make_config(transport(tmp_path), [], [ep], "agent-0")):
            conf.insert_json5("connect/exit_on_failure", "true")
            conf.insert_json5("connect/timeout_ms", "1000")
            with pytest.raises(zenoh.ZError, match="Timeout"):
                zenoh.open(conf)


def test_world_listener_refuses_an_agent_truth_and_other_robots_keys(plain_dir: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port_pair()}"
    k = Keys("acl")
    with node(plain_dir, "world", ep) as world, \
            node(plain_dir, "agent-1", None, (ep,)) as agent, \
            node(plain_dir, "observer", None, (ep,)) as obs:
        world.subscribe(k.cmd("*"), "cmd")
        world.subscribe(f"{k.root}/clock/**", "clock")
        world.subscribe(f"{k.root}/radio/**", "radio")
        agent.subscribe(k.truth(), "truth")
        agent.subscribe(f"{k.root}/truth/**", "truth/**")
        agent.subscribe(f"{k.root}/robot/*/sensors", "any sensors")  # not its own: refused
        agent.subscribe(k.sensors(1), "own sensors")
        agent.subscribe(k.sensors(0), "robot 0 sensors")
        obs.subscribe(k.truth(), "truth")
        pumps = [(world.publisher(key, remote_only=True), JUNK)
                 for key in (k.truth(), k.sensors(0), k.sensors(1))]
        seen = _numbered(agent, pumps, k.sensors(1))
        assert count(obs, Counter(), {"truth": 20}, 10.0, pumps)["truth"] >= 20
        # Nothing of truth or of robot 0 reached the agent, on any of its subscriptions.
        assert not any(seen.get(t) for t in ("truth", "truth/**", "robot 0 sensors"))
        assert {key for key, _ in seen["any sensors"]} == {k.sensors(1)}  # its own, only
        # Each subscription reaches the world on its own, so the wildcard may begin later
        # than the exact one; from the first put both have, both hold every put, once.
        own = [n for _, n in seen["own sensors"]]
        wild = [n for _, n in seen["any sensors"]]
        first = max(own[0], wild[0])
        assert [n for n in wild if n >= first] == [n for n in own if n >= first] == list(
            range(first, own[-1] + 1))
        assert own[-1] - first + 1 >= 20  # twenty puts that both subscriptions heard
        # forged puts first, then one allowed put: one link delivers in order, so when the
        # allowed one has arrived every forged one would have too
        for key in (k.cmd(0), k.stop(), k.tick(), k.supervisor_done(), k.ready("supervisor"),
                    k.ready("agent", 0), k.radio_down(1), k.radio_up(1)):
            agent.session.put(key, JUNK)
        agent.session.put(k.cmd(1), JUNK)
        got = count(world, Counter(), {"cmd": 1}, 10.0)
        assert got == Counter({"cmd": 1})


def test_supervisor_listener_refuses_forged_radio_down_stop_and_env(plain_dir: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port_pair()}"
    k = Keys("acl2")
    with node(plain_dir, "supervisor", ep) as sup, \
            node(plain_dir, "agent-1", None, (ep,)) as agent:
        sup.subscribe(k.radio_up("*"), "up")
        sup.subscribe(k.cmd("*"), "cmd")
        sup.subscribe(f"{k.root}/radio/down/**", "down")
        sup.subscribe(f"{k.root}/clock/**", "clock")
        sup.subscribe(k.env(), "env")
        agent.subscribe(k.radio_down(1), "own down")
        agent.subscribe(k.radio_down(0), "robot 0 down")
        agent.subscribe(k.env(), "env")
        # remote_only: the supervisor's own subscribers must not hear its pumps.
        pumps = [(sup.publisher(key, remote_only=True), JUNK)
                 for key in (k.radio_down(0), k.radio_down(1), k.env())]
        seen = count(agent, Counter(), {"own down": 10, "env": 10}, 10.0, pumps)
        assert seen["robot 0 down"] == 0
        stop_all = encode(StopAll(robot=0, tick=1, reason="forged", hotspots=4))
        block = encode(Block(robot=0, tick=1, x=0.0, y=0.0, r=100.0))
        for key, payload in ((k.radio_down(0), stop_all), (k.radio_down(0), block),
                             (k.radio_down(1), stop_all), (k.env(), JUNK),
                             (k.stop(), encode(Stop(tick=0, reason="all_hotspots"))),
                             (k.radio_up(0), JUNK), (k.cmd(0), JUNK)):
            agent.session.put(key, payload)
        agent.session.put(k.radio_up(1), JUNK)
        assert count(sup, Counter(), {"up": 1}, 10.0) == Counter({"up": 1})


def test_tls_needs_a_certificate_of_the_runs_own_ca(tls_dir: Path, tmp_path: Path) -> None:
    port = free_port_pair()
    ep = f"tls/127.0.0.1:{port}"
    k = Keys("tls")
    foreign = generate(tmp_path / "other", 2, "--tls")
    no_cert = json.loads((tls_dir / "agent-0.json5").read_text())
    tls = no_cert["transport"]["link"]["tls"]
    for key in ("connect_certificate_base64", "connect_private_key_base64"):
        del tls[key]
    tls["enable_mtls"] = False
    (tmp_path / "agent-0.json5").write_text(json.dumps(no_cert))
    with node(tls_dir, "world", ep) as world, node(tls_dir, "agent-0", None, (ep,)) as probe:
        probe.subscribe(k.sensors(0), "sensors")
        pump = [(world.publisher(k.sensors(0)), JUNK)]
        assert count(probe, Counter(), {"sensors": 5}, 10.0, pump)["sensors"] >= 5
        refused = [make_config(transport(tmp_path), [], [ep], "agent-0"),  # no client cert
                   make_config(transport(foreign), [], [ep], "agent-0"),  # another CA
                   make_config(transport(plain_dir_of(tls_dir)), [], [ep], "agent-0"),
                   make_config(transport(tls_dir), [], [f"tcp/127.0.0.1:{port}"],
                               "agent-0")]  # plain tcp to a TLS port
        for conf in refused:
            conf.insert_json5("connect/exit_on_failure", "true")
            conf.insert_json5("connect/timeout_ms", "1000")
            with pytest.raises(zenoh.ZError):
                zenoh.open(conf)
        assert len(list(world.session.info.peers_zid())) == 1
    # a TLS set only speaks TLS: it cannot even listen on plain TCP
    with pytest.raises(zenoh.ZError, match="Unsupported protocol"):
        zenoh.open(make_config(transport(tls_dir), [f"tcp/127.0.0.1:{port}"], [], "world"))


def plain_dir_of(tls_dir: Path) -> Path:
    """Right credentials, no TLS at all: the agent-0 file of ``tls_dir`` without its link."""
    out = tls_dir.parent / f"{tls_dir.name}-notls"
    out.mkdir(exist_ok=True)
    conf = json.loads((tls_dir / "agent-0.json5").read_text())
    del conf["transport"]["link"]
    (out / "agent-0.json5").write_text(json.dumps(conf))
    return out


# --- whole missions ------------------------------------------------------------------------

def _attack(secure: Path | None, port: int, run_id: str, total: int
            ) -> tuple[Counter[str], Counter[str], int]:
    """Join a running mission as agent-1 (spy + forger) and as observer; forge mid-run.

    The forger is a session of its own (a session hears its own puts). Returns what the spy
    and the observer received, and how many truth messages the observer had by the forgery.
    """
    k = Keys(run_id)
    eps = (f"tcp/127.0.0.1:{port}", f"tcp/127.0.0.1:{port + 1}")
    with node(secure, "agent-1", None, eps) as spy, node(secure, "observer", None, eps) as obs, \
            node(secure, "agent-1", None, eps) as forger:
        spy.subscribe(k.truth(), "truth")
        spy.subscribe(f"{k.root}/truth/**", "truth/**")
        spy.subscribe(k.sensors(1), "own sensors")
        spy.subscribe(k.sensors(0), "robot 0 sensors")
        spy.subscribe(k.radio_down(0), "robot 0 down")
        obs.subscribe(k.truth(), "truth")
        obs.subscribe(k.progress(), "progress")
        seen = count(spy, Counter(), {"own sensors": 20}, 60.0)
        watched = count(obs, Counter(), {"truth": 20}, 30.0)
        forged_at = watched["truth"]
        assert forged_at < total - 100, "the run ended before the forgery: lengthen it"
        junk_keys = [k.tick(), k.supervisor_done(), k.hello("world"), k.hello("supervisor"),
                     k.ready("supervisor"), k.ready("agent", 0), k.env(), k.truth(),
                     k.sensors(0), k.sensors(1), k.cmd(0), k.radio_up(0), k.progress()]
        forged = [(k.stop(), encode(Stop(tick=0, reason="all_hotspots")))]
        for r in (0, 1):
            forged += [(k.radio_down(r), encode(StopAll(robot=r, tick=0, reason="forged",
                                                        hotspots=4))),
                       (k.radio_down(r), encode(Block(robot=r, tick=0, x=0.0, y=0.0,
                                                      r=100.0)))]
        for _ in range(3):
            for key, payload in [*forged, *((key, JUNK) for key in junk_keys)]:
                forger.session.put(key, payload)
        # allowed garbage, counted exactly at the far end: proof the forger's links worked
        forger.session.put(k.cmd(1), JUNK)  # the world counts it (it relays only valid ones)
        forger.session.put(k.radio_up(1), JUNK)  # the supervisor counts it
        count(spy, seen, {"own sensors": seen["own sensors"] + 20}, 30.0)
        count(obs, watched, {"truth": watched["truth"] + 20}, 30.0)
        seen += Counter(item.topic for item in spy.drain())
        watched += Counter(item.topic for item in obs.drain())
    return seen, watched, forged_at


def _proc(out: Path, name: str) -> dict:
    return json.loads((out / "proc" / f"{name}.json").read_text())


@pytest.mark.slow
def test_secure_mission_survives_a_spying_and_forging_agent(plain_dir: Path,
                                                            tmp_path: Path) -> None:
    port, total = free_port_pair(), 500
    proc = launch(tmp_path, "--secure", str(plain_dir), "--listen", f"tcp/127.0.0.1:{port}",
                  "--robots", "2", "--duration", str(total * 0.032), "--run-id", "sec1",
                  "--weather", "rain")
    try:
        seen, watched, forged_at = _attack(plain_dir, port, "sec1", total)
    finally:
        code = finish(proc, timeout=120)
    assert code == 0, (tmp_path / "launch.log").read_text()
    res = results(tmp_path)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == total
    assert res["robots_lost"] == []
    assert res["messages"]["lost_in_transit"] == 0
    assert res["messages"]["dropped"] > 0  # rain: the radio (radio/down) is in use
    # the spy heard its own sensors every tick, never truth nor another robot's keys
    assert seen["own sensors"] >= 40
    assert seen["truth"] == seen["truth/**"] == 0
    assert seen["robot 0 sensors"] == seen["robot 0 down"] == 0
    assert watched["truth"] >= 40  # while an observer with rights did get truth
    # forged STOP, STOP_ALL and BLOCK changed nothing: everyone ran every tick
    sup = _proc(tmp_path, "supervisor")
    assert sup["ticks"] == total and sup["stop_reason"] == ""
    for r in (0, 1):
        agent = _proc(tmp_path, f"agent-{r}")
        assert agent["ticks_handled"] == total and agent["invalid"] == 0
    # exactly the allowed junk arrived (cmd/1 at the world, radio/up/1 at the supervisor)
    assert _proc(tmp_path, "world")["invalid"] == 1
    assert sup["invalid"] == 1
    assert forged_at < total - 100


@pytest.mark.slow
def test_without_access_control_the_same_forged_stop_ends_the_supervisor(
        tmp_path: Path) -> None:
    """Control: the attack of the secure test is real when no ACL is configured.

    The run is far longer than the test: the spy must hear 20 TRUTH before it ends, and
    a 500-tick run (16 s simulated, about a second of wall time) once ended first in a
    clean clone's suite (2026-12-22), so nothing came. The forged STOP ends it instead."""
    port, total = free_port_pair(), 30_000
    proc = launch(tmp_path, "--listen", f"tcp/127.0.0.1:{port}", "--robots", "2",
                  "--duration", str(total * 0.032), "--run-id", "open1")
    try:
        k = Keys("open1")
        eps = (f"tcp/127.0.0.1:{port}", f"tcp/127.0.0.1:{port + 1}")
        with node(None, "agent-1", None, eps) as spy:
            spy.subscribe(k.truth(), "truth")
            seen = count(spy, Counter(), {"truth": 20}, 60.0)
            spy.session.put(k.stop(), encode(Stop(tick=0, reason="all_hotspots")))
            spy.session.put(k.cmd(0), JUNK)
            # the supervisor obeys and exits; then stop the rest (the world would wait on)
            with contextlib.suppress(psutil.NoSuchProcess):
                psutil.Process(pids(tmp_path)["supervisor"]).wait(timeout=30)
            proc.send_signal(signal.SIGINT)
    finally:
        finish(proc, timeout=120)
    assert seen["truth"] >= 20  # without ACL anyone reads the truth
    sup = _proc(tmp_path, "supervisor")
    assert sup["ticks"] < total  # the forged STOP stopped it mid-run
    assert _proc(tmp_path, "world")["invalid"] >= 1


@pytest.mark.slow
def test_tls_mission_completes(tls_dir: Path, tmp_path: Path) -> None:
    # No --listen: launch.py reads the set's manifest and listens on TLS by itself.
    total = 300
    proc = launch(tmp_path, "--secure", str(tls_dir), "--robots", "2", "--duration",
                  str(total * 0.032), "--run-id", "tls1", "--weather", "rain")
    assert finish(proc, timeout=120) == 0, (tmp_path / "launch.log").read_text()
    res = results(tmp_path)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == total
    assert res["robots_lost"] == [] and res["messages"]["lost_in_transit"] == 0
    assert res["messages"]["dropped"] > 0
    assert all(v["invalid"] == 0 for v in res["messages"]["per_process"].values())
    assert json.loads((tmp_path / "endpoints.json").read_text())["world"].startswith("tls/")


# --- the run's config over Zenoh (issue 17) --------------------------------------------------

def _serve(session: zenoh.Session, keys: list[str]) -> tuple[threading.Event, threading.Thread]:
    """Answer queries on ``keys`` from ``session`` on a thread (the world's idle)."""
    from rant.core.messages import RunConfig

    qs = [session.declare_queryable(key, zenoh.handlers.FifoChannel(16)) for key in keys]
    payload = encode(RunConfig(run_id="acl", toml="x = 1", config=""))
    done = threading.Event()

    def pump() -> None:
        while not done.is_set():
            for key, q in zip(keys, qs, strict=True):
                while (query := q.try_recv()) is not None:
                    query.reply(key, payload)
            done.wait(0.005)

    t = threading.Thread(target=pump, daemon=True)
    t.start()
    return done, t


def _answers(session: zenoh.Session, selector: str, tries: int = 20) -> int:
    """Replies to ``selector`` (asked up to ``tries`` times until one comes)."""
    for _ in range(tries):
        got = sum(r.ok is not None for r in session.get(selector, timeout=0.3))
        if got:
            return got
    return 0


def test_an_agent_may_query_the_runs_config_and_nothing_else(plain_dir: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port_pair()}"
    k = Keys("acl")
    with node(plain_dir, "world", ep) as world, node(plain_dir, "agent-0", None, (ep,)) as a:
        done, t = _serve(world.session, [k.config(), k.progress()])
        try:
            assert _answers(a.session, k.config()) == 1
            assert _answers(a.session, "rant/*/config") == 1  # the form an agent asks first
            assert _answers(a.session, k.progress(), tries=3) == 0  # denied by the ACL
        finally:
            done.set()
            t.join(5)


def test_the_generated_router_carries_the_config_query_between_world_and_agent(
        plain_dir: Path, tmp_path: Path) -> None:
    """router.json5 opened as a router session in this process: world (a peer) and agent-0
    (a client: Zenoh 1.10 routes nothing between two peers through a router, measured) dial
    it only, no link between them; the agent fetches the config through it, and the
    router's own ACL refuses the agent's query for any other key."""
    port = free_port_pair()
    conf = json.loads((plain_dir / "router.json5").read_text())
    conf["listen"]["endpoints"] = [f"tcp/127.0.0.1:{port}"]
    path = tmp_path / "router.json5"
    path.write_text(json.dumps(conf))
    ep = f"tcp/127.0.0.1:{port}"
    k = Keys("acl")
    with zenoh.open(zenoh.Config.from_file(str(path))), \
            node(plain_dir, "world", None, (ep,)) as world, \
            Node(make_config(replace(transport(plain_dir), mode="client"), [], (ep,),
                             "agent-0")) as a:
        done, t = _serve(world.session, [k.config(), k.progress()])
        try:
            assert _answers(a.session, k.config()) == 1
            assert _answers(a.session, k.progress(), tries=3) == 0
        finally:
            done.set()
            t.join(5)
