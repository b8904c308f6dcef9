"""One mission with its evaluation: the launcher's processes, then the evaluator's metrics.

The launch layer runs processes and cannot import the analysis above it; this is where the
two meet for every caller (``launch.py``, experiments, the Python API, tests).
"""

from __future__ import annotations

from typing import Any

from rant.analysis.evaluate import evaluate_run
from rant.core.config import Config
from rant.launch.launcher import launch


def run_mission(cfg: Config, **kwargs: Any) -> dict[str, Any]:
    """Run one resolved mission (:func:`rant.launch.launcher.resolve`) and evaluate it.

    Keyword arguments are :func:`rant.launch.launcher.launch`'s; returns ``results.json``.
    """
    return launch(cfg, evaluate=evaluate_run, **kwargs)
