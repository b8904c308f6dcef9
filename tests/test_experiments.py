"""Experiments: the pure grid, the runner with injected run functions, reports and the CLI."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import pytest
from synthetic_run import results_dict, write_run

from rant.core.config import load_config
from rant.experiments import RunSpec, SubprocessExecutor, grid, run_experiment, run_specs
from rant.experiments.hypotheses import evaluate
from rant.experiments.records import flatten, read_csv

TESTS = Path(__file__).parent


# ----------------------------------------------------------------------------- grid


def test_grid_is_pure_and_complete(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    a = grid("team-size", [1, 2, 3], ["run.duration_s=30"])
    assert a == grid("team-size", [1, 2, 3], ["run.duration_s=30"])
    assert list(tmp_path.iterdir()) == []  # no files touched
    assert len(a) == 9 and len({s.name for s in a}) == 9
    assert [s.value for s in a[:3]] == [1, 1, 1] and a[0].name == "n1-s001"
    cfg = load_config(None, a[-1].overrides)
    assert (cfg.run.robots, cfg.run.seed, cfg.run.duration_s) == (5, 3, 30.0)
    assert cfg.run.localisation == "pf" and cfg.run.coordination


@pytest.mark.parametrize("name, conditions, check", [
    ("team-size", ["N=1", "N=3", "N=5"], lambda c: c.run.robots),
    ("localisation", ["pf", "none", "odometry", "gps", "truth"], lambda c: c.run.localisation),
    ("coordination", ["on", "off"], lambda c: c.run.coordination),
    ("weather", ["clear", "fog", "rain"], lambda c: c.run.weather),
])
def test_every_experiment_builds_valid_configs(name: str, conditions: list[str],
                                               check: Any) -> None:
    specs = grid(name, [7])
    assert [s.condition for s in specs] == conditions
    cfgs = [load_config(None, s.overrides) for s in specs]
    assert len({check(c) for c in cfgs}) == len(conditions)  # the factor really varies
    if name != "team-size":
        assert all(c.run.robots == 5 for c in cfgs)


def test_grid_refuses_bad_input() -> None:
    assert [s.value for s in grid("team-size", [1], robots=[2, 4])] == [2, 4]
    with pytest.raises(ValueError, match="varies"):
        grid("coordination", [1], ["run.coordination=false"])
    with pytest.raises(ValueError, match="per run"):
        grid("weather", [1], ["run.seed=3"])
    with pytest.raises(ValueError, match="repeat"):
        grid("weather", [1, 1])
    with pytest.raises(ValueError, match="unknown experiment"):
        grid("speed", [1])


# --------------------------------------------------------------------------- runner


def _coordination_fake(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
    """On: lower redundancy, same recall; seed 3 of 'off' fails."""
    if spec.condition == "off" and spec.seed == 3:
        raise RuntimeError("boom: supervisor died")
    on = spec.condition == "on"
    res = results_dict(5, spec.seed, {"redundancy": (0.3 if on else 0.6) + 0.01 * spec.seed,
                                      "blob_recall": 0.5 + 0.01 * spec.seed})
    write_run(run_dir, robots=2, seed=spec.seed, ticks=40, results=res)
    return res


def test_runner_records_failure_progress_csv_and_report(tmp_path: Path) -> None:
    err = io.StringIO()
    records, report = run_experiment("coordination", [1, 2, 3, 4, 5], tmp_path, jobs=2,
                                     execute=_coordination_fake, progress=err)
    assert len(records) == 10
    failed = [r for r in records if r["status"] == "failed"]
    assert len(failed) == 1 and "boom: supervisor died" in failed[0]["error"]
    lines = err.getvalue().splitlines()
    assert len(lines) == 10 and lines[-1].startswith("[10/10]") and "ETA" in lines[0]
    assert "1 failed" in lines[-1]

    rows = read_csv(tmp_path / "runs.csv")
    assert len(rows) == 10 and rows[0]["condition"] == "on"
    assert {"metrics.world_coverage", "localisation.per_robot.0.mae_m", "messages.dropped",
            "robots_lost.count", "derived.blob_mode_fraction"} <= set(rows[0])
    text = report.read_text()
    assert "| World coverage (%) |" in text and "on paper" in text and "| 18.1 |" in text
    assert "**H3a** **held**" in text and "**H3b** **held**" in text
    assert "boom: supervisor died" in text
    figs = tmp_path / "figures"
    assert (figs / "visits_by_condition.png").exists()
    assert (figs / "masks_by_condition.png").exists()
    assert (figs / "redundancy.png").exists()


def test_report_rebuilds_from_csv(tmp_path: Path) -> None:
    from rant.app.rant_cmd import main

    run_experiment("coordination", [1, 2], tmp_path, execute=_coordination_fake,
                   progress=None, plots=False)
    (tmp_path / "report.md").unlink()
    assert main(["report", str(tmp_path), "--no-plots"]) == 0
    assert "**H3a**" in (tmp_path / "report.md").read_text()


def test_subprocess_runs_isolate_crashes_and_hangs(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")]))
    specs = grid("coordination", [1, 2, 3, 4])[:4]
    ex = SubprocessExecutor(run_fn="fake_missions:run", timeout_s=4.0)
    records = run_specs(specs, tmp_path, ex, jobs=2, progress=None)
    by_seed = {r["seed"]: r for r in records}
    assert by_seed[1]["status"] == "ok" and by_seed[1]["metrics.f1"] == pytest.approx(0.27)
    assert (tmp_path / "runs" / "on-s001" / "maps.npz").exists()
    assert "simulated world crash" in by_seed[2]["error"]
    assert "exit code 3" in by_seed[3]["error"]
    assert "timeout" in by_seed[4]["error"]


# ----------------------------------------------------------------- hypotheses, records


def _team_records(slope: float) -> list[dict[str, Any]]:
    recs = []
    for n in (1, 3, 5):
        for s in range(5):
            res = results_dict(n, s, {"world_coverage": 0.05 + slope * n + 0.002 * s,
                                      "blob_recall": 0.1 + slope * n + 0.003 * s,
                                      "redundancy": 0.4 + 0.01 * n + 0.01 * s,
                                      "covered_cells": 200, "samples": 400})
            recs.append({"condition": f"N={n}", "value": n, "status": "ok", **flatten(res)})
    return recs


def test_team_size_hypotheses() -> None:
    h1a, h1b = evaluate("team-size", _team_records(0.03), [1, 3, 5])
    assert h1a.held is True and h1a.tests[0][1].statistic > 0.9
    # baseline at N=5: 1 - 200 / (5 * 400) = 0.9, observed about 0.47: held
    assert h1b.held is True
    flat, _ = evaluate("team-size", _team_records(0.0), [1, 3, 5])
    assert flat.held is not True


def test_flatten_lists_and_nesting() -> None:
    f = flatten({"a": {"b": 1}, "lost": [{"robot": 1, "tick": 5}], "x": None})
    assert f == {"a.b": 1, "lost": '[{"robot": 1, "tick": 5}]', "lost.count": 1, "x": None}


def test_cli_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    from rant.app.rant_cmd import main

    for argv in (["experiment", "nope"], ["experiment", "weather", "--seeds", "0"],
                 ["experiment", "weather", "--set", "run.bogus=1"],
                 ["experiment", "coordination", "--robots-list", "1,3"],
                 ["experiment", "team-size", "--robots-list", "a"], []):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2, argv
    assert "bogus" in capsys.readouterr().err


def test_retry_failed_reruns_only_the_failed_runs(tmp_path: Path) -> None:
    run_experiment("coordination", [1, 2, 3], tmp_path, execute=_coordination_fake,
                   progress=None, plots=False)
    ran: list[str] = []

    def fixed(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        ran.append(spec.name)
        res = results_dict(5, spec.seed, {"redundancy": 0.6, "blob_recall": 0.5})
        write_run(run_dir, robots=2, seed=spec.seed, ticks=40, results=res)
        return res

    records, _ = run_experiment("coordination", [1, 2, 3], tmp_path, execute=fixed,
                                progress=None, plots=False, retry_failed=True)
    assert ran == ["off-s003"]
    assert [r["status"] for r in records] == ["ok"] * 6
    assert [Path(str(r["run_dir"])).name for r in records] == [
        "on-s001", "on-s002", "on-s003", "off-s001", "off-s002", "off-s003"]
    assert len(read_csv(tmp_path / "runs.csv")) == 6


def test_preset_reaches_every_run_and_experiment_json(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")]))
    specs = grid("coordination", [1])[:1]
    ex = SubprocessExecutor(run_fn="fake_missions:run", timeout_s=30.0, preset="paper")
    records, _ = run_experiment("coordination", [1], tmp_path, execute=ex, progress=None,
                                plots=False, preset="paper")
    job = json.loads((tmp_path / "runs" / specs[0].name / "job.json").read_text())
    assert job["preset"] == "paper" and records[0]["status"] == "ok"
    assert json.loads((tmp_path / "experiment.json").read_text())["preset"] == "paper"


def test_a_run_worker_stops_when_its_parent_dies(tmp_path: Path) -> None:
    """An orphaned worker (its runner or Dask worker SIGKILLed) must not run on."""
    import signal
    import subprocess
    import sys

    import psutil

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    job = run_dir / "job.json"
    spec = {"run_fn": "fake_missions:run", "config": None,
            "overrides": ["run.seed=4", f'run.out="{run_dir}"'],
            "result": str(run_dir / "r.json")}
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")])}
    # The parent writes the job with its pid, as SubprocessExecutor does, then starts it.
    parent = subprocess.Popen(
        [sys.executable, "-c", "import json, os, subprocess, sys; "
         f"job = {spec!r}; job['parent_pid'] = os.getpid(); "
         f"open({str(job)!r}, 'w').write(json.dumps(job)); "
         "p = subprocess.Popen([sys.executable, '-m', 'rant.experiments.worker', "
         f"{str(job)!r}], start_new_session=True); print(p.pid, flush=True); p.wait()"],
        stdout=subprocess.PIPE, text=True, env=env)
    assert parent.stdout is not None
    worker = psutil.Process(int(parent.stdout.readline()))
    assert worker.is_running()  # seed 4 of fake_missions hangs: only a signal ends it
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    worker.wait(timeout=30)  # raises psutil.TimeoutExpired if the orphan runs on
