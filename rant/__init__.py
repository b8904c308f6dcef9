"""RANT: a process-per-robot swarm runtime after *RANT: Ant-Inspired Multi-Robot Rainforest
Exploration*.

The Python API (see README.md, "Python API", and ``examples/``)::

    import rant
    res = rant.run(robots=5, weather="rain", seed=3, duration_s=300, out="runs/demo")
    res.metrics.blob_recall, res.hotspots_found, res.localisation.mae_m
    rant.load("runs/demo") == res            # the same, read back from the folder
    res.to_frame()                           # one-row pandas DataFrame
    rant.load_experiment("experiments/coordination").frame   # one row per run

Every process of a run imports this package, so it imports nothing itself: the names
below are loaded on first use (PEP 562).
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module holding it
_LAZY = {
    "run": "rant.app.api",
    "load": "rant.app.api",
    "load_experiment": "rant.app.api",
    "ExperimentResults": "rant.app.api",
    "Results": "rant.launch.schema",
}

__all__ = ["ExperimentResults", "Results", "__version__", "load", "load_experiment", "run"]


def __getattr__(name: str) -> Any:
    """Load an API name (or ``__version__``) on first access."""
    if name == "__version__":
        from rant.provenance import version

        return version()
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rant' has no attribute '{name}'")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
