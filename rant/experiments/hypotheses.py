"""The paper's hypotheses H1a..H3b as tests over seeds, each returning held / not held.

H2c and H2d are ours: the paper's failure-mode claims about localisation (III-B, V-B)
tested on the arms this reproduction adds (odometry, pf-unstable), labelled as ours.

Each test is stated in the paper's words and made operational here (docs/experiments.md
says why each choice). Conditions share seeds (seed s gives the same field, layout and
spawn in every condition), so every comparison is paired by seed: Page's L test for a
trend over team sizes, otherwise the paired t-test or Wilcoxon's signed-rank test, chosen
on the differences by Shapiro-Wilk (:func:`rant.analysis.stats.paired`). One-sided where the
paper claims a direction; H3b's "maintain or improve" is a non-inferiority test with the
margin ``experiments.noninferiority_margin``. The p-values of one report's hypotheses form
one family: each verdict is decided on Holm-adjusted p at ``experiments.alpha``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from rant.analysis import stats
from rant.core.config import Config, load_config
from rant.experiments.records import number

Record = Mapping[str, Any]
STAT_NAME = {"paired-t": "t", "wilcoxon": "W+", "page-L": "L", "welch-t": "t",
             "mann-whitney-u": "U", "spearman-rho": "rho", "paired": "--"}


@dataclass(frozen=True)
class Analysis:
    """What the tests need beyond the records: levels, the H3b margin, blobs per field."""

    alpha: float
    normality_alpha: float
    noninferiority_margin: float
    blob_count: int

    @classmethod
    def from_config(cls, cfg: Config | None = None) -> Analysis:
        """The settings of ``cfg`` (the defaults when None): [experiments] and the blobs."""
        cfg = cfg or load_config()
        e = cfg.experiments
        return cls(e.alpha, e.normality_alpha, e.noninferiority_margin,
                   cfg.supervisor.blob_count)


@dataclass(frozen=True)
class Verdict:
    """One hypothesis: claim, how it was tested, the tests run, and whether it held.

    ``rule`` says how the tests decide: ``all`` significant or ``none`` significant (after
    Holm); ``also`` is an extra condition that must hold (H2b's zero check).
    """

    name: str
    claim: str
    method: str
    tests: tuple[tuple[str, stats.TestResult], ...]
    rule: Literal["all", "none"] = "all"
    also: bool = True
    held: bool | None = None  # None: not enough data to decide (set by :func:`evaluate`)

    def line(self) -> str:
        """The tests as text: test, statistic, p raw and Holm, effect size, pairs."""
        return "; ".join(f"{label}: {describe(t)}" for label, t in self.tests)


def describe(t: stats.TestResult) -> str:
    """'wilcoxon W+ = 3, p = 0.002, p_Holm = 0.006, rank-biserial r = -0.92, n = 20 pairs'."""
    parts = [f"{t.test} {STAT_NAME.get(t.test, 'stat')} = {t.statistic:.3g}",
             f"p = {t.p:.3g}", f"p_Holm = {t.p_adjusted:.3g}"]
    if t.effect_name:
        parts.append(f"{t.effect_name} = {t.effect:.2f}")
    parts.append(f"n = {t.n} pairs" if t.test != "page-L" else f"n = {t.n} seeds")
    if t.estimate is not None and t.estimate.n:
        e = t.estimate
        parts.append(f"mean difference {e.mean:.3g} [{e.lo:.3g}, {e.hi:.3g}]")
    text = ", ".join(parts)
    return f"{text} ({t.note})" if t.note else text


def by_seed(records: Sequence[Record], cond: str, key: str) -> dict[int, float]:
    """``key`` of the completed runs of condition ``cond``, keyed by seed."""
    return {int(r["seed"]): number(r, key) for r in records
            if r["condition"] == cond and r["status"] == "ok"}


def _paired(records: Sequence[Record], a: str, b: str, key: str, alternative: stats.Alternative,
            an: Analysis, null_diff: float = 0.0) -> stats.TestResult:
    x, y = stats.pair_up(by_seed(records, a, key), by_seed(records, b, key))
    return stats.paired(x, y, alternative, null_diff, an.normality_alpha)


def h1a(records: Sequence[Record], an: Analysis) -> Verdict:
    """Coverage and blob recall increase with N (Page's trend test over seeds)."""
    ok = [r for r in records if r["status"] == "ok"]
    conds = sorted({(number(r, "value"), str(r["condition"])) for r in ok})
    labels = [c for _, c in conds]
    tests = []
    for k in ("world_coverage", "blob_recall"):
        if len(labels) == 2:
            t = _paired(records, labels[1], labels[0], f"metrics.{k}", "greater", an)
        else:
            cols = [by_seed(records, c, f"metrics.{k}") for c in labels]
            seeds = sorted(set.intersection(*(set(c) for c in cols))) if cols else []
            t = stats.page_trend(np.array([[c[s] for c in cols] for s in seeds]).reshape(
                len(seeds), len(cols)))
        tests.append((k, t))
    return Verdict("H1a", "Increasing N increases world coverage and blob recall.",
                   "Per metric, Page's L test for a trend increasing with N, seeds as blocks "
                   "(paired: every seed is run at every N); with two team sizes, the paired "
                   "test of the larger N against the smaller, one-sided. Held if both Holm-"
                   f"adjusted p < {an.alpha:g}.", tuple(tests))


def h1b(records: Sequence[Record], sizes: Sequence[int], an: Analysis) -> Verdict:
    """Redundancy at the largest N stays below the pure-overlap baseline built from N_min."""
    lo, hi = min(sizes), max(sizes)
    k = hi / lo
    base = {int(r["seed"]): (1.0 - number(r, "metrics.covered_cells")
                             / (k * number(r, "metrics.samples"))
                             if number(r, "metrics.samples") > 0 else np.nan)
            for r in records if r["status"] == "ok" and number(r, "value") == lo}
    observed = {int(r["seed"]): number(r, "metrics.redundancy") for r in records
                if r["status"] == "ok" and number(r, "value") == hi}
    x, y = stats.pair_up(observed, base)
    t = stats.paired(x, y, "less", 0.0, an.normality_alpha)
    return Verdict("H1b", "Coordination keeps redundancy from growing linearly with N.",
                   f"Naive 'more robots = more overlap' baseline: N={hi} robots sampling "
                   f"{k:g}x as often as N={lo} but covering only the cells N={lo} covers, "
                   f"redundancy_base = 1 - covered(N={lo}) / ({k:g} samples(N={lo})), per "
                   f"seed. Paired one-sided test: redundancy(N={hi}) < baseline of the same "
                   f"seed; held if Holm-adjusted p < {an.alpha:g}.",
                   ((f"N={hi} vs baseline", t),))


def h2a(records: Sequence[Record], an: Analysis) -> Verdict:
    """PF-on robots react to hotspots (validate them); PF-off robots do not."""
    t = _paired(records, "pf", "none", "hotspots_found", "greater", an)
    return Verdict("H2a", "PF-enabled robots enter BLOB mode and dwell in hotspots; PF-off "
                   "robots traverse them without reacting.",
                   "Hotspots validated per run (each needs a BLOB episode ending in a "
                   "BULLSEYE), paired by seed, one-sided pf > none; held if Holm-adjusted "
                   f"p < {an.alpha:g}. The fraction of telemetry in BLOB mode is reported "
                   "beside it.", (("hotspots found, pf > none", t),))


def h2b(records: Sequence[Record], an: Analysis) -> Verdict:
    """PF-on runs produce many samples; PF-off runs produce none and no coverage."""
    none_samples = list(by_seed(records, "none", "metrics.samples").values())
    none_cov = list(by_seed(records, "none", "metrics.world_coverage").values())
    t = _paired(records, "pf", "none", "metrics.samples", "greater", an)
    zero = bool(none_samples) and all(v == 0 for v in none_samples + none_cov)
    return Verdict("H2b", "PF-on runs generate many valid SAMPLE_REQUESTs; PF-off runs "
                   "produce no samples and no coverage.",
                   "Samples per run, paired by seed, one-sided pf > none, and every PF-off run "
                   f"with zero samples and zero coverage (here: {'yes' if zero else 'no'}); "
                   f"held if both (Holm-adjusted p < {an.alpha:g}).",
                   (("samples, pf > none", t),), also=zero)


def _present(records: Sequence[Record], *conds: str) -> bool:
    """True when every condition of ``conds`` has runs among ``records`` (any status)."""
    have = {str(r["condition"]) for r in records}
    return all(c in have for c in conds)


def h2c(records: Sequence[Record], an: Analysis) -> Verdict:
    """A coherent PF keeps localisation error below dead reckoning and the unstable filter."""
    tests = tuple((f"MAE, pf < {other}",
                   _paired(records, "pf", other, "localisation.mae_m", "less", an))
                  for other in ("odometry", "pf-unstable"))
    return Verdict("H2c", "(ours, from the paper's III-B failure modes and V-B) A healthy PF "
                   "keeps localisation error low: below dead reckoning from the first fix "
                   "and below the mis-tuned filter whose drift 'grows to metre scale'.",
                   "Team localisation MAE per run, paired by seed, one-sided pf < odometry "
                   "and pf < pf-unstable; held if both Holm-adjusted p < "
                   f"{an.alpha:g}.", tests)


def h2d(records: Sequence[Record], an: Analysis) -> Verdict:
    """Hotspot engagement needs a coherent estimate: pf validates more than the others."""
    tests = tuple((f"hotspots found, pf > {other}",
                   _paired(records, "pf", other, "hotspots_found", "greater", an))
                  for other in ("odometry", "pf-unstable"))
    return Verdict("H2d", "(ours, from the paper's V-B failure modes) With a drifting "
                   "estimate 'hotspots remain effectively invisible': the healthy PF "
                   "validates more hotspots than dead reckoning and than the unstable "
                   "filter.",
                   "Hotspots validated per run, paired by seed, one-sided pf > odometry and "
                   f"pf > pf-unstable; held if both Holm-adjusted p < {an.alpha:g}.", tests)


def h3a(records: Sequence[Record], an: Analysis) -> Verdict:
    """Coordination lowers redundancy."""
    t = _paired(records, "on", "off", "metrics.redundancy", "less", an)
    return Verdict("H3a", "Blocking and no-revisit reduce the fraction of samples on "
                   "already-visited cells.",
                   "Redundancy, paired by seed, one-sided on < off; held if Holm-adjusted "
                   f"p < {an.alpha:g}.", (("redundancy, on < off", t),))


def detection_rate(records: Sequence[Record], blob_count: int) -> list[dict[str, Any]]:
    """``records`` with ``derived.blob_detection_rate`` = blobs detected / blobs in the field."""
    return [{**r, "derived.blob_detection_rate": number(r, "metrics.blobs_detected")
             / blob_count} for r in records]


def h3b(records: Sequence[Record], an: Analysis) -> Verdict:
    """Coordination is not worse than off by more than the margin in recall and detection."""
    m = an.noninferiority_margin
    recs = detection_rate(records, an.blob_count)
    tests = tuple((f"{label}, on > off - {100 * m:g} pp",
                   _paired(recs, "on", "off", key, "greater", an, null_diff=-m))
                  for label, key in (("blob recall", "metrics.blob_recall"),
                                     ("blob detection rate", "derived.blob_detection_rate")))
    return Verdict("H3b", "Coordination maintains or improves blob recall and the number of "
                   "distinct blobs discovered.",
                   "'Maintain or improve' as non-inferiority with margin "
                   f"{100 * m:g} percentage points (experiments.noninferiority_margin): per "
                   "seed d = on - off of blob recall and of the detection rate (blobs detected "
                   f"/ {an.blob_count}), H0: d <= -{m:g}, H1: d > -{m:g}, paired one-sided "
                   f"test of d + {m:g} > 0; held if both Holm-adjusted p < {an.alpha:g}. The "
                   "mean difference is of on - off itself.", tests)


def decide(v: Verdict, alpha: float) -> bool | None:
    """Held / not held / undecided from the (Holm-adjusted) tests of ``v``."""
    if not v.tests or any(np.isnan(t.p) for _, t in v.tests):
        return None
    sig = [t.significant(alpha, adjusted=True) for _, t in v.tests]
    held = all(sig) if v.rule == "all" else not any(sig)
    return held and v.also


def adjust(verdicts: Sequence[Verdict], alpha: float) -> list[Verdict]:
    """Holm's correction over every test of ``verdicts`` (one family), then the decisions."""
    flat = [t for v in verdicts for _, t in v.tests]
    adjusted = iter(stats.holm(flat))
    out = []
    for v in verdicts:
        tests = tuple((label, next(adjusted)) for label, _ in v.tests)
        v2 = replace(v, tests=tests)
        out.append(replace(v2, held=decide(v2, alpha)))
    return out


def evaluate(experiment: str, records: Sequence[Record], sizes: Sequence[int] = (),
             analysis: Analysis | None = None) -> list[Verdict]:
    """The verdicts of the hypotheses that ``experiment`` tests (none for weather)."""
    an = analysis or Analysis.from_config()
    table: dict[str, list[Callable[[], Verdict]]] = {
        "team-size": [lambda: h1a(records, an), lambda: h1b(records, sizes, an)],
        "localisation": [lambda: h2a(records, an), lambda: h2b(records, an)],
        "coordination": [lambda: h3a(records, an), lambda: h3b(records, an)],
    }
    if experiment == "team-size" and len(set(sizes)) < 2:
        return []
    if experiment == "localisation" and _present(records, "odometry", "pf-unstable"):
        # our two extensions, tested only where their arms ran (older folders lack them)
        table["localisation"] += [lambda: h2c(records, an), lambda: h2d(records, an)]
    return adjust([f() for f in table.get(experiment, [])], an.alpha)
