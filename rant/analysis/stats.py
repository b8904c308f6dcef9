"""Statistics over seeds: mean with a t-based 95 % interval, two-sample tests, trend tests.

Pure functions on sequences of numbers. Non-finite values (a metric a failed or PF-off run
could not define) are dropped before any computation, and every function copes with the
degenerate cases a small experiment produces (one sample, zero variance, ties).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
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
    """Outcome of one test: its name, statistic and p-value for the stated alternative."""

    test: str
    statistic: float
    p: float
    alternative: str

    def significant(self, level: float = 0.05) -> bool:
        """True when ``p`` is below ``level`` (NaN is never significant)."""
        return bool(self.p < level)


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
