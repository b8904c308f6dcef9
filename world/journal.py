"""Crash-safe record of the true trajectories: appended every tick, turned into npz at the end.

If the world process is killed, the journal on disk still holds every finished tick, and
:func:`recover` turns it into the ``trajectories_true.npz`` the evaluator reads.
Layout: an int64 robot count N, then per tick one int64 tick and 3*N float64 (x, y, theta
of every robot; NaN for a robot not in the run).

Records are written into a shared memory map of the file, not with a ``write`` call each
tick: inside a run's tick that system call cost about 15 us (2.5 % of a one-process tick in
py-spy), and a store into a mapped page costs a copy. The pages are the file's page cache,
so a killed process leaves them on disk exactly as ``write`` would (neither survives a
machine crash: the journal never asked for ``fsync``). The file grows by ``CHUNK_TICKS``
records at a time, filled with ``0xFF`` bytes (tick -1), and each record's poses are stored
before its tick, so a record whose tick is not -1 is whole and the first -1 ends the
journal. The fill is written, not left sparse: a full disk fails at the growth with an
``OSError``, as a ``write`` would, not with a SIGBUS on a later store (on file systems that
overwrite in place; a copy-on-write one may still need a block then, docs/runtime.md).
``close`` truncates the unused tail, leaving the plain append-only layout.
"""

from __future__ import annotations

import mmap
import os
from pathlib import Path

import numpy as np

from rant.core.files import npz_bytes, write_atomic

JOURNAL = "trajectories_true.journal"
NPZ = "trajectories_true.npz"
HEADER_BYTES = 8  # the int64 robot count
CHUNK_TICKS = 4096  # records the file grows by at a time (131 s at the paper's 32-ms tick)
UNWRITTEN = -1  # the tick field of the fill: 8 bytes of 0xFF


def record_bytes(robots: int) -> int:
    """Bytes of one tick's record: its int64 tick and 3 * ``robots`` float64 poses."""
    return 8 + 24 * robots


class TruthJournal:
    """Append-only journal of true poses, one record per tick."""

    def __init__(self, path: Path, robots: int) -> None:
        self.path = path
        self.robots = robots
        self.record = record_bytes(robots)
        self.count = 0  # records written
        self.capacity = 0  # records the file and its map hold
        self._map: mmap.mmap | None = None
        self._ticks: np.ndarray | None = None  # (capacity,) int64 view of the tick fields
        self._poses: np.ndarray | None = None  # (capacity, 3, N) float64 view of the poses
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        # Only the header until the first tick: a watcher takes a longer file for a run going.
        os.write(self.fd, np.int64(robots).tobytes())

    def _grow(self) -> None:
        """Add ``CHUNK_TICKS`` unwritten records to the file and map it again."""
        self._unmap()
        at = HEADER_BYTES + self.capacity * self.record
        fill = memoryview(b"\xff" * (CHUNK_TICKS * self.record))
        while fill:  # a nearly full disk may take part of it: the rest then raises ENOSPC
            done = os.pwrite(self.fd, fill, at)
            fill, at = fill[done:], at + done
        self.capacity += CHUNK_TICKS
        self._map = mmap.mmap(self.fd, HEADER_BYTES + self.capacity * self.record)
        n, rec = self.robots, self.record
        self._ticks = np.ndarray((self.capacity,), "<i8", self._map, HEADER_BYTES, (rec,))
        self._poses = np.ndarray((self.capacity, 3, n), "<f8", self._map, HEADER_BYTES + 8,
                                 (rec, 8 * n, 8))

    def _unmap(self) -> None:
        self._ticks = self._poses = None  # the views hold the map's buffer: drop them first
        if self._map is not None:
            self._map.close()
            self._map = None

    def append(self, tick: int, poses: np.ndarray) -> None:
        """Write tick ``tick``'s poses, shape (3, N); the poses first, then the tick, so a
        record is whole or reads as absent."""
        if self.count == self.capacity:
            self._grow()
        assert self._poses is not None and self._ticks is not None
        self._poses[self.count] = poses
        self._ticks[self.count] = tick
        self.count += 1

    def close(self, cut_tail: bool = True) -> None:
        """Close the file (idempotent), first cutting its unwritten tail unless ``cut_tail``
        is False: a stale world leaves a folder that is another's now as it found it."""
        if self.fd >= 0:
            self._unmap()
            if cut_tail:
                os.ftruncate(self.fd, HEADER_BYTES + self.count * self.record)
            os.close(self.fd)
            self.fd = -1


def has_ticks(run_dir: Path) -> bool:
    """True once the world journaled a tick in ``run_dir`` (a whole first record): the run is
    going, whatever a watcher has heard of it yet."""
    try:
        with (run_dir / JOURNAL).open("rb") as f:
            f.seek(HEADER_BYTES)
            first = f.read(8)
    except OSError:
        return False
    return len(first) == 8 and int.from_bytes(first, "little", signed=True) != UNWRITTEN


def read(path: Path) -> dict[str, np.ndarray]:
    """The journal as arrays ``ticks`` (T,), ``x y theta`` (N, T): every whole record, up to a
    torn last one or the unwritten tail of a journal its world did not close."""
    raw = path.read_bytes()
    if len(raw) < HEADER_BYTES:  # cut inside its header (killed before its first write)
        return {"ticks": np.zeros(0, np.int64), **{k: np.zeros((0, 0)) for k in ("x", "y",
                                                                                 "theta")}}
    n = int(np.frombuffer(raw[:HEADER_BYTES], "<i8")[0])
    rec = record_bytes(n)
    count = (len(raw) - HEADER_BYTES) // rec
    body = np.frombuffer(raw[HEADER_BYTES:HEADER_BYTES + count * rec],
                         dtype=np.uint8).reshape(count, rec)
    ticks = body[:, :8].copy().view("<i8").ravel()
    unwritten = np.flatnonzero(ticks == UNWRITTEN)
    if unwritten.size:  # records are written in order: the first unwritten one ends it
        count = int(unwritten[0])
        body, ticks = body[:count], ticks[:count]
    poses = body[:, 8:].copy().view("<f8").reshape(count, 3, n)
    return {"ticks": ticks, "x": poses[:, 0, :].T.copy(), "y": poses[:, 1, :].T.copy(),
            "theta": poses[:, 2, :].T.copy()}


def write_npz(run_dir: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``trajectories_true.npz`` atomically, stored rather than deflated: true poses
    are float noise that zlib shrinks by about 12 % (2.40 -> 2.12 MB for a 600-s mission of
    five robots) for about 0.1 s of CPU a run."""
    return write_atomic(run_dir / NPZ, npz_bytes(arrays, compress=False))


def recover(run_dir: Path) -> bool:
    """If the world died before writing the npz, rebuild it from the journal; True if done."""
    journal = run_dir / JOURNAL
    if (run_dir / NPZ).exists() or not journal.exists():
        return False
    write_npz(run_dir, read(journal))
    return True
