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
