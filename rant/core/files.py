"""Atomic file writes: write a sibling ``<name>.tmp``, then rename it over the target.

A reader (the launcher, the evaluator, a resumed supervisor) sees the old file or the
whole new one, never half of one, even if the writer is killed mid-write: a rename within
one folder is atomic on POSIX.

:func:`npz_bytes` makes ``.npz`` archives that depend on the arrays alone (numpy's own
``savez`` stamps each member with the wall-clock time), so the same seed gives the same
bytes on any host and an agent's outputs sent over Zenoh can be compared byte for byte.
"""

from __future__ import annotations

import contextlib
import io
import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

NPZ_TIME = (1980, 1, 1, 0, 0, 0)  # the earliest time a zip member can carry: no clock in it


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


def npz_bytes(arrays: Mapping[str, Any], compress: bool = True) -> bytes:
    """``arrays`` as the bytes of an ``.npz`` (``np.load`` reads it), with no timestamp in it."""
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=NPZ_TIME)
            info.compress_type = method
            info.create_system = 3  # unix, whatever the writing host: bytes equal everywhere
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()
