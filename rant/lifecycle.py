"""Process lifecycle: SIGTERM behaves like Ctrl-C so every process writes its outputs."""

from __future__ import annotations

import gc
import signal
import types
from pathlib import Path

from rant.config import Config
from rant.radio import mark_loop_start

DEFAULT_RUN_ID = "default"


def install_signal_handlers() -> None:
    """Turn SIGTERM (and SIGINT) into KeyboardInterrupt in the main thread."""

    def handler(signum: int, frame: types.FrameType | None) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def run_id(cfg: Config) -> str:
    """The run id, or the default one for a process started by hand without one."""
    return cfg.run.run_id or DEFAULT_RUN_ID


def run_dir(cfg: Config) -> Path:
    """The run folder (created)."""
    path = Path(cfg.run.out) if cfg.run.out else Path("runs") / run_id(cfg)
    path.mkdir(parents=True, exist_ok=True)
    return path


def begin_loop() -> None:
    """The tick loop starts (later calls are no-ops): freeze the start-up heap, mark CPU.

    Imports leave 30,000 (agents) to 120,000 (world, with numba) long-lived objects that
    every full garbage collection would scan again; frozen, the collector skips them
    (it cost the world 0.1 ms a tick). The CPU mark lets benchmarks leave start-up out.
    """
    if not _began:
        _began.append(True)
        gc.collect()
        gc.freeze()
        mark_loop_start()


_began: list[bool] = []
