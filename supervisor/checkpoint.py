"""Crash recovery of the supervisor: a periodic snapshot plus a journal of what it received.

Every clock and radio payload the supervisor accepts is appended to the journal before it
is used, and a DONE record follows each finished tick. Every few simulated seconds the
whole state (referee, radio stream, counters) is pickled atomically and the journal
restarts. A restarted supervisor loads the snapshot and replays the journal through the
same code, so every confirmed sample survives and the replay draws the same random numbers.
"""

from __future__ import annotations

import os
import pickle
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rant.core.files import write_atomic

SNAPSHOT = "supervisor_checkpoint.pkl"
JOURNAL = "supervisor_journal.bin"

KIND_TICK, KIND_CMD, KIND_UP, KIND_DONE = 1, 2, 3, 4
_HEAD = struct.Struct("<BIq")  # kind, payload length, tick (DONE) or -1


@dataclass
class Recovered:
    """What a restart finds on disk: the last snapshot and the journal after it."""

    state: dict[str, Any] | None
    records: list[tuple[int, int, bytes]] = field(default_factory=list)  # kind, tick, payload


class Journal:
    """Append-only record of accepted payloads and finished ticks."""

    def __init__(self, run_dir: Path, append: bool = False) -> None:
        self.path = run_dir / JOURNAL
        flags = os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC)
        self.fd = os.open(self.path, flags, 0o644)

    def add(self, kind: int, payload: bytes = b"", tick: int = -1) -> None:
        """Append one record in a single write (whole or absent after a crash)."""
        os.write(self.fd, _HEAD.pack(kind, len(payload), tick) + payload)

    def restart(self) -> None:
        """Empty the journal (right after a snapshot made its contents redundant)."""
        os.ftruncate(self.fd, 0)
        os.lseek(self.fd, 0, os.SEEK_SET)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def save_snapshot(run_dir: Path, state: dict[str, Any]) -> None:
    """Pickle ``state`` atomically (tmp + rename)."""
    write_atomic(run_dir / SNAPSHOT, pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL))


def recover(run_dir: Path) -> Recovered:
    """The snapshot (None if none) and the journal's whole records, in order."""
    snap = run_dir / SNAPSHOT
    state = None
    if snap.exists():
        with open(snap, "rb") as fh:
            state = pickle.load(fh)  # our own file in our own run folder
    out = Recovered(state)
    path = run_dir / JOURNAL
    if not path.exists():
        return out
    raw = path.read_bytes()
    pos = 0
    while pos + _HEAD.size <= len(raw):
        kind, length, tick = _HEAD.unpack_from(raw, pos)
        end = pos + _HEAD.size + length
        if end > len(raw):
            break  # torn last record: the process died in the middle of it
        out.records.append((kind, tick, raw[pos + _HEAD.size:end]))
        pos = end
    return out
