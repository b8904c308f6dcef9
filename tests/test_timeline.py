"""Metrics over time: maps_timeline.npz -> metrics_timeline.csv, and values at mission times."""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path

import numpy as np
import pytest
from synthetic_run import write_run

from rant.analysis.evaluate import TIMELINE_CSV, TIMELINE_NPZ, evaluate_run
from rant.analysis.timeline import read_timeline, value_at, values_at
from rant.core.config import load_config
from rant.core.messages import Bullseye, SampleRequest, Telemetry
from supervisor.referee import Referee

CENTRES = [[-3.0, 3.0], [3.0, 3.0], [-3.0, -1.0], [3.0, -1.0]]
LIVE = [0, 1, 2]


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _same(cell: str, value: object) -> bool:
    """A CSV cell holds exactly ``value`` (None as empty, floats bit for bit)."""
    if value is None:
        return cell == ""
    return float(cell) == value


def test_last_row_equals_results_json(tmp_path: Path) -> None:
    run = write_run(tmp_path / "run", robots=3, seed=5, ticks=200, timeline_period=30)
    res = evaluate_run(run)
    rows = _rows(run / TIMELINE_CSV)
    with np.load(run / TIMELINE_NPZ) as tl:
        assert [int(r["tick"]) for r in rows] == tl["tick"].tolist()
    last = rows[-1]
    assert set(res["metrics"]) == {k.removeprefix("metrics.") for k in last
                                   if k.startswith("metrics.")}
    for key, value in res["metrics"].items():
        assert _same(last[f"metrics.{key}"], value), key
    for key in ("mae_m", "rmse_m", "max_m", "samples"):
        assert _same(last[f"localisation.{key}"], res["localisation"][key]), key
    assert int(last["hotspots_found"]) == res["hotspots_found"] == 2
    # earlier rows: fewer samples and cells, hotspots counted by the tick they came in
    samples = [int(r["metrics.samples"]) for r in rows]
    covered = [int(r["metrics.covered_cells"]) for r in rows]
    assert samples == sorted(samples) and samples[0] < samples[-1]
    assert covered == sorted(covered) and covered[0] < covered[-1]
    assert [int(r["hotspots_found"]) for r in rows][:3] == [0, 0, 0]
    loc_n = [int(r["localisation.samples"]) for r in rows]
    assert loc_n == sorted(loc_n) and loc_n[0] < loc_n[-1]


def _mission(ref: Referee, ticks: int, snap_every: int) -> list[dict[str, np.ndarray]]:
    """A little scripted mission; the maps after every ``snap_every`` ticks and at the end."""
    rng = np.random.default_rng(0)
    snaps = []
    for t in range(ticks):
        msgs: list[SampleRequest | Bullseye | Telemetry] = []
        for robot in LIVE:
            x, y = rng.uniform(-4.5, 4.5, size=2)
            msgs.append(SampleRequest(robot=robot, tick=t, seq=t, x=float(x), y=float(y)))
            msgs.append(Telemetry(robot=robot, tick=t, seq=t, x=float(x), y=float(y),
                                  theta=0.1, mode="EXPLORE", neff=100.0, particles=[]))
        if t % 10 == 5:
            cx, cy = ref.field.centres_m[t // 10]
            msgs.append(Bullseye(robot=0, tick=t, seq=100 + t, x=float(cx), y=float(cy)))
        ref.handle(t, msgs, LIVE)
        ref.end_tick(t)
        if (t + 1) % snap_every == 0 or t == ticks - 1:
            m = ref.maps
            snaps.append({"tick": t, "P": m.P.copy(), "V": m.V.copy(), "B": m.B.copy(),
                          "C": m.C.copy()})
    return snaps


def _folder(path: Path, ticks: int, snap_every: int) -> Path:
    """A run folder of the scripted mission cut at ``ticks``, truth = estimate + 0.1 t mm."""
    cfg = load_config(overrides=[f"supervisor.blob_centers_m={CENTRES}"])
    path.mkdir()
    (path / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
    ref = Referee(cfg, 3)
    snaps = _mission(ref, ticks, snap_every)
    ref.save(path)
    with np.load(path / "telemetry.npz") as tel:
        tx = np.full((3, ticks), np.nan)
        ty = np.full((3, ticks), np.nan)
        tx[tel["robot"], tel["tick"]] = tel["x"] + 1e-4 * tel["tick"]  # error grows with t
        ty[tel["robot"], tel["tick"]] = tel["y"]
    np.savez(path / "trajectories_true.npz", ticks=np.arange(ticks), x=tx, y=ty,
             theta=np.zeros_like(tx))
    tick = np.array([s["tick"] for s in snaps])
    np.savez_compressed(path / TIMELINE_NPZ, tick=tick, sim_time_s=tick * cfg.clock.period_s,
                        **{k: np.stack([s[k] for s in snaps]) for k in ("P", "V", "B", "C")})
    return path


def test_a_snapshot_row_equals_the_run_cut_at_its_tick(tmp_path: Path) -> None:
    """Row k of a long run's timeline is the evaluation of the same mission stopped there."""
    long = _folder(tmp_path / "long", 30, 10)
    short = _folder(tmp_path / "short", 20, 10)  # the same script, stopped after tick 19
    evaluate_run(long)
    row = next(r for r in _rows(long / TIMELINE_CSV) if r["tick"] == "19")
    res = evaluate_run(short)
    for key, value in res["metrics"].items():
        assert _same(row[f"metrics.{key}"], value), key
    for key in ("mae_m", "max_m", "samples"):
        assert _same(row[f"localisation.{key}"], res["localisation"][key]), key
    assert int(row["hotspots_found"]) == res["hotspots_found"] == 2
    assert float(row["metrics.blocked_fraction"]) > 0
    final = _rows(long / TIMELINE_CSV)[-1]
    assert float(final["localisation.max_m"]) > float(row["localisation.max_m"])


def test_no_timeline_no_csv_and_a_bad_one_spoils_nothing(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    plain = write_run(tmp_path / "plain", ticks=60)
    assert evaluate_run(plain)["metrics"]["samples"] > 0
    assert not (plain / TIMELINE_CSV).exists()
    bad = write_run(tmp_path / "bad", ticks=60, timeline_period=20)
    np.savez(bad / TIMELINE_NPZ, tick=np.array([0, 59]), sim_time_s=np.array([0.0, 1.9]))
    with caplog.at_level(logging.WARNING, logger="rant.analysis.evaluate"):
        res = evaluate_run(bad)
    assert res["metrics"] == evaluate_run(plain)["metrics"]  # same seed, same maps.npz
    assert not (bad / TIMELINE_CSV).exists() and "not written" in caplog.text


def test_values_at_mission_times(tmp_path: Path) -> None:
    run = write_run(tmp_path / "run", ticks=100, timeline_period=25)
    evaluate_run(run)
    cols = read_timeline(run / TIMELINE_CSV)
    t, s = cols["sim_time_s"], cols["metrics.samples"]
    assert t.tolist() == pytest.approx([0, 0.8, 1.6, 2.4, 3.168])
    assert value_at(cols, "metrics.samples", 0.8) == s[1]       # a snapshot exactly at t
    assert value_at(cols, "metrics.samples", 1.59) == s[1]      # the last one before t
    assert value_at(cols, "metrics.samples", 600.0) == s[-1]    # the run had ended: its end
    assert math.isnan(value_at(cols, "metrics.samples", -1.0))  # before the first snapshot
    assert np.isnan(values_at(cols, "metrics.nope", [1.0])).all()
