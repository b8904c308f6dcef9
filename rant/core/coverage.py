"""The paper's blob-vs-coverage encoding (Fig. 2), shared by the supervisor and the evaluator."""

from __future__ import annotations

import numpy as np


def coverage_mask(visited: np.ndarray, blob_mask: np.ndarray) -> np.ndarray:
    """Blob-vs-coverage mask, paper Fig. 2: -1 visited background, 1 hotspot, 2 covered
    hotspot, 0 other (unvisited background)."""
    v = np.asarray(visited, dtype=bool)
    b = np.asarray(blob_mask, dtype=bool)
    out = np.zeros(v.shape, dtype=np.int8)
    out[v & ~b] = -1
    out[b] = 1
    out[v & b] = 2
    return out
