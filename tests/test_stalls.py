"""A stall is not a death (issue 16): a process paused within ``faults.stall_timeout_s`` is
waited for in lockstep; past it, it is handled as dead, and a supervisor that ends any way
but a clean stop is restarted.

The unit tests check the pieces (the lease, the waits, the launcher's causes); the slow ones
pause a real process with SIGSTOP, hold it 10 s and resume it with SIGCONT.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest
from runtime_helpers import Observer, finish, observed_launch, pids, results

from rant.core.config import ConfigError, load_config
from rant.core.messages import Block, Codec, Sensors, encode
from rant.launch.launcher import exit_cause
from rant.net.transport import link_lease_ms, make_config

PAUSE_S = 10.0  # s (wall) ; the pause: three leases of old, a third of the stall timeout
SETTLE_S = 2.0  # s (wall) ; progress already on its way when the pause began arrives in this
PERIOD_S = 0.032  # s ; clock.period_s of the default config
DURATION_S = 12.0  # s (simulated) ; 375 ticks: a few hundred, so the whole file stays short
PAUSE_AT_TICK = 100  # pause once the world reports this tick


# ------------------------------------------------------------------------------- unit


@pytest.mark.parametrize("keep_alives", [1, 2, 4, 10])
@pytest.mark.parametrize("stall_s", [0.5, 30.0])
def test_the_lease_outlasts_a_stall_of_the_timeout(keep_alives: int, stall_s: float) -> None:
    """The silence a link survives (a lease less one keep-alive interval) covers the stall
    timeout whatever the keep-alive count, and the configured lease stays the floor."""
    cfg = load_config(overrides=[f"transport.keep_alives_per_lease={keep_alives}"])
    lease = link_lease_ms(cfg.transport, stall_s)
    interval = lease / keep_alives
    survives = lease - interval if keep_alives > 1 else lease / 2
    assert survives >= stall_s * 1000.0
    assert lease >= cfg.transport.lease_ms
    assert link_lease_ms(cfg.transport) == cfg.transport.lease_ms  # a bare node: as before
    conf = json.loads(str(make_config(cfg.transport, [], [], "world", stall_s)))
    assert conf["transport"]["link"]["tx"]["lease"] == lease


def test_the_default_lease_follows_the_stall_timeout() -> None:
    """Default config: 30 s stall timeout, 4 keep-alives per lease -> a 40 s lease (one
    keep-alive every 10 s on an idle link); a longer stall timeout lengthens it."""
    cfg = load_config()
    assert cfg.faults.stall_timeout_s == 30.0
    assert link_lease_ms(cfg.transport, cfg.faults.stall_timeout_s) == 40000
    longer = load_config(overrides=["faults.stall_timeout_s=60"])
    assert link_lease_ms(longer.transport, longer.faults.stall_timeout_s) == 80000


@pytest.mark.parametrize("value", ["0", "-1.0"])
def test_a_stall_timeout_must_be_positive(value: str) -> None:
    with pytest.raises(ConfigError, match=r"faults\.stall_timeout_s' must be positive"):
        load_config(overrides=[f"faults.stall_timeout_s={value}"])


TOKEN_HOLDER = """
import sys
from rant.core.config import load_config
from rant.net.transport import Node, make_config
cfg = load_config(overrides=sys.argv[2:])
node = Node(make_config(cfg.transport, [sys.argv[1]], [], "world", cfg.faults.stall_timeout_s))
node.declare_alive("stalltest/alive/world/0")
print("up", flush=True)
sys.stdin.read()
"""


def test_a_token_outlives_a_pause_within_the_stall_timeout_and_goes_past_it() -> None:
    """Zenoh itself, with the derived lease: a peer paused for half the stall timeout keeps
    its liveliness token; paused on, it loses it (between the timeout and the lease)."""
    import subprocess
    import sys

    from runtime_helpers import ROOT

    from rant.net.transport import Node, free_tcp_endpoint

    over = ["faults.stall_timeout_s=2.0", "transport.lease_ms=1"]  # lease 2667 ms
    cfg = load_config(overrides=over)
    ep = free_tcp_endpoint()
    child = subprocess.Popen([sys.executable, "-c", TOKEN_HOLDER, ep, *over], cwd=ROOT,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert child.stdout is not None and child.stdout.readline() == b"up\n"
        with Node(make_config(cfg.transport, [], [ep], "agent-0",
                              cfg.faults.stall_timeout_s)) as node:
            node.watch_alive("stalltest/alive/**")
            first = node.next(10.0)
            assert first is not None and first.alive
            os.kill(child.pid, signal.SIGSTOP)
            during = node.next(cfg.faults.stall_timeout_s / 2)  # a pause of half the timeout
            os.kill(child.pid, signal.SIGCONT)
            assert during is None  # no DELETE: the link held
            os.kill(child.pid, signal.SIGSTOP)
            gone = node.next(10.0)  # paused on past the lease
            os.kill(child.pid, signal.SIGCONT)
            assert gone is not None and not gone.alive
    finally:
        child.kill()
        child.wait()


class _Pub:
    def put(self, payload: bytes) -> None:
        pass


class _Node:
    """Enough of a Node for an AgentCore: publishers that go nowhere."""

    def publisher(self, key: str, express: bool = False) -> _Pub:
        return _Pub()


def _core(overrides: list[str]) -> Any:
    from agent.core import AgentCore

    cfg = load_config(overrides=["run.robots=2", *overrides])
    return AgentCore(cfg, 0, _Node(), mind=None, codec=Codec(2))  # type: ignore[arg-type]


def _sensors(tick: int, n_down: int) -> Sensors:
    return Sensors(tick=tick, robot=0, enc_l=0.0, enc_r=0.0, compass=0.0, ir=[1.0] * 16,
                   n_down=n_down)


def test_an_agent_waits_the_stall_timeout_for_counted_messages() -> None:
    """A counted radio-down message not here yet: the supervisor may be paused, so the wait
    lasts ``faults.stall_timeout_s``, not ``clock.message_timeout_s``; the message
    coming completes the tick."""
    core = _core(["faults.stall_timeout_s=300", "clock.message_timeout_s=5"])
    core.accept_sensors_msg(_sensors(5, n_down=1))
    assert not core.ready()
    assert core.overdue.left() > 200  # the stall timeout, not the message timeout
    core.accept_down(encode(Block(robot=0, tick=4, x=0.0, y=0.0, r=1.0)))
    assert core.ready()  # the message came after all: the tick is complete
    assert core.overdue is None and core.counters.lost_in_transit == 0


def test_exit_causes_name_the_signal_or_the_reason(tmp_path: Path) -> None:
    log = tmp_path / "supervisor.log"
    log.write_text("supervisor: resumed at tick 3\nsupervisor: supervisor: world disappeared\n\n")
    assert exit_cause(-signal.SIGKILL, log) == "killed by SIGKILL"
    assert exit_cause(-signal.SIGSEGV, log) == "killed by SIGSEGV"
    four = exit_cause(4, log)
    assert four.startswith("lost the world") and four.endswith("world disappeared")
    assert exit_cause(130, log) == "interrupted (SIGTERM or SIGINT)"  # no log line: not an error
    assert exit_cause(7, tmp_path / "missing.log") == "exit code 7"


# ------------------------------------------------------------------------------- slow

ROLES = {"world": "world", "supervisor": "supervisor", "agent": "agent-1",
         "agent host": "agents-0-1"}
ROLE_ARGS = {"agent host": ("--set", "run.agents_per_process=2")}


def _quiet_for(obs: Observer, seconds: float) -> int:
    """Take the observer's messages for ``seconds``; the last tick the world reported."""
    with contextlib.suppress(TimeoutError):
        obs.wait_tick(1 << 30, timeout=seconds)  # never reached: returns by its timeout
    return obs.tick


def _pause(obs: Observer, pid: int) -> tuple[int, int]:
    """SIGSTOP ``pid`` for :data:`PAUSE_S`, then SIGCONT; the ticks reported after the first
    :data:`SETTLE_S` and at the end of the pause."""
    os.kill(pid, signal.SIGSTOP)
    try:
        settled = _quiet_for(obs, SETTLE_S)
        held = _quiet_for(obs, PAUSE_S - SETTLE_S)
    finally:
        os.kill(pid, signal.SIGCONT)
    return settled, held


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The fault-free run every paused run is compared with (same seed, same length)."""
    from rant.analysis.mission import run_mission
    from rant.launch.launcher import resolve

    out = tmp_path_factory.mktemp("ref")
    cfg = resolve(load_config(overrides=[
        f'run.out="{out}"', "run.robots=3", f"run.duration_s={DURATION_S}", "run.seed=5"]))
    return run_mission(cfg, quiet=True)


@pytest.mark.slow
@pytest.mark.parametrize("role", list(ROLES))
def test_a_role_paused_within_the_stall_timeout_is_waited_for(
        tmp_path: Path, role: str, reference: dict[str, Any]) -> None:
    """Any one role paused for 10 s mid-run: the lockstep run holds still, then carries on
    to its time limit with every robot there, and its results are the fault-free run's
    (in lockstep nothing was in flight that a pause could change)."""
    run_id = "stall-" + role.replace(" ", "-")
    with observed_launch(tmp_path, run_id, 3, "--duration", str(DURATION_S), "--seed", "5",
                         *ROLE_ARGS.get(role, ())) as (obs, proc):
        obs.wait_tick(PAUSE_AT_TICK, timeout=120)
        settled, held = _pause(obs, pids(tmp_path)[ROLES[role]])
        assert finish(proc, timeout=120) == 0
    assert held == settled < round(DURATION_S / PERIOD_S)  # nothing moved while it was paused
    res = results(tmp_path)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == round(DURATION_S / PERIOD_S)
    assert res["robots_lost"] == [] and [x["tick"] for x in res["robots_joined"]] == [0] * 3
    assert res["supervisor_restarts"] == [] and res["supervisor_events"] == []
    assert res["messages"]["lost_in_transit"] == 0
    ref = dict(reference)
    # Wall time, and the provenance of the code that ran (a commit made while the suite ran
    # changes it), are not results.
    for key in ("wall_time_s", "git_commit", "rant_version"):
        res.pop(key), ref.pop(key)
    assert res == ref


@pytest.mark.slow
def test_a_supervisor_paused_past_the_stall_timeout_is_restarted(tmp_path: Path) -> None:
    """Past the stall timeout the supervisor is handled as dead: the world waits for a new
    one, and the launcher, seeing its token gone while the process is stopped, starts one
    with --resume at once; the paused one, resumed, finds a newer generation and steps
    aside (tests/test_environment.py has the details), so the run completes with the
    restart and its cause in results.json."""
    with observed_launch(tmp_path, "stall-past", 3, "--duration", str(DURATION_S), "--set",
                         "faults.stall_timeout_s=2.0") as (obs, proc):
        obs.wait_tick(PAUSE_AT_TICK, timeout=120)
        first = pids(tmp_path)["supervisor"]
        _pause(obs, first)
        assert finish(proc, timeout=180) == 0
    res = results(tmp_path)
    assert res["stop_reason"] == "time_limit" and res["ticks"] == round(DURATION_S / PERIOD_S)
    assert res["robots_lost"] == []
    (restart,) = res["supervisor_restarts"]
    assert restart["exit_code"] is None and restart["cause"].startswith("silent past")
    # The world lost it and got a supervisor back (the old one may relink for a moment
    # before it finds the world gone, and be lost again).
    events = [e["event"] for e in res["supervisor_events"]]
    assert events[0] == "lost" and events[-1] == "rejoined" and set(events) == {
        "lost", "rejoined"}
    assert res["supervisor_resumed"] is not None
    assert pids(tmp_path)["supervisor"] != first == pids(tmp_path)["supervisor-stale-1"]
