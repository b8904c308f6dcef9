"""Atomic file writes: write a sibling ``<name>.tmp``, then rename it over the target.

A reader (the launcher, the evaluator, a resumed supervisor) sees the old file or the
whole new one, never half of one, even if the writer is killed mid-write: a rename within
one folder is atomic on POSIX.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any


def write_atomic(path: Path, data: bytes | str) -> Path:
    """Write ``data`` (text as UTF-8, no newline translation) to ``path`` atomically."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
        tmp.replace(path)
    except OSError:  # a full disk or a folder gone: leave no half-written sibling behind
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def write_json_atomic(path: Path, data: Any, *, indent: int | None = 1, sort_keys: bool = True,
                      allow_nan: bool = True) -> Path:
    """Write ``data`` as JSON to ``path`` atomically (keyword arguments as ``json.dumps``)."""
    return write_atomic(path, json.dumps(data, indent=indent, sort_keys=sort_keys,
                                         allow_nan=allow_nan))
