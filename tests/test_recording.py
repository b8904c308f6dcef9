"""A post-hoc recording read back with rerun's own loader: entities and timelines present."""

from __future__ import annotations

from pathlib import Path

import pytest
from rerun.chunk import RrdReader
from synthetic_run import write_run

from rant.analysis import recording


@pytest.fixture(autouse=True)
def _no_analytics(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


def _read(path: Path) -> dict[str, dict]:
    """Entity path -> {'static': bool, 'ticks': [...], 'sim_time_s': [...], 'rows': n}."""
    reader = RrdReader(path)
    (entry,) = reader.recordings()
    assert entry.application_id == "rant"
    out: dict[str, dict] = {}
    for chunk in reader.stream().to_chunks():
        batch = chunk.to_record_batch()
        info = out.setdefault(chunk.entity_path, {"static": chunk.is_static, "ticks": [],
                                                  "sim_time_s": [], "rows": 0})
        info["rows"] += chunk.num_rows
        if "tick" in batch.schema.names:
            info["ticks"] += batch.column("tick").to_pylist()
            info["sim_time_s"] += [d.total_seconds()
                                   for d in batch.column("sim_time").to_pylist()]
    return out


def test_recording_has_every_entity_and_covers_the_run(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", robots=3, ticks=200)
    path = recording.write_recording(run_dir, tmp_path / "out" / "run.rrd", recording_id="t1")
    assert path.exists() and path.stat().st_size > 10_000
    ents = _read(path)
    for r in range(3):
        for name in ("true", "estimate", "particles"):
            assert f"/arena/robots/{r}/{name}" in ents
        for name in ("mode", "mode_changes", "loc_error_m", "neff"):
            assert f"/robots/{r}/{name}" in ents
    for name in ("/arena/richness", "/maps/richness"):
        assert ents[name]["static"]
    for name in ("/maps/pheromone", "/maps/visits", "/arena/visited", "/arena/blocked",
                 "/radio/dropped", "/events"):
        assert ents[name]["ticks"], name

    true0 = ents["/arena/robots/0/true"]
    assert true0["rows"] == 200
    assert min(true0["ticks"]) == 0 and max(true0["ticks"]) == 199
    assert max(true0["sim_time_s"]) == pytest.approx(199 * 0.032)
    # the robot that died half way has no true pose after its death
    assert max(ents["/arena/robots/2/true"]["ticks"]) == 99
    all_ticks = [t for e in ents.values() for t in e["ticks"]]
    assert min(all_ticks) == 0 and max(all_ticks) == 199


def test_recording_default_path_and_optional_files(tmp_path: Path) -> None:
    import numpy as np

    run_dir = write_run(tmp_path / "run", robots=1, ticks=50)
    (run_dir / "particles.npz").unlink()
    np.savez(run_dir / "messages.npz", tick=np.arange(0, 50, 10),
             sent=np.arange(5) * 3, dropped=np.arange(5))
    path = recording.write_recording(run_dir)
    assert path == run_dir / "run.rrd"
    ents = _read(path)
    assert "/arena/robots/0/particles" not in ents
    assert ents["/radio/dropped"]["ticks"] == [0, 10, 20, 30, 40]


def test_open_viewer_without_display(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert recording.open_viewer(tmp_path / "x.rrd") is False
