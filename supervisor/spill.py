"""Append-only logs of fixed-size records in a file of the run folder, so a long run's
telemetry and map snapshots do not grow the supervisor's memory.

Before, the supervisor kept every TELEMETRY (with its particles) and every map snapshot as
Python objects and put all of them into each checkpoint: its RSS grew by about 0.15 MiB
a simulated second at 20 robots in rain (109 -> 191 MiB from 369 s to 906 s), and a
checkpoint every 5 simulated seconds grew with the run (``docs/performance.md``, "Long
runs"). A :class:`RecordLog` writes each record to its
file as it comes (buffered); a checkpoint keeps only how many records there were, and a
resumed supervisor cuts the file back to that count before it replays the journal, which
appends the rest again through the same code. Without a path (tests, the compute floor)
the log lives in memory and a checkpoint carries the records themselves, as before.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import IO

import numpy as np

from rant.core.plain import StateError


class RecordLog:
    """Records of one numpy dtype, appended in order; read back whole at the end."""

    def __init__(self, path: Path | None, dtype: np.dtype | str) -> None:
        """``path``: the file (created, or emptied, at the first append); None: in memory."""
        self.path, self.dtype = path, np.dtype(dtype)
        self.n = 0
        self._f: IO[bytes] | None = None if path is not None else io.BytesIO()
        self._closed = False

    @property
    def spilled(self) -> bool:
        """True when the records go to a file (a checkpoint then keeps only their count)."""
        return self.path is not None

    def _file(self) -> IO[bytes]:
        if self._f is None:
            assert self.path is not None and not self._closed, "a closed RecordLog"
            self._f = self.path.open("w+b")  # a fresh run, or a resume with no checkpoint
        return self._f

    def append(self, records: np.ndarray) -> None:
        """Append ``records`` (an array of this log's dtype)."""
        data = np.ascontiguousarray(records, dtype=self.dtype)
        self._file().write(data.tobytes())
        self.n += data.shape[0]

    def array(self) -> np.ndarray:
        """Every record so far, in order (read from the file)."""
        f = self._file()
        f.flush()
        f.seek(0)
        out = np.frombuffer(f.read(self.n * self.dtype.itemsize), dtype=self.dtype)
        f.seek(0, io.SEEK_END)
        return out

    def count(self) -> int:
        """How many records there are, flushed to the file (what a checkpoint keeps)."""
        if self._f is not None:
            self._f.flush()
        return self.n

    def peek(self, n: int) -> np.ndarray:
        """The first ``n`` records in the file, changing nothing (a resume checks them
        before it cuts the file back); StateError if it holds fewer."""
        if self.path is None:
            data = self._file().getvalue()[:n * self.dtype.itemsize]  # type: ignore[attr-defined]
        elif self.path.exists():
            with self.path.open("rb") as f:
                data = f.read(n * self.dtype.itemsize)
        else:
            data = b""
        have = len(data) // self.dtype.itemsize
        if have < n:
            name = self.path.name if self.path else "log"
            raise StateError(f"{name} holds {have} records, the checkpoint counts {n}")
        return np.frombuffer(data, dtype=self.dtype)

    def truncate(self, n: int) -> None:
        """Keep only the first ``n`` records: a resume cuts the file back to its
        checkpoint; StateError if the file holds fewer."""
        if self._f is None:
            assert self.path is not None
            if not self.path.exists() and n > 0:
                raise StateError(f"{self.path.name}: missing, the checkpoint counts {n} records")
            self._f = self.path.open("r+b" if self.path.exists() else "w+b")
        self._f.flush()
        have = self._f.seek(0, io.SEEK_END) // self.dtype.itemsize
        if not 0 <= n <= have:
            raise StateError(f"{self.path.name if self.path else 'log'}: holds {have} "
                             f"records, the checkpoint counts {n}")
        self._f.truncate(n * self.dtype.itemsize)
        self._f.seek(0, io.SEEK_END)
        self.n = n

    def close(self) -> None:
        """Close the file (the records stay there)."""
        if self._f is not None and self.path is not None:
            self._f.close()
            self._f, self._closed = None, True
