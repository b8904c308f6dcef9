"""The Python API: run one mission, read a run folder, read an experiment's table.

``rant.run`` builds its config exactly as ``launch.py`` does (the same flag-to-key table
and resolution, :mod:`rant.app.launch_cmd`) and runs the same processes
(:func:`rant.analysis.mission.run_mission`), so the same arguments give the same
``results.json``. Results come back as :class:`rant.launch.schema.Results`, the one
definition ``results.json`` is written through.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from rant.launch.schema import Results


def run(robots: int | None = None, weather: str | None = None, seed: int | None = None,
        duration_s: float | None = None, *, out: str | Path | None = None,
        overrides: Sequence[str] = (), preset: str | None = None,
        config: str | Path | None = None, localisation: str | None = None,
        coordination: bool | None = None, clock: str | None = None,
        radio_loss: float | None = None, run_id: str | None = None, quiet: bool = False,
        plots: bool = False, rrd: str | Path | None = None) -> Results:
    """Run one mission as ``launch.py`` does and return its results.

    Arguments left ``None`` keep the config's value (defaults < ``preset`` < ``config``
    < the named arguments < ``overrides``, each ``"section.key=value"``). ``out`` is the
    run folder (default ``runs/<run_id>/``). ``quiet`` hides the progress line and the
    summary; ``plots`` and ``rrd`` write figures and a rerun recording afterwards.
    Raises :class:`rant.core.config.ConfigError` for a bad value and
    :class:`rant.launch.launcher.LaunchError` when a process fails to start. Ctrl-C
    stops the mission and returns what it got (``stop_reason == "interrupted"``).

    >>> res = rant.run(robots=2, seed=5, duration_s=30, out="runs/api")  # doctest: +SKIP
    >>> res.metrics.blob_recall, res.hotspots_found, res.localisation.mae_m  # doctest: +SKIP
    """
    from rant.analysis.mission import run_mission
    from rant.app.launch_cmd import flag_overrides, mission_config

    values = {"robots": robots, "weather": weather, "seed": seed, "duration": duration_s,
              "out": None if out is None else str(Path(out)), "run_id": run_id,
              "clock": clock, "localisation": localisation, "coordination": coordination}
    texts = [t for t, _ in flag_overrides(values)] + list(overrides)
    cfg = mission_config(config, texts, preset=preset, radio_loss=radio_loss)
    results = run_mission(cfg, quiet=quiet)
    if plots or rrd:
        from rant.analysis.outputs import write_extras

        write_extras(Path(cfg.run.out), plots=plots, rrd=None if rrd is None else str(rrd),
                     viewer=False)
    return Results.from_dict(results)


def load(run_dir: str | Path) -> Results:
    """The results of the run folder ``run_dir`` (its ``results.json``, any schema version)."""
    return Results.read(Path(run_dir) / "results.json")


@dataclass(frozen=True)
class ExperimentResults:
    """An experiment folder: what ran (``meta``), one record per run, and a DataFrame."""

    path: Path
    meta: dict[str, Any]
    records: tuple[dict[str, Any], ...]

    @property
    def name(self) -> str:
        """The experiment's name (``coordination``, ``team-size``, ...)."""
        return str(self.meta["experiment"])

    @property
    def seeds(self) -> list[int]:
        """The seeds every condition ran."""
        return [int(s) for s in self.meta["seeds"]]

    @cached_property
    def frame(self) -> Any:
        """``runs.csv`` as a ``pandas.DataFrame``: one row per run, the columns of runs.csv
        (``condition``, ``seed``, ``status``, ``metrics.blob_recall``, ...), ``run_dir``
        absolute."""
        import pandas as pd

        from rant.experiments.records import columns

        return pd.DataFrame.from_records(list(self.records), columns=columns(self.records))

    def results(self, run: str) -> Results:
        """The full results of run ``run`` (a run name such as ``on-s001``) from its folder."""
        for r in self.records:
            if Path(str(r["run_dir"])).name == run:
                return load(r["run_dir"])
        raise KeyError(f"{self.path}: no run '{run}' (runs: "
                       f"{', '.join(Path(str(r['run_dir'])).name for r in self.records)})")


def load_experiment(folder: str | Path) -> ExperimentResults:
    """The experiment folder ``folder`` as written by ``rant experiment`` (or committed)."""
    from rant.experiments.records import experiment_meta, read_csv

    path = Path(folder)
    if not (path / "runs.csv").exists():
        raise FileNotFoundError(f"{path} holds no runs.csv")
    return ExperimentResults(path, experiment_meta(path), tuple(read_csv(path / "runs.csv")))
