"""PF cost per control tick (predict, update, resample when needed, estimate), numpy steps
and compiled steps (agent.pfkernel, same bits), and the resampler against filterpy's, at 150
and 1000 particles. Run: python -m benchmarks.bench_pf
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


def per_tick_us(particles: int, ticks: int, seed: int, compiled: bool) -> float:
    """Mean wall time of one PF tick (us), GPS every 8 ticks as in the default world."""
    cfg = load_config()
    params = dataclasses.replace(cfg.agent.pf, particles=particles)
    rng = np.random.default_rng(seed)
    pf = ParticleFilter(params, rng, compiled=compiled)
    pf.initialise((0.0, 0.0), 0.0)
    for k in range(20):  # compile (or load from the cache) every specialisation first
        pf.step(0.0096, 0.0, (0.0, 0.0096 * k) if k % 8 == 0 else None, 0.0)
    pf = ParticleFilter(params, np.random.default_rng(seed), compiled=compiled)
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
    import numba  # noqa: F401 - the compiled steps are offered only where numba is loaded

    print(f"{'particles':>9} {'numpy us/tick':>14} {'compiled us/tick':>17} {'resample us':>12} "
          f"{'filterpy us':>12} {'speed-up':>9}")
    for n in (150, 1000):
        plain = per_tick_us(n, args.ticks, args.seed, compiled=False)
        fast = per_tick_us(n, args.ticks, args.seed, compiled=True)
        ours, theirs = resample_us(n, 500, args.seed)
        print(f"{n:>9} {plain:>14.1f} {fast:>17.1f} {ours:>12.1f} {theirs:>12.1f} "
              f"{theirs / ours:>8.1f}x")


if __name__ == "__main__":
    main()
