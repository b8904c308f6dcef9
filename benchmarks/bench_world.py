"""World cost per control tick (physics + sensors) for 5, 20 and 50 robots, one core.

Robots wander with seeded random wheel speeds from the spawn area, so the ticks measured
mix open ground, walls, obstacles and neighbours as a mission does. Prints ms per tick for
``step()`` (physics) and ``sense()`` (encoders, compass, GPS, IR), their sum (wall clock),
the ratio to the first size, the process CPU time per tick (less sensitive to other load
on the machine), and for comparison the cost of the plain per-ray pymunk IR cast.

    python benchmarks/bench_world.py [--ticks 2000] [--robots 5 20 50] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rant.core.config import load_config, with_overrides
from world.sim import WorldSim

WARMUP_TICKS = 100  # ticks before timing: robots leave their spawn rows
REFERENCE_CASTS = 50  # per-ray pymunk casts timed for comparison (they are slow)
COMMAND_PERIOD = 25  # ticks between new random wheel commands (0.8 s, as the FSM's turns)


def bench(robots: int, ticks: int, seed: int) -> dict[str, float]:
    """Time ``ticks`` ticks of a wandering swarm; ms per tick by part."""
    cfg = with_overrides(load_config(), [f"run.robots={robots}"])
    sim = WorldSim(cfg, seed)
    rng = np.random.default_rng(seed)
    top = sim.drive.max_wheel

    def command() -> None:
        for i in range(robots):
            sim.set_wheels(i, *rng.uniform(0.2 * top, top, size=2))

    for t in range(WARMUP_TICKS):
        if t % COMMAND_PERIOD == 0:
            command()
        sim.step()
        sim.sense(t)
    t_step = t_sense = 0.0
    clock = time.perf_counter
    cpu0 = time.process_time()
    for t in range(WARMUP_TICKS, WARMUP_TICKS + ticks):
        if t % COMMAND_PERIOD == 0:
            command()
        a = clock()
        sim.step()
        b = clock()
        sim.sense(t)
        t_sense += clock() - b
        t_step += b - a
    cpu = time.process_time() - cpu0
    a = clock()
    for _ in range(REFERENCE_CASTS):
        sim.ray_distances(reference=True)
    t_ref = (clock() - a) / REFERENCE_CASTS
    return {"robots": robots, "step_ms": 1e3 * t_step / ticks,
            "sense_ms": 1e3 * t_sense / ticks, "tick_ms": 1e3 * (t_step + t_sense) / ticks,
            "cpu_tick_ms": 1e3 * cpu / ticks,
            "reference_ir_ms": 1e3 * t_ref}


def main() -> None:
    """Run the table and print it (and optionally write it as JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--robots", type=int, nargs="+", default=[5, 20, 50])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    rows = [bench(n, args.ticks, args.seed) for n in args.robots]
    base = rows[0]["tick_ms"]
    print(f"{'robots':>6} {'step ms':>8} {'sense ms':>9} {'tick ms':>8} {'x first':>8} "
          f"{'cpu ms':>7} {'pymunk IR ms':>13}")
    for r in rows:
        r["ratio"] = r["tick_ms"] / base
        print(f"{r['robots']:>6} {r['step_ms']:>8.3f} {r['sense_ms']:>9.3f} {r['tick_ms']:>8.3f} "
              f"{r['ratio']:>8.2f} {r['cpu_tick_ms']:>7.3f} {r['reference_ir_ms']:>13.3f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
