"""The paper's hypotheses H1a..H3b as tests over seeds, each returning held / not held.

Each test is stated in the paper's words and made operational here (docs/experiments.md
says why each choice): one-sided where the paper claims a direction, a rank test for counts
and bounded scores, Welch's t for continuous metrics, alpha = 0.05.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rant.analysis import stats
from rant.experiments.records import number

ALPHA = 0.05
Record = Mapping[str, Any]


@dataclass(frozen=True)
class Verdict:
    """One hypothesis: claim, how it was tested, the tests run, and whether it held."""

    name: str
    claim: str
    method: str
    tests: tuple[tuple[str, stats.TestResult], ...]
    held: bool | None  # None: not enough data to decide

    def line(self) -> str:
        """The tests as 'label: stat = s, p = p' text."""
        return "; ".join(f"{label}: {t.test} = {t.statistic:.3g}, p = {t.p:.3g}"
                         for label, t in self.tests)


def _values(records: Sequence[Record], cond: str, key: str) -> list[float]:
    return [number(r, key) for r in records if r["condition"] == cond and r["status"] == "ok"]


def _decide(tests: Sequence[stats.TestResult], want_significant: bool) -> bool | None:
    if any(np.isnan(t.p) for t in tests):
        return None
    sig = [t.significant(ALPHA) for t in tests]
    return all(sig) if want_significant else not any(sig)


def h1a(records: Sequence[Record]) -> Verdict:
    """Coverage and blob recall increase with N (Spearman, one-sided)."""
    ok = [r for r in records if r["status"] == "ok"]
    n = [number(r, "robots") if "robots" in r else number(r, "value") for r in ok]
    tests = tuple((k, stats.spearman(n, [number(r, f"metrics.{k}") for r in ok], "greater"))
                  for k in ("world_coverage", "blob_recall"))
    return Verdict("H1a", "Increasing N increases world coverage and blob recall.",
                   "Spearman rank correlation of each metric with N over all runs, one-sided "
                   "rho > 0; held if both p < 0.05.", tests,
                   _decide([t for _, t in tests], True))


def h1b(records: Sequence[Record], sizes: Sequence[int]) -> Verdict:
    """Redundancy at the largest N stays below the pure-overlap baseline built from N_min."""
    lo, hi = min(sizes), max(sizes)
    base = [r for r in records if r["status"] == "ok" and number(r, "value") == lo]
    k = hi / lo
    baseline = [1.0 - number(r, "metrics.covered_cells") / (k * number(r, "metrics.samples"))
                if number(r, "metrics.samples") > 0 else np.nan for r in base]
    observed = [number(r, "metrics.redundancy") for r in records
                if r["status"] == "ok" and number(r, "value") == hi]
    t = stats.welch(observed, baseline, "less")
    return Verdict("H1b", "Coordination keeps redundancy from growing linearly with N.",
                   f"Naive 'more robots = more overlap' baseline: N={hi} robots sampling "
                   f"{k:g}x as often as N={lo} but covering only the cells N={lo} covers, "
                   f"redundancy_base = 1 - covered(N={lo}) / ({k:g} samples(N={lo})). Welch t, "
                   f"one-sided: redundancy(N={hi}) < baseline; held if p < 0.05.",
                   ((f"N={hi} vs baseline", t),), _decide([t], True))


def h2a(records: Sequence[Record]) -> Verdict:
    """PF-on robots react to hotspots (validate them); PF-off robots do not."""
    tests = (("hotspots found, pf > none",
              stats.mann_whitney(_values(records, "pf", "hotspots_found"),
                                 _values(records, "none", "hotspots_found"), "greater")),)
    return Verdict("H2a", "PF-enabled robots enter BLOB mode and dwell in hotspots; PF-off "
                   "robots traverse them without reacting.",
                   "Hotspots validated per run (each needs a BLOB episode ending in a "
                   "BULLSEYE), Mann-Whitney U one-sided pf > none; held if p < 0.05. The "
                   "fraction of telemetry in BLOB mode is reported beside it.", tests,
                   _decide([t for _, t in tests], True))


def h2b(records: Sequence[Record]) -> Verdict:
    """PF-on runs produce many samples; PF-off runs produce none and no coverage."""
    none_samples = _values(records, "none", "metrics.samples")
    none_cov = _values(records, "none", "metrics.world_coverage")
    t = stats.mann_whitney(_values(records, "pf", "metrics.samples"), none_samples, "greater")
    zero = bool(none_samples) and all(v == 0 for v in none_samples + none_cov)
    held = _decide([t], True)
    return Verdict("H2b", "PF-on runs generate many valid SAMPLE_REQUESTs; PF-off runs "
                   "produce no samples and no coverage.",
                   "Samples per run, Mann-Whitney U one-sided pf > none, and every PF-off run "
                   f"with zero samples and zero coverage (here: {'yes' if zero else 'no'}); "
                   "held if both.", (("samples, pf > none", t),),
                   None if held is None else held and zero)


def h3a(records: Sequence[Record]) -> Verdict:
    """Coordination lowers redundancy."""
    t = stats.welch(_values(records, "on", "metrics.redundancy"),
                    _values(records, "off", "metrics.redundancy"), "less")
    return Verdict("H3a", "Blocking and no-revisit reduce the fraction of samples on "
                   "already-visited cells.",
                   "Redundancy, Welch t one-sided on < off; held if p < 0.05.",
                   (("redundancy, on < off", t),), _decide([t], True))


def h3b(records: Sequence[Record]) -> Verdict:
    """Coordination does not make recall or blobs detected worse (no significant decrease)."""
    tests = tuple((f"{k}, on < off", stats.mann_whitney(
        _values(records, "on", f"metrics.{k}"), _values(records, "off", f"metrics.{k}"), "less"))
        for k in ("blob_recall", "blobs_detected"))
    return Verdict("H3b", "Coordination maintains or improves blob recall and the number of "
                   "distinct blobs discovered.",
                   "'Maintain or improve' read as no evidence of a decrease: Mann-Whitney U "
                   "one-sided on < off for each metric; held if neither p < 0.05.", tests,
                   _decide([t for _, t in tests], False))


def evaluate(experiment: str, records: Sequence[Record],
             sizes: Sequence[int] = ()) -> list[Verdict]:
    """The verdicts of the hypotheses that ``experiment`` tests (none for weather)."""
    table: dict[str, list[Callable[[], Verdict]]] = {
        "team-size": [lambda: h1a(records), lambda: h1b(records, sizes)],
        "localisation": [lambda: h2a(records), lambda: h2b(records)],
        "coordination": [lambda: h3a(records), lambda: h3b(records)],
    }
    if experiment == "team-size" and len(set(sizes)) < 2:
        return []
    return [f() for f in table.get(experiment, [])]
