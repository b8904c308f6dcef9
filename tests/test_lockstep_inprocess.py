"""Lockstep clock over real Zenoh sessions, all roles as threads of the test process."""

from __future__ import annotations

import json
from pathlib import Path

from rant.core.config import load_config
from rant.launch import inprocess
from rant.testing.doubles import EchoJudge, EchoMind, KinematicSim


def test_five_agents_see_every_tick_once_in_order(tmp_path: Path) -> None:
    ticks = 1000
    cfg = load_config(overrides=[
        "run.robots=5", f"run.duration_s={ticks * 0.032}", 'run.run_id="inproc1"',
        f'run.out="{tmp_path}"', "weather.clear.radio_loss=0.3"])
    minds: dict[int, EchoMind] = {}
    judges: list[EchoJudge] = []

    def mind(c, r):
        minds[r] = EchoMind(c, r)
        return minds[r]

    def judge(c):
        judges.append(EchoJudge(c))
        return judges[0]

    run = inprocess.start(cfg, KinematicSim, mind, judge)
    assert run.join(120), "run did not finish"
    assert not run.errors, run.errors
    assert set(run.codes.values()) == {0}, run.codes
    for r in range(5):
        assert minds[r].ticks == list(range(ticks)), f"robot {r} tick sequence wrong"
    world = json.loads((tmp_path / "proc" / "world.json").read_text())
    assert world["ticks"] == ticks and world["stop_reason"] == "time_limit"
    # Radio with 30 % loss: requests the judge saw are exactly those the agents did not drop.
    seen = judges[0].seen
    sent = sum(json.loads((tmp_path / "proc" / f"agent-{r}.json").read_text())["sent"]
               for r in range(5))
    dropped = sum(json.loads((tmp_path / "proc" / f"agent-{r}.json").read_text())["dropped"]
                  for r in range(5))
    assert len(seen) == sent - dropped
    assert 0.2 < dropped / sent < 0.4
    # Every reply that was not dropped reached its robot, in the tick after the request.
    sup = json.loads((tmp_path / "proc" / "supervisor.json").read_text())
    got = sum(len(m.responses) for m in minds.values())
    assert got == sup["sent"] - sup["dropped"]
