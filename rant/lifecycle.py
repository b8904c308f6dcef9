"""Process lifecycle: SIGTERM behaves like Ctrl-C so every process writes its outputs."""

from __future__ import annotations

import signal
import types
from pathlib import Path

from rant.config import Config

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
