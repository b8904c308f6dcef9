"""Metric functions against the paper's Tables I and II and hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rant.analysis import metrics as mt
from rant.core.coverage import coverage_mask

CELLS = 2500


def _maps(blob_cells: int, blob_covered: int, covered: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat 50x50 masks with the given counts: blob cells first, then background."""
    blob = np.zeros(CELLS, dtype=bool)
    blob[:blob_cells] = True
    visited = np.zeros(CELLS, dtype=bool)
    visited[:blob_covered] = True
    visited[blob_cells:blob_cells + covered - blob_covered] = True
    return visited.reshape(50, 50), blob.reshape(50, 50)


# (name, blob covered, covered cells, coverage %, recall %, precision %, F1, accuracy %)
# Table II (N = 5, Coord. ON / OFF) gives every count; Table I's N = 1 and N = 3 columns
# give percentages only: 36 / 212 and 84 / 244 are the counts that reproduce all of them.
PAPER = [
    ("tableII_on", 118, 452, 18.1, 65.6, 26.1, 0.373, 84.2),
    ("tableII_off", 61, 366, 14.6, 33.9, 16.7, 0.223, 83.0),
    ("tableI_n1", 36, 212, 8.5, 20.0, 17.0, 0.184, None),
    ("tableI_n3", 84, 244, 9.8, 46.7, 34.4, 0.396, None),
]


@pytest.mark.parametrize(("name", "tp", "covered", "cov", "rec", "prec", "f1", "acc"), PAPER,
                         ids=[p[0] for p in PAPER])
def test_paper_tables(name: str, tp: int, covered: int, cov: float, rec: float, prec: float,
                      f1: float, acc: float | None) -> None:
    """The paper's printed values follow from the counts with our definitions."""
    visited, blob = _maps(180, tp, covered)
    labels = np.where(blob, 1, 0)
    out = mt.coverage_metrics(visited, blob, visited.astype(int), np.zeros_like(blob), labels)
    assert out["blob_cells"] == 180
    assert out["blob_cells_covered"] == tp
    assert out["covered_cells"] == covered
    assert round(100 * out["world_coverage"], 1) == cov
    assert round(100 * out["blob_recall"], 1) == rec
    assert round(100 * out["precision"], 1) == prec
    assert round(out["f1"], 3) == f1
    if acc is not None:
        assert round(100 * out["accuracy"], 1) == acc


def test_table_ii_exact() -> None:
    """Table II Coord. ON, to the issue's three decimals, and its confusion counts."""
    visited, blob = _maps(180, 118, 452)
    tp, fp, fn, tn = mt.confusion(visited, blob)
    assert (tp, fp, fn, tn) == (118, 334, 62, 1986)
    rec, prec = mt.blob_recall(tp, 180), mt.precision(tp, 452)
    assert rec == pytest.approx(0.656, abs=5e-4)
    assert prec == pytest.approx(0.261, abs=5e-4)
    assert mt.f1(prec, rec) == pytest.approx(0.373, abs=5e-4)
    assert mt.accuracy(tp, tn, CELLS) == pytest.approx(0.842, abs=5e-4)


def test_undefined_metrics_are_none() -> None:
    """No visits: precision, F1, redundancy and entropy are undefined, recall is 0."""
    visited, blob = _maps(180, 0, 0)
    out = mt.coverage_metrics(visited, blob, np.zeros((50, 50), int), np.zeros_like(blob),
                             blob.astype(int))
    assert out["blob_recall"] == 0.0
    assert out["precision"] is None and out["f1"] is None
    assert out["redundancy"] is None and out["visit_entropy"] is None
    assert out["accuracy"] == pytest.approx((CELLS - 180) / CELLS)
    assert out["samples"] == 0
    assert mt.f1(0.0, 0.0) == 0.0


def test_redundancy_entropy_blocked() -> None:
    """Redundancy = 1 - unique/samples; entropy normalised to [0, 1]; blocked fraction."""
    assert mt.redundancy(covered_cells=40, samples=100) == pytest.approx(0.6)
    assert mt.redundancy(covered_cells=10, samples=10) == 0.0
    uniform = np.ones((50, 50))
    assert mt.visit_entropy(uniform) == pytest.approx(1.0)
    one = np.zeros((50, 50))
    one[3, 4] = 17
    assert mt.visit_entropy(one) == pytest.approx(0.0)
    two = np.zeros((50, 50))
    two[0, 0] = two[0, 1] = 5
    assert mt.visit_entropy(two) == pytest.approx(math.log(2) / math.log(2500))
    b = np.zeros((50, 50), dtype=bool)
    b[:5, :10] = True
    assert mt.blocked_fraction(b) == pytest.approx(50 / 2500)


def test_blobs_detected_counts_distinct_blobs() -> None:
    """A blob counts once however many of its cells were visited."""
    labels = np.zeros((50, 50), dtype=int)
    labels[0:3, 0:3] = 1
    labels[10:13, 10:13] = 2
    labels[20:23, 20:23] = 3
    v = np.zeros((50, 50), dtype=bool)
    v[0:3, 0:2] = True
    v[21, 21] = True
    v[40, 40] = True  # background
    assert mt.blobs_detected(v, labels) == 2


def test_coverage_mask_encoding() -> None:
    """-1 visited background, 1 hotspot, 2 covered hotspot, 0 other."""
    v = np.array([[True, True], [False, False]])
    b = np.array([[True, False], [True, False]])
    assert coverage_mask(v, b).tolist() == [[2, -1], [1, 0]]


def test_localisation_matched_by_tick() -> None:
    """Errors use the truth at the telemetry's own tick; dead or missing ticks are skipped."""
    ticks = np.array([0, 10, 20, 30])
    tx = np.array([[0.0, 1.0, 2.0, 3.0], [0.0, 0.0, np.nan, np.nan]])
    ty = np.zeros_like(tx)
    robot = np.array([0, 0, 0, 1, 1, 0])
    tick = np.array([10, 20, 30, 10, 20, 15])  # r1 dead at 20; tick 15 has no truth
    ex = np.array([1.3, 2.0, 3.0, 0.0, 5.0, 9.0])
    ey = np.array([0.0, 0.4, 0.0, 0.0, 0.0, 9.0])
    err = mt.match_errors(robot, tick, ex, ey, ticks, tx, ty)
    assert err[0] == pytest.approx([0.3, 0.4, 0.0])
    assert err[1] == pytest.approx([0.0])
    loc = mt.localisation_errors(err)
    assert loc["mae_m"] == pytest.approx(0.7 / 4)
    assert loc["rmse_m"] == pytest.approx(math.sqrt(0.25 / 4))
    assert loc["max_m"] == pytest.approx(0.4)
    assert loc["per_robot"]["0"]["mae_m"] == pytest.approx(0.7 / 3)
    assert loc["per_robot"]["1"]["max_m"] == 0.0


def test_localisation_none_is_null() -> None:
    """No telemetry at all (localisation 'none'): every value null, no robots listed."""
    loc = mt.localisation_errors({})
    assert loc["mae_m"] is None and loc["rmse_m"] is None and loc["max_m"] is None
    assert loc["per_robot"] == {}
