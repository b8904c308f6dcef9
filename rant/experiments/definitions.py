"""The four experiments as data, factorial sweeps, and the pure step that expands one into
run specs.

An :class:`Experiment` is a list of conditions (config overrides) plus the paper's values
for them; :func:`grid` crosses conditions with seeds into :class:`RunSpec` records without
touching the disk, so it is tested on its own (mesa's batchrunner shape). A sweep
(:func:`sweep`, from a ``[grid]`` table of dotted config keys to lists of values) is an
Experiment whose conditions are the full factorial of its keys.
"""

from __future__ import annotations

import itertools
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rant.core.config import ConfigError, load_config, override, parse_override


@dataclass(frozen=True)
class Condition:
    """One level of the experiment's factor: a label, a file-safe slug and its overrides."""

    label: str
    slug: str
    value: float | str
    overrides: tuple[str, ...]
    levels: tuple[tuple[str, Any], ...] = ()  # sweeps: (dotted key, value) of each factor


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
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()  # sweeps: (dotted key, values)

    @property
    def varied(self) -> tuple[str, ...]:
        """The config keys the conditions set (a sweep's grid keys, else ``factor``)."""
        return tuple(k for k, _ in self.grid) or (self.factor,)


@dataclass(frozen=True)
class RunSpec:
    """One run to execute: which experiment, condition and seed, and its full override list."""

    experiment: str
    condition: str
    value: float | str
    seed: int
    name: str
    overrides: tuple[str, ...]
    levels: tuple[tuple[str, Any], ...] = ()  # the condition's factor levels (sweeps)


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
    "pf-unstable": {"localisation.mae_m": 0.363, "localisation.rmse_m": 0.914,  # "a drifting
                    "localisation.max_m": 3.783},                            # PF", V-B
}
# The paper's unstable filter (V-B: "mis-tuned resampling": the cloud spreads and never
# collapses, drift grows to metre scale; III-B: "if ... resampling is too infrequent the
# cloud diffuses") as settings of our filter: resampling never runs (alpha = 0: N_eff < 0
# never holds) and the re-seeding guard, which the paper's filter does not have, is off
# (a gate of 1e6 GPS sigmas, 30 km). Why this one and what it gives: docs/experiments.md.
PF_UNSTABLE = ('run.localisation="pf"', "agent.pf.alpha=0.0",
               "agent.pf.reinit_gate_sigma=1000000.0")
LOCALISATION_ARMS = ("pf", "none", "odometry", "gps", "truth", "pf-unstable")

DEFAULT_ROBOTS = (1, 3, 5)
# Sweeps run each mission in the one-process deployment (every role on one Zenoh session,
# one thread, rant.launch.oneprocess) with a team's robots on one bundled body link:
# results are identical to one process per robot (tests/test_oneprocess.py) at a fraction
# of the CPU per tick, which is what bounds a sweep on two cores.
# ``--set run.deployment=processes --set run.agents_per_process=1`` restores the paper's
# process-per-robot runtime.
SWEEP_HOSTING = ('run.deployment="one-process"', "run.agents_per_process=5")
_FIVE = ("run.robots=5",)


def _team_size(robots: Sequence[int]) -> Experiment:
    conds = tuple(Condition(f"N={n}", f"n{n}", n, (f"run.robots={n}",)) for n in robots)
    return Experiment(
        "team-size", "Team size N with PF localisation and coordination on (paper Exp. 1)",
        "run.robots", ('run.localisation="pf"', "run.coordination=true"), conds,
        ("H1a", "H1b"), {k: v for k, v in _T1.items() if k in {c.label for c in conds}})


def _choice(name: str, description: str, key: str, values: Sequence[str],
            base: tuple[str, ...], hyps: tuple[str, ...],
            paper: dict[str, dict[str, float]], toml: dict[str, str] | None = None,
            special: Mapping[str, tuple[str, ...]] | None = None) -> Experiment:
    toml = toml or {}  # value -> its TOML spelling; default a quoted string
    special = special or {}  # value -> its own overrides (a named setting, not a key's level)
    conds = tuple(Condition(v, v, v, special.get(v) or (f"{key}=" + toml.get(v, f'"{v}"'),))
                  for v in values)
    return Experiment(name, description, key, base, conds, hyps, paper)


def experiment(name: str, robots: Sequence[int] | None = None) -> Experiment:
    """The experiment called ``name``; ``robots`` replaces team-size's N list."""
    if name == "team-size":
        return _team_size(tuple(robots) if robots else DEFAULT_ROBOTS)
    if name == "localisation":
        return _choice("localisation", "Localisation fidelity, N = 5 (paper Exp. 2; odometry, "
                       "gps, truth and the unstable filter of V-B, pf-unstable = pf with "
                       "alpha 0 and no re-seeding, extend it)", "run.localisation",
                       LOCALISATION_ARMS, (*_FIVE, "run.coordination=true"),
                       ("H2a", "H2b", "H2c", "H2d"), _LOC,
                       special={"pf-unstable": PF_UNSTABLE})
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


def grid(name: str | Experiment, seeds: Sequence[int], overrides: Sequence[str] = (),
         robots: Sequence[int] | None = None) -> list[RunSpec]:
    """Every (condition, seed) run of experiment ``name`` (or of a sweep), condition-major.

    Override order: the sweep's hosting default, the experiment base, then the user's
    ``overrides``, then the condition, then ``run.seed``. A user override of a key the
    conditions set is refused (it would make every condition the same run).
    """
    exp = name if isinstance(name, Experiment) else experiment(name, robots)
    if not seeds:
        raise ValueError("at least one seed is needed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds repeat: {list(seeds)}")
    for text in overrides:
        keys, _ = parse_override(text)
        dotted = ".".join(keys)
        if dotted in exp.varied:
            raise ValueError(f"--set {text}: '{dotted}' is what experiment {exp.name} varies")
        if dotted in PER_RUN:
            raise ValueError(f"--set {text}: '{dotted}' is set per run by the experiment")
    specs = []
    for cond in exp.conditions:
        for seed in seeds:
            specs.append(RunSpec(
                exp.name, cond.label, cond.value, int(seed),
                f"{_SLUG.sub('_', cond.slug)}-s{int(seed):03d}",
                (*SWEEP_HOSTING, *exp.base, *overrides, *cond.overrides,
                 f"run.seed={int(seed)}"), cond.levels))
    return specs


# ------------------------------------------------------------------------------ sweeps

PER_RUN = ("run.seed", "run.run_id", "run.out")  # keys every run sets for itself
NAME_MAX = 24  # characters of a sweep's name and of a condition's slug: run ids stay < 64
_GRID_FILE_KEYS = {"grid", "name", "description", "set"}


class GridError(ValueError):
    """A sweep's grid is unusable; the message names the key."""


def _short(key: str, keys: Sequence[str]) -> str:
    """The shortest dotted suffix of ``key`` that no other key of ``keys`` ends with."""
    parts = key.split(".")
    for n in range(1, len(parts) + 1):
        tail = ".".join(parts[-n:])
        if not any(k != key and (k == tail or k.endswith("." + tail)) for k in keys):
            return tail
    return key


def _spell(value: Any) -> str:
    """A grid value as the report shows it (TOML spelling, strings without quotes)."""
    if isinstance(value, str):
        return value
    return override("v", value).split("=", 1)[1]


def check_grid(table: Mapping[str, Any]) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    """Validate a ``[grid]`` table against the config schema; (key, values) in file order.

    Raises :class:`GridError` naming the key: not a list, an empty or repeating list, a key
    set per run, an unknown key or a value of the wrong type (the config loader decides).
    """
    if not isinstance(table, Mapping) or not table:
        raise GridError("the [grid] table is missing or empty")
    out = []
    for key, values in table.items():
        if isinstance(values, Mapping):
            raise GridError(f"grid key '{key}': write the full dotted key in quotes, e.g. "
                            f"\"{key}.name\" = [...], not a sub-table")
        if not isinstance(values, list):
            raise GridError(f"grid key '{key}': expected a list of values, got {values!r}")
        if not values:
            raise GridError(f"grid key '{key}': the list of values is empty")
        if key in PER_RUN:
            raise GridError(f"grid key '{key}': set per run by the experiment, cannot vary")
        spelled = [override(key, v) for v in values]
        if len(set(spelled)) != len(spelled):
            raise GridError(f"grid key '{key}': values repeat: {values}")
        for text in spelled:
            try:
                load_config(None, [text])
            except ConfigError as exc:
                raise GridError(f"grid key '{key}': {exc}") from None
        out.append((key, tuple(values)))
    return tuple(out)


def check_fixed(fixed: Any, keys: Sequence[str]) -> tuple[str, ...]:
    """Validate a grid file's ``set`` list: ``"section.key=value"`` overrides that every
    cell shares (the study's fixed settings, e.g. N = 5); none may be a grid key or a key
    set per run. Raises :class:`GridError` naming the entry."""
    if not isinstance(fixed, list) or not all(isinstance(t, str) for t in fixed):
        raise GridError(f"'set' must be a list of \"section.key=value\" strings, got "
                        f"{fixed!r}")
    seen: set[str] = set()
    for text in fixed:
        try:
            dotted = ".".join(parse_override(text)[0])
            load_config(None, [text])
        except ConfigError as exc:
            raise GridError(f"set entry '{text}': {exc}") from None
        if dotted in keys:
            raise GridError(f"set entry '{text}': '{dotted}' is a grid key (vary it or fix "
                            "it, not both)")
        if dotted in PER_RUN:
            raise GridError(f"set entry '{text}': '{dotted}' is set per run by the experiment")
        if dotted in seen:
            raise GridError(f"set entry '{text}': '{dotted}' is set twice")
        seen.add(dotted)
    return tuple(fixed)


def sweep(table: Mapping[str, Any], name: str = "sweep", description: str = "",
          fixed: Sequence[str] = ()) -> Experiment:
    """The full factorial of a ``[grid]`` table as an Experiment (conditions in grid order:
    the last key varies fastest), every cell also given the overrides ``fixed`` (a grid
    file's ``set``). Raises :class:`GridError` for a bad grid."""
    grid_keys = check_grid(table)
    keys = [k for k, _ in grid_keys]
    short = {k: _short(k, keys) for k in keys}
    conds = []
    for i, combo in enumerate(itertools.product(*(vals for _, vals in grid_keys))):
        levels = tuple(zip(keys, combo, strict=True))
        label = ", ".join(f"{short[k]}={_spell(v)}" for k, v in levels)
        slug = f"c{i:02d}-" + "_".join(_spell(v) for v in combo)
        conds.append(Condition(label, _SLUG.sub("_", slug)[:NAME_MAX], label,
                               tuple(override(k, v) for k, v in levels), levels))
    safe = _SLUG.sub("_", name)[:NAME_MAX] or "sweep"
    text = description or ("Factorial sweep of " + " x ".join(
        f"{k} in {{{', '.join(_spell(v) for v in vals)}}}" for k, vals in grid_keys))
    base = check_fixed(list(fixed) if isinstance(fixed, tuple) else fixed, keys)
    return Experiment(safe, text, ", ".join(keys), base, tuple(conds), (), {}, grid_keys)


def load_grid(path: str | Path) -> Experiment:
    """The sweep of the TOML file ``path``: a ``[grid]`` table, optional ``name``,
    ``description`` (the name defaults to ``sweep-<file stem>``) and ``set``, a list of
    ``"section.key=value"`` overrides every cell shares."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GridError(f"grid file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"{p}: not valid TOML: {exc}") from None
    extra = sorted(set(data) - _GRID_FILE_KEYS)
    if extra:
        raise GridError(f"{p}: unknown top-level key '{extra[0]}' (known: "
                        f"{', '.join(sorted(_GRID_FILE_KEYS))})")
    try:
        return sweep(data.get("grid", {}), str(data.get("name", f"sweep-{p.stem}")),
                     str(data.get("description", "")), data.get("set", []))
    except GridError as exc:
        raise GridError(f"{p}: {exc}") from None
