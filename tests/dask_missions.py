"""Stand-ins for run_mission on Dask workers: one that takes its worker down once."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

from fake_missions import run as fake_run


def kill_worker_once(cfg: Any, quiet: bool = True) -> dict[str, Any]:
    """The first attempt of each seed SIGKILLs the Dask worker running it; later ones run.

    ``RANT_TEST_MARKERS`` names a folder where each first attempt leaves a marker.
    """
    marker = Path(os.environ["RANT_TEST_MARKERS"]) / f"seed{cfg.run.seed}"
    if not marker.exists():
        marker.write_text(str(os.getppid()), encoding="utf-8")
        os.kill(os.getppid(), signal.SIGKILL)  # the worker process that started this run
        threading.Event().wait()  # the worker module's parent watch stops us
    return fake_run(cfg, quiet)
