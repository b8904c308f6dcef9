"""Read a finished run folder into arrays, for figures, recordings and experiment reports.

A run folder holds (see docs/experiments.md for the full layout):

- ``config.toml`` resolved config; ``results.json`` metrics; ``environment_state.json``;
- ``maps.npz``: ``R`` (G,G) float, ``blob_mask`` (G,G) bool, ``P V B C`` (G,G),
  ``mask`` (G,G) int in {-1, 0, 1, 2}, ``blob_centers`` (k,2) m; row j = y, column i = x;
- ``trajectories_true.npz``: ``ticks`` (T,), ``x y theta`` (N,T), NaN where a robot is dead;
- ``telemetry.npz``: 1-D ``robot tick x y theta mode neff``, one row per TELEMETRY received;
  ``mode`` is the index into :data:`MODE_NAMES` (or into an optional ``mode_names`` array);
- ``particles.npz``: ``robot`` (M,), ``tick`` (M,), ``px`` ``py`` (M,K) float, one row per
  particle snapshot, NaN-padded when a snapshot holds fewer than K particles
  (an ``xy`` (M,K,2) array is accepted instead of ``px``/``py``).

Every file but ``results.json`` is optional: a missing one reads as ``None``.
"""

from __future__ import annotations

import json
import tomllib
import typing
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rant.core import messages
from rant.launch.schema import Results

MODE_NAMES: tuple[str, ...] = typing.get_args(typing.get_type_hints(messages.Telemetry)["mode"])


@dataclass(frozen=True)
class Particles:
    """Particle snapshots: ``robot`` and ``tick`` (M,), positions ``px`` ``py`` (M,K)."""

    robot: np.ndarray
    tick: np.ndarray
    px: np.ndarray
    py: np.ndarray


@dataclass(frozen=True)
class RunData:
    """Everything a run folder holds, as arrays; files that are absent are ``None``."""

    path: Path
    results: dict[str, Any]
    period_s: float
    half_size_m: float
    maps: dict[str, np.ndarray] | None
    truth: dict[str, np.ndarray] | None
    telemetry: dict[str, np.ndarray] | None
    particles: Particles | None
    environment: dict[str, Any] | None
    mode_names: tuple[str, ...]

    @property
    def typed_results(self) -> Results:
        """``results`` as the typed :class:`rant.launch.schema.Results` (any schema version)."""
        return Results.from_dict(self.results)

    @property
    def robots(self) -> int:
        """Team size of the run."""
        if "robots" in self.results:
            return int(self.results["robots"])
        return 0 if self.truth is None else int(self.truth["x"].shape[0])


def _npz(path: Path) -> dict[str, np.ndarray] | None:
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _particles(path: Path) -> Particles | None:
    raw = _npz(path)
    if raw is None or raw["robot"].size == 0:
        return None
    if "px" in raw:
        px, py = raw["px"], raw["py"]
    else:
        xy = raw["xy"]
        px, py = xy[..., 0], xy[..., 1]
    px = np.atleast_2d(np.asarray(px, dtype=float))
    py = np.atleast_2d(np.asarray(py, dtype=float))
    return Particles(raw["robot"].astype(int), raw["tick"].astype(int), px, py)


ARRAYS = ("maps", "truth", "telemetry", "particles")  # the run folder's array files


def load_run(run_dir: str | Path, arrays: Collection[str] = ARRAYS) -> RunData:
    """Load the run folder ``run_dir`` (``results.json`` required, the rest optional).

    ``arrays``: which of :data:`ARRAYS` to read; the others are ``None`` as if absent (a
    sweep's per-run metric needs the telemetry only, not a 600-s run's 7 MB of particles
    and true poses)."""
    unknown = set(arrays) - set(ARRAYS)
    if unknown:
        raise ValueError(f"unknown run arrays {sorted(unknown)}; choose from {ARRAYS}")
    path = Path(run_dir)
    results = json.loads((path / "results.json").read_text(encoding="utf-8"))
    period_s, half = 0.032, 5.0
    if (path / "config.toml").exists():
        # Read only what drawing needs, without the strict schema: a run folder written by
        # an older or newer RANT still plots.
        raw = tomllib.loads((path / "config.toml").read_text(encoding="utf-8"))
        period_s = float(raw.get("clock", {}).get("period_s", period_s))
        half = float(raw.get("world", {}).get("arena", {}).get("half_size_m", half))
    env_path = path / "environment_state.json"
    env = json.loads(env_path.read_text(encoding="utf-8")) if env_path.exists() else None
    tel = _npz(path / "telemetry.npz") if "telemetry" in arrays else None
    names = MODE_NAMES
    if tel is not None and "mode_names" in tel:
        names = tuple(str(n) for n in tel.pop("mode_names"))
    return RunData(path, results, period_s, half,
                   _npz(path / "maps.npz") if "maps" in arrays else None,
                   _npz(path / "trajectories_true.npz") if "truth" in arrays else None, tel,
                   _particles(path / "particles.npz") if "particles" in arrays else None,
                   env, names)


def load_results(run_dir: str | Path) -> Results:
    """The typed ``results.json`` of the run folder ``run_dir``, without reading any array."""
    return Results.read(Path(run_dir) / "results.json")


def localisation_error(run: RunData) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per robot, (ticks, metres) of the estimate's distance to the true pose at that tick.

    Telemetry rows whose tick has no live true pose are left out (matched by tick only).
    """
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if run.telemetry is None or run.truth is None:
        return out
    tel, tr = run.telemetry, run.truth
    ticks = np.asarray(tr["ticks"]).astype(int)
    order = np.argsort(ticks)
    for rid in np.unique(tel["robot"]).astype(int):
        if rid >= tr["x"].shape[0]:
            continue
        rows = tel["robot"] == rid
        tk = tel["tick"][rows].astype(int)
        pos = np.searchsorted(ticks, tk, sorter=order)
        pos = np.clip(pos, 0, ticks.size - 1)
        idx = order[pos]
        hit = ticks[idx] == tk
        ex = tel["x"][rows][hit] - tr["x"][rid, idx[hit]]
        ey = tel["y"][rows][hit] - tr["y"][rid, idx[hit]]
        err = np.hypot(ex, ey)
        ok = np.isfinite(err)
        out[rid] = (tk[hit][ok], err[ok])
    return out


def mode_fraction(run: RunData, mode: str) -> float:
    """Fraction of telemetry rows reporting FSM ``mode``; NaN when no telemetry arrived."""
    if run.telemetry is None or run.telemetry["mode"].size == 0 or mode not in run.mode_names:
        return float("nan")
    code = run.mode_names.index(mode)
    return float(np.mean(run.telemetry["mode"].astype(int) == code))
