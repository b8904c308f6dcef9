"""The coordination ablation's contrasts: right cells paired, right signs, one Holm family."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rant.experiments import ablation
from rant.experiments.records import write_csv

SEEDS = range(1, 13)


def _records(on_gain: float, survey_gain: float) -> list[dict[str, Any]]:
    """A synthetic 2 x 2 x 3 x 2 grid: recall = base(seed) + survey_gain (survey) + on_gain
    (ON, only at BLOCK 0.8 m) + small seeded noise; strict OFF is 0.02 above OFF."""
    rng = np.random.default_rng(7)
    base = {s: 0.3 + 0.1 * rng.random() for s in SEEDS}
    out = []
    for coord, survey, block, forbid, seed in itertools.product(
            (True, False), (0.0, 0.5), (0.4, 0.8, 1.2), (True, False), SEEDS):
        recall = base[seed] + (survey_gain if survey else 0.0) + rng.normal(0, 0.005)
        if coord and block == 0.8:
            recall += on_gain
        if not coord and not forbid:
            recall += 0.02
        out.append({"experiment": "coordination-ablation", "condition": "c", "value": "",
                    "seed": seed, "status": "ok", "error": "", "run_dir": f"r{seed}",
                    "wall_s": 1.0, ablation.COORD: coord, ablation.SURVEY: survey,
                    ablation.BLOCK: block, ablation.FORBID: forbid,
                    "metrics.blob_recall": recall})
    return out


def test_contrasts_pair_the_right_cells_and_find_the_planted_effects() -> None:
    found = {c.label: c.result for c in ablation.contrasts(_records(0.1, 0.4))}
    assert len(found) == 2 * 2 * 3 + 2
    on_off = found["ON vs OFF | survey 0.5 m, block 0.8 m"]
    assert on_off.estimate is not None
    assert on_off.estimate.mean == pytest.approx(0.1, abs=0.01)
    assert on_off.p_adjusted < 0.01
    # away from BLOCK 0.8 m, ON equals OFF but for noise; strict OFF sits 2 pp higher
    flat = found["ON vs OFF | survey 0 m, block 0.4 m"]
    assert flat.estimate is not None and abs(flat.estimate.mean) < 0.01
    strict = found["ON vs strict OFF | survey 0 m, block 1.2 m"]
    assert strict.estimate is not None
    assert strict.estimate.mean == pytest.approx(-0.02, abs=0.01)
    survey = found["survey 0.5 m vs 0 | ON, block 0.8 m"]
    assert survey.estimate is not None
    assert survey.estimate.mean == pytest.approx(0.4, abs=0.01)
    # one Holm family: adjusted p never below raw p, and the smallest multiplied by 14
    results = list(found.values())
    assert all(r.p_adjusted >= r.p for r in results)
    smallest = min(results, key=lambda r: r.p)
    assert smallest.p_adjusted == pytest.approx(min(1.0, smallest.p * len(results)))


def test_cli_prints_one_bullet_a_contrast_and_refuses_other_folders(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_csv(_records(0.0, 0.4), tmp_path / "abl" / "runs.csv")
    assert ablation.main([str(tmp_path / "abl")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 14 and all(line.startswith("- ") for line in lines)
    assert any("survey 0.5 m vs 0 | OFF" in line and "+40." in line for line in lines)
    assert ablation.main([str(tmp_path / "none")]) == 2
    assert "not found" in capsys.readouterr().err
    write_csv([{"experiment": "x", "condition": "c", "value": 1, "seed": 1, "status": "ok",
                "error": "", "run_dir": "r", "wall_s": 1.0}], tmp_path / "other" / "runs.csv")
    assert ablation.main([str(tmp_path / "other")]) == 2
    assert "not a coordination ablation" in capsys.readouterr().err
