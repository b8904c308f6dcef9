"""Pure metric functions of a run, exactly as the paper defines them (IV, V, Tables I-II).

Coverage metrics treat blob cells as positives and visited cells as predicted positives:
TP = visited blob cells, FP = visited background, FN = unvisited blob cells, TN = the rest.
Every function returns ``None`` where the quantity is undefined (e.g. precision with no
visited cell), so ``results.json`` holds ``null`` rather than a made-up number.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def _ratio(num: float, den: float) -> float | None:
    return None if den == 0 else float(num) / float(den)


def confusion(visited: np.ndarray, blob_mask: np.ndarray) -> tuple[int, int, int, int]:
    """(TP, FP, FN, TN) of visited cells against blob cells, over the whole grid."""
    v = np.asarray(visited, dtype=bool)
    b = np.asarray(blob_mask, dtype=bool)
    tp = int(np.sum(v & b))
    fp = int(np.sum(v & ~b))
    fn = int(np.sum(~v & b))
    return tp, fp, fn, v.size - tp - fp - fn


def world_coverage(covered_cells: int, total_cells: int) -> float:
    """Fraction of grid cells ever visited (paper Exp. 1)."""
    return covered_cells / total_cells


def blob_recall(blob_cells_covered: int, blob_cells: int) -> float | None:
    """Fraction of blob cells visited."""
    return _ratio(blob_cells_covered, blob_cells)


def precision(blob_cells_covered: int, covered_cells: int) -> float | None:
    """Fraction of visited cells that are blob cells ("precision on coverage")."""
    return _ratio(blob_cells_covered, covered_cells)


def f1(prec: float | None, rec: float | None) -> float | None:
    """Harmonic mean of precision and recall; 0 when both are 0, None when either is."""
    if prec is None or rec is None:
        return None
    return 0.0 if prec + rec == 0 else 2.0 * prec * rec / (prec + rec)


def accuracy(tp: int, tn: int, total_cells: int) -> float:
    """(TP + TN) / cells: whole-world accuracy of 'visited' as a blob detector (Table II)."""
    return (tp + tn) / total_cells


def blobs_detected(visited: np.ndarray, blob_labels: np.ndarray) -> int:
    """Blobs with at least one visited cell; ``blob_labels`` is 0 off-blob, k+1 on blob k."""
    hit = np.asarray(blob_labels)[np.asarray(visited, dtype=bool)]
    return int(np.unique(hit[hit > 0]).size)


def redundancy(covered_cells: int, samples: int) -> float | None:
    """1 - unique visited cells / total samples (paper eq. 11): share of repeat samples."""
    r = _ratio(covered_cells, samples)
    return None if r is None else 1.0 - r


def visit_entropy(counts: np.ndarray) -> float | None:
    """Shannon entropy of the visit distribution C / sum C, divided by ln(cells) -> [0, 1].

    1 means samples spread evenly over every cell, 0 all samples in one cell. The paper
    names the metric without a formula; docs/supervisor.md records this choice.
    """
    c = np.asarray(counts, dtype=np.float64).ravel()
    total = c.sum()
    if total <= 0 or c.size < 2:
        return None
    p = c[c > 0] / total
    return float(-(p * np.log(p)).sum() / math.log(c.size))


def blocked_fraction(blocked: np.ndarray) -> float:
    """Fraction of grid cells inside blocked discs."""
    b = np.asarray(blocked, dtype=bool)
    return float(b.sum()) / b.size


def coverage_metrics(visited: np.ndarray, blob_mask: np.ndarray, counts: np.ndarray,
                     blocked: np.ndarray, blob_labels: np.ndarray) -> dict[str, float | int | None]:
    """The ``metrics`` block of results.json from the final maps (names fixed by issue 5)."""
    tp, fp, fn, tn = confusion(visited, blob_mask)
    total = tp + fp + fn + tn
    covered, blob = tp + fp, tp + fn
    samples = int(np.asarray(counts).sum())
    prec, rec = precision(tp, covered), blob_recall(tp, blob)
    return {
        "world_coverage": world_coverage(covered, total),
        "blob_recall": rec,
        "precision": prec,
        "f1": f1(prec, rec),
        "accuracy": accuracy(tp, tn, total),
        "blobs_detected": blobs_detected(visited, blob_labels),
        "redundancy": redundancy(covered, samples),
        "visit_entropy": visit_entropy(counts),
        "blocked_fraction": blocked_fraction(blocked),
        "blob_cells": blob,
        "blob_cells_covered": tp,
        "covered_cells": covered,
        "samples": samples,
    }


def localisation_errors(errors: Mapping[int, np.ndarray]) -> dict[str, object]:
    """MAE, RMSE, max of e(t) (paper eq. 10) per robot and pooled over the team, metres.

    ``errors`` maps robot id -> its matched position errors; robots without any are null.
    """
    def stats(e: np.ndarray) -> dict[str, float | int | None]:
        if e.size == 0:
            return {"mae_m": None, "rmse_m": None, "max_m": None, "samples": 0}
        return {"mae_m": float(np.mean(e)), "rmse_m": float(np.sqrt(np.mean(e * e))),
                "max_m": float(np.max(e)), "samples": int(e.size)}

    per_robot = {str(r): stats(np.asarray(errors[r], dtype=float)) for r in sorted(errors)}
    pooled = [np.asarray(errors[r], dtype=float) for r in sorted(errors)]
    team = stats(np.concatenate(pooled) if pooled else np.zeros(0))
    return {"mae_m": team["mae_m"], "rmse_m": team["rmse_m"], "max_m": team["max_m"],
            "samples": team["samples"], "per_robot": per_robot}


def match_errors(tel_robot: np.ndarray, tel_tick: np.ndarray, tel_x: np.ndarray,
                 tel_y: np.ndarray, ticks: np.ndarray, true_x: np.ndarray,
                 true_y: np.ndarray) -> dict[int, np.ndarray]:
    """Position error of each telemetry row against the true pose at the same tick.

    ``ticks`` (T,) are the truth ticks, ``true_x``/``true_y`` (N, T) with NaN where a
    robot is dead; rows whose tick or robot has no finite truth are left out.
    """
    timed = match_errors_timed(tel_robot, tel_tick, tel_x, tel_y, ticks, true_x, true_y)
    return {r: e for r, (_, e) in timed.items()}


def match_errors_timed(tel_robot: np.ndarray, tel_tick: np.ndarray, tel_x: np.ndarray,
                       tel_y: np.ndarray, ticks: np.ndarray, true_x: np.ndarray,
                       true_y: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """:func:`match_errors` with the tick of each error: robot -> (ticks, errors), in
    telemetry order, so a prefix cut at a tick gives the errors known by then."""
    robot = np.asarray(tel_robot, dtype=np.int64)
    tick = np.asarray(tel_tick, dtype=np.int64)
    ex, ey = np.asarray(tel_x, dtype=float), np.asarray(tel_y, dtype=float)
    ticks = np.asarray(ticks, dtype=np.int64)
    tx_all, ty_all = np.asarray(true_x, dtype=float), np.asarray(true_y, dtype=float)
    if ticks.size == 0 or tx_all.size == 0:
        return {int(r): (np.zeros(0, dtype=np.int64), np.zeros(0)) for r in np.unique(robot)}
    order = np.argsort(ticks, kind="stable")
    k = np.minimum(np.searchsorted(ticks[order], tick), ticks.size - 1)
    col = order[k]
    ok = (ticks[col] == tick) & (robot >= 0) & (robot < tx_all.shape[0])
    r_safe = np.where(ok, robot, 0)
    tx = np.where(ok, tx_all[r_safe, col], np.nan)
    ty = np.where(ok, ty_all[r_safe, col], np.nan)
    e = np.hypot(ex - tx, ey - ty)
    good = np.isfinite(e)
    return {int(r): (tick[good & (robot == r)], e[good & (robot == r)])
            for r in np.unique(robot)}
