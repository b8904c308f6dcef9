"""The compute floor (rant.testing.floor) is the runtime's computation without the transport.

The slow tests run the multi-process runtime and the floor on the same config and seed
and require the same run: every process's message digest (each published payload, in
order), the referee's counts, the validated hotspots, the samples and the final maps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rant.core.config import Config, load_config
from rant.testing.floor import maps_digest, run_floor

# Radio loss on, a hotspot validated, BLOCK sent and blocked samples answered (seed 6).
LOSSY = ("run.robots=4", "run.seed=6", "run.duration_s=80", "weather.clear.radio_loss=0.2")


def _cfg(*overrides: str) -> Config:
    return load_config(overrides=list(overrides))


def test_digests_do_not_change_the_floor_run() -> None:
    """Encoding every message (digests) draws nothing and changes nothing; a seed does."""
    cfg = _cfg("run.robots=3", "run.seed=2", "run.duration_s=20", "weather.clear.radio_loss=0.3")
    plain, coded = run_floor(cfg), run_floor(cfg, digests=True)
    assert plain.ticks == coded.ticks == 625
    assert plain.samples == coded.samples > 0
    assert plain.maps_digest == coded.maps_digest
    assert plain.counts == coded.counts
    assert {k: (v["sent"], v["dropped"]) for k, v in plain.messages.items()} == {
        k: (v["sent"], v["dropped"]) for k, v in coded.messages.items()}
    assert sum(v["dropped"] for v in plain.messages.values()) > 0
    other = run_floor(_cfg("run.robots=3", "run.seed=3", "run.duration_s=20",
                           "weather.clear.radio_loss=0.3"))
    assert other.maps_digest != plain.maps_digest


def test_floor_stops_like_the_world() -> None:
    """STOP_ALL ends the run on the tick the referee decides it; the time limit otherwise."""
    res = run_floor(_cfg(*LOSSY, "supervisor.hotspots_to_stop=1"))
    assert res.stop_reason == "all_hotspots" and res.hotspots_found == 1
    assert res.ticks < round(80 / 0.032)
    capped = run_floor(_cfg(*LOSSY), ticks=100)
    assert capped.ticks == 100 and capped.stop_reason == "tick_limit"


@pytest.mark.slow
@pytest.mark.parametrize("extra", [
    ("run.agents_per_process=1", "supervisor.hotspots_to_stop=2"),
    ("run.agents_per_process=2", "supervisor.hotspots_to_stop=1"),
], ids=["one-per-process-time-limit", "hosted-stop-all"])
def test_floor_is_the_multi_process_run(tmp_path: Path, extra: tuple[str, ...]) -> None:
    """Same config and seed: the floor's run is the runtime's, message for message."""
    import json

    from rant.analysis.mission import run_mission
    from rant.launch.launcher import resolve

    cfg = resolve(load_config(overrides=[*LOSSY, *extra, f'run.out="{tmp_path}"']))
    res = run_mission(cfg, quiet=True)
    floor = run_floor(cfg, digests=True)
    assert res["messages"]["lost_in_transit"] == 0 and res["messages"]["invalid"] == 0
    assert (res["ticks"], res["stop_reason"]) == (floor.ticks, floor.stop_reason)
    assert res["hotspots_found"] == floor.hotspots_found >= 1
    assert res["messages"]["dropped"] > 0
    runtime = {name: {"sent": p["sent"], "dropped": p["dropped"],
                      "digest": res["digests"][name]}
               for name, p in res["messages"]["per_process"].items()}
    assert runtime == floor.messages
    hot = json.loads((tmp_path / "hotspots.json").read_text())
    assert hot["counts"] == floor.counts
    maps = np.load(tmp_path / "maps.npz")
    assert maps_digest(maps["P"], maps["V"], maps["B"], maps["C"]) == floor.maps_digest
    assert int(maps["C"].sum()) == floor.samples
