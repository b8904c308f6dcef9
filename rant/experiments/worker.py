"""Subprocess entry for one experiment run: ``python -m rant.experiments.worker JOB.json``.

The job file names the run function (``module:function``, default
``rant.analysis.mission:run_mission``), the base config file and the overrides; the function's
results dict is written to the job's ``result`` path. A failure exits non-zero with the
traceback on stderr, which the runner keeps as the run's error.

The worker stops its mission when its parent dies (a Dask worker killed, the runner
SIGKILLed): it runs in its own session, so nothing else would tell it, and an orphaned
mission would hold a host's cores for a run nobody collects.
"""

from __future__ import annotations

import importlib
import json
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from rant.core.config import load_config
from rant.core.files import write_json_atomic
from rant.net.lifecycle import install_signal_handlers

DEFAULT_RUN_FN = "rant.analysis.mission:run_mission"
PARENT_POLL_S = 1.0  # s (wall): how often the worker checks that its parent still lives


def resolve(spec: str) -> Any:
    """Import ``module:attr`` and return the attribute."""
    module, _, attr = spec.partition(":")
    if not attr:
        raise ValueError(f"run function '{spec}' must look like module:function")
    return getattr(importlib.import_module(module), attr)


def _stop_with_parent(parent: int | None) -> None:
    """SIGTERM this process (so the mission stops its children) once its parent is gone.

    ``parent`` is the pid the job file names (the runner writes its own): read here, the
    parent could already be gone, as when a worker is killed while this one starts.
    """
    parent = parent or os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            threading.Event().wait(PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="rant-parent-watch", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    """Run the job described by the JSON file ``argv[0]``; 0 on success."""
    args = sys.argv[1:] if argv is None else argv
    # SIGTERM (the runner's timeout) becomes Ctrl-C, so the mission stops its children.
    install_signal_handlers((signal.SIGTERM,))
    job = json.loads(Path(args[0]).read_text(encoding="utf-8"))
    _stop_with_parent(job.get("parent_pid"))
    cfg = load_config(job.get("config") or None, job["overrides"], preset=job.get("preset"))
    results = resolve(job.get("run_fn") or DEFAULT_RUN_FN)(cfg, quiet=True)
    write_json_atomic(Path(job["result"]), results, indent=None, sort_keys=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
