"""Seeded random streams: one independent generator per (run seed, role, id, purpose).

Every random draw in RANT comes from a generator made here, so a run is a pure function
of its config and seed. Streams are keyed by name, not by creation order, so adding a new
stream never shifts the draws of the existing ones.
"""

from __future__ import annotations

import zlib

import numpy as np


def _key(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


def stream(seed: int, role: str, index: int = 0, purpose: str = "main") -> np.random.Generator:
    """Generator for ``role`` number ``index`` drawing for ``purpose``, from the run seed.

    Example: ``stream(seed, "agent", 3, "pf")`` is robot 3's particle-filter noise.
    """
    ss = np.random.SeedSequence(entropy=seed, spawn_key=(_key(role), index, _key(purpose)))
    return np.random.Generator(np.random.PCG64(ss))
