"""Crash recovery of the supervisor: a periodic snapshot plus a journal of what it received.

Every clock and radio payload the supervisor accepts is appended to the journal before it
is used, and a DONE record follows each finished tick. Every few simulated seconds the
whole state (the judge's ``state()``, the radio stream, counters) is written atomically and
the journal restarts. A restarted supervisor loads the snapshot and replays the journal
through the same code, so every confirmed sample survives and the replay draws the same
random numbers.

The snapshot holds data only (:mod:`rant.core.plain`: one ``.npz`` of arrays plus a
msgpack document, read with no pickle), and loading it checks every item, so a run folder
someone else can write to never becomes code execution: a tampered file is refused with
an error naming the bad item. A pickled snapshot of an older RANT is refused too.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rant.core.contract import Judge
from rant.core.plain import Reader, State, StateError, dumps, loads

SNAPSHOT = "supervisor_checkpoint.npz"
LEGACY_SNAPSHOT = "supervisor_checkpoint.pkl"  # older RANT pickled it: never loaded
JOURNAL = "supervisor_journal.bin"
KIND = "rant-supervisor-checkpoint"
VERSION = 1  # of the snapshot's layout; another version is refused

# Kind 2 was a lone WHEEL_CMD; commands now come inside the world's TICK (KIND_TICK).
KIND_TICK, KIND_UP, KIND_DONE = 1, 3, 4
_HEAD = struct.Struct("<BIq")  # kind, payload length, tick (DONE) or -1
_COUNTS = ("sent", "dropped", "invalid", "lost_in_transit")  # rant.net.radio.Counters ints
_DIGEST_BYTES = 16  # Counters.digest, a blake2b-128 hash chain


class CheckpointError(StateError):
    """The snapshot on disk cannot be used; the message names the file and the bad item."""


@dataclass
class Recovered:
    """What a restart finds on disk: the last snapshot and the journal after it.

    ``state`` is the checked envelope of :func:`load_snapshot`; its ``judge`` item is
    checked when :meth:`restore_judge` hands it to the judge.
    """

    state: dict[str, Any] | None
    records: list[tuple[int, int, bytes]] = field(default_factory=list)  # kind, tick, payload
    path: Path | None = None  # the snapshot's file

    def restore_judge(self, judge: Judge) -> None:
        """``judge.restore`` the snapshot's judge state; CheckpointError naming the file."""
        if self.state is None:
            return
        try:
            judge.restore(self.state["judge"])
        except StateError as exc:
            raise CheckpointError(f"cannot resume from {self.path}: {exc}") from None


class Journal:
    """Append-only record of accepted payloads and finished ticks.

    Records are kept in memory until :meth:`flush`, which the supervisor calls before it
    uses any of them (at the start of each ``advance``, and after each DONE record): what
    a crash can lose is then only what was received and not yet used, as before, at one
    write per batch instead of one per record (about 7 a tick at 5 robots).
    """

    def __init__(self, run_dir: Path, append: bool = False) -> None:
        self.path = run_dir / JOURNAL
        flags = os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC)
        self.fd = os.open(self.path, flags, 0o644)
        self.pending: list[bytes] = []

    def add(self, kind: int, payload: bytes = b"", tick: int = -1) -> None:
        """Queue one record; :meth:`flush` writes it (whole or absent after a crash)."""
        self.pending += (_HEAD.pack(kind, len(payload), tick), payload)

    def flush(self) -> None:
        """Write the queued records in a single write."""
        if self.pending and self.fd >= 0:
            os.write(self.fd, b"".join(self.pending))
        self.pending.clear()

    def restart(self) -> None:
        """Empty the journal (right after a snapshot made its contents redundant)."""
        self.flush()
        os.ftruncate(self.fd, 0)
        os.lseek(self.fd, 0, os.SEEK_SET)

    def close(self) -> None:
        """Write what is queued and close the file (idempotent)."""
        if self.fd >= 0:
            self.flush()
            os.close(self.fd)
            self.fd = -1


def save_snapshot(run_dir: Path, state: dict[str, Any]) -> None:
    """Write ``state`` (SupervisorProcess.snapshot: plain data only) atomically (tmp + rename).

    Keys: ``tick``, ``invalid`` (ints), ``counters`` (the Counters fields), ``radio_rng``
    (a PCG64 state), ``judge`` (the judge's ``state()``), ``timeline`` (the map snapshots
    so far, supervisor.timeline).
    """
    data = dumps({"kind": KIND, "version": VERSION, **state})
    tmp = run_dir / (SNAPSHOT + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(run_dir / SNAPSHOT)


def load_snapshot(path: Path) -> State:
    """The snapshot at ``path``, every item of the envelope checked (the judge's part is
    checked by its ``restore``); CheckpointError naming the file otherwise."""
    try:
        r = Reader(loads(path.read_bytes(), "checkpoint"), "checkpoint")
        r.keys(("kind", "version", "tick", "invalid", "counters", "radio_rng", "judge",
                "timeline"))
        r.string("kind", (KIND,))
        r.integer("version", VERSION, VERSION)
        c = r.child("counters")
        c.keys((*_COUNTS, "digest"))
        counters: dict[str, Any] = {k: c.integer(k, 0) for k in _COUNTS}
        counters["digest"] = c.raw("digest", _DIGEST_BYTES)
        r.child("judge")
        return {"tick": r.integer("tick", 0), "invalid": r.integer("invalid", 0),
                "counters": counters, "radio_rng": r.generator("radio_rng"),
                "judge": r.tree["judge"], "timeline": _timeline(r.child("timeline"))}
    except StateError as exc:
        raise CheckpointError(f"cannot resume from {path}: {exc}") from None


def _timeline(r: Reader) -> dict[str, Any]:
    """The map snapshots so far (supervisor.timeline): ticks (K,) and K maps of each kind,
    or the ticks alone when the maps are in the run folder's file (supervisor.spill)."""
    if "P" not in r.tree:
        r.keys(("ticks",))
        return {"ticks": r.array("ticks", "i", (None,))}
    r.keys(("ticks", "P", "V", "B", "C"))
    out: dict[str, Any] = {"ticks": r.array("ticks", "i", (None,))}
    for key, kind in (("P", "f"), ("V", "b"), ("B", "b"), ("C", "i")):
        out[key] = r.array(key, kind, (len(out["ticks"]), None, None))
    return out


def recover(run_dir: Path) -> Recovered:
    """The snapshot (None if none) and the journal's whole records, in order."""
    legacy = run_dir / LEGACY_SNAPSHOT
    if legacy.exists():
        raise CheckpointError(
            f"cannot resume from {legacy}: a pickled checkpoint of an older RANT; pickles "
            f"are never loaded (unpickling can run code). This run cannot be resumed.")
    snap = run_dir / SNAPSHOT
    state = load_snapshot(snap) if snap.exists() else None
    out = Recovered(state, path=snap)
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
