"""Statistics helpers on inputs whose answers are known by hand, from tables or from scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sst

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


# ------------------------------------------------------------------ paired designs

def test_paired_t_when_differences_look_normal() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(0.5, 0.1, 20)
    b = a - 0.03 + rng.normal(0, 0.01, 20)
    r = stats.paired(a, b, "greater")
    ref = sst.ttest_rel(a, b, alternative="greater")
    assert r.test == "paired-t" and r.n == 20
    assert r.statistic == pytest.approx(ref.statistic) and r.p == pytest.approx(ref.pvalue)
    d = a - b
    assert r.effect == pytest.approx(d.mean() / d.std(ddof=1))
    assert r.estimate is not None and r.estimate.mean == pytest.approx(d.mean())
    assert "Shapiro" in r.note


def test_wilcoxon_when_differences_are_not_normal() -> None:
    # one huge outlier among small differences: Shapiro rejects, the rank test is used
    a = np.array([1.0, 2, 3, 4, 5, 6, 7, 8, 9, 10])
    b = a - np.array([0.1, 0.2, 0.15, 0.12, 0.3, 0.11, 0.25, 0.18, 0.22, 9.0])
    r = stats.paired(a, b, "greater")
    assert r.test == "wilcoxon" and r.effect_name == "rank-biserial r"
    assert r.p == pytest.approx(1 / 2**10)  # every difference positive: exact p = 2^-n
    assert r.effect == 1.0
    # half the rank sum each way: r = 0
    assert stats.rank_biserial(np.array([1.0, -1.0, 2.0, -2.0])) == 0.0
    # ranks 1, 2, 3 with 3 negative: (1 + 2 - 3) / 6 = 0
    assert stats.rank_biserial(np.array([0.1, 0.2, -0.3])) == pytest.approx(0.0)
    assert stats.rank_biserial(np.array([0.1, -0.2, 0.3, 0.0])) == pytest.approx(4 / 6 - 2 / 6)


def test_paired_drops_incomplete_pairs_and_degenerate_cases() -> None:
    assert stats.paired([1.0, math.nan, 3.0, 4.0], [0.0, 1.0, None, 2.0]).n == 2  # type: ignore[list-item]
    assert math.isnan(stats.paired([1.0], [0.0]).p)
    same = stats.paired([0.3, 0.4, 0.5], [0.3, 0.4, 0.5], "less")
    assert same.p == 1.0 and same.effect == 0.0
    with pytest.raises(ValueError):
        stats.paired([1.0, 2.0], [1.0])


def test_pair_up_matches_by_seed() -> None:
    x, y = stats.pair_up({1: 0.1, 2: 0.2, 3: math.nan, 5: 0.5}, {2: 1.2, 1: 1.1, 3: 1.3, 4: 1.4})
    assert x.tolist() == [0.1, 0.2] and y.tolist() == [1.1, 1.2]


@pytest.mark.parametrize(("loss", "held"), [(0.01, True), (0.10, False)])
def test_non_inferiority_margin(loss: float, held: bool) -> None:
    """on loses `loss` of recall with noise: inside a 5-point margin -> non-inferior."""
    rng = np.random.default_rng(11)
    off = rng.uniform(0.6, 0.8, 20)
    on = off - loss + rng.normal(0, 0.01, 20)
    r = stats.paired(on, off, "greater", null_diff=-0.05)
    assert r.significant(0.05) is held
    assert r.estimate is not None and r.estimate.mean == pytest.approx(-loss, abs=0.01)
    # plain superiority would not be claimed either way
    assert not stats.paired(on, off, "greater").significant(0.05)


def test_holm_matches_the_textbook() -> None:
    ts = [stats.TestResult("x", 0.0, p, "two-sided") for p in (0.01, 0.04, 0.03, math.nan)]
    adj = [t.p_adjusted for t in stats.holm(ts)]
    # sorted p: 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 -> max(0.04, 0.06) = 0.06
    assert adj[:3] == pytest.approx([0.03, 0.06, 0.06]) and math.isnan(adj[3])
    assert stats.holm(ts)[0].significant(0.05, adjusted=True)
    assert not stats.holm(ts)[2].significant(0.05, adjusted=True)


def test_page_trend_over_seeds() -> None:
    rising = np.array([[0.1, 0.2, 0.3], [0.12, 0.25, 0.31], [0.08, 0.22, 0.4],
                       [0.11, 0.21, 0.33], [0.09, 0.3, 0.35]])
    r = stats.page_trend(rising)
    assert r.effect == 1.0 and r.n == 5 and r.p < 0.001
    assert r.statistic == 5 * (1 + 4 + 9)  # L = sum_j j * R_j, every row ranked 1, 2, 3
    flat = stats.page_trend(rising[:, ::-1])
    assert flat.effect == -1.0 and flat.p > 0.99
    assert math.isnan(stats.page_trend(rising[:, :2]).p)  # Page needs 3 conditions


def test_kaplan_meier_censored_median_and_restricted_mean() -> None:
    # stops at 100, 200, 300; two runs reach the 600 s horizon without STOP_ALL
    km = stats.kaplan_meier([100, 200, 300, 600, 600], [True, True, True, False, False], 600)
    assert (km.n, km.events) == (5, 3)
    # S = 1, 0.8, 0.6, 0.4 on [0,100), [100,200), [200,300), [300,600]
    assert km.median == 300.0
    assert km.rmst == pytest.approx(100 + 80 + 60 + 0.4 * 300)
    # the mean of the runs that stopped (200 s) is what the old report showed: biased low
    assert km.rmst > 200
    never = stats.kaplan_meier([600.0, 600.0], [False, False], 600)
    assert math.isnan(never.median) and never.rmst == 600
    all_stop = stats.kaplan_meier([50.0, 150.0], [True, True], 600)
    assert all_stop.rmst == pytest.approx(50 + 0.5 * 100)
