"""The Python API and the results schema: rant.run / rant.load / rant.load_experiment.

Fast tests hold the writer to the schema on synthetic run folders; the slow ones run real
missions (heavy lock) and compare rant.run with launch.py seed for seed.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import ndimage
from synthetic_run import results_dict, write_run

import rant
from rant.analysis.evaluate import evaluate_run
from rant.core.config import load_config
from rant.experiments import RunSpec, run_experiment
from rant.experiments.records import FIRST, make_record
from rant.launch.results import assemble_results
from rant.launch.schema import SCHEMA_VERSION, Results

ROOT = Path(__file__).resolve().parents[1]


def test_import_rant_loads_nothing_else() -> None:
    code = ("import sys, rant; print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rant', 'numpy', 'msgspec', 'pandas', 'zenoh', 'tqdm')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "['rant']"


def _run_folder(tmp_path: Path) -> Path:
    """A synthetic run folder with what the processes and the evaluator read."""
    run = write_run(tmp_path / "run", robots=3, seed=4)
    with np.load(run / "maps.npz") as m:
        maps = {k: m[k] for k in m.files}
    maps["blob_labels"] = ndimage.label(maps["blob_mask"])[0]
    np.savez(run / "maps.npz", **maps)
    proc = run / "proc"
    proc.mkdir(exist_ok=True)
    stats = {"sent": 10, "dropped": 1, "invalid": 0, "lost_in_transit": 0}
    (proc / "world.json").write_text(json.dumps(
        {**stats, "digest": "aa" * 16, "ticks": 200, "sim_time_s": 6.4,
         "stop_reason": "time_limit", "robots_lost": [{"robot": 2, "tick": 100}],
         "robots_joined": [{"robot": r, "tick": 0} for r in range(3)]}))
    (proc / "supervisor.json").write_text(json.dumps({**stats, "digest": "bb" * 16,
                                                      "hotspots": 1}))
    for r in range(3):
        (proc / f"agent-{r}.json").write_text(json.dumps({**stats, "digest": f"{r}c" * 16}))
    return run


def test_the_writer_goes_through_the_schema(tmp_path: Path,
                                            caplog: pytest.LogCaptureFixture) -> None:
    run = _run_folder(tmp_path)
    cfg = load_config(None, ["run.robots=3", "run.seed=4"])
    with caplog.at_level(logging.WARNING, logger="rant.launch.results"):
        res = assemble_results(cfg, run, 1.5, evaluate=evaluate_run,
                               supervisor_restarts=[{"exit_code": -9, "wall_s": 2.0}])
    assert not caplog.records, "the evaluator reports a key the schema lacks"
    assert res["schema_version"] == SCHEMA_VERSION and res["rant_version"] == rant.__version__
    assert res["digests"] == {"world": "aa" * 16, "supervisor": "bb" * 16,
                              **{f"agent-{r}": f"{r}c" * 16 for r in range(3)}}
    assert all("digest" not in p for p in res["messages"]["per_process"].values())
    assert res["messages"]["sent"] == 50 and res["messages"]["dropped"] == 5
    typed = Results.from_dict(res)
    assert typed.to_dict() == res  # nothing lost, nothing added: one definition
    assert typed.robots_lost[0].robot == 2 and typed.supervisor_restarts[0].exit_code == -9
    assert typed.metrics.samples == int(np.load(run / "maps.npz")["C"].sum())
    assert typed.localisation.per_robot["0"].mae_m is not None


def test_the_writer_warns_of_keys_the_schema_would_drop(tmp_path: Path,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    run = _run_folder(tmp_path)

    def evaluate(out: Path) -> dict[str, Any]:
        block = evaluate_run(out)
        block["metrics"]["made_up"] = 1.0
        return block

    with caplog.at_level(logging.WARNING, logger="rant.launch.results"):
        res = assemble_results(load_config(), run, 1.0, evaluate=evaluate)
    assert "metrics.made_up" in caplog.text and "made_up" not in res["metrics"]


def test_old_results_migrate_and_unknown_keys_are_ignored() -> None:
    old = results_dict(2, 3)
    for key in ("schema_version", "rant_version", "git_commit", "digests"):
        old.pop(key, None)  # a results.json of before the schema had none of these
    old["messages"]["per_process"] = {"world": {"sent": 1, "digest": "ab"},
                                      "agent-0": {"sent": 2, "digest": "cd"}}
    old["from_the_future"] = {"x": 1}
    res = Results.from_dict(old)
    assert res.schema_version == 0 and res.digests == {"world": "ab", "agent-0": "cd"}
    assert res.messages.per_process["agent-0"].sent == 2
    assert res.metrics.blob_recall == pytest.approx(0.4) and res.hotspots_found == 2


def test_load_and_to_frame_match_the_run_records(tmp_path: Path) -> None:
    run = write_run(tmp_path / "r", robots=2, seed=1)
    res = rant.load(run)
    assert res == Results.read(run / "results.json")
    frame = res.to_frame()
    spec = RunSpec("weather", "clear", "clear", 1, "clear-s001", ())
    record = make_record(spec, "ok", run, 1.0, json.loads((run / "results.json").read_text()))
    for col in frame.columns:
        if col in record and col not in FIRST:
            assert frame[col].iloc[0] == record[col] or (
                frame[col].iloc[0] is None and record[col] is None), col
    assert frame["metrics.f1"].iloc[0] == pytest.approx(0.27)


def _fake(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
    res = results_dict(5, spec.seed, {"blob_recall": 0.5 + 0.1 * (spec.condition == "on")})
    write_run(run_dir, robots=2, seed=spec.seed, ticks=40, results=res)
    return res


def test_load_experiment_frame(tmp_path: Path) -> None:
    run_experiment("coordination", [1, 2, 3], tmp_path, execute=_fake, progress=None,
                   plots=False)
    exp = rant.load_experiment(tmp_path)
    assert exp.name == "coordination" and exp.seeds == [1, 2, 3]
    frame = exp.frame
    assert len(frame) == 6 and set(frame["condition"]) == {"on", "off"}
    means = frame.groupby("condition")["metrics.blob_recall"].mean()
    assert means["on"] - means["off"] == pytest.approx(0.1)
    assert exp.results("off-s002").seed == 2
    with pytest.raises(KeyError, match="no run"):
        exp.results("nope")


def test_load_experiment_reads_a_committed_folder() -> None:
    exp = rant.load_experiment(ROOT / "docs/results/coordination/default")
    assert exp.name == "coordination" and len(exp.seeds) == 20
    assert len(exp.frame) == 40
    assert all(Path(p).parent == ROOT / "docs/results/coordination/default/runs"
               for p in exp.frame["run_dir"])


# ----------------------------------------------------------------- real missions (slow)


@pytest.mark.slow
def test_rant_run_gives_launch_py_results(tmp_path: Path) -> None:
    from rant.app.launch_cmd import main

    assert main(["--robots", "2", "--seed", "5", "--duration", "30", "--out",
                 str(tmp_path / "cli"), "--quiet"]) == 0
    res = rant.run(robots=2, seed=5, duration_s=30, out=tmp_path / "api", quiet=True)
    cli = rant.load(tmp_path / "cli")
    assert res.metrics.samples > 0
    assert res.metrics == cli.metrics and res.hotspots_found == cli.hotspots_found
    assert res.localisation == cli.localisation and res.digests == cli.digests
    a, b = res.to_dict(), cli.to_dict()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    assert rant.load(tmp_path / "api") == res


@pytest.mark.slow
def test_the_example_runs(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py"),
                          str(tmp_path / "qs")], env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    assert "blob recall" in out.stdout
    assert Results.read(tmp_path / "qs").robots == 2
