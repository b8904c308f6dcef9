"""Supervisor crash recovery files (supervisor/checkpoint.py): journal records survive
whole or not at all, a torn last record is cut, snapshots are atomic."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from supervisor.checkpoint import (
    JOURNAL,
    KIND_DONE,
    KIND_TICK,
    KIND_UP,
    Journal,
    recover,
)

Rec = tuple[int, int, bytes]  # kind, tick, payload
records = st.lists(st.tuples(st.sampled_from([KIND_TICK, KIND_UP, KIND_DONE]),
                             st.integers(-1, 2**40), st.binary(max_size=64)), max_size=30)


def _write(run_dir: Path, recs: list[Rec]) -> list[int]:
    """Journal ``recs``, each written on its own (``flush``); the file size after each."""
    j = Journal(run_dir)
    ends = []
    for kind, tick, payload in recs:
        j.add(kind, payload, tick)
        j.flush()
        ends.append((run_dir / JOURNAL).stat().st_size)
    j.close()
    return ends


@settings(max_examples=60, deadline=None)
@given(recs=records)
def test_journal_round_trip(tmp_path_factory: pytest.TempPathFactory, recs: list[Rec]) -> None:
    """Every record comes back, in order, as (kind, tick, payload)."""
    run = tmp_path_factory.mktemp("run")
    _write(run, recs)
    assert recover(run).records == recs


@settings(max_examples=60, deadline=None)
@given(recs=records.filter(bool), data=st.data())
def test_a_journal_cut_anywhere_recovers_every_whole_record_before_the_cut(
        tmp_path_factory: pytest.TempPathFactory, recs: list[Rec], data: st.DataObject) -> None:
    """A crash mid-write leaves a prefix of the file: exactly the records that end at or
    before the cut are recovered, and nothing of the torn one."""
    run = tmp_path_factory.mktemp("run")
    ends = _write(run, recs)
    path = run / JOURNAL
    raw = path.read_bytes()
    cut = data.draw(st.integers(0, len(raw)), label="cut")
    path.write_bytes(raw[:cut])
    whole = sum(1 for e in ends if e <= cut)
    assert recover(run).records == recs[:whole]


def test_every_cut_inside_the_last_record_keeps_all_the_others(tmp_path: Path) -> None:
    """Cutting the last record at each of its bytes (header and payload) keeps the rest."""
    recs = [(KIND_TICK, -1, b"tick 5"), (KIND_UP, -1, b"sample"), (KIND_DONE, 5, b"\x00" * 8),
            (KIND_TICK, -1, b"a tick with its commands, of some length")]
    ends = _write(tmp_path, recs)
    raw = (tmp_path / JOURNAL).read_bytes()
    for cut in range(ends[-2], ends[-1]):
        (tmp_path / JOURNAL).write_bytes(raw[:cut])
        assert recover(tmp_path).records == recs[:-1], cut


def test_restart_empties_and_append_continues(tmp_path: Path) -> None:
    """restart() (after a snapshot) empties the journal; a resumed process appends."""
    j = Journal(tmp_path)
    j.add(KIND_TICK, b"old")
    j.restart()
    j.add(KIND_TICK, b"new", 7)
    j.close()
    j.close()  # idempotent
    again = Journal(tmp_path, append=True)
    again.add(KIND_DONE, b"", 7)
    again.close()
    assert recover(tmp_path).records == [(KIND_TICK, 7, b"new"), (KIND_DONE, 7, b"")]
    Journal(tmp_path).close()  # a fresh (not resumed) supervisor starts empty
    assert recover(tmp_path).records == []
