"""Experiments over seeds: the paper's studies as data, a parallel runner, reports.

``grid`` (pure) expands an experiment into run specs; ``run_specs`` executes them;
``run_experiment`` does both and writes ``runs.csv``, ``report.md`` and figures.
``rant.experiments.cluster.DaskExecutor`` runs them on a Dask cluster instead (imported
only when asked: it needs distributed). Command line: ``rant experiment NAME ...``.
"""

from rant.experiments.definitions import NAMES, Condition, Experiment, RunSpec, experiment, grid
from rant.experiments.runner import (
    InProcessExecutor,
    RunError,
    SubprocessExecutor,
    WarmExecutor,
    run_experiment,
    run_specs,
)

__all__ = ["NAMES", "Condition", "Experiment", "InProcessExecutor", "RunError", "RunSpec",
           "SubprocessExecutor", "WarmExecutor", "experiment", "grid", "run_experiment",
           "run_specs"]
