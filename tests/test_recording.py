"""The post-hoc recording read back with rerun's own reader: archetypes, entities, timelines,
values kept as they were, and a file that ``rerun rrd verify`` accepts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rrd_read import read, verify
from synthetic_run import write_run

from rant.analysis import recording, scene
from rant.analysis.rundata import MODE_NAMES
from rant.core.config import load_config

TICKS = 200
SNAP = 50  # synthetic snapshot period (ticks): snapshots at 0, 50, 100, 150 and the end


@pytest.fixture(autouse=True)
def _no_analytics(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


OBSTACLES = [["rock", 3.0, -3.0, 0.3], ["tree", -3.5, 0.5, 0.15]]


@pytest.fixture
def recorded(tmp_path: Path):
    run_dir = write_run(tmp_path / "run", robots=3, ticks=TICKS, timeline_period=SNAP)
    (run_dir / "proc").mkdir(exist_ok=True)  # what the world writes at its end
    (run_dir / "proc" / "world.json").write_text(json.dumps({"obstacles": OBSTACLES}))
    path = recording.write_recording(run_dir, tmp_path / "out" / "run.rrd", recording_id="t1")
    ents, views = read(path)
    return run_dir, path, ents, views


def _rgba(packed: int) -> tuple[int, int, int, int]:
    return tuple(int(packed).to_bytes(4, "big"))  # type: ignore[return-value]


def test_rrd_holds_the_archetypes_a_rerun_user_expects_and_verifies(recorded, tmp_path):
    _, path, ents, views = recorded
    for r in range(3):
        base = f"/arena/robots/{r}"
        assert "Points2D" in ents[f"{base}/truth"].archetypes
        assert "Arrows2D" in ents[f"{base}/heading"].archetypes
        assert "LineStrips2D" in ents[f"{base}/trail"].archetypes
        assert "Points2D" in ents[f"{base}/estimate"].archetypes
        assert "Arrows2D" in ents[f"{base}/estimate_heading"].archetypes
        assert "Points2D" in ents[f"{base}/particles"].archetypes
        for name in ("loc_error_m", "neff"):
            assert "Scalars" in ents[f"/robots/{r}/{name}"].archetypes
        assert "TextLog" in ents[f"/robots/{r}/mode"].archetypes
    for name in ("world_coverage", "blob_recall", "blocked_fraction", "samples_confirmed",
                 "hotspots_found"):
        assert "Scalars" in ents[f"/team/{name}"].archetypes, name
    assert "Scalars" in ents["/radio/up/telemetry"].archetypes
    # maps: images over time (>= 3 ticks) with their raw values beside them
    for name in ("P", "C", "visits", "V", "covered", "B"):
        assert "Image" in ents[f"/arena/maps/{name}/image"].archetypes
        assert len(set(ents[f"/arena/maps/{name}/image"].ticks)) >= 3, name
        assert "Tensor" in ents[f"/arena/maps/{name}/raw"].archetypes
        assert "Transform3D" in ents[f"/arena/maps/{name}"].archetypes
    assert "SegmentationImage" in ents["/arena/maps/mask/image"].archetypes
    assert "AnnotationContext" in ents["/arena/maps/mask"].archetypes
    assert ents["/arena/maps/richness/image"].static
    # scenery: walls, rocks and trees, the y flip of the arena frame
    assert "Boxes2D" in ents["/arena/walls"].archetypes
    assert ents["/arena/obstacles/rocks"].static and ents["/arena/obstacles/trees"].static
    assert "Transform3D" in ents["/arena"].archetypes
    # a default blueprint: arena, maps, per-robot series, logs
    for view in ("arena", "pheromone P", "blob mask (paper Fig. 2)", "localisation error (m)",
                 "coverage and recall", "FSM modes and events"):
        assert view in views
    done = verify(path, tmp_path / "xdg")
    assert done.returncode == 0, done.stdout + done.stderr


def test_timelines_cover_the_run_and_a_dead_robot_stops(recorded):
    _, _, ents, _ = recorded
    true0 = ents["/arena/robots/0/truth"]
    assert sorted(true0.ticks) == list(range(TICKS))
    assert max(true0.sim_time_s) == pytest.approx((TICKS - 1) * 0.032)
    for t, s in zip(true0.ticks, true0.sim_time_s, strict=True):
        assert s == pytest.approx(t * 0.032)
    assert max(ents["/arena/robots/2/truth"].ticks) == TICKS // 2 - 1  # died half way
    assert sorted(set(ents["/arena/maps/P/image"].ticks)) == [0, 50, 100, 150, TICKS - 1]


def test_values_are_kept_as_the_run_wrote_them(recorded):
    run_dir, _, ents, _ = recorded
    tl = np.load(run_dir / "maps_timeline.npz")
    raw = ents["/arena/maps/C/raw"].at("Tensor:data", 100)[0]
    assert raw["shape"] == [50, 50] and raw["names"] == ["y", "x"]
    np.testing.assert_array_equal(np.asarray(raw["buffer"]).reshape(50, 50), tl["C"][2])
    tr = np.load(run_dir / "trajectories_true.npz")
    # the trail pieces put together are the true track, point for point, no gap
    strips = [np.asarray(s[0]) for _, s in sorted(zip(ents["/arena/robots/0/trail"].ticks,
                                                      ents["/arena/robots/0/trail"].columns[
                                                          "LineStrips2D:strips"], strict=True))]
    track = np.concatenate([strips[0], *(s[1:] for s in strips[1:])])
    np.testing.assert_allclose(track, np.column_stack([tr["x"][0], tr["y"][0]]), rtol=1e-6)
    # heading arrows point along theta (from +y towards +x)
    arrow = np.asarray(ents["/arena/robots/0/heading"].at("Arrows2D:vectors", 120)[0])
    th = tr["theta"][0, 120]
    np.testing.assert_allclose(arrow, scene.HEADING_M * np.array([np.sin(th), np.cos(th)]),
                               rtol=1e-5)
    # coverage over time is the visited fraction of each snapshot
    cov = ents["/team/world_coverage"]
    assert cov.at("Scalars:scalars", 150)[0] == pytest.approx(float((tl["V"][3] > 0).mean()))
    # FSM modes by name, one line per change (the synthetic mode changes every 50 ticks)
    mode = ents["/robots/0/mode"]
    assert sorted(mode.ticks) == [0, 50, 100, 150]
    assert {t[0].split(": ")[1] for t in mode.columns["TextLog:text"]} <= set(MODE_NAMES)
    assert mode.at("TextLog:text", 50) == ["robot 0: BLOB"]


def test_one_colour_per_robot_for_truth_estimate_and_particles(recorded):
    _, _, ents, _ = recorded
    colours = []
    for r in range(3):
        base = f"/arena/robots/{r}"
        rgb = {_rgba(ents[f"{base}/{part}"].columns[f"{arch}:colors"][0][0])[:3]
               for part, arch in (("truth", "Points2D"), ("estimate", "Points2D"),
                                  ("particles", "Points2D"), ("heading", "Arrows2D"),
                                  ("trail", "LineStrips2D"))}
        assert rgb == {scene.robot_rgb(r)}
        colours.append(rgb.pop())
        assert ents[f"{base}/truth"].columns["Points2D:labels"][0] == [f"robot {r}"]
    assert len(set(colours)) == 3


def test_obstacles_from_the_world_and_hotspots_over_time(recorded):
    run_dir, _, ents, _ = recorded
    rocks = ents["/arena/obstacles/rocks"]
    assert rocks.columns["Points2D:positions"][0] == [[3.0, -3.0]]
    assert rocks.columns["Points2D:radii"][0] == [pytest.approx(0.3)]
    validated = json.loads((run_dir / "hotspots.json").read_text())["validated"]
    ticks = [v["tick"] for v in validated]
    found = ents["/team/hotspots_found"]
    assert [found.at("Scalars:scalars", t) for t in ticks] == [[1.0], [2.0]]
    blocks = ents["/arena/blocks"]  # the BLOCK discs around the validated blobs' centres
    assert "Ellipses2D" in blocks.archetypes and blocks.ticks == ticks
    centres = np.load(run_dir / "maps.npz")["blob_centers"]
    np.testing.assert_allclose(blocks.at("Ellipses2D:centers", ticks[-1]),
                               centres[[v["blob"] for v in validated]], rtol=1e-6)


def test_without_optional_files_the_layout_comes_from_the_config(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", robots=1, ticks=50)  # no timeline, no world.json
    (run_dir / "particles.npz").unlink()
    path = recording.write_recording(run_dir)
    assert path == run_dir / "run.rrd"
    ents, _ = read(path)
    assert ents["/arena/robots/0/particles"].ticks == []  # its style only, no clouds
    assert sorted(set(ents["/arena/maps/P/image"].ticks)) == [49]  # the final maps only
    cfg = load_config(run_dir / "config.toml")
    _, placed = scene.layout(cfg)
    rocks = [o[1:3] for o in placed if o[0] == "rock"]
    np.testing.assert_allclose(ents["/arena/obstacles/rocks"].columns["Points2D:positions"][0],
                               rocks, rtol=1e-6)
    assert json.loads((run_dir / "results.json").read_text())["robots"] == 1


def test_trail_pieces_carry_an_unfinished_piece_and_break_at_gaps() -> None:
    t = np.r_[np.arange(0, 40), np.arange(50, 55)]
    x = t.astype(float)
    ticks, strips, keep = scene.trail_pieces(t, x, x, every=16)
    assert ticks.tolist() == [16, 32, 39, 54]
    assert [(s[0, 0], s[-1, 0]) for s in strips] == [(0, 16), (16, 32), (32, 39), (50, 54)]
    ticks, strips, keep = scene.trail_pieces(t[:40], x[:40], x[:40], every=16, final=False)
    assert ticks.tolist() == [16, 32] and keep == 32  # 32..39 waits for more ticks


def test_open_viewer_without_display(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(recording.sys, "platform", "linux")
    assert recording.open_viewer(tmp_path / "x.rrd") is False
