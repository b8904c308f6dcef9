"""The live observer: its MAPS message, its scene fed message by message, its web server's
binding, launch.py's flags, and a real run with an observer that has the results of one
without."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import numpy as np
import pytest
from rrd_read import read, verify

from rant.analysis import live, scene
from rant.core import messages as m
from rant.core.config import load_config
from rant.core.keys import Keys

G = 50


@pytest.fixture(autouse=True)
def _no_analytics(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


def _grids(k: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(k)
    C = rng.integers(0, 4, (G, G)).astype(float) * (k + 1)
    return {"P": rng.random((G, G)), "V": (C > 0).astype(float), "B": np.zeros((G, G)),
            "C": C, "visits": C * 2, "covered": (C > 2).astype(float)}


# ------------------------------------------------------------------ MAPS message


def test_maps_snapshot_round_trips_exactly_as_float32() -> None:
    grids = _grids(3)
    msg = m.MapsSnapshot.of(tick=640, sim_time_s=20.48, maps=grids)
    codec = m.Codec(5)
    back = codec.decode(m.MapsSnapshot, m.encode(msg))
    assert back == msg and codec.invalid == 0
    for name, g in back.arrays().items():
        np.testing.assert_array_equal(g, g.astype(np.float32))
        np.testing.assert_array_equal(g, grids[name].astype(np.float32))
    assert Keys("r1").maps() == "rant/r1/supervisor/maps"


@pytest.mark.parametrize("spoil", ["short", "nan", "negative", "mask_two", "cells", "field"])
def test_maps_snapshot_hostile_payloads_are_refused(spoil: str) -> None:
    import msgpack

    plain = msgpack.unpackb(m.encode(m.MapsSnapshot.of(1, 0.032, _grids(1))))
    bad = np.zeros((G, G), "<f4")
    if spoil == "short":
        plain["P"] = plain["P"][:-4]
    elif spoil == "nan":
        bad[3, 3] = np.nan
        plain["C"] = bad.tobytes()
    elif spoil == "negative":
        bad[0, 0] = -1.0
        plain["P"] = bad.tobytes()
    elif spoil == "mask_two":
        bad[0, 0] = 2.0
        plain["V"] = bad.tobytes()
    elif spoil == "cells":
        plain["cells"] = 49
    else:
        plain["extra"] = 1
    codec = m.Codec(5)
    assert codec.decode(m.MapsSnapshot, msgpack.packb(plain)) is None
    assert codec.invalid == 1


def test_maps_snapshot_refuses_arrays_of_another_shape() -> None:
    grids = _grids(0)
    grids["B"] = np.zeros((G, G + 1))
    with pytest.raises(ValueError, match="map B"):
        m.MapsSnapshot.of(0, 0.0, grids)


# ------------------------------------------------------------------ the scene, fed by hand


def _truth(tick: int) -> m.Truth:
    xs = [-1.0 + 0.01 * tick, 1.0]
    ys = [-4.0 + 0.01 * tick, -4.0 + 0.005 * tick]
    return m.Truth(tick=tick, robots=[0, 1], x=xs, y=ys, theta=[0.01 * tick, 0.5])


def _telemetry(robot: int, tick: int) -> m.Telemetry:
    t = _truth(tick)
    mode = "EXPLORE" if tick < 50 else "BLOB"
    return m.Telemetry(robot=robot, tick=tick, seq=tick, x=t.x[robot] + 0.3, y=t.y[robot],
                       theta=t.theta[robot], mode=mode, neff=100.0 + tick,
                       particles=[t.x[robot], t.y[robot]] * (3 + robot))


def _feed(tmp_path: Path, order: str) -> dict:
    import rerun as rr

    cfg = load_config(overrides=["run.robots=2", "run.seed=2"])
    rec = rr.RecordingStream(scene.APP_ID, recording_id="live-test")
    path = tmp_path / f"{order}.rrd"
    rec.save(path, default_blueprint=scene.blueprint(2, 5.0, live=True))
    sc = live.LiveScene(rec, cfg)
    sc.take(m.EnvState(weather="rain", speed_factor=0.9, slip_sigma=0.1,
                       motion_noise_factor=1.5, sample_period_s=0.5, gradient_gain=0.8,
                       radio_loss=0.3))
    ahead = 1 if order == "telemetry_first" else 0  # the radio overtakes the world's truth
    for tick in range(-ahead, 100):
        radio = tick + ahead
        if radio < 100:
            for msg in [_telemetry(r, radio) for r in (0, 1)] if radio % 10 == 0 else []:
                sc.take(msg)
            sc.take(m.SampleRequest(robot=radio % 2, tick=radio, seq=radio, x=0.0, y=0.0))
        if tick < 0:
            sc.flush()  # telemetry of tick 0 is here, its truth is not: it must wait
            continue
        sc.take(_truth(tick))
        if tick in (20, 60, 90):
            sc.take(m.MapsSnapshot.of(tick, tick * 0.032, _grids(tick)))
        if tick == 70:
            for r in (0, 1):  # one validated hotspot: every robot is told, one disc drawn
                sc.take(m.Block(robot=r, tick=tick, x=2.0, y=2.0, r=0.8))
            sc.take(m.Progress(tick=tick, total=100, live=2, hotspots=1))
        if tick == 80:
            sc.alive(1, False)
        if tick % 7 == 6:  # flushes at odd places: pieces and waits carry over
            sc.flush()
    sc.finish("stop at tick 99: time_limit")
    rec.flush()
    rec.disconnect()
    ents, views = read(path)
    return {"ents": ents, "views": views, "path": path}


@pytest.mark.parametrize("order", ["truth_first", "telemetry_first"])
def test_live_scene_draws_what_the_recording_draws(tmp_path: Path, order: str) -> None:
    out = _feed(tmp_path, order)
    ents = out["ents"]
    for r in (0, 1):
        base = f"/arena/robots/{r}"
        assert sorted(ents[f"{base}/truth"].ticks) == list(range(100))
        assert "Arrows2D" in ents[f"{base}/heading"].archetypes
        assert sorted(ents[f"{base}/estimate"].ticks) == list(range(0, 100, 10))
        particles = ents[f"{base}/particles"]
        assert len(particles.at("Points2D:positions", 30)) == 3 + r
        # the estimate is 0.3 m east of the truth: that is the localisation error
        err = ents[f"/robots/{r}/loc_error_m"]
        assert sorted(err.ticks) == list(range(0, 100, 10))
        assert np.allclose([v[0] for v in err.columns["Scalars:scalars"]], 0.3)
        assert sorted(ents[f"/robots/{r}/mode"].ticks) == [0, 50]
        # the trail pieces put together are the truth, point for point
        trail = ents[f"{base}/trail"]
        strips = [np.asarray(s[0]) for _, s in sorted(zip(
            trail.ticks, trail.columns["LineStrips2D:strips"], strict=True))]
        track = np.concatenate([strips[0], *(s[1:] for s in strips[1:])])
        truth = np.array([[_truth(t).x[r], _truth(t).y[r]] for t in range(100)])
        np.testing.assert_allclose(track, truth, rtol=1e-6)
    # maps at three ticks, raw values as sent (float32), the mask, the team series
    for name in ("P", "C", "V", "B", "visits", "covered"):
        assert sorted(set(ents[f"/arena/maps/{name}/image"].ticks)) == [20, 60, 90]
    raw = ents["/arena/maps/C/raw"].at("Tensor:data", 60)[0]
    np.testing.assert_array_equal(np.asarray(raw["buffer"]).reshape(G, G),
                                  _grids(60)["C"].astype(np.float32))
    assert sorted(set(ents["/arena/maps/mask/image"].ticks)) == [20, 60, 90]
    assert sorted(ents["/team/world_coverage"].ticks) == [20, 60, 90]
    assert ents["/team/hotspots_found"].at("Scalars:scalars", 70) == [1.0]
    assert ents["/arena/blocks"].ticks == [70]  # two BLOCK messages, one disc
    # radio counters: cumulative by tick, never going back
    up = ents["/radio/up/sample_request"]
    counts = [v[0] for _, v in sorted(zip(up.ticks, up.columns["Scalars:scalars"],
                                          strict=True))]
    assert counts == list(range(1, 101))
    tel = ents["/radio/up/telemetry"]
    assert tel.at("Scalars:scalars", 90) == [20.0]
    texts = [t[0] for t in ents["/events"].columns["TextLog:text"]]
    assert any(t.startswith("environment: weather rain") for t in texts)
    assert "robot 1 lost" in texts and any(t.startswith("stop at tick 99") for t in texts)
    assert "arena" in out["views"]
    done = verify(out["path"], tmp_path / "xdg")
    assert done.returncode == 0, done.stdout + done.stderr


class _ScriptedFeed:
    """A feed whose every poll hands out the next step of a script: (messages, tokens)."""

    def __init__(self, steps: list[tuple[list[object], list[tuple[str, str, bool]]]]) -> None:
        self.steps = steps
        self.polls = 0

    def poll(self) -> list[object]:
        self.polls += 1
        return self.steps[self.polls - 1][0] if self.polls <= len(self.steps) else []

    def tokens(self) -> list[tuple[str, str, bool]]:
        return self.steps[self.polls - 1][1] if self.polls <= len(self.steps) else []


class _Events:
    """What observe asks of a scene: the events it logs, with their ticks."""

    def __init__(self) -> None:
        self.latest_truth = 40
        self.events: list[tuple[int, str]] = []

    def take(self, msg: object) -> None:
        pass

    def flush(self) -> None:
        pass

    def alive(self, robot: int, alive: bool, tick: int | None = None) -> None:
        self.events.append((tick if tick is not None else -1,
                            f"robot {robot} {'joined' if alive else 'lost'}"))


_LEAVING = [("agent", "0", False), ("agent", "1", False), ("world", "0", False)]


def test_a_stop_overtaken_by_the_tokens_of_those_leaving_still_ends_the_run() -> None:
    """The agents' and the world's tokens come over other links than STOP and can be seen
    first (a clean clone's suite once logged two lost robots and 'the world is gone' for a
    run that ended on its time limit): STOP still says why the run ended, and no robot that
    left after it is called lost."""
    import threading

    cfg = load_config(overrides=["run.robots=2"])
    feed = _ScriptedFeed([([], _LEAVING), ([], []), ([m.Stop(tick=300, reason="time_limit")],
                                                     [])])
    scene_ = _Events()
    ended = live.observe(cfg, feed, scene_, threading.Event(), grace_s=60.0)  # type: ignore[arg-type]
    assert ended == "stop at tick 300: time_limit"
    assert scene_.events == []


def test_without_a_stop_the_losses_and_the_worlds_end_are_told() -> None:
    """With no STOP the held token changes count: each robot lost at the tick it was seen
    at, a robot that came back as joined, then the world's end."""
    import threading

    cfg = load_config(overrides=["run.robots=2"])
    feed = _ScriptedFeed([([], [("agent", "1", False)]), ([], [("agent", "1", True)]),
                          ([], _LEAVING)])
    scene_ = _Events()
    ended = live.observe(cfg, feed, scene_, threading.Event(), grace_s=0.0)  # type: ignore[arg-type]
    assert ended == "the world is gone"
    assert scene_.events == [(40, "robot 1 lost"), (40, "robot 1 joined"),
                             (40, "robot 0 lost"), (40, "robot 1 lost")]


# ------------------------------------------------------------------ serving, flags


def _listeners(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on ``port``."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as fh:
            for line in fh.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, hexport = local.rsplit(":", 1)
                if state == "0A" and int(hexport, 16) == port:
                    out.add(addr)
    return out


def test_web_viewer_listens_on_loopback_only() -> None:
    ports = []
    for _ in range(2):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    proc, url = live.serve("127.0.0.1", ports[0], ports[1])
    try:
        assert url == f"rerun+http://127.0.0.1:{ports[0]}/proxy"
        for port in ports:
            assert _listeners(port) == {"0100007F"}, port  # 127.0.0.1, nothing else
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert _listeners(ports[0]) == _listeners(ports[1]) == set()  # stopped, no orphan server
    assert "127.0.0.1%3A" in live.web_url("127.0.0.1", ports[1], ports[0])


def test_launch_flags_pick_the_observer_and_fall_back_without_display(
        monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    from rant.analysis import recording
    from rant.app import launch_cmd

    parser = launch_cmd.build_parser()
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["--viewer", "--serve"])
    assert exc.value.code == 2
    flags, fallback = launch_cmd.live_viewer(parser.parse_args(["--serve"]))
    assert flags[:3] == ["--serve", "--serve-host", "127.0.0.1"] and not fallback
    assert "http://127.0.0.1:9090/" in capsys.readouterr().err
    monkeypatch.setattr(recording, "has_display", lambda: False)
    flags, fallback = launch_cmd.live_viewer(parser.parse_args(["--viewer"]))
    assert flags is None and fallback
    assert "no display" in capsys.readouterr().err
    monkeypatch.setattr(recording, "has_display", lambda: True)
    assert launch_cmd.live_viewer(parser.parse_args(["--viewer"])) == (["--spawn"], False)
    assert launch_cmd.live_viewer(parser.parse_args([])) == (None, False)


def test_a_launch_without_an_observer_never_loads_rerun_or_matplotlib() -> None:
    """They cost about a second of every launch's start-up and a plain run needs neither."""
    import subprocess
    import sys

    code = ("import sys; from rant.app import launch_cmd as c; "
            "c.live_viewer(c.build_parser().parse_args(['--robots', '2'])); "
            "print(sorted(m for m in ('rerun', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.strip() == "[]"


def test_secure_observer_checks_the_agents_passwords(tmp_path: Path) -> None:
    from rant.core.config import override
    from rant.security.generate import generate

    generate(tmp_path / "sec", robots=1)
    cfg = load_config(overrides=[override("transport.zenoh_config",
                                          str(tmp_path / "sec" / "{role}.json5"))])
    conf = live._zenoh_config(cfg, ["tcp/127.0.0.1:0"], [])
    assert json.loads(conf.get_json("transport/auth/usrpwd/dictionary_file")) == str(
        tmp_path / "sec" / "credentials.txt")


# ------------------------------------------------------------------ a real run


@pytest.mark.slow
def test_a_run_with_a_live_observer_has_the_results_of_one_without(tmp_path: Path) -> None:
    from rant.analysis.mission import run_mission
    from rant.launch.launcher import resolve

    common = ["run.robots=2", "run.duration_s=9.6", "run.seed=3", 'run.weather="rain"']

    def cfg(name: str):
        return resolve(load_config(overrides=[f'run.out="{tmp_path / name}"', *common]))

    rrd = tmp_path / "live.rrd"
    watched = run_mission(cfg("watched"), quiet=True, viewer=["--rrd", str(rrd)])
    plain = run_mission(cfg("plain"), quiet=True)
    assert json.loads((tmp_path / "watched" / "endpoints.json").read_text())["observer"]
    assert watched["messages"]["dropped"] > 0  # rain: the radio is lossy, and still equal
    for res in (watched, plain):
        for key in ("wall_time_s", "git_commit", "rant_version"):  # not results
            res.pop(key)
    assert watched == plain
    ents, _ = read(rrd)
    ticks = watched["ticks"]
    for r in (0, 1):
        # Truth from the world on every tick from the one the observer's link came up on
        # (it holds no tick, so when that is depends on the machine's load) to the end,
        # with no gap; telemetry from the agents' links.
        seen = sorted(set(ents[f"/arena/robots/{r}/truth"].ticks))
        assert seen and seen == list(range(seen[0], ticks))
        assert ents[f"/arena/robots/{r}/estimate"].ticks
    texts = [t[0] for t in ents["/events"].columns["TextLog:text"]]
    # "stop at tick N: time_limit", with "; K ticks of truth missed" when the observer's link
    # came up after the first ticks (it holds no tick).
    assert any(t.startswith("stop at tick") and "time_limit" in t for t in texts), texts
    assert not any(t.endswith("lost") for t in texts), texts
    done = verify(rrd, tmp_path / "xdg")
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.slow
def test_a_secure_run_streams_to_its_observer(tmp_path: Path) -> None:
    """Under --secure the agents' links to the observer carry their credentials: it checks
    them against the folder's credentials.txt, and the ACL lets it subscribe to truth."""
    from rant.analysis.mission import run_mission
    from rant.core.config import override
    from rant.launch.launcher import resolve
    from rant.security.generate import generate

    generate(tmp_path / "sec", robots=2)
    cfg = resolve(load_config(overrides=[
        f'run.out="{tmp_path / "run"}"', "run.robots=2", "run.duration_s=6.4", "run.seed=4",
        override("transport.zenoh_config", str(tmp_path / "sec" / "{role}.json5"))]))
    rrd = tmp_path / "live.rrd"
    res = run_mission(cfg, quiet=True, viewer=["--rrd", str(rrd)])
    assert res["stop_reason"] == "time_limit"
    ents, _ = read(rrd)
    for r in (0, 1):
        assert max(ents[f"/arena/robots/{r}/truth"].ticks) == res["ticks"] - 1
        assert ents[f"/arena/robots/{r}/estimate"].ticks  # the agent's link was let in
