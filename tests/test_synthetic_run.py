"""The synthetic run folder (tests/synthetic_run.py) has what a real run writes: the keys
of results.json and the arrays of each file, checked against the real writers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from synthetic_run import results_dict, write_run

from rant.analysis.evaluate import evaluate_run
from rant.core.config import load_config
from rant.core.messages import Bullseye, EnvState, encode
from rant.launch.results import assemble_results
from supervisor.referee import Referee
from world.journal import JOURNAL, TruthJournal, read

ROBOTS = 3
LAUNCHER_KEYS = {"supervisor_restarts"}  # added by rant.launch.launcher.launch itself


def _keys(d: dict[str, Any], *path: str) -> set[str]:
    for p in path:
        d = d[p]
    return set(d)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One synthetic run."""
    return write_run(tmp_path_factory.mktemp("syn") / "run", robots=ROBOTS)


@pytest.fixture(scope="module")
def real(folder: Path) -> dict[str, Any]:
    """results.json as the launcher assembles it from the folder, with the real evaluator."""
    cfg = load_config(overrides=[f"run.robots={ROBOTS}"])
    return assemble_results(cfg, folder, 1.0, evaluate=evaluate_run)


def test_the_real_evaluator_reads_the_synthetic_folder(real: dict[str, Any]) -> None:
    """Every file the evaluator needs is there, in the shape it expects."""
    assert real.get("evaluation_error") is None  # the schema keeps the key, null
    assert real["metrics"]["samples"] > 0 and real["localisation"]["mae_m"] is not None
    assert real["hotspots_found"] == results_dict(ROBOTS, 1)["hotspots_found"]


def test_results_dict_has_every_key_of_a_real_results_json(folder: Path,
                                                           real: dict[str, Any]) -> None:
    """Top level, metrics, localisation (team and per robot), messages (and per process)."""
    fake = results_dict(ROBOTS, 1)
    assert set(fake) == set(real) | LAUNCHER_KEYS
    assert json.loads((folder / "results.json").read_text()).keys() == fake.keys()
    for path in (("metrics",), ("localisation",), ("localisation", "per_robot"),
                 ("localisation", "per_robot", "0"), ("messages",),
                 ("messages", "per_process"), ("messages", "per_process", "agent-0")):
        assert _keys(fake, *path) == _keys(real, *path), path


def test_results_dict_refuses_keys_a_real_run_does_not_write() -> None:
    """Overrides can change values, never invent keys."""
    assert results_dict(ROBOTS, 1, stop_reason="all_hotspots")["stop_reason"] == "all_hotspots"
    with pytest.raises(KeyError, match=r"not keys of results\.json"):
        results_dict(ROBOTS, 1, no_such_key=1)


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_supervisor_files_have_the_arrays_the_referee_writes(folder: Path,
                                                             tmp_path: Path) -> None:
    """maps, telemetry, particles and hotspots: the names, dtypes kinds and ranks the
    supervisor's Referee.save writes."""
    cfg = load_config(overrides=[f"run.robots={ROBOTS}"])
    ref = Referee(cfg, 1)
    ref.handle(0, [], list(range(ROBOTS)))
    ref.save(tmp_path)
    for name in ("maps.npz", "telemetry.npz", "particles.npz"):
        fake, true = _npz(folder / name), _npz(tmp_path / name)
        assert set(fake) == set(true), name
        for k in true:
            assert fake[k].dtype.kind == true[k].dtype.kind, (name, k)
            assert fake[k].ndim == true[k].ndim, (name, k)
    maps, true_maps = _npz(folder / "maps.npz"), _npz(tmp_path / "maps.npz")
    for k in ("R", "blob_mask", "blob_labels", "P", "V", "B", "C", "mask"):
        assert maps[k].shape == true_maps[k].shape, k
    hot = json.loads((folder / "hotspots.json").read_text())
    assert set(hot) == set(ref.hotspots_record())


def test_validated_claims_have_the_referees_fields(folder: Path) -> None:
    """Each validated claim in hotspots.json carries what the referee records."""
    cfg = load_config(overrides=[f"run.robots={ROBOTS}"])
    ref = Referee(cfg, 1)
    cx, cy = ref.field.centres_m[0]
    ref.handle(3, [Bullseye(robot=0, tick=3, seq=0, x=float(cx), y=float(cy))], [0])
    (claim,) = ref.hotspots_record()["validated"]
    for fake in json.loads((folder / "hotspots.json").read_text())["validated"]:
        assert set(fake) == set(claim)


def test_world_and_environment_files_match_their_writers(folder: Path, tmp_path: Path) -> None:
    """trajectories_true.npz has the journal's arrays; environment_state.json the fields of
    the ENV message, and decodes as one."""
    j = TruthJournal(tmp_path / JOURNAL, ROBOTS)
    j.append(0, np.zeros((3, ROBOTS)))
    j.close()
    fake = _npz(folder / "trajectories_true.npz")
    true = read(tmp_path / JOURNAL)
    assert set(fake) == set(true)
    assert all(fake[k].ndim == true[k].ndim for k in true)
    assert fake["x"].shape == (ROBOTS, fake["ticks"].size)
    env = json.loads((folder / "environment_state.json").read_text())
    assert set(env) - {"type"} == set(EnvState.__struct_fields__)
    assert encode(msgspec.convert(env, EnvState))  # a valid ENV state
