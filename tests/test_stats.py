"""Statistics helpers on inputs whose answers are known by hand or from tables."""

from __future__ import annotations

import math

import pytest

from rant.analysis import stats


def test_summary_matches_hand_computed_t_interval() -> None:
    # mean 3, sd sqrt(2.5), t_{0.975,4} = 2.776445
    s = stats.summarize([1, 2, 3, 4, 5])
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)
    assert s.n == 5 and s.mean == pytest.approx(3.0)
    assert s.lo == pytest.approx(3.0 - half) and s.hi == pytest.approx(3.0 + half)


def test_summary_drops_non_finite_and_handles_small_n() -> None:
    assert stats.summarize([None, math.nan, 2.0]).n == 1
    one = stats.summarize([2.0])
    assert one.mean == 2.0 and math.isnan(one.lo)
    assert math.isnan(stats.summarize([]).mean)
    const = stats.summarize([0.5, 0.5, 0.5])
    assert const.lo == const.hi == 0.5


def test_welch_known_value() -> None:
    # equal variances 5/3, se = sqrt(5/6): t = -2 / 0.91287 = -2.19089, df = 6
    a, b = [1.0, 2.0, 3.0, 4.0], [3.0, 4.0, 5.0, 6.0]
    r = stats.welch(a, b)
    assert r.statistic == pytest.approx(-2.1908902, rel=1e-6)
    assert r.p == pytest.approx(0.07099, abs=1e-4)
    assert stats.welch(a, b, "less").p == pytest.approx(r.p / 2)


def test_welch_constant_samples() -> None:
    assert stats.welch([1, 1, 1], [1, 1, 1]).p == 1.0
    assert stats.welch([2, 2, 2], [1, 1, 1], "greater").p == 0.0
    assert stats.welch([2, 2, 2], [1, 1, 1], "less").p == 1.0
    assert math.isnan(stats.welch([1.0], [2.0, 3.0]).p)


def test_mann_whitney_complete_separation() -> None:
    # U = 9 for a > b entirely; exact one-sided p = 1 / C(6, 3) = 0.05
    r = stats.mann_whitney([4, 5, 6], [1, 2, 3], "greater")
    assert r.statistic == 9 and r.p == pytest.approx(0.05)
    assert stats.mann_whitney([0, 0], [0, 0]).p == 1.0


def test_spearman_monotone_and_degenerate() -> None:
    r = stats.spearman([1, 1, 3, 3, 5, 5], [0.1, 0.2, 0.3, 0.35, 0.5, 0.6], "greater")
    assert r.statistic == pytest.approx(0.956, abs=1e-3) and r.p < 0.01
    assert math.isnan(stats.spearman([1, 2, 3], [1, 1, 1]).p)
    assert not stats.spearman([1, 2, 3], [1, 1, 1]).significant()
    with pytest.raises(ValueError):
        stats.spearman([1, 2], [1])
