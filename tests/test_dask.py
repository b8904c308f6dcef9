"""Experiments on a Dask cluster: a real ``distributed.LocalCluster`` of 2 worker processes.

The fake run functions of tests/fake_missions.py give the same records on the cluster as
with the local runner (ok, raised, died, hung); a worker killed in the middle of a run
costs a retry, not the run; and (slow) real missions give the same results.json as the
local runner, seed for seed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

distributed = pytest.importorskip("distributed")

from rant.experiments import SubprocessExecutor, grid, run_experiment, run_specs  # noqa: E402
from rant.experiments.cluster import DaskExecutor  # noqa: E402

TESTS = Path(__file__).parent
HANG_TIMEOUT_S = 10.0  # s (wall) ; the runner's timeout where a fake run hangs (seed 4)
SAME = ("status", "condition", "seed", "metrics.f1", "hotspots_found", "robots")


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """Two worker processes (one thread each) that import the tests' fake run functions."""
    markers = tmp_path_factory.mktemp("markers")
    old = dict(os.environ)
    os.environ["PYTHONPATH"] = os.pathsep.join([str(TESTS), old.get("PYTHONPATH", "")])
    os.environ["RANT_TEST_MARKERS"] = str(markers)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    c = distributed.Client(cluster, set_as_default=False)
    try:
        yield c
    finally:
        c.close()
        cluster.close()
        os.environ.clear()
        os.environ.update(old)


def _records(records: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    return [tuple(r.get(k) for k in SAME) for r in records]


def test_cluster_records_match_the_local_runner(client: Any, tmp_path: Path) -> None:
    specs = grid("coordination", [1, 2, 3, 4])[:4]
    # Seed 4 hangs until this timeout; the others must finish well inside it, start-up of a
    # fresh interpreter included, also on a loaded machine (4 s was not: two failed there).
    ex = DaskExecutor(client=client, run_fn="fake_missions:run", timeout_s=HANG_TIMEOUT_S)
    assert ex.slots() == 2
    remote = run_specs(specs, tmp_path / "dask", ex, jobs=4, progress=None)
    local = run_specs(specs, tmp_path / "local",
                      SubprocessExecutor(run_fn="fake_missions:run", timeout_s=HANG_TIMEOUT_S),
                      jobs=2, progress=None)
    assert _records(remote) == _records(local)
    by_seed = {r["seed"]: r for r in remote}
    assert by_seed[1]["status"] == "ok" and by_seed[1]["metrics.f1"] == pytest.approx(0.27)
    assert "simulated world crash" in by_seed[2]["error"]
    assert "exit code 3" in by_seed[3]["error"]
    assert "timeout" in by_seed[4]["error"]
    # the folder came back from the worker's host: files, and the failed runs' logs
    run1 = tmp_path / "dask" / "runs" / "on-s001"
    assert (run1 / "maps.npz").exists() and (run1 / "results.json").exists()
    assert "simulated world crash" in (tmp_path / "dask" / "runs" / "on-s002" /
                                       "worker.log").read_text()
    assert by_seed[1]["run_dir"] == str(run1)


def test_a_lost_worker_means_a_retried_run(client: Any, tmp_path: Path) -> None:
    specs = grid("weather", [5])[:1]
    ex = DaskExecutor(client=client, run_fn="dask_missions:kill_worker_once", timeout_s=30.0)
    (record,) = run_specs(specs, tmp_path, ex, jobs=1, progress=None)
    marker = Path(os.environ["RANT_TEST_MARKERS"]) / "seed5"
    assert marker.exists(), "the first attempt never ran"
    assert record["status"] == "ok", record["error"]
    assert (tmp_path / "runs" / specs[0].name / "maps.npz").exists()
    client.wait_for_workers(2, timeout=60)  # the nanny brought the killed worker back


def test_retry_failed_on_the_cluster_keeps_the_ok_runs(client: Any, tmp_path: Path) -> None:
    ex = DaskExecutor(client=client, run_fn="fake_missions:run", timeout_s=60.0)  # none hangs
    first, _ = run_experiment("coordination", [1, 2], tmp_path, 2, execute=ex, progress=None,
                              plots=False)
    assert [r["status"] for r in first] == ["ok", "failed", "ok", "failed"]
    again, _ = run_experiment("coordination", [1, 2], tmp_path, 2, execute=ex, progress=None,
                              plots=False, retry_failed=True)
    assert [r["wall_s"] for r in again][::2] == [r["wall_s"] for r in first][::2]  # kept


@pytest.mark.slow
def test_real_missions_on_the_cluster_give_the_local_results(client: Any,
                                                             tmp_path: Path) -> None:
    overrides = ["run.duration_s=20", "run.robots=2"]
    ex = DaskExecutor(client=client, timeout_s=300.0)
    remote, _ = run_experiment("coordination", [1], tmp_path / "dask", 2, overrides,
                               execute=ex, progress=None, plots=False)
    local, _ = run_experiment("coordination", [1], tmp_path / "local", 2, overrides,
                              execute=SubprocessExecutor(timeout_s=300.0), progress=None,
                              plots=False)
    assert [r["status"] for r in remote + local] == ["ok"] * 4, [r["error"] for r in remote]
    for name in ("on-s001", "off-s001"):
        a, b = (json.loads((tmp_path / d / "runs" / name / "results.json").read_text())
                for d in ("dask", "local"))
        a.pop("wall_time_s"), b.pop("wall_time_s")
        assert a["metrics"]["samples"] > 0
        assert a == b, name
