"""rant.core.files: an atomic write leaves the old file or the whole new one, never half."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rant.core.files import write_atomic, write_json_atomic


def test_bytes_and_text_round_trip_without_newline_translation(tmp_path: Path) -> None:
    raw = bytes(range(256))
    assert write_atomic(tmp_path / "b.bin", raw).read_bytes() == raw
    text = "a,b\r\nä,\n"
    write_atomic(tmp_path / "t.csv", text)
    assert (tmp_path / "t.csv").read_bytes() == text.encode("utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin", "t.csv"]  # no .tmp left


def test_json_layout_follows_the_keywords(tmp_path: Path) -> None:
    data = {"b": 1, "a": [1.5, None]}
    write_json_atomic(tmp_path / "d.json", data)
    assert (tmp_path / "d.json").read_text() == json.dumps(data, indent=1, sort_keys=True)
    write_json_atomic(tmp_path / "c.json", data, indent=None, sort_keys=False)
    assert (tmp_path / "c.json").read_text() == '{"b": 1, "a": [1.5, null]}'


def test_nan_is_refused_when_asked_and_the_old_file_stays(tmp_path: Path) -> None:
    path = tmp_path / "results.json"
    write_json_atomic(path, {"v": 1}, allow_nan=False)
    with pytest.raises(ValueError):
        write_json_atomic(path, {"v": math.nan}, allow_nan=False)
    assert json.loads(path.read_text()) == {"v": 1}


def test_a_write_killed_halfway_leaves_the_old_file_whole(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "state.bin"
    write_atomic(path, b"old state")
    real = Path.write_bytes

    def torn(self: Path, data: bytes) -> int:
        real(self, data[: len(data) // 2])
        raise OSError("disk full")

    monkeypatch.setattr(Path, "write_bytes", torn)
    with pytest.raises(OSError):
        write_atomic(path, b"new state, longer than the old one")
    assert path.read_bytes() == b"old state"
