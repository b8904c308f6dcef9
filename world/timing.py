"""Wall time of each phase of every world tick, for the benchmarks (never for control)."""

from __future__ import annotations

from array import array

import numpy as np


class TickTiming:
    """Phase durations of every tick: sense, publish, barrier, step."""

    PHASES = ("sense", "publish", "barrier", "step")

    def __init__(self) -> None:
        # Packed doubles, 8 bytes a value (a list of floats took 32): a long run keeps
        # four a tick (docs/performance.md, "Long runs").
        self.samples: dict[str, array[float]] = {p: array("d") for p in self.PHASES}

    def add(self, **phases: float) -> None:
        """Record one tick's phase durations (seconds)."""
        for name, value in phases.items():
            self.samples[name].append(value)

    def summary(self) -> dict[str, dict[str, float]]:
        """Median, p99 and mean of each phase in milliseconds."""
        out = {}
        for name, vals in self.samples.items():
            if vals:
                a = np.asarray(vals) * 1e3
                out[name] = {"median_ms": float(np.median(a)), "p99_ms":
                             float(np.percentile(a, 99)), "mean_ms": float(a.mean())}
        return out
