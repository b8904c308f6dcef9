"""The real runtime: world, supervisor and agents as separate OS processes over Zenoh."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from runtime_helpers import finish, observed_launch, pid_alive, pids, results

from rant.analysis.mission import run_mission
from rant.core.config import load_config
from rant.core.keys import Keys
from rant.launch.launcher import resolve

pytestmark = pytest.mark.slow


def _cfg(tmp: Path, *extra: str):
    return resolve(load_config(overrides=[f'run.out="{tmp}"', *extra]))


def test_five_agent_processes_see_every_tick_once_in_order(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "run.robots=5", "run.duration_s=32.0", 'run.weather="rain"')
    res = run_mission(cfg, quiet=True)
    ticks = res["ticks"]
    assert ticks == 1000 and res["stop_reason"] in ("time_limit", "all_hotspots")
    per = res["messages"]["per_process"]
    assert set(per) == {"world", "supervisor", *(f"agent-{r}" for r in range(5))}
    every = round(cfg.agent.telemetry_period_s / cfg.clock.period_s)
    for r in range(5):
        st = json.loads((tmp_path / "proc" / f"agent-{r}.json").read_text())
        # Each tick handled once, from 0, in order: ticks_handled steps of +1 from 0 end
        # one past the world's last tick, with none seen twice and none skipped.
        assert st["first_tick"] == 0
        assert st["ticks_handled"] == ticks and st["ticks"] == ticks
        assert st["duplicate_ticks"] == 0 and st["ticks_skipped"] == 0
        assert st["lost_in_transit"] == 0
        assert per[f"agent-{r}"]["sent"] > 0 and res["digests"][f"agent-{r}"] != "00" * 16
        # The mind itself saw them in order: its estimate is logged every telemetry tick.
        with np.load(tmp_path / f"agent_{r}" / f"belief_robot{r}.npz") as b:
            logged = b["trajectory_est"][:, 0]
        assert np.array_equal(logged, every * np.arange(logged.size))
        if res["stop_reason"] == "time_limit":
            assert logged.size == -(-ticks // every)
    assert res["messages"]["dropped"] > 0  # rain's radio loss is active
    assert res["messages"]["lost_in_transit"] == 0


def _burner() -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def test_same_seed_with_radio_loss_gives_identical_message_digests(tmp_path: Path) -> None:
    common = ("run.robots=4", "run.duration_s=12.8", "run.seed=7",
              "weather.clear.radio_loss=0.3")
    a = run_mission(_cfg(tmp_path / "a", *common), quiet=True)
    burner = _burner()
    try:
        b = run_mission(_cfg(tmp_path / "b", *common), quiet=True)
    finally:
        burner.kill()
        burner.wait()
    da, db = a["digests"], b["digests"]
    assert set(da) == {"world", "supervisor", "agent-0", "agent-1", "agent-2", "agent-3"}
    assert da == db
    assert a["messages"]["dropped"] > 0
    for key in ("wall_time_s",):
        a.pop(key), b.pop(key)
    assert a == b


def test_sigkilled_agent_is_reported_and_run_completes(tmp_path: Path) -> None:
    with observed_launch(tmp_path, "kill1", 3, "--duration", "20") as (obs, proc):
        obs.wait_tick(150, timeout=60)
        os.kill(pids(tmp_path)["agent-1"], signal.SIGKILL)
        assert finish(proc, timeout=120) == 0
    res = results(tmp_path)
    assert res["stop_reason"] in ("time_limit", "all_hotspots")
    lost = res["robots_lost"]
    assert [x["robot"] for x in lost] == [1]
    assert 150 <= lost[0]["tick"] < res["ticks"]


def test_ctrl_c_on_launch_stops_every_child_and_writes_results(tmp_path: Path) -> None:
    # A mission short enough to reach its time limit within finish()'s timeout: a Ctrl-C
    # that did not stop the world would end it with "time_limit" at the full tick count.
    duration = 60.0
    full = round(duration / load_config().clock.period_s)
    with observed_launch(tmp_path, "ctrlc1", 3, "--duration", str(duration)) as (obs, proc):
        seen = obs.wait_tick(50, timeout=60)
        children = pids(tmp_path)
        proc.send_signal(signal.SIGINT)
        code = finish(proc, timeout=60)
    assert code == 130
    assert set(children) == {"world", "supervisor", "agent-0", "agent-1", "agent-2"}
    assert not [name for name, pid in children.items() if pid_alive(pid)]
    res = results(tmp_path)
    assert res["stop_reason"] == "interrupted"
    world = json.loads((tmp_path / "proc" / "world.json").read_text())
    assert world["stop_reason"] == "interrupted"  # the world stopped on the signal itself
    assert seen <= res["ticks"] < full
    # Every child wrote its outputs on the way down: the world its completed ticks, the
    # others at most the tick the world was in when it stopped (res["ticks"] itself).
    with np.load(tmp_path / "trajectories_true.npz") as tr:
        assert tr["x"].shape == (3, res["ticks"])
    sup = json.loads((tmp_path / "proc" / "supervisor.json").read_text())
    assert seen <= sup["ticks"] <= res["ticks"] + 1
    for r in range(3):
        st = json.loads((tmp_path / "proc" / f"agent-{r}.json").read_text())
        assert seen <= st["ticks_handled"] <= res["ticks"] + 1
    assert (tmp_path / "maps.npz").exists()


def _garbage(rng, valid: bytes) -> list[bytes]:
    import msgpack

    return [
        bytes(rng.integers(0, 256, size=int(rng.integers(1, 64)), dtype="uint8")),
        valid[: max(1, len(valid) // 2)],  # truncated real message
        msgpack.packb({"type": "WHEEL_CMD", "tick": "soon", "robot": 0, "left": 1, "right": 1}),
        msgpack.packb({"type": "SAMPLE_REQUEST", "robot": 0, "tick": 1, "seq": 0,
                       "x": float("nan"), "y": 0.0}),
        msgpack.packb({"type": "SENSORS", "tick": -5}),
        msgpack.packb([1, 2, 3]),
        b"",
    ]


@pytest.mark.parametrize("hosted", [False, True], ids=["solo", "hosted"])
def test_garbage_on_every_key_is_counted_and_nothing_dies(tmp_path: Path, hosted: bool) -> None:
    """Hostile payloads on every key (the hosted run adds its bundle keys and forged bundles)."""
    import numpy as np

    from rant.core import bundle
    from rant.core.messages import SampleRequest, WheelCmd, encode

    robots = 3
    run_id = f"junk{int(hosted)}"
    k = Keys(run_id)
    keys = [k.tick(), k.supervisor_done(), k.stop(), k.env(), k.progress(), k.hello("world"),
            k.hello("supervisor"), k.ready("supervisor"), k.truth(), f"{k.root}/unknown/key"]
    for r in range(robots):
        keys += [k.sensors(r), k.cmd(r), k.radio_up(r), k.radio_down(r),
                 k.ready("agent", r)]
    if hosted:
        keys += [k.host_sensors(0), k.host_cmd(0), k.host_cmd(1)]
    valid = encode(SampleRequest(robot=0, tick=1, seq=0, x=0.0, y=0.0))
    # Well-formed bundles with bad items: junk, a command from a robot of no such host.
    forged = [bundle.pack([b"junk", valid]),
              bundle.pack([encode(WheelCmd(tick=10**6, robot=2, left=0.0, right=0.0,
                                           n_up=0))])]
    rng = np.random.default_rng(3)
    extra = ("--set", "run.agents_per_process=3") if hosted else ()
    with observed_launch(tmp_path, run_id, robots, "--duration", "16", *extra) as (obs, proc):
        obs.wait_tick(20, timeout=60)
        pubs = [obs.node.publisher(key) for key in keys]
        for _ in range(5):
            for pub in pubs:
                for payload in [*_garbage(rng, valid), *(forged if hosted else ())]:
                    pub.put(payload)
        obs.wait_tick(300, timeout=60)
        code = finish(proc, timeout=120)
    assert code == 0
    res = results(tmp_path)
    assert res["stop_reason"] in ("time_limit", "all_hotspots")
    assert res["robots_lost"] == []
    per = res["messages"]["per_process"]
    # A host counts its shared decoder's refusals once, on its first robot.
    agents = ["agent-0"] if hosted else [f"agent-{r}" for r in range(robots)]
    for name in ["world", "supervisor", *agents]:
        assert per[name]["invalid"] > 0, f"{name} saw no invalid input"
    if hosted:
        world = json.loads((tmp_path / "proc" / "world.json").read_text())
        assert world["bundled_hosts"] == {"0": [0, 1, 2]}


def test_agents_sharing_a_process_give_the_same_results(tmp_path: Path) -> None:
    common = ("run.robots=4", "run.duration_s=9.6", "run.seed=5", 'run.weather="rain"')
    solo = run_mission(_cfg(tmp_path / "solo", *common), quiet=True)
    shared = run_mission(_cfg(tmp_path / "shared", *common, "run.agents_per_process=4"),
                         quiet=True)
    assert solo["messages"]["per_process"] == shared["messages"]["per_process"]
    assert solo["digests"] == shared["digests"]
    assert solo["messages"]["dropped"] > 0
    # The shared host's body link really went bundled, and the solo one did not.
    bundled = [json.loads((tmp_path / d / "proc" / "world.json").read_text())["bundled_hosts"]
               for d in ("solo", "shared")]
    assert bundled == [{}, {"0": [0, 1, 2, 3]}]
    for res in (solo, shared):
        res.pop("wall_time_s")
    assert solo == shared


HOSTILE_DURATION_S = 32.0


@pytest.fixture(scope="module")
def clean_reference(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The 3-robot run the hostile-key runs are compared with, without any hostile input."""
    out = tmp_path_factory.mktemp("clean")
    return run_mission(_cfg(out, "run.robots=3", f"run.duration_s={HOSTILE_DURATION_S}"),
                       quiet=True)


def _hostile(kind: str, k: Keys, tick: int) -> list[tuple[str, bytes]]:
    """(key, payload) pairs: keys whose robot chunk is a Unicode digit, or is no number at
    all with payloads speaking for robot 1 in the ticks to come."""
    from rant.core.messages import SampleRequest, WheelCmd, encode

    # Progress comes every 0.25 s, so the world may be well past ``tick``: cover the rest.
    ahead = range(tick + 1, round(HOSTILE_DURATION_S / load_config().clock.period_s))
    cmd = [encode(WheelCmd(tick=t, robot=1, left=5.0, right=-5.0, n_up=0)) for t in ahead]
    up = [encode(SampleRequest(robot=1, tick=t, seq=900_000 + t, x=0.0, y=0.0))
          for t in ahead]
    if kind == "none":  # the control: the comparison itself holds
        return []
    if kind == "unicode":
        return [(key, p) for key in (f"{k.root}/robot/²/cmd", f"{k.root}/radio/up/²",
                                     f"{k.root}/host/²/cmd") for p in cmd[:3]]
    return ([(f"{k.root}/robot/x/cmd", p) for p in cmd]
            + [(f"{k.root}/radio/up/x", p) for p in up])


@pytest.mark.parametrize("kind", [
    "none",
    "unicode",
    "no-robot-key",
])
def test_hostile_keys_change_nothing(tmp_path: Path, clean_reference: dict, kind: str) -> None:
    """Payloads on keys that name no robot of the run are refused: the run completes and
    every process's message digest is that of the same run without them."""
    run_id = f"hkey{kind[0]}"
    with observed_launch(tmp_path, run_id, 3, "--duration", str(HOSTILE_DURATION_S)) as (
            obs, proc):
        tick = obs.wait_tick(20, timeout=60)
        for key, payload in _hostile(kind, Keys(run_id), tick):
            obs.node.publisher(key).put(payload)
        code = finish(proc, timeout=120)
    assert code == 0
    res = results(tmp_path)
    assert res["digests"] == clean_reference["digests"]
    for key in ("metrics", "localisation", "hotspots_found", "robots_lost", "ticks"):
        assert res[key] == clean_reference[key]
