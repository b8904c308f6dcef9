"""Statistics over seeds: mean with a t-based 95 % interval, paired and two-sample tests,
trend tests, Holm's correction, and censored times (Kaplan-Meier).

Pure functions on sequences of numbers. Non-finite values (a metric a failed or PF-off run
could not define) are dropped before any computation, and every function copes with the
degenerate cases a small experiment produces (one sample, zero variance, ties).

scipy and statsmodels compute every test, p-value and survival curve; what is written
here is only what neither offers: the two effect sizes (Cohen's d_z, the matched-pairs
rank-biserial r), the mean within-seed Spearman rho beside Page's L, and the restricted
mean survival time (the area under statsmodels' Kaplan-Meier step function).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from scipy import stats as _st

Alternative = Literal["two-sided", "greater", "less"]


@dataclass(frozen=True)
class Summary:
    """Mean of ``n`` finite values with the two ends of its 95 % confidence interval."""

    n: int
    mean: float
    lo: float
    hi: float
    sd: float


@dataclass(frozen=True)
class TestResult:
    """Outcome of one test: its name, statistic and p-value for the stated alternative.

    Paired tests also carry an effect size (``effect_name``, ``effect``), the number of
    pairs ``n``, the mean difference with its 95 % interval (``estimate``) and a ``note``
    (the normality screen); :func:`holm` fills ``p_adjusted``.
    """

    test: str
    statistic: float
    p: float
    alternative: str
    effect_name: str = ""
    effect: float = math.nan
    n: int = 0
    p_adjusted: float = math.nan
    estimate: Summary | None = None
    note: str = ""

    def significant(self, level: float = 0.05, adjusted: bool = False) -> bool:
        """True when ``p`` (Holm's ``p_adjusted`` if ``adjusted``) is below ``level``; NaN
        is never significant."""
        return bool((self.p_adjusted if adjusted else self.p) < level)


def finite(values: Sequence[float | None]) -> np.ndarray:
    """The finite values of ``values`` as a float array (None, NaN and inf dropped)."""
    arr = np.array([np.nan if v is None else v for v in values], dtype=float)
    return arr[np.isfinite(arr)]


def summarize(values: Sequence[float | None], level: float = 0.95) -> Summary:
    """Mean and two-sided ``level`` confidence interval from Student's t (NaN if n < 2)."""
    x = finite(values)
    n = int(x.size)
    if n == 0:
        return Summary(0, math.nan, math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if n == 1:
        return Summary(1, mean, math.nan, math.nan, math.nan)
    sd = float(x.std(ddof=1))
    half = float(_st.t.ppf(0.5 + level / 2.0, n - 1)) * sd / math.sqrt(n)
    return Summary(n, mean, mean - half, mean + half, sd)


def _degenerate_p(diff: float, alternative: Alternative) -> float:
    """p-value when both samples are constant: 0 if the difference lies in the alternative."""
    if diff == 0.0:
        return 1.0
    if alternative == "two-sided":
        return 0.0
    return 0.0 if (diff > 0) == (alternative == "greater") else 1.0


def welch(a: Sequence[float | None], b: Sequence[float | None],
          alternative: Alternative = "two-sided") -> TestResult:
    """Welch's unequal-variance t-test of mean(a) against mean(b)."""
    x, y = finite(a), finite(b)
    if x.size < 2 or y.size < 2:
        return TestResult("welch-t", math.nan, math.nan, alternative)
    if x.var(ddof=1) == 0.0 and y.var(ddof=1) == 0.0:
        diff = float(x.mean() - y.mean())
        stat = 0.0 if diff == 0 else math.copysign(math.inf, diff)
        return TestResult("welch-t", stat, _degenerate_p(diff, alternative), alternative)
    with warnings.catch_warnings():  # one constant sample is fine; scipy warns about it
        warnings.simplefilter("ignore", RuntimeWarning)
        res = _st.ttest_ind(x, y, equal_var=False, alternative=alternative)
    return TestResult("welch-t", float(res.statistic), float(res.pvalue), alternative)


def mann_whitney(a: Sequence[float | None], b: Sequence[float | None],
                 alternative: Alternative = "two-sided") -> TestResult:
    """Mann-Whitney U test of a against b (rank based; for counts and bounded scores)."""
    x, y = finite(a), finite(b)
    if x.size < 1 or y.size < 1:
        return TestResult("mann-whitney-u", math.nan, math.nan, alternative)
    if np.all(x == x[0]) and np.all(y == x[0]):
        return TestResult("mann-whitney-u", x.size * y.size / 2.0, 1.0, alternative)
    res = _st.mannwhitneyu(x, y, alternative=alternative)
    return TestResult("mann-whitney-u", float(res.statistic), float(res.pvalue), alternative)


def spearman(x: Sequence[float | None], y: Sequence[float | None],
             alternative: Alternative = "two-sided") -> TestResult:
    """Spearman rank correlation of y with x (pairs with a non-finite member dropped)."""
    xa = np.array([np.nan if v is None else v for v in x], dtype=float)
    ya = np.array([np.nan if v is None else v for v in y], dtype=float)
    if xa.shape != ya.shape:
        raise ValueError(f"spearman: x has {xa.size} values, y has {ya.size}")
    keep = np.isfinite(xa) & np.isfinite(ya)
    xa, ya = xa[keep], ya[keep]
    if xa.size < 3 or np.all(xa == xa[0]) or np.all(ya == ya[0]):
        return TestResult("spearman-rho", math.nan, math.nan, alternative)
    res = _st.spearmanr(xa, ya, alternative=alternative)
    return TestResult("spearman-rho", float(res.statistic), float(res.pvalue), alternative)


# ------------------------------------------------------------------ paired designs


def pair_up(a: Mapping[int, float | None],
            b: Mapping[int, float | None]) -> tuple[np.ndarray, np.ndarray]:
    """The values of ``a`` and ``b`` (keyed by seed) for the seeds where both are finite."""
    keys = sorted(set(a) & set(b))
    x = np.array([np.nan if a[k] is None else a[k] for k in keys], dtype=float)
    y = np.array([np.nan if b[k] is None else b[k] for k in keys], dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def rank_biserial(d: np.ndarray) -> float:
    """Matched-pairs rank-biserial r of differences ``d`` (Kerby 2014), zeros dropped as in
    Wilcoxon's test: (rank sum of d > 0 - rank sum of d < 0) / total rank sum, in [-1, 1]."""
    nz = d[d != 0]
    if nz.size == 0:
        return 0.0
    ranks = _st.rankdata(np.abs(nz))
    return float((ranks[nz > 0].sum() - ranks[nz < 0].sum()) / ranks.sum())


def paired(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
           alternative: Alternative = "two-sided", null_diff: float = 0.0,
           normality_alpha: float = 0.05) -> TestResult:
    """Paired test of the differences a - b against ``null_diff`` (pairs given in order).

    The test is chosen on the differences: the paired t-test (effect Cohen's d_z) when there
    are at least 3 pairs, they are not all equal and Shapiro-Wilk does not reject normality
    at ``normality_alpha``; otherwise Wilcoxon's signed-rank test (effect the matched-pairs
    rank-biserial r). Both are computed on d = a - b - null_diff, so ``null_diff`` = -margin
    with ``alternative="greater"`` is a non-inferiority test. ``estimate`` is mean(a - b)
    with its t interval.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"paired: a has {x.size} values, b has {y.size}")
    keep = np.isfinite(x) & np.isfinite(y)
    raw = x[keep] - y[keep]
    d = raw - null_diff
    n = int(d.size)
    est = summarize(raw.tolist())
    if n < 2:
        return TestResult("paired", math.nan, math.nan, alternative, "", math.nan, n,
                          estimate=est)
    if np.all(d == 0):
        return TestResult("wilcoxon", 0.0, 1.0, alternative, "rank-biserial r", 0.0, n,
                          estimate=est, note="every difference is zero")
    note, normal = "", False
    if n >= 3 and np.ptp(d) > 0:
        sh = float(_st.shapiro(d).pvalue)
        normal = sh >= normality_alpha
        note = f"Shapiro-Wilk p = {sh:.3g} on the differences"
    else:
        note = "too few or all-equal differences for a normality check"
    if normal:
        res = _st.ttest_1samp(d, 0.0, alternative=alternative)
        dz = float(np.mean(d) / np.std(d, ddof=1))
        return TestResult("paired-t", float(res.statistic), float(res.pvalue), alternative,
                          "Cohen's d_z", dz, n, estimate=est, note=note)
    with warnings.catch_warnings():  # ties and zeros: scipy warns, then uses the normal approx.
        warnings.simplefilter("ignore", UserWarning)
        res = _st.wilcoxon(d, alternative=alternative)
    return TestResult("wilcoxon", float(res.statistic), float(res.pvalue), alternative,
                      "rank-biserial r", rank_biserial(d), n, estimate=est, note=note)


def page_trend(blocks: np.ndarray) -> TestResult:
    """Page's L test for a metric increasing across ordered conditions (columns) within
    matched blocks (rows: seeds); effect = mean within-seed Spearman rho of the metric with
    the condition order (a seed whose metric is equal everywhere counts 0)."""
    data = np.asarray(blocks, dtype=float)
    data = data[np.all(np.isfinite(data), axis=1)] if data.ndim == 2 else data
    if data.ndim != 2 or data.shape[0] < 2 or data.shape[1] < 3:
        return TestResult("page-L", math.nan, math.nan, "greater", n=int(data.shape[0])
                          if data.ndim == 2 else 0)
    res = _st.page_trend_test(data)
    order = np.arange(data.shape[1])
    rhos = [0.0 if np.ptp(row) == 0 else float(_st.spearmanr(order, row).statistic)
            for row in data]
    return TestResult("page-L", float(res.statistic), float(res.pvalue), "greater",
                      "mean within-seed Spearman rho", float(np.mean(rhos)), int(data.shape[0]),
                      note=f"{data.shape[1]} ordered conditions, {res.method} p")


def holm(results: Sequence[TestResult]) -> list[TestResult]:
    """``results`` with Holm-adjusted p-values (one family; NaN p-values stay out of it)."""
    from statsmodels.stats.multitest import multipletests  # heavy (pandas): load on use

    ok = [k for k, r in enumerate(results) if math.isfinite(r.p)]
    out = list(results)
    if ok:
        adj = multipletests([results[k].p for k in ok], method="holm")[1]
        for k, p in zip(ok, adj, strict=True):
            out[k] = replace(results[k], p_adjusted=float(p))
    return out


# ------------------------------------------------------------------ censored times


@dataclass(frozen=True)
class Survival:
    """Kaplan-Meier summary of times to an event, censored at each run's end.

    ``median`` = first time S(t) < 0.5 (statsmodels' convention, as SAS's; NaN when not reached)
    with its Brookmeyer-Crowley 95 % interval (``hi`` inf when open), and the restricted
    mean ``rmst`` = area under the curve from 0 to ``horizon``.
    """

    n: int
    events: int
    median: float
    lo: float
    hi: float
    rmst: float
    horizon: float


def kaplan_meier(times: Sequence[float], events: Sequence[bool],
                 horizon: float) -> Survival:
    """Kaplan-Meier median and restricted mean up to ``horizon`` (statsmodels' estimator).

    ``times`` are event times where ``events`` is true, censoring times (the run's end)
    where it is false.
    """
    t = np.asarray(times, dtype=float)
    e = np.asarray(events, dtype=bool)
    keep = np.isfinite(t)
    t, e = t[keep], e[keep]
    if t.size == 0:
        return Survival(0, 0, math.nan, math.nan, math.nan, math.nan, horizon)
    if not e.any():  # no event: the curve stays at 1, nothing to estimate but the RMST
        return Survival(int(t.size), 0, math.nan, math.nan, math.nan, float(horizon), horizon)
    from statsmodels.duration.survfunc import SurvfuncRight  # heavy (pandas): load on use

    sf = SurvfuncRight(t, e.astype(int))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = sf.quantile_ci(0.5)
    steps_t = np.asarray(sf.surv_times, dtype=float)
    steps_s = np.asarray(sf.surv_prob, dtype=float)
    # RMST: S is 1 until the first event time, then steps_s[k] from steps_t[k] on.
    edges = np.clip(np.concatenate([[0.0], steps_t, [horizon]]), 0.0, horizon)
    level = np.concatenate([[1.0], steps_s])
    rmst = float(np.sum(np.diff(edges) * level))
    median = float(sf.quantile(0.5))
    return Survival(int(t.size), int(e.sum()), median, float(lo), float(hi), rmst, horizon)
