"""Experiments: the pure grid, the runner with injected run functions, reports and the CLI."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np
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
    ("localisation", ["pf", "none", "odometry", "gps", "truth", "pf-unstable"],
     lambda c: (c.run.localisation, c.agent.pf.alpha, c.agent.pf.reinit_gate_sigma)),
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
    """On: lower redundancy, recall 1 point lower (inside the 5-point margin); seed 3 of
    'off' fails. Seed-to-seed spread, as real runs have."""
    if spec.condition == "off" and spec.seed == 3:
        raise RuntimeError("boom: supervisor died")
    on = spec.condition == "on"
    wobble = 0.01 * ((spec.seed * 7) % 5) + 0.003 * on * ((spec.seed * 3) % 4)
    res = results_dict(5, spec.seed, {"redundancy": (0.3 if on else 0.6) + wobble,
                                      "blob_recall": 0.5 + wobble - 0.01 * on})
    write_run(run_dir, robots=2, seed=spec.seed, ticks=40, results=res)
    return res


@pytest.fixture
def run_figure_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The run folders the report asked to draw, without drawing them: a run's figures cost
    about 13 s of CPU each (tests/test_figures.py draws them), the report's own figures stay."""
    from rant.analysis import figures

    calls: list[str] = []
    monkeypatch.setattr(figures, "make_run_figures",
                        lambda run_dir, out_dir=None: calls.append(str(run_dir)) or [])
    return calls


SEEDS8 = list(range(1, 9))  # 7 complete pairs: enough for p < 0.05 / 3 in a rank test


def test_runner_records_failure_progress_csv_and_report(tmp_path: Path,
                                                        run_figure_calls: list[str]) -> None:
    err = io.StringIO()
    records, report = run_experiment("coordination", SEEDS8, tmp_path, jobs=2,
                                     execute=_coordination_fake, progress=err)
    assert len(records) == 16
    failed = [r for r in records if r["status"] == "failed"]
    assert len(failed) == 1 and "boom: supervisor died" in failed[0]["error"]
    lines = err.getvalue().splitlines()
    assert len(lines) == 16 and lines[-1].startswith("[16/16]") and "ETA" in lines[0]
    assert "1 failed" in lines[-1]

    rows = read_csv(tmp_path / "runs.csv")
    assert len(rows) == 16 and rows[0]["condition"] == "on"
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
    assert [Path(d).name for d in run_figure_calls] == ["on-s001", "off-s001"]  # one a condition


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
    # The timeout must outlast a loaded machine's interpreter start-up (6 s seen at load 20)
    # for the runs that finish; only the hanging one (seed 4) waits it out.
    ex = SubprocessExecutor(run_fn="fake_missions:run", timeout_s=30.0)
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


# --------------------------------------------------------------------------- sweeps

GRID = {"run.robots": [1, 3], "supervisor.block_radius_m": [0.4, 0.8]}


def test_sweep_is_the_full_factorial() -> None:
    from rant.experiments.definitions import sweep

    exp = sweep(GRID, "ablation")
    assert [c.label for c in exp.conditions] == [
        "robots=1, block_radius_m=0.4", "robots=1, block_radius_m=0.8",
        "robots=3, block_radius_m=0.4", "robots=3, block_radius_m=0.8"]
    specs = grid(exp, [5, 6])
    assert len(specs) == 8 and len({s.name for s in specs}) == 8
    cfgs = [load_config(None, s.overrides) for s in specs]
    assert {(c.run.robots, c.supervisor.block_radius_m, c.run.seed) for c in cfgs} == {
        (n, r, s) for n in (1, 3) for r in (0.4, 0.8) for s in (5, 6)}
    with pytest.raises(ValueError, match="varies"):
        grid(exp, [1], ["supervisor.block_radius_m=1.0"])
    # keys that share a last part are told apart by one more part
    two = sweep({"weather.fog.speed_factor": [0.5], "weather.rain.speed_factor": [0.4]})
    assert two.conditions[0].label == "fog.speed_factor=0.5, rain.speed_factor=0.4"


@pytest.mark.parametrize(("table", "key", "why"), [
    ({"run.bogus": [1]}, "run.bogus", "unknown key"),
    ({"run.robots": [1, 2.5]}, "run.robots", "integer"),
    ({"run.coordination": ["yes"]}, "run.coordination", "true or false"),
    ({"run.robots": []}, "run.robots", "empty"),
    ({"run.robots": 3}, "run.robots", "list"),
    ({"run.seed": [1, 2]}, "run.seed", "per run"),
    ({"run.robots": [1, 1]}, "run.robots", "repeat"),
])
def test_bad_grids_exit_2_naming_the_key(tmp_path: Path, table: dict[str, Any], key: str,
                                         why: str, capsys: pytest.CaptureFixture[str]) -> None:
    import tomli_w

    from rant.app.rant_cmd import main

    path = tmp_path / "grid.toml"
    path.write_text(tomli_w.dumps({"grid": table}), encoding="utf-8")
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "sweep", "--grid", str(path), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"'{key}'" in err and why in err
    assert not (tmp_path / "out").exists()  # refused before any run


def test_cli_sweep_flags_exit_2(tmp_path: Path) -> None:
    from rant.app.rant_cmd import main

    path = tmp_path / "g.toml"
    path.write_text('[grid]\n"run.robots" = [1]\n', encoding="utf-8")
    for argv in (["experiment", "sweep"], ["experiment", "weather", "--grid", str(path)],
                 ["experiment", "sweep", "--grid", str(tmp_path / "none.toml")],
                 ["experiment", "weather", "--at", "0"], ["experiment", "weather", "--at", "x"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2, argv


def test_sweep_2x2_gives_4_recorded_runs_with_timelines(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, run_figure_calls: list[str]) -> None:
    """A 2 x 2 grid through the subprocess runner: 4 runs, report, at-time tables, curves;
    the report rebuilds from runs.csv and timelines.csv once the run folders are gone."""
    import shutil

    from rant.app.rant_cmd import main
    from rant.experiments.definitions import sweep

    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")]))
    exp = sweep(GRID, "sweep-test")
    ex = SubprocessExecutor(run_fn="fake_missions:run_with_timeline", timeout_s=60.0)
    records, report = run_experiment(exp, [1], tmp_path, jobs=2, execute=ex, progress=None,
                                     at=[1.0])
    assert [r["status"] for r in records] == ["ok"] * 4
    rows = read_csv(tmp_path / "runs.csv")
    assert len(rows) == 4
    assert [(r["grid.run.robots"], r["grid.supervisor.block_radius_m"]) for r in rows] == [
        (1, 0.4), (1, 0.8), (3, 0.4), (3, 0.8)]
    assert all((Path(str(r["run_dir"])) / "metrics_timeline.csv").exists() for r in rows)
    text = report.read_text()
    assert "### At 1 s of mission time" in text and "| robots=3, block_radius_m=0.8 |" in text
    assert "A sweep is descriptive" in text
    assert (tmp_path / "figures" / "timeline_world_coverage.png").exists()
    assert (tmp_path / "timelines.csv").exists()
    assert len(run_figure_calls) == 4  # one run of each of the 4 cells
    at_table = text.split("### At 1 s")[1].split("\n\n")[0]

    shutil.rmtree(tmp_path / "runs")
    (tmp_path / "report.md").unlink()
    assert main(["report", str(tmp_path), "--no-plots"]) == 0
    assert (tmp_path / "report.md").read_text().split("### At 1 s")[1].split("\n\n")[0] \
        == at_table


def test_retry_failed_works_for_sweeps(tmp_path: Path) -> None:
    from rant.experiments.definitions import sweep

    exp = sweep({"run.robots": [1, 3]}, "retry")
    calls: list[str] = []

    def flaky(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        calls.append(spec.name)
        if spec.condition == "robots=3" and len(calls) <= 2:
            raise RuntimeError("first time unlucky")
        res = results_dict(int(dict(spec.levels)["run.robots"]), spec.seed)
        write_run(run_dir, robots=1, seed=spec.seed, ticks=20, results=res)
        return res

    run_experiment(exp, [1], tmp_path, execute=flaky, progress=None, plots=False)
    records, _ = run_experiment(exp, [1], tmp_path, execute=flaky, progress=None,
                                plots=False, retry_failed=True)
    assert calls == ["c00-1-s001", "c01-3-s001", "c01-3-s001"]
    assert [r["status"] for r in records] == ["ok", "ok"]


@pytest.mark.slow
def test_sweep_of_real_missions(tmp_path: Path) -> None:
    """One real tiny run through `rant experiment sweep`: recorded, reported; where the
    supervisor left a maps timeline, the run's metrics_timeline.csv ends at results.json."""
    import json

    from rant.app.rant_cmd import main

    path = tmp_path / "grid.toml"
    path.write_text('[grid]\n"supervisor.block_radius_m" = [0.8]\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["experiment", "sweep", "--grid", str(path), "--seeds", "1", "--jobs", "1",
                 "--duration", "4", "--set", "run.robots=2", "--no-plots", "--at", "2",
                 "--out", str(out)]) == 0
    (row,) = read_csv(out / "runs.csv")
    assert row["status"] == "ok" and row["grid.supervisor.block_radius_m"] == 0.8
    run = Path(str(row["run_dir"]))
    res = json.loads((run / "results.json").read_text())
    assert res["metrics"]["samples"] > 0 and row["metrics.samples"] == res["metrics"]["samples"]
    assert "## At fixed mission times" in (out / "report.md").read_text()
    if (run / "maps_timeline.npz").exists():
        from rant.analysis.timeline import read_timeline

        cols = read_timeline(run / "metrics_timeline.csv")
        for key, value in res["metrics"].items():
            last = cols[f"metrics.{key}"][-1]
            assert (value is None and np.isnan(last)) or last == value, key


def _coordination_records(recall_loss: float, stops: dict[str, list[float | None]]
                          ) -> list[dict[str, Any]]:
    recs = []
    for cond in ("on", "off"):
        for s in range(1, 11):
            jitter = 0.01 * ((s * 7) % 5)
            on = cond == "on"
            stop = stops[cond][s - 1]
            res = results_dict(5, s, {"redundancy": (0.3 if on else 0.5) + jitter,
                                      "blob_recall": 0.7 + jitter - recall_loss * on,
                                      "blobs_detected": 4},
                               time_to_stop_all_s=stop, sim_time_s=stop or 600.0,
                               stop_reason="all_hotspots" if stop else "time_limit")
            recs.append({"condition": cond, "value": cond, "seed": s, "status": "ok",
                         **flatten(res)})
    return recs


NEVER: list[float | None] = [None] * 10


def test_h3b_non_inferiority_and_holm() -> None:
    h3a, h3b = evaluate("coordination", _coordination_records(0.01, {"on": NEVER,
                                                                     "off": NEVER}))
    assert h3a.held is True and h3b.held is True
    assert all(t.p_adjusted >= t.p for v in (h3a, h3b) for _, t in v.tests)
    assert {t.n for v in (h3a, h3b) for _, t in v.tests} == {10}
    _, worse = evaluate("coordination", _coordination_records(0.10, {"on": NEVER,
                                                                     "off": NEVER}))
    assert worse.held is False  # a 10-point loss is outside the 5-point margin
    from rant.experiments.hypotheses import Analysis

    wide = Analysis(0.05, 0.05, 0.15, 4)
    assert evaluate("coordination", _coordination_records(0.10, {"on": NEVER, "off": NEVER}),
                    analysis=wide)[1].held is True


def test_report_treats_time_to_stop_all_as_censored(tmp_path: Path) -> None:
    from rant.experiments.definitions import experiment
    from rant.experiments.report import write_report

    # on: 6 of 10 runs stop, at 100..350 s; off: none. The mean of the stopped runs would
    # say 'on' needs 225 s. Kaplan-Meier: S = 0.9 ... 0.4 after each stop; the median is the
    # first time S < 0.5 (statsmodels' convention, as SAS's): 350 s.
    on: list[float | None] = [100.0, 150.0, 200.0, 250.0, 300.0, 350.0, None, None, None, None]
    recs = _coordination_records(0.0, {"on": on, "off": NEVER})
    text = write_report(experiment("coordination"), recs, tmp_path, list(range(1, 11)),
                        plots=False).read_text()
    median = next(ln for ln in text.splitlines() if "Kaplan-Meier median" in ln)
    rmst = next(ln for ln in text.splitlines() if "restricted mean to 600 s" in ln)
    assert median.split(" | ")[1].startswith("350 [100, ") and "not reached" in median
    # RMST(on) = 100 + 0.9*50 + 0.8*50 + 0.7*50 + 0.6*50 + 0.5*50 + 0.4*250 = 375
    assert rmst.split(" | ")[1] == "375" and rmst.split(" | ")[3] == "600"
    assert "p_Holm" in text and ("rank-biserial r" in text or "Cohen's d_z" in text)


def test_restricted_mean_horizon_ignores_a_condition_that_always_stopped(
        tmp_path: Path) -> None:
    from rant.experiments.definitions import experiment
    from rant.experiments.report import survival

    on: list[float | None] = [100.0 + 10 * k for k in range(10)]  # every run stops by 190 s
    km = survival(experiment("coordination"), _coordination_records(0.0, {"on": on,
                                                                          "off": NEVER}))
    assert km["on"].horizon == km["off"].horizon == 600.0
    assert km["on"].rmst == pytest.approx(np.mean(on)) and km["off"].rmst == 600.0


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


# ----------------------------------------------------------------- localisation study

LOC = {  # condition -> (team MAE m or None, hotspots, blob recall, samples)
    "pf": (0.01, 4, 0.70, 600), "none": (None, 0, 0.0, 0), "odometry": (0.80, 1, 0.30, 500),
    "gps": (0.03, 3, 0.60, 590), "truth": (0.0, 4, 0.75, 610),
    "pf-unstable": (0.35, 2, 0.50, 550)}


def _localisation_fake(spec: RunSpec, run_dir: Path, unstable_hot: int = 2) -> dict[str, Any]:
    """A synthetic localisation run per arm: the PF modes carry particles, the others not;
    pf and truth reach STOP_ALL, the rest run to the limit; seed-to-seed spread."""
    mae, hot, recall, samples = LOC[spec.condition]
    if spec.condition == "pf-unstable":
        hot = unstable_hot
    wob = 0.002 * ((spec.seed * 7) % 5)
    none = spec.condition == "none"
    loc = ({"mae_m": None, "rmse_m": None, "max_m": None, "samples": 0, "per_robot": {}}
           if mae is None else {"mae_m": mae + wob, "rmse_m": 1.5 * mae + wob,
                                "max_m": 4 * mae + wob, "samples": 100, "per_robot": {}})
    stop = 150.0 + spec.seed if hot == 4 else None
    res = results_dict(5, spec.seed, {"blob_recall": recall + wob, "samples": samples,
                                      "world_coverage": 0.0 if none else 0.15 + wob},
                       hotspots_found=hot, localisation=loc, time_to_stop_all_s=stop,
                       sim_time_s=stop or 600.0,
                       stop_reason="all_hotspots" if stop else "time_limit")
    write_run(run_dir, robots=2, seed=spec.seed, ticks=60, results=res)
    if spec.condition not in ("pf", "pf-unstable"):  # as the referee writes it without PF
        np.savez(run_dir / "particles.npz", robot=np.zeros(0, dtype=np.int64),
                 tick=np.zeros(0, dtype=np.int64), px=np.zeros((0, 0)), py=np.zeros((0, 0)))
    return res


def test_pf_unstable_is_pf_without_resampling_or_reseeding_and_keeps_its_own_alpha() -> None:
    specs = {s.condition: s for s in grid("localisation", [3], ["agent.pf.alpha=0.95"])}
    pf, bad = (load_config(None, specs[c].overrides) for c in ("pf", "pf-unstable"))
    assert (pf.run.localisation, pf.agent.pf.alpha, pf.agent.pf.reinit_gate_sigma) == (
        "pf", 0.95, load_config().agent.pf.reinit_gate_sigma)  # --set reaches pf
    assert (bad.run.localisation, bad.agent.pf.alpha) == ("pf", 0.0)  # its own wins
    assert bad.agent.pf.reinit_gate_sigma * bad.agent.pf.gps_sigma_m > 1e3  # guard off (m)
    assert specs["pf-unstable"].name == "pf-unstable-s003" and bad.run.robots == 5


def test_localisation_report_has_every_verdict_and_the_success_table(tmp_path: Path) -> None:
    records, report = run_experiment("localisation", SEEDS8, tmp_path, plots=False,
                                     execute=_localisation_fake, progress=None)
    assert [r["status"] for r in records] == ["ok"] * 48
    text = report.read_text()
    for name in ("H2a", "H2b", "H2c", "H2d"):
        assert f"**{name}** **held**" in text, name
    assert "Holm over the 6 tests" in text
    assert "| pf-unstable | pf-unstable paper |" in text  # the paper's 0.363 m beside it
    section = text.split("## Localisation error and mission success")[1].split("## ")[0]
    rows = {ln.split(" | ")[0].strip("| "): ln for ln in section.splitlines()
            if ln.startswith("| ")}
    assert rows["none"].split(" | ")[1:3] == ["0/8", "--"]  # PF-off: no estimate, no MAE
    assert rows["pf"].split(" | ")[-1].strip(" |") == "8/8"
    assert rows["odometry"].split(" | ")[-1].strip(" |") == "0/8"
    # larger error, fewer hotspots: a clearly negative rank correlation over 40 runs
    rho = float(section.split("- hotspots validated: rho = ")[1].split(",")[0])
    assert rho < -0.5 and "Across the 40 runs with a team MAE" in section


def test_clouds_at_a_fixed_time_for_the_pf_arms_of_a_common_seed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rant.experiments.definitions import experiment
    from rant.experiments.report import cloud_figures

    failing = {("pf", 1)}

    def fake(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        if (spec.condition, spec.seed) in failing:
            raise RuntimeError("lost")
        return _localisation_fake(spec, run_dir)

    records, _ = run_experiment("localisation", [1, 2], tmp_path, plots=False, execute=fake,
                                progress=None)
    made = cloud_figures(experiment("localisation"), records, tmp_path / "f", 1.0)
    assert sorted(p.name for p in made) == ["particle_clouds_at_1s.png",
                                            "particles_at_1s_pf-unstable.png",
                                            "particles_at_1s_pf.png"]  # PF modes only
    assert all(p.with_suffix(".pdf").exists() for p in made)
    # seed 1 of pf failed: both arms are drawn from seed 2, the smallest common one
    from rant.analysis import figures

    panels: list[Any] = []
    real = figures.build_cloud_comparison
    monkeypatch.setattr(figures, "build_cloud_comparison",
                        lambda p: panels.extend(p) or real(p))
    cloud_figures(experiment("localisation"), records, tmp_path / "g", 1.0)
    assert [label for label, _, _ in panels] == ["pf, seed 2", "pf-unstable, seed 2"]
    # at or before 1 s (tick 31) with both robots: robot 1 dies at tick 30, so tick 20
    assert [tick for _, _, tick in panels] == [20, 20]
    assert cloud_figures(experiment("localisation"), records, tmp_path / "h", 0.1) != []
    gone = [{**r, "run_dir": str(tmp_path / "nowhere")} for r in records]
    assert cloud_figures(experiment("localisation"), gone, tmp_path / "i", 1.0) == []


def test_report_draws_clouds_at_the_default_time_for_localisation_only(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rant.experiments import report as rp
    from rant.experiments.definitions import experiment, sweep

    asked: list[tuple[str, float]] = []
    monkeypatch.setattr(rp, "cloud_figures", lambda exp, recs, out, t: asked.append(
        (exp.name, t)) or [])
    monkeypatch.setattr(rp, "make_figures", lambda *a: [])
    monkeypatch.setattr(rp.figures, "mae_vs_success", lambda s, p: p)
    recs = [{"condition": "pf", "value": "pf", "seed": 1, "status": "ok",
             **flatten(results_dict(5, 1))}]
    rp.write_report(experiment("localisation"), recs, tmp_path, [1])
    rp.write_report(experiment("localisation"), recs, tmp_path, [1], cloud_at=60.0)
    rp.write_report(sweep({"world.sensors.gps_period_s": [1.0]}, "g"), [], tmp_path, [1])
    rp.write_report(experiment("coordination"), [], tmp_path, [1])
    rp.write_report(experiment("coordination"), [], tmp_path, [1], cloud_at=30.0)
    assert asked == [("localisation", rp.CLOUD_AT_S), ("localisation", 60.0), ("g", 120.0),
                     ("coordination", 30.0)]


def test_h2d_fails_when_the_unstable_filter_finds_as_many_hotspots() -> None:
    from rant.experiments.definitions import experiment

    recs = []
    for spec in grid(experiment("localisation"), SEEDS8):
        mae, hot, _, samples = LOC[spec.condition]
        hot = 4 if spec.condition == "pf-unstable" else hot
        wob = 0.002 * ((spec.seed * 7) % 5)
        res = results_dict(5, spec.seed, {"samples": samples,
                                          "world_coverage": 0.0 if samples == 0 else 0.1},
                           hotspots_found=hot, localisation={
                               "mae_m": None if mae is None else mae + wob, "rmse_m": None,
                               "max_m": None, "samples": 0, "per_robot": {}})
        recs.append({"condition": spec.condition, "value": spec.value, "seed": spec.seed,
                     "status": "ok", **flatten(res)})
    verdicts = {v.name: v for v in evaluate("localisation", recs)}
    assert verdicts["H2c"].held is True and verdicts["H2d"].held is False
    assert verdicts["H2d"].tests[1][1].p == 1.0  # pf - pf-unstable is 0 on every seed
    # a folder without the extension arms (an older study) gets the paper's two only
    old = [r for r in recs if r["condition"] in ("pf", "none", "odometry", "gps", "truth")]
    assert [v.name for v in evaluate("localisation", old)] == ["H2a", "H2b"]


def test_shipped_localisation_grids_load_with_their_fixed_settings() -> None:
    from rant.experiments.definitions import load_grid

    grids = TESTS.parent / "rant" / "experiments" / "grids"
    gps = load_grid(grids / "localisation-gps.toml")
    assert len(gps.conditions) == 8
    cfgs = [load_config(None, s.overrides) for s in grid(gps, [1])]
    assert {(c.world.sensors.gps_period_s, c.world.sensors.gps_dropout) for c in cfgs} == {
        (p, d) for p in (0.256, 1.0, 2.0, 5.0) for d in (0.0, 0.3)}
    assert {(c.run.robots, c.run.localisation, c.run.coordination) for c in cfgs} == {
        (5, "pf", True)}
    alpha = load_grid(grids / "localisation-alpha.toml")
    assert [c.label for c in alpha.conditions] == [
        "alpha=0.0", "alpha=0.2", "alpha=0.7", "alpha=0.95"]
    # a user --set of a fixed key wins over the file (it comes later), as over a study base
    (spec,) = grid(alpha, [1], ["run.robots=3"])[:1]
    assert load_config(None, spec.overrides).run.robots == 3


@pytest.mark.parametrize(("fixed", "why"), [
    ('"run.robots=5"', "list"),
    ('["run.bogus=1"]', "bogus"),
    ('["run.robots=5", "run.robots=3"]', "twice"),
    ('["supervisor.block_radius_m=0.4"]', "grid key"),
    ('["run.seed=4"]', "per run"),
])
def test_bad_fixed_settings_exit_2(tmp_path: Path, fixed: str, why: str,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    from rant.app.rant_cmd import main

    path = tmp_path / "grid.toml"
    path.write_text(f'set = {fixed}\n[grid]\n"supervisor.block_radius_m" = [0.4, 0.8]\n',
                    encoding="utf-8")
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "sweep", "--grid", str(path), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2 and why in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def fake_block(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
    """A plain synthetic run (for a sweep of a setting that is not localisation's)."""
    res = results_dict(5, spec.seed)
    write_run(run_dir, robots=2, seed=spec.seed, ticks=40, results=res)
    return res


def test_sweep_of_pf_settings_gets_the_success_section_but_no_verdicts(tmp_path: Path) -> None:
    from rant.experiments.definitions import sweep

    exp = sweep({"agent.pf.alpha": [0.0, 0.7]}, "alpha", fixed=["run.robots=5"])

    def fake(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        a = float(dict(spec.levels)["agent.pf.alpha"])
        res = results_dict(5, spec.seed, {"blob_recall": 0.4 + a / 2},
                           hotspots_found=2 + round(2 * a),
                           localisation={"mae_m": 0.3 - 0.2 * a + 0.01 * spec.seed,
                                         "rmse_m": 0.4, "max_m": 1.0, "samples": 10,
                                         "per_robot": {}})
        write_run(run_dir, robots=2, seed=spec.seed, ticks=60, results=res)
        return res

    _, report = run_experiment(exp, [1, 2, 3], tmp_path, execute=fake, progress=None,
                               plots=False)
    text = report.read_text()
    assert "Every cell also sets: `run.robots=5`." in text
    assert "## Localisation error and mission success" in text
    assert "A sweep is descriptive" in text
    other = sweep({"supervisor.block_radius_m": [0.4, 0.8]}, "block")
    _, report = run_experiment(other, [1], tmp_path / "b", execute=fake_block, progress=None,
                               plots=False)
    assert "## Localisation error and mission success" not in report.read_text()


def test_the_ablation_grids_differ_only_in_each_presets_own_survey_radius() -> None:
    """The paper-preset ablation's 'today's survey' is the preset's radius, not the default's."""
    from rant.core.config import load_config as load
    from rant.experiments.definitions import load_grid

    grids = TESTS.parent / "rant" / "experiments" / "grids"
    default, paper = (load_grid(grids / f) for f in (
        "coordination-ablation.toml", "coordination-ablation-paper.toml"))
    assert len(default.conditions) == len(paper.conditions) == 24
    radius = "agent.fsm.survey_radius_m"
    axes = [dict(g.grid) for g in (default, paper)]
    assert sorted(axes[0][radius]) == [0.0, load(None).agent.fsm.survey_radius_m]
    assert sorted(axes[1][radius]) == [0.0, load(None, preset="paper").agent.fsm.survey_radius_m]
    assert axes[1][radius] != axes[0][radius]
    assert {k: v for k, v in axes[0].items() if k != radius} == {
        k: v for k, v in axes[1].items() if k != radius}


def test_a_runs_metric_reads_its_telemetry_only(tmp_path: Path) -> None:
    """derived_metrics loads the telemetry alone (not the particles and true poses) and gets
    the BLOB fraction a full load gives; load_run refuses an array it does not know."""
    from rant.analysis.rundata import load_run, mode_fraction
    from rant.experiments.runner import derived_metrics

    path = write_run(tmp_path / "run", robots=3)
    full, light = load_run(path), load_run(path, arrays=("telemetry",))
    assert full.maps is not None and full.truth is not None and full.particles is not None
    assert light.maps is None and light.truth is None and light.particles is None
    assert light.telemetry is not None and full.telemetry is not None
    assert light.telemetry.keys() == full.telemetry.keys()
    assert all(np.array_equal(light.telemetry[k], full.telemetry[k]) for k in full.telemetry)
    assert light.mode_names == full.mode_names
    assert derived_metrics(path) == {"blob_mode_fraction": mode_fraction(full, "BLOB")}
    with pytest.raises(ValueError, match="unknown run arrays"):
        load_run(path, arrays=("trajectories",))
