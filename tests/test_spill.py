"""The supervisor's long-run logs (supervisor.spill): telemetry and map snapshots go to
files of the run folder, so its memory stays flat over a long run, and every file it
writes is the one it wrote when it kept them in memory."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from rant.core.config import load_config
from rant.core.keys import Keys
from rant.core.messages import Telemetry
from rant.core.plain import StateError
from supervisor.referee import Referee
from supervisor.spill import RecordLog
from supervisor.timeline import MapTimeline

MESSAGES = 6000  # a simulated hour of 20 robots sends about 160,000 (one every 10 ticks)


class _Null:
    """A node whose publishers drop everything (the timeline publishes each snapshot)."""

    def publisher(self, key: str, express: bool = False) -> _Null:
        return self

    def put(self, payload: bytes) -> None:
        pass


def _telemetry(k: int) -> Telemetry:
    rng = np.random.default_rng(k)
    return Telemetry(robot=k % 5, tick=k, seq=k, x=float(rng.uniform(-4, 4)),
                     y=float(rng.uniform(-4, 4)), theta=0.25, mode="EXPLORE",
                     neff=float(rng.uniform(1, 150)),
                     particles=rng.uniform(-5, 5, size=2 * (k % 31)).tolist())


def _npz(path: Path) -> dict[str, bytes]:
    with np.load(path) as z:
        return {k: z[k].tobytes() + str(z[k].dtype).encode() for k in z.files}


def test_spilled_telemetry_keeps_memory_flat_and_writes_the_same_files(tmp_path: Path) -> None:
    cfg = load_config(overrides=["run.robots=5"])
    msgs = [_telemetry(k) for k in range(MESSAGES)]
    kept, spilled = Referee(cfg, 1), Referee(cfg, 1)
    spilled.spill_to(tmp_path / "run")
    (tmp_path / "run").mkdir()
    tracemalloc.start()
    for k in range(0, MESSAGES, 20):
        spilled.handle(k, msgs[k:k + 20], [0, 1, 2, 3, 4])
    grown, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # In memory this log takes about 2 kB a message (12 MB here); spilled, a few kB all told.
    assert grown < 200_000, grown
    for k in range(0, MESSAGES, 20):
        kept.handle(k, msgs[k:k + 20], [0, 1, 2, 3, 4])
    kept.save(tmp_path / "kept")
    spilled.save(tmp_path / "spilled")
    for name in ("telemetry.npz", "particles.npz"):
        assert _npz(tmp_path / "kept" / name) == _npz(tmp_path / "spilled" / name), name
    assert spilled.state()["telemetry"] == {"rows": MESSAGES,
                                            "particles": sum(2 * (k % 31)
                                                             for k in range(MESSAGES))}


def test_spilled_timeline_keeps_memory_flat_and_writes_the_same_file(tmp_path: Path) -> None:
    cfg = load_config(overrides=["run.robots=5", "supervisor.snapshot_period_s=0.032"])
    judge = Referee(cfg, 1)
    keys = Keys("spill")
    kept = MapTimeline(cfg, _Null(), keys, spill=None)  # type: ignore[arg-type]
    spilled = MapTimeline(cfg, _Null(), keys, spill=tmp_path)  # type: ignore[arg-type]
    rng = np.random.default_rng(3)
    for t in range(1, 301):
        judge.maps.P[:] = rng.uniform(size=judge.maps.P.shape)
        judge.maps.C[t % 50, :] += 1
        spilled.after_tick(t, judge)
        kept.after_tick(t, judge)
    assert len(spilled.ticks) == 300
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    kept.save(tmp_path / "a", 300, judge)
    spilled.save(tmp_path / "b", 300, judge)
    assert _npz(tmp_path / "a" / "maps_timeline.npz") == _npz(tmp_path / "b" /
                                                                "maps_timeline.npz")
    assert spilled.state().keys() == {"ticks"}  # a checkpoint keeps the ticks only


def test_spilled_timeline_holds_no_snapshot_in_memory(tmp_path: Path) -> None:
    cfg = load_config(overrides=["run.robots=5", "supervisor.snapshot_period_s=0.032"])
    judge = Referee(cfg, 1)
    spilled = MapTimeline(cfg, _Null(), Keys("spill"), spill=tmp_path)  # type: ignore[arg-type]
    spilled.after_tick(1, judge)
    tracemalloc.start()
    for t in range(2, 202):
        spilled.after_tick(t, judge)
    grown, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # 200 snapshots of 50 x 50 cells are 9 MB in memory; spilled, the ticks list only.
    assert grown < 200_000, grown


def test_a_resume_cuts_the_log_back_to_its_checkpoint(tmp_path: Path) -> None:
    path = tmp_path / "x.bin"
    log = RecordLog(path, "<i8")
    log.append(np.arange(10))
    assert log.count() == 10
    again = RecordLog(path, "<i8")
    assert again.peek(7).tolist() == list(range(7))
    again.truncate(7)
    again.append(np.array([70]))
    assert again.array().tolist() == [*range(7), 70]
    with pytest.raises(StateError, match="holds 8 records, the checkpoint counts 9"):
        RecordLog(path, "<i8").peek(9)
    fresh = RecordLog(path, "<i8")
    fresh.append(np.array([1]))  # a fresh run (or a resume without a checkpoint) empties it
    assert fresh.array().tolist() == [1]
