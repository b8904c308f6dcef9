"""PF cost per control tick (predict, update, resample when needed, estimate) and the
resampler against filterpy's, at 150 and 1000 particles. Run: python benchmarks/bench_pf.py
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from filterpy.monte_carlo import systematic_resample as filterpy_systematic

from agent.pf import ParticleFilter
from agent.resample import systematic_resample
from rant.core.config import load_config


def per_tick_us(particles: int, ticks: int, seed: int) -> float:
    """Mean wall time of one PF tick (us), GPS every 8 ticks as in the default world."""
    cfg = load_config()
    params = dataclasses.replace(cfg.agent.pf, particles=particles)
    rng = np.random.default_rng(seed)
    pf = ParticleFilter(params, rng)
    pf.initialise((0.0, 0.0), 0.0)
    noise = np.random.default_rng(seed + 1)
    y = 0.0
    t0 = time.perf_counter()
    for k in range(ticks):
        y += 0.0096
        gps = (0.02 * noise.standard_normal(), y + 0.02 * noise.standard_normal()) \
            if k % 8 == 0 else None
        pf.step(0.0096, 0.0, gps, 0.05 * noise.standard_normal())
    return (time.perf_counter() - t0) / ticks * 1e6


def resample_us(particles: int, reps: int, seed: int) -> tuple[float, float]:
    """(ours, filterpy's) mean resampling time in us; filterpy seeded through the global RNG."""
    rng = np.random.default_rng(seed)
    w = rng.random(particles)
    w /= w.sum()
    t0 = time.perf_counter()
    for _ in range(reps):
        systematic_resample(w, rng)
    ours = (time.perf_counter() - t0) / reps * 1e6
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        t0 = time.perf_counter()
        for _ in range(reps):
            filterpy_systematic(w)
        theirs = (time.perf_counter() - t0) / reps * 1e6
    finally:
        np.random.set_state(saved)
    return ours, theirs


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"{'particles':>9} {'PF us/tick':>11} {'resample us':>12} {'filterpy us':>12} "
          f"{'speed-up':>9}")
    for n in (150, 1000):
        tick = per_tick_us(n, args.ticks, args.seed)
        ours, theirs = resample_us(n, 500, args.seed)
        print(f"{n:>9} {tick:>11.1f} {ours:>12.1f} {theirs:>12.1f} {theirs / ours:>8.1f}x")


if __name__ == "__main__":
    main()
