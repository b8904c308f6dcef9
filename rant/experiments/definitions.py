"""The four experiments as data, and the pure step that expands one into run specs.

An :class:`Experiment` is a list of conditions (config overrides) plus the paper's values
for them; :func:`grid` crosses conditions with seeds into :class:`RunSpec` records without
touching the disk, so it is tested on its own (mesa's batchrunner shape).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

from rant.core.config import parse_override


@dataclass(frozen=True)
class Condition:
    """One level of the experiment's factor: a label, a file-safe slug and its overrides."""

    label: str
    slug: str
    value: float | str
    overrides: tuple[str, ...]


@dataclass(frozen=True)
class Experiment:
    """A named study: the factor it varies, its conditions, hypotheses and paper values."""

    name: str
    description: str
    factor: str  # the config key the conditions set, e.g. "run.robots"
    base: tuple[str, ...]
    conditions: tuple[Condition, ...]
    hypotheses: tuple[str, ...]
    paper: dict[str, dict[str, float]] = field(default_factory=dict)  # label -> key -> value


@dataclass(frozen=True)
class RunSpec:
    """One run to execute: which experiment, condition and seed, and its full override list."""

    experiment: str
    condition: str
    value: float | str
    seed: int
    name: str
    overrides: tuple[str, ...]


# Paper values in the units of results.json: fractions stay fractions (shown as %).
_T1 = {  # Table I, team size
    "N=1": {"metrics.world_coverage": 0.085, "metrics.blob_recall": 0.200,
            "metrics.precision": 0.170, "metrics.f1": 0.184, "metrics.blobs_detected": 1},
    "N=3": {"metrics.world_coverage": 0.098, "metrics.blob_recall": 0.467,
            "metrics.precision": 0.344, "metrics.f1": 0.396, "metrics.blobs_detected": 3},
    "N=5": {"metrics.world_coverage": 0.181, "metrics.blob_recall": 0.656,
            "metrics.precision": 0.261, "metrics.f1": 0.373, "metrics.blobs_detected": 4,
            "time_to_stop_all_s": 356.0},
}
_T2 = {  # Table II, coordination (5 robots)
    "on": {"metrics.blob_cells": 180, "metrics.blob_cells_covered": 118,
           "metrics.blob_recall": 0.656, "metrics.covered_cells": 452,
           "metrics.world_coverage": 0.181, "metrics.precision": 0.261,
           "metrics.accuracy": 0.842, "metrics.f1": 0.373, "metrics.blobs_detected": 4},
    "off": {"metrics.blob_cells": 180, "metrics.blob_cells_covered": 61,
            "metrics.blob_recall": 0.339, "metrics.covered_cells": 366,
            "metrics.world_coverage": 0.146, "metrics.precision": 0.167,
            "metrics.accuracy": 0.830, "metrics.f1": 0.223, "metrics.blobs_detected": 4},
}
_LOC = {  # Section V-B: the successful 5-robot run with alpha = 0.7; PF-off logs no samples
    "pf": {"localisation.mae_m": 0.133, "localisation.rmse_m": 0.208,
           "localisation.max_m": 1.105},
    "none": {"metrics.samples": 0, "metrics.world_coverage": 0.0},
}

DEFAULT_ROBOTS = (1, 3, 5)
# Sweeps host a team's robots in one agent process with a bundled body link: results are
# identical to one process per robot (tested) at about 0.6x the CPU per tick, which is
# what bounds a sweep on two cores. ``--set run.agents_per_process=1`` restores the
# paper's process-per-robot runtime.
SWEEP_HOSTING = ("run.agents_per_process=5",)
_FIVE = ("run.robots=5",)


def _team_size(robots: Sequence[int]) -> Experiment:
    conds = tuple(Condition(f"N={n}", f"n{n}", n, (f"run.robots={n}",)) for n in robots)
    return Experiment(
        "team-size", "Team size N with PF localisation and coordination on (paper Exp. 1)",
        "run.robots", ('run.localisation="pf"', "run.coordination=true"), conds,
        ("H1a", "H1b"), {k: v for k, v in _T1.items() if k in {c.label for c in conds}})


def _choice(name: str, description: str, key: str, values: Sequence[str],
            base: tuple[str, ...], hyps: tuple[str, ...],
            paper: dict[str, dict[str, float]], toml: dict[str, str] | None = None
            ) -> Experiment:
    toml = toml or {}  # value -> its TOML spelling; default a quoted string
    conds = tuple(Condition(v, v, v, (f"{key}=" + toml.get(v, f'"{v}"'),)) for v in values)
    return Experiment(name, description, key, base, conds, hyps, paper)


def experiment(name: str, robots: Sequence[int] | None = None) -> Experiment:
    """The experiment called ``name``; ``robots`` replaces team-size's N list."""
    if name == "team-size":
        return _team_size(tuple(robots) if robots else DEFAULT_ROBOTS)
    if name == "localisation":
        return _choice("localisation", "Localisation fidelity, N = 5 (paper Exp. 2; odometry, "
                       "gps and truth extend it)", "run.localisation",
                       ("pf", "none", "odometry", "gps", "truth"),
                       (*_FIVE, "run.coordination=true"), ("H2a", "H2b"), _LOC)
    if name == "coordination":
        return _choice("coordination", "Coordination on vs off, N = 5 (paper Exp. 3)",
                       "run.coordination", ("on", "off"), (*_FIVE, 'run.localisation="pf"'),
                       ("H3a", "H3b"), _T2, {"on": "true", "off": "false"})
    if name == "weather":
        return _choice("weather", "Weather clear vs fog vs rain, N = 5 (paper II-C, III-E)",
                       "run.weather", ("clear", "fog", "rain"),
                       (*_FIVE, 'run.localisation="pf"', "run.coordination=true"), (), {})
    raise ValueError(f"unknown experiment '{name}' (known: {', '.join(NAMES)})")


NAMES = ("team-size", "localisation", "coordination", "weather")
_SLUG = re.compile(r"[^A-Za-z0-9_.-]")


def grid(name: str, seeds: Sequence[int], overrides: Sequence[str] = (),
         robots: Sequence[int] | None = None) -> list[RunSpec]:
    """Every (condition, seed) run of experiment ``name``, condition-major, as RunSpecs.

    Override order: the sweep's hosting default, the experiment base, then the user's
    ``overrides``, then the condition, then ``run.seed``. A user override of the factor
    itself is refused (it would make every condition the same run).
    """
    exp = experiment(name, robots)
    if not seeds:
        raise ValueError("at least one seed is needed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds repeat: {list(seeds)}")
    for text in overrides:
        keys, _ = parse_override(text)
        dotted = ".".join(keys)
        if dotted == exp.factor:
            raise ValueError(f"--set {text}: '{dotted}' is what experiment {name} varies")
        if dotted in ("run.seed", "run.run_id", "run.out"):
            raise ValueError(f"--set {text}: '{dotted}' is set per run by the experiment")
    specs = []
    for cond in exp.conditions:
        for seed in seeds:
            specs.append(RunSpec(
                exp.name, cond.label, cond.value, int(seed),
                f"{_SLUG.sub('_', cond.slug)}-s{int(seed):03d}",
                (*SWEEP_HOSTING, *exp.base, *overrides, *cond.overrides,
                 f"run.seed={int(seed)}")))
    return specs
