"""Issue 17: the run's config over Zenoh, the config check in the handshake, start errors.

Fast tests run the world's queryable, an agent's fetch and the handshake's check in this
process over loopback sessions; slow ones (under the heavy lock) start ``launch.py
--no-agents`` and agents by hand from another folder with ``--connect`` alone.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh
from runtime_helpers import ROOT, finish, free_port_pair, launch, results

from agent.process import AgentHost, ConfigMismatchError
from rant.core.config import (
    PER_PROCESS_KEYS,
    config_diff,
    config_digest,
    config_from_toml,
    load_config,
    shared_values,
)
from rant.core.keys import Keys, run_of_config_key
from rant.core.messages import Codec, Hello, Ready, RunConfig, encode
from rant.net.runconfig import ConfigServer, NoRunError, SeveralRunsError, fetch, query_runs
from rant.net.transport import Deadline, Inbound, Node, free_tcp_endpoint, make_config
from rant.testing.doubles import EchoMind, KinematicSim
from world.process import WorldProcess

# --- the digest ---------------------------------------------------------------------------


def test_per_process_keys_name_real_keys() -> None:
    flat = set(shared_values(load_config())) | {k for k in PER_PROCESS_KEYS if "*" not in k}
    cfg = load_config().to_dict()
    for key in PER_PROCESS_KEYS:
        section, _, rest = key.partition(".")
        assert section in cfg, key
        if rest != "*":
            node = cfg
            for part in key.split("."):
                node = node[part]  # KeyError: a typo would silently check nothing
    assert "run.seed" in flat and "run.out" not in shared_values(load_config())


@pytest.mark.parametrize("key,value", [
    ("run.out", "/elsewhere"), ("transport.zenoh_config", "secure/{role}.json5"),
    ("transport.lease_ms", 9000), ("run.agents_per_process", 3),
    ("clock.startup_timeout_s", 300.0), ("faults.reconnect_timeout_s", 99.0),
    ("experiments.alpha", 0.01)])
def test_per_process_keys_leave_the_digest_alone(key: str, value: object) -> None:
    base = load_config()
    other = load_config(overrides=[f"{key}={json.dumps(value)}"])
    assert other != base
    assert config_digest(other) == config_digest(base)
    assert config_diff(base, other) == []


@pytest.mark.parametrize("key,value", [
    ("run.seed", 7), ("agent.pf.particles", 123), ("run.weather", "\"rain\""),
    ("clock.period_s", 0.016), ("world.sensors.gps_sigma_m", 2.5), ("run.run_id", "\"x\"")])
def test_a_shared_key_changes_the_digest_and_is_named(key: str, value: object) -> None:
    base = load_config()
    other = load_config(overrides=[f"{key}={value}"])
    assert config_digest(other) != config_digest(base)
    assert config_diff(base, other) == [key]


def test_the_served_toml_loads_back_to_the_same_digest() -> None:
    cfg = load_config(overrides=["run.seed=11", "run.robots=3", "run.run_id=abc"])
    back = config_from_toml(cfg.to_toml())
    assert back == cfg and config_digest(back) == config_digest(cfg)
    local = config_from_toml(cfg.to_toml(), ["run.out=/tmp/x"])
    assert local.run.out == "/tmp/x" and config_digest(local) == config_digest(cfg)


def test_config_key_round_trip() -> None:
    assert run_of_config_key(Keys("r-1").config()) == "r-1"
    for key in ("rant/r/config/x", "rant//config", "x/r/config", Keys("r").env()):
        assert run_of_config_key(key) is None


def test_handshake_messages_carry_a_digest_and_refuse_junk() -> None:
    codec = Codec(3)
    digest = config_digest(load_config())
    msg = codec.decode(Ready, encode(Ready(role="agent", id=1, config=digest)))
    assert isinstance(msg, Ready) and msg.config == digest
    assert codec.decode(Hello, encode(Hello(role="world", robots=3, config="Z" * 16))) is None
    assert codec.decode(Hello, encode(Hello(role="world", robots=3, config="0" * 17))) is None
    assert codec.invalid == 2


# --- the queryable and the fetch ----------------------------------------------------------


@contextmanager
def serving(*run_ids: str, seed: int = 0) -> Iterator[tuple[str, list[ConfigServer]]]:
    """A 'world' session listening on loopback that serves the config of each run id."""
    endpoint = free_tcp_endpoint()
    cfg0 = load_config()
    with zenoh.open(make_config(cfg0.transport, [endpoint], [], "world")) as session:
        servers = []
        for rid in run_ids:
            cfg = load_config(overrides=[f"run.run_id={rid}", f"run.seed={seed}"])
            servers.append(ConfigServer(session, Keys(rid), cfg, rid))
        done = threading.Event()

        def pump() -> None:  # the world's idle(), on a thread of the test
            while not done.is_set():
                for s in servers:
                    s.serve()
                done.wait(0.005)

        thread = threading.Thread(target=pump, daemon=True)
        thread.start()
        try:
            yield endpoint, servers
        finally:
            done.set()
            thread.join(5)
            for s in servers:
                s.close()


def agent_session(endpoint: str) -> zenoh.Session:
    return zenoh.open(make_config(load_config().transport, [], [endpoint], "agent-0"))


def test_an_agent_fetches_the_only_run_and_its_config_loads() -> None:
    with serving("r1", seed=42) as (ep, servers), agent_session(ep) as s:
        run = fetch(s, None, [ep], timeout_s=20, query_s=0.2, notice_s=5, stream=io.StringIO())
        cfg = config_from_toml(run.toml)
        assert run.run_id == "r1" and cfg.run.seed == 42 and cfg.run.run_id == "r1"
        assert run.config == config_digest(cfg)
        assert servers[0].served >= 1


def test_several_runs_are_refused_by_name_and_run_id_picks_one() -> None:
    with serving("alpha", "beta") as (ep, _), agent_session(ep) as s:
        fetch(s, "alpha", [ep], 20, 0.2, 5, io.StringIO())  # linked: both are declared
        with pytest.raises(SeveralRunsError, match=r"alpha, beta.*--run-id"):
            fetch(s, None, [ep], timeout_s=20, query_s=0.5, notice_s=5, stream=io.StringIO())
        assert fetch(s, "beta", [ep], 20, 0.2, 5, io.StringIO()).run_id == "beta"


def test_an_unknown_run_id_names_the_runs_that_answer() -> None:
    with serving("alpha") as (ep, _), agent_session(ep) as s:
        # wait for the link: the query for alpha answers once the world is reached
        fetch(s, "alpha", [ep], 20, 0.2, 5, io.StringIO())
        notices = io.StringIO()
        with pytest.raises(NoRunError, match=r"run 'gamma'.*runs answering: alpha"):
            fetch(s, "gamma", [ep], timeout_s=1.0, query_s=0.2, notice_s=0.3, stream=notices)
        assert "no world answers for run 'gamma'" in notices.getvalue()
        assert "runs answering: alpha" in notices.getvalue()


def test_with_no_world_the_agent_says_so_and_keeps_trying() -> None:
    nowhere = free_tcp_endpoint()
    notices = io.StringIO()
    with agent_session(nowhere) as s, pytest.raises(NoRunError, match=nowhere):
        fetch(s, None, [nowhere], timeout_s=1.0, query_s=0.2, notice_s=0.3, stream=notices)
    lines = notices.getvalue().splitlines()
    assert lines and all("still trying" in line and nowhere in line for line in lines)


def test_a_reply_whose_run_id_is_not_its_key_is_ignored() -> None:
    with serving("good") as (ep, servers), agent_session(ep) as a:
        session = servers[0].queryable  # the serving session holds a forger beside it
        assert session is not None
        forger = None
        endpoint2 = free_tcp_endpoint()
        tr = load_config().transport
        with zenoh.open(make_config(tr, [endpoint2], [ep], "world")) as w:
            forger = w.declare_queryable(Keys("liar").config(), zenoh.handlers.FifoChannel(8))
            forged = encode(RunConfig(run_id="good", toml="", config=""))
            done, answered = threading.Event(), threading.Event()

            def pump() -> None:
                while not done.is_set():
                    while (query := forger.try_recv()) is not None:
                        query.reply(Keys("liar").config(), forged)
                        answered.set()
                    done.wait(0.005)

            t = threading.Thread(target=pump, daemon=True)
            t.start()
            try:
                with zenoh.open(make_config(tr, [], [ep, endpoint2], "agent-1")) as both:
                    deadline = Deadline(20)
                    while not answered.is_set() and not deadline.expired():
                        found = query_runs(both, None, 0.3)
                        assert set(found) <= {"good"}
                        assert all(m.toml for m in found.values())  # never the forged one
                    assert answered.is_set(), "the forger was never asked"
                    found = query_runs(both, None, 0.5)
                    assert set(found) == {"good"} and found["good"].toml
            finally:
                done.set()
                t.join(5)
                forger.undeclare()
        del a


# --- the check at READY -------------------------------------------------------------------


def test_world_refuses_a_ready_with_another_digest_and_says_who() -> None:
    cfg = load_config(overrides=["run.robots=2", "run.run_id=chk", "clock.startup_timeout_s=0"])
    other = load_config(overrides=["run.robots=2", "run.run_id=chk", "run.seed=9"])
    with Node(make_config(cfg.transport, [], [], "world")) as node:
        world = WorldProcess(cfg, node, KinematicSim(cfg))
        key = Keys("chk").ready("agent", 0)
        world.handle(Inbound("ready", key, encode(Ready(role="agent", id=0,
                                                        config=config_digest(other)))))
        world.handle(Inbound("ready", Keys("chk").ready("agent", 1), encode(
            Ready(role="agent", id=1, config=config_digest(cfg)))))
        assert world.roster.pending == {1}
        assert set(world.gate.refused) == {"agent 0"}
        err = world.gate.startup_error(world.n, world.roster.pending, world.sup.ready)
        text = str(err)
        assert "agent 0 missing" in text and "refused" in text and "agent 0" in text
        assert "supervisor never said READY" in text
        assert err.facts["agents_missing"] == [0] and err.facts["refused"] == {
            "agent 0": config_digest(other)}
        world.gate.close()


def test_agent_refuses_a_world_with_another_seed_naming_run_seed() -> None:
    theirs = load_config(overrides=["run.robots=2", "run.run_id=seedy", "run.seed=1"])
    ours = load_config(overrides=["run.robots=2", "run.run_id=seedy", "run.seed=2"])
    endpoint = free_tcp_endpoint()
    with zenoh.open(make_config(theirs.transport, [endpoint], [], "world")) as w:
        server = ConfigServer(w, Keys("seedy"), theirs, "seedy")
        done = threading.Event()

        def pump() -> None:
            while not done.is_set():
                server.serve()
                done.wait(0.005)

        t = threading.Thread(target=pump, daemon=True)
        t.start()
        try:
            with Node(make_config(ours.transport, [], [endpoint], "agent-0")) as node:
                host = AgentHost(ours, [0], node, {0: EchoMind(ours, 0)})
                fetch(node.session, "seedy", [endpoint], 20, 0.2, 5, io.StringIO())  # linked
                hello = encode(Hello(role="world", robots=2, config=config_digest(theirs)))
                with pytest.raises(ConfigMismatchError, match=r"differing keys run\.seed;"):
                    host.handle(Inbound("hello", Keys("seedy").hello("world"), hello))
                same = encode(Hello(role="world", robots=2, config=config_digest(ours)))
                host.handle(Inbound("hello", Keys("seedy").hello("world"), same))
                assert host.heard_world
        finally:
            done.set()
            t.join(5)
            server.close()


def test_agent_without_config_or_endpoints_exits_2_saying_what_to_give() -> None:
    proc = subprocess.run([sys.executable, "-m", "agent", "--robot-id", "0"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--connect" in proc.stderr


# --- whole missions (heavy: run them under flock /tmp/rant-heavy.lock) ----------------------


def _agent(robot: int, port: int, cwd: Path, *extra: str) -> subprocess.Popen[str]:
    """``python -m agent`` from ``cwd`` (no config there), dialling the run's two ports."""
    return subprocess.Popen(
        [sys.executable, "-m", "agent", "--robot-id", str(robot),
         "--connect", f"tcp/127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{port + 1}",
         *extra], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "RUST_LOG": "error"})


@pytest.mark.slow
def test_agents_join_by_connect_alone_and_a_seed_mismatch_is_refused(tmp_path: Path) -> None:
    port, total, run = free_port_pair(), 60, tmp_path / "run"
    elsewhere = tmp_path / "agent-host"
    elsewhere.mkdir()
    proc = launch(run, "--no-agents", "--listen", f"tcp/127.0.0.1:{port}", "--robots", "2",
                  "--duration", str(total * 0.032), "--run-id", "cfg17", "--seed", "3")
    try:
        # A stale copy of the run's config with another seed: refused, exit 2, run.seed named.
        stale = elsewhere / "stale.toml"
        stale.write_text(load_config(overrides=[
            "run.robots=2", f"run.duration_s={total * 0.032}", "run.run_id=cfg17",
            "run.seed=4"]).to_toml())
        bad = _agent(0, port, elsewhere, "--config", str(stale))
        out, _ = bad.communicate(timeout=120)
        assert bad.returncode == 2, out
        assert "run.seed" in out and "differing keys" in out
        good = [_agent(r, port, elsewhere) for r in (0, 1)]
        logs = [g.communicate(timeout=180)[0] for g in good]
        assert [g.returncode for g in good] == [0, 0], logs
        assert all("joining run cfg17" in text for text in logs)
        assert finish(proc, timeout=120) == 0, (run / "launch.log").read_text()
    finally:
        if proc.poll() is None:
            finish(proc, timeout=60)
    res = results(run)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == total
    for r in (0, 1):  # every agent's outputs are in the launching host's run folder
        assert (run / "proc" / f"agent-{r}.json").is_file()
        assert any((run / f"agent_{r}").iterdir())
    # (the refused agent made runs/cfg17/ there for its own run.out, and wrote nothing in it)
    assert not list(elsewhere.glob("runs/*/agent_*")), "an agent wrote under its own folder"
    assert not list(elsewhere.glob("runs/*/proc/*"))
    printed = (run / "launch.log").read_text()
    assert "python -m agent --robot-id K --connect" in printed and "--config" not in printed


@pytest.mark.slow
def test_no_agent_names_the_missing_agents_and_skips_evaluation(tmp_path: Path) -> None:
    port = free_port_pair()
    proc = launch(tmp_path, "--no-agents", "--listen", f"tcp/127.0.0.1:{port}", "--robots",
                  "2", "--run-id", "lonely", "--set", "clock.startup_timeout_s=4")
    assert finish(proc, timeout=120) == 1
    text = (tmp_path / "launch.log").read_text()
    assert "no agent joined within 4 s: agent 0, 1 missing; start them with: python -m " \
           "agent --robot-id K --connect" in text, text
    assert "world failed to start" not in text and "evaluation failed" not in text
    res = results(tmp_path)
    assert "no agent joined" in res["error"] and res.get("evaluation_error") is None


# --- start-up errors and --secure (no mission) ----------------------------------------------


def test_missing_agents_are_named_with_the_command_that_starts_them(tmp_path: Path) -> None:
    from rant.launch.launcher import Mission, _missing, agent_command
    from rant.net.topology import Topology

    cfg = load_config(overrides=["run.robots=3", "run.run_id=m",
                                 'transport.zenoh_config="/s/{role}.json5"'])
    mission = Mission(cfg, tmp_path)
    mission.agent_hint = agent_command(cfg, Topology.from_listen("tls/0.0.0.0:7447"))
    assert mission.agent_hint == ("python -m agent --robot-id K --connect tls/0.0.0.0:7447 "
                                  "--connect tls/0.0.0.0:7448 --zenoh-config /s/agent-K.json5")
    facts = {"timeout_s": 60.0, "supervisor_ready": True, "agents_missing": [0, 1, 2],
             "refused": {}}
    text = _missing(mission, facts, None)  # type: ignore[arg-type]
    assert text == ("no agent joined within 60 s: agent 0, 1, 2 missing; start them with: "
                    + mission.agent_hint)
    some = _missing(mission, {**facts, "agents_missing": [2], "refused": {"agent 2": "ab"}},
                    None)  # type: ignore[arg-type]
    assert some.startswith("not every agent joined within 60 s: agent 2 missing")
    assert "refused for a config that is not the run's" in some and "agent 2" in some


@pytest.mark.parametrize("tls", [True, False])
def test_secure_picks_tls_endpoints_from_the_manifest(tmp_path: Path, tls: bool) -> None:
    from rant.app.launch_cmd import build_parser, check
    from rant.security.generate import main as generate

    out = tmp_path / "s"
    assert generate(["generate", "--robots", "1", "--out", str(out), *(["--tls"] * tls)]) == 0
    parser = build_parser()
    args = parser.parse_args(["--secure", str(out), "--robots", "1", "--out",
                              str(tmp_path / "run")])
    check(args, parser)
    assert (args.listen or "").startswith("tls/127.0.0.1:") == tls
    assert (args.listen is None) == (not tls)
    wrong = "tcp/127.0.0.1:7447" if tls else "tls/127.0.0.1:7447"
    args = parser.parse_args(["--secure", str(out), "--listen", wrong])
    with pytest.raises(SystemExit) as exc:
        check(args, parser)
    assert exc.value.code == 2
