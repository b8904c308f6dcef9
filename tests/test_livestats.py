"""Live statistics (rant/net/livestats.py): inbox depth per window, lines on a period, and a
mission whose results do not change when every process writes them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from rant.analysis.mission import run_mission
from rant.core.config import ConfigError, load_config
from rant.launch.launcher import resolve
from rant.net.livestats import LiveStats, live_stats
from rant.net.transport import Inbound, Node, make_config

TRANSPORT = load_config().transport
NOT_RESULTS = ("wall_time_s", "git_commit", "rant_version")  # wall clock and provenance


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


def test_polled_node_reports_the_deepest_drain_since_the_last_line(tmp_path: Path) -> None:
    with zenoh.open(make_config(TRANSPORT)) as session:
        node = Node(session=session, poll=True)
        node.subscribe("soak/test", "t")
        pub = node.publisher("soak/test")
        for i in range(3):
            pub.put(bytes([i]))  # same session: in the channel when put returns
        live = LiveStats(tmp_path / "live" / "x.jsonl", 10.0, {"x": node}, lambda: 7)
        assert len(node.drain()) == 3
        live.write()
        pub.put(b"a")
        assert len(node.drain()) == 1
        live.write()
        node.close()
    first, second = _lines(tmp_path / "live" / "x.jsonl")
    assert first["tick"] == 7 and first["inbox"] == {"x": 3} and first["inbox_max"] == {"x": 3}
    # The window was reset by the first line; the run's deepest stays.
    assert second["inbox"] == {"x": 1} and second["inbox_max"] == {"x": 3}


def test_callback_node_counts_what_waits_behind_the_sample_taken(tmp_path: Path) -> None:
    with Node(make_config(TRANSPORT)) as node:
        for i in range(4):
            node.inbox.put(Inbound("t", "k", bytes([i])))
        assert node.next(0.0) is not None
        assert (node.window_backlog, node.max_backlog) == (3, 3)
        node.window_backlog = 0
        assert node.next(0.0) is not None
        assert (node.window_backlog, node.max_backlog) == (2, 3)


def test_lines_come_once_a_period(tmp_path: Path) -> None:
    ticks = iter(range(100))
    with Node(make_config(TRANSPORT)) as node:
        live = LiveStats(tmp_path / "w.jsonl", 2.0, {"world": node}, lambda: next(ticks))
        for now in (100.0, 100.5, 101.9, 102.0, 103.0, 104.1):
            live.poll(now)
    assert [x["tick"] for x in _lines(tmp_path / "w.jsonl")] == [0, 1, 2]  # 100, 102, 104.1


def test_off_by_default_and_never_negative(tmp_path: Path) -> None:
    cfg = load_config()
    assert cfg.clock.live_stats_s == 0.0
    assert live_stats(cfg.clock.live_stats_s, tmp_path, "world", {}, lambda: 0) is None
    assert not (tmp_path / "live").exists()
    with pytest.raises(ConfigError, match=r"clock\.live_stats_s"):
        load_config(overrides=["clock.live_stats_s=-1"])


def _mission(out: Path, *extra: str) -> dict:
    cfg = resolve(load_config(overrides=[
        f'run.out="{out}"', "run.robots=3", "run.duration_s=20.0", "run.seed=3",
        'run.weather="rain"', *extra]))
    res = run_mission(cfg, quiet=True)
    for key in NOT_RESULTS:
        res.pop(key, None)
    return res


@pytest.mark.slow
@pytest.mark.parametrize("deployment", ["processes", "one-process"])
def test_results_are_the_same_with_live_statistics_on(tmp_path: Path, deployment: str) -> None:
    dep = f'run.deployment="{deployment}"'
    off = _mission(tmp_path / "off", dep)
    on = _mission(tmp_path / "on", dep, "clock.live_stats_s=0.05")
    assert on == off
    assert off["stop_reason"] == "time_limit" and off["messages"]["dropped"] > 0
    assert not (tmp_path / "off" / "live").exists()
    names = {p.stem for p in (tmp_path / "on" / "live").glob("*.jsonl")}
    roles = {"world", "supervisor", "agent-0", "agent-1", "agent-2"}
    if deployment == "processes":
        assert names == roles
        world = _lines(tmp_path / "on" / "live" / "world.jsonl")
    else:
        assert names == {"mission"}
        world = _lines(tmp_path / "on" / "live" / "mission.jsonl")
        assert set(world[-1]["inbox"]) == roles
    ticks = [x["tick"] for x in world]
    assert ticks == sorted(ticks) and ticks[-1] > 0 and len(ticks) > 2
