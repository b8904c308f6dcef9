"""Subprocess entry for one experiment run: ``python -m rant.experiments.worker JOB.json``.

The job file names the run function (``module:function``, default
``rant.analysis.mission:run_mission``), the base config file and the overrides; the function's
results dict is written to the job's ``result`` path. A failure exits non-zero with the
traceback on stderr, which the runner keeps as the run's error.
"""

from __future__ import annotations

import importlib
import json
import signal
import sys
from pathlib import Path
from typing import Any

from rant.core.config import load_config
from rant.core.files import write_json_atomic
from rant.net.lifecycle import install_signal_handlers

DEFAULT_RUN_FN = "rant.analysis.mission:run_mission"


def resolve(spec: str) -> Any:
    """Import ``module:attr`` and return the attribute."""
    module, _, attr = spec.partition(":")
    if not attr:
        raise ValueError(f"run function '{spec}' must look like module:function")
    return getattr(importlib.import_module(module), attr)


def main(argv: list[str] | None = None) -> int:
    """Run the job described by the JSON file ``argv[0]``; 0 on success."""
    args = sys.argv[1:] if argv is None else argv
    # SIGTERM (the runner's timeout) becomes Ctrl-C, so the mission stops its children.
    install_signal_handlers((signal.SIGTERM,))
    job = json.loads(Path(args[0]).read_text(encoding="utf-8"))
    cfg = load_config(job.get("config") or None, job["overrides"])
    results = resolve(job.get("run_fn") or DEFAULT_RUN_FN)(cfg, quiet=True)
    write_json_atomic(Path(job["result"]), results, indent=None, sort_keys=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
