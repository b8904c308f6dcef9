"""Crash-safe record of the true trajectories: appended every tick, turned into npz at the end.

If the world process is killed, the journal on disk still holds every finished tick, and
:func:`recover` turns it into the ``trajectories_true.npz`` the evaluator reads.
Layout: an int64 robot count N, then per tick one int64 tick and 3*N float64 (x, y, theta
of every robot; NaN for a robot not in the run).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from rant.core.files import write_atomic

JOURNAL = "trajectories_true.journal"
NPZ = "trajectories_true.npz"


class TruthJournal:
    """Append-only journal of true poses, one record per tick."""

    def __init__(self, path: Path, robots: int) -> None:
        self.path = path
        self.robots = robots
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self.fd, np.int64(robots).tobytes())

    def append(self, tick: int, poses: np.ndarray) -> None:
        """Write tick ``tick``'s poses, shape (3, N); one write so a record is whole or absent."""
        os.write(self.fd, np.int64(tick).tobytes() + np.ascontiguousarray(poses, "<f8").tobytes())

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def has_ticks(run_dir: Path) -> bool:
    """True once the world journaled a tick in ``run_dir`` (a record after the header): the
    run is going, whatever a watcher has heard of it yet."""
    try:
        return (run_dir / JOURNAL).stat().st_size > 8  # the header: the robot count, int64
    except OSError:
        return False


def read(path: Path) -> dict[str, np.ndarray]:
    """The journal as arrays ``ticks`` (T,), ``x y theta`` (N, T); a torn last record is cut."""
    raw = path.read_bytes()
    if len(raw) < 8:  # cut inside its header (killed before its first write): no ticks
        return {"ticks": np.zeros(0, np.int64), **{k: np.zeros((0, 0)) for k in ("x", "y",
                                                                                 "theta")}}
    n = int(np.frombuffer(raw[:8], "<i8")[0])
    rec = 8 + 24 * n
    count = (len(raw) - 8) // rec
    body = np.frombuffer(raw[8:8 + count * rec], dtype=np.uint8).reshape(count, rec)
    ticks = body[:, :8].copy().view("<i8").ravel()
    poses = body[:, 8:].copy().view("<f8").reshape(count, 3, n)
    return {"ticks": ticks, "x": poses[:, 0, :].T.copy(), "y": poses[:, 1, :].T.copy(),
            "theta": poses[:, 2, :].T.copy()}


def write_npz(run_dir: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``trajectories_true.npz`` atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # stub: ** may hit allow_pickle
    return write_atomic(run_dir / NPZ, buf.getvalue())


def recover(run_dir: Path) -> bool:
    """If the world died before writing the npz, rebuild it from the journal; True if done."""
    journal = run_dir / JOURNAL
    if (run_dir / NPZ).exists() or not journal.exists():
        return False
    write_npz(run_dir, read(journal))
    return True
