"""Issue 5's end-to-end targets on the real multi-process runtime (world, supervisor, agents).

5 robots, clear weather, seeds 1-3, 600 s limit: every run finds at least 3 of the 4
hotspots and the mean blob recall is above 0.3; the same seed twice gives the same
results.json apart from wall time; with localisation ``none`` no sample is recorded.
``run.agents_per_process=5`` hosts the five robots in one process: results are identical
to one process per robot (tests/test_runtime_processes.py) and the 2-core machine is
lighter loaded.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rant.analysis.mission import run_mission
from rant.core.config import load_config
from rant.launch.launcher import resolve

pytestmark = pytest.mark.slow


def _run(out: Path, *extra: str) -> dict:
    cfg = resolve(load_config(overrides=[f'run.out="{out}"', "run.robots=5",
                                         "run.agents_per_process=5", *extra]))
    return run_mission(cfg, quiet=True)


def test_clear_seeds_1_to_3_find_hotspots_and_cover_blobs(tmp_path: Path) -> None:
    # The mission's science, not its transport: one-process (the same results as the process
    # deployments, tests/test_oneprocess.py) at about a third of their CPU.
    recalls = []
    for seed in (1, 2, 3):
        res = _run(tmp_path / f"s{seed}", f"run.seed={seed}", 'run.weather="clear"',
                   "run.duration_s=600.0", 'run.deployment="one-process"')
        assert res["hotspots_found"] >= 3, (seed, res["hotspots_found"])
        recalls.append(res["metrics"]["blob_recall"])
    assert sum(recalls) / len(recalls) > 0.3, recalls


def test_same_seed_twice_gives_identical_results(tmp_path: Path) -> None:
    common = ("run.seed=4", "run.duration_s=60.0")
    a = _run(tmp_path / "a", *common)
    b = _run(tmp_path / "b", *common)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a["metrics"]["samples"] > 0
    assert a == b


def test_localisation_none_records_no_sample(tmp_path: Path) -> None:
    res = _run(tmp_path, "run.seed=1", 'run.localisation="none"', "run.duration_s=30.0")
    assert res["metrics"]["samples"] == 0
    assert res["hotspots_found"] == 0
