"""The world's truth journal (world/journal.py): poses back bit for bit, a torn last
record cut, and the npz rebuilt after a crash."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from world.journal import JOURNAL, NPZ, TruthJournal, read, recover, write_npz

HEADER = 8  # bytes: the int64 robot count


def _journal(path: Path, robots: int, ticks: int, seed: int = 0) -> np.ndarray:
    """Write ``ticks`` records of random poses (robot 1 dead from tick 3); (T, 3, N) back."""
    rng = np.random.default_rng(seed)
    poses = rng.normal(0.0, 3.0, (ticks, 3, robots))
    if robots > 1:
        poses[3:, :, 1] = np.nan
    j = TruthJournal(path, robots)
    for t in range(ticks):
        j.append(t, poses[t])
    j.close()
    j.close()  # idempotent
    return poses


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


@settings(max_examples=40, deadline=None)
@given(robots=st.integers(1, 6), ticks=st.integers(0, 40))
def test_poses_come_back_bit_for_bit(tmp_path_factory: pytest.TempPathFactory, robots: int,
                                     ticks: int) -> None:
    """ticks (T,) and x, y, theta (N, T), NaN of dead robots included."""
    path = tmp_path_factory.mktemp("run") / JOURNAL
    poses = _journal(path, robots, ticks)
    got = read(path)
    assert _same(got["ticks"], np.arange(ticks))
    for axis, name in enumerate(("x", "y", "theta")):
        assert _same(got[name], poses[:, axis, :].T)


@settings(max_examples=60, deadline=None)
@given(robots=st.integers(1, 5), ticks=st.integers(1, 20), data=st.data())
def test_a_journal_cut_mid_record_recovers_every_whole_record_before_it(
        tmp_path_factory: pytest.TempPathFactory, robots: int, ticks: int,
        data: st.DataObject) -> None:
    """Killed mid-write: every tick whose record is complete is read, the torn one is not."""
    path = tmp_path_factory.mktemp("run") / JOURNAL
    poses = _journal(path, robots, ticks)
    raw = path.read_bytes()
    record = 8 + 24 * robots
    assert len(raw) == HEADER + ticks * record
    cut = data.draw(st.integers(HEADER, len(raw)), label="cut")
    path.write_bytes(raw[:cut])
    whole = (cut - HEADER) // record
    got = read(path)
    assert _same(got["ticks"], np.arange(whole))
    assert _same(got["x"], poses[:whole, 0, :].T)
    assert _same(got["theta"], poses[:whole, 2, :].T)


@pytest.mark.parametrize("cut", [0, 3, 7])
def test_a_journal_cut_inside_its_header_reads_as_no_ticks(tmp_path: Path, cut: int) -> None:
    """No whole record: no ticks, and no exception."""
    path = tmp_path / JOURNAL
    _journal(path, 2, 5)
    path.write_bytes(path.read_bytes()[:cut])
    assert read(path)["ticks"].size == 0


def test_recover_rebuilds_the_npz_only_when_the_world_did_not(tmp_path: Path) -> None:
    """After a crash (journal, no npz) recover writes the npz from the journal; with an npz
    already there, or no journal, it does nothing."""
    assert recover(tmp_path) is False  # nothing to recover from
    poses = _journal(tmp_path / JOURNAL, 3, 12)
    raw = (tmp_path / JOURNAL).read_bytes()
    (tmp_path / JOURNAL).write_bytes(raw[:-5])  # torn last record
    assert recover(tmp_path) is True
    with np.load(tmp_path / NPZ) as z:
        assert _same(z["ticks"], np.arange(11))
        assert _same(z["y"], poses[:11, 1, :].T)
    before = (tmp_path / NPZ).read_bytes()
    assert recover(tmp_path) is False  # the npz wins: a finished world wrote it
    assert (tmp_path / NPZ).read_bytes() == before


def test_write_npz_is_atomic(tmp_path: Path) -> None:
    """Only the final file is left; its arrays are the ones given."""
    arrays = {"ticks": np.arange(3), "x": np.ones((2, 3)), "y": np.zeros((2, 3)),
              "theta": np.full((2, 3), np.nan)}
    path = write_npz(tmp_path, arrays)
    assert [p.name for p in tmp_path.iterdir()] == [NPZ] and path == tmp_path / NPZ
    with np.load(path) as z:
        assert all(_same(z[k], v) for k, v in arrays.items())


KILLED_WRITER = """
import os, signal, sys
import numpy as np
import world.journal as wj
from pathlib import Path
wj.CHUNK_TICKS = int(sys.argv[3])
robots, ticks = 3, int(sys.argv[2])
poses = np.random.default_rng(5).normal(0.0, 3.0, (ticks, 3, robots))
j = wj.TruthJournal(Path(sys.argv[1]), robots)
for t in range(ticks):
    j.append(t, poses[t])
os.kill(os.getpid(), signal.SIGKILL)  # no close, no exit: the map's pages are all there is
"""


@pytest.mark.parametrize(("ticks", "chunk"), [(1, 4096), (10, 4), (12, 4), (3000, 4096)])
def test_a_killed_world_leaves_every_tick_it_journaled(tmp_path: Path, ticks: int,
                                                       chunk: int) -> None:
    """SIGKILL right after the last append, never closed: every tick reads back bit for bit,
    the unwritten tail of the last chunk (none, when the chunks are full) is not read."""
    import signal
    import subprocess
    import sys

    path = tmp_path / JOURNAL
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path), str(ticks),
                           str(chunk)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    poses = np.random.default_rng(5).normal(0.0, 3.0, (ticks, 3, 3))
    got = read(path)
    assert _same(got["ticks"], np.arange(ticks))
    for axis, name in enumerate(("x", "y", "theta")):
        assert _same(got[name], poses[:, axis, :].T)
    assert path.stat().st_size == HEADER + -(-ticks // chunk) * chunk * (8 + 24 * 3)


def test_a_record_whose_tick_was_not_stored_reads_as_absent(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Killed between a record's poses and its tick: that record and none before it is cut."""
    import world.journal as wj

    monkeypatch.setattr(wj, "CHUNK_TICKS", 8)
    path = tmp_path / JOURNAL
    j = TruthJournal(path, 2)
    poses = np.arange(5 * 6, dtype=float).reshape(5, 3, 2)
    for t in range(4):
        j.append(t, poses[t])
    assert j._poses is not None
    j._poses[4] = poses[4]  # the fifth record's poses, and no tick
    got = read(path)
    assert _same(got["ticks"], np.arange(4)) and _same(got["y"], poses[:4, 1, :].T)
    j.close()
    assert path.stat().st_size == HEADER + 4 * (8 + 24 * 2)  # the tail cut on close


def test_has_ticks_says_whether_a_whole_first_record_is_there(tmp_path: Path) -> None:
    """Not with the header alone (the world's token goes out then), yes after one append,
    closed or not; no folder or file: no."""
    from world.journal import has_ticks

    assert not has_ticks(tmp_path)
    j = TruthJournal(tmp_path / JOURNAL, 2)
    assert not has_ticks(tmp_path)
    assert (tmp_path / JOURNAL).stat().st_size == HEADER
    j.append(0, np.zeros((3, 2)))
    assert has_ticks(tmp_path)
    j.close()
    assert has_ticks(tmp_path)
    assert not has_ticks(tmp_path / "gone")


def test_a_stale_worlds_journal_is_left_as_it_was(tmp_path: Path) -> None:
    """abandon() (the run folder is another's now) closes the journal without cutting its
    unwritten tail: not a byte of the file changes; the ticks still read back."""
    from rant.core.config import load_config
    from world.truth import TruthRecorder

    class _Node:  # the recorder's publisher and matching flag, not a network
        def publisher(self, key: str) -> object:
            return object()

        def matching(self, pub: object) -> object:
            class _Off:
                matching = False
            return _Off()

    cfg = load_config(overrides=["run.robots=2"])
    rec = TruthRecorder(cfg, _Node(), "truth", 10)  # type: ignore[arg-type]
    rec.open_journal(tmp_path, 2)
    for t in range(3):
        rec.record(t, [0, 1], [(1.0 * t, 2.0, 0.5), (3.0, 4.0 * t, -0.5)])
    before = (tmp_path / JOURNAL).read_bytes()
    rec.abandon()
    assert (tmp_path / JOURNAL).read_bytes() == before
    assert _same(read(tmp_path / JOURNAL)["ticks"], np.arange(3))


def test_a_short_write_of_the_fill_is_finished_or_raises(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """pwrite may take part of the fill (a nearly full disk): the rest is written before the
    file is mapped, and an error on the rest surfaces as the OSError, never as a map past
    the end of the file."""
    import errno
    import os

    import world.journal as wj

    monkeypatch.setattr(wj, "CHUNK_TICKS", 5)
    real, calls = os.pwrite, []

    def short(fd: int, data: bytes | memoryview, offset: int) -> int:
        calls.append(len(data))
        return real(fd, bytes(data)[:7], offset)  # seven bytes at a time

    monkeypatch.setattr(wj.os, "pwrite", short)
    j = TruthJournal(tmp_path / JOURNAL, 1)
    for t in range(7):
        j.append(t, np.full((3, 1), float(t)))
    assert len(calls) > 2 and _same(read(tmp_path / JOURNAL)["ticks"], np.arange(7))
    j.close()

    def full(fd: int, data: bytes | memoryview, offset: int) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(wj.os, "pwrite", full)
    j = TruthJournal(tmp_path / "other", 1)
    with pytest.raises(OSError, match="No space"):
        j.append(0, np.zeros((3, 1)))
