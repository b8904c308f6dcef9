"""What a robot's mind costs: microseconds of ``Brain.step`` per tick per robot, in the floor.

The minds are driven by the compute floor (``rant.testing.floor``: the real world, the
real referee, the runtime's tick order and radio), so every robot sees what it would see
in a run: GPS every 8 ticks, samples answered, BLOB, RECOVER and unstuck as they come. Each
repeat is a fresh mission on the same seed; the table gives every repeat and the median.
``--profile`` prints the functions under ``Brain.step`` by own time (cProfile) instead.

Usage: python -m benchmarks.bench_mind [--robots 5] [--seconds 60] [--repeats 5]
       [--particles 150] [--weather clear] [--profile] [--json FILE]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import statistics
import time
from pathlib import Path

from rant.core.config import Config, load_config
from rant.testing.floor import Floor


def mission(a: argparse.Namespace) -> Config:
    """The benchmark's mission: never stops early on the hotspots."""
    return load_config(overrides=[
        f"run.robots={a.robots}", f"run.duration_s={a.seconds}", f"run.seed={a.seed}",
        f'run.weather="{a.weather}"', f"agent.pf.particles={a.particles}",
        "supervisor.hotspots_to_stop=1000"])


def once(cfg: Config) -> dict[str, float]:
    """One floor mission; mind us per tick per robot and the floor's ms per tick."""
    res = Floor(cfg).run()
    return {"mind_us": res.split_ms()["mind_per_robot_us"], "floor_ms": res.ms_per_tick,
            "ticks": res.ticks}


def profile(cfg: Config, top: int) -> None:
    """cProfile of the minds only (the world and referee run unprofiled)."""
    floor = Floor(cfg)
    prof = cProfile.Profile()
    for mind in floor.minds:
        step = mind.step

        def wrapped(*args, _step=step):  # type: ignore[no-untyped-def]
            prof.enable()
            try:
                return _step(*args)
            finally:
                prof.disable()

        mind.step = wrapped  # type: ignore[method-assign]
    floor.run()
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main() -> None:
    """Print the table (and optionally write JSON)."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", type=int, default=5)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--particles", type=int, default=150)
    p.add_argument("--weather", default="clear")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--profile", action="store_true")
    p.add_argument("--top", type=int, default=30)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    cfg = mission(a)
    if a.profile:
        profile(cfg, a.top)
        return
    print(f"# {platform.node()} {platform.machine()} python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, {a.robots} robots, {a.particles} particles, "
          f"{a.weather}, {a.seconds:g} s, seed {a.seed}, load average "
          f"{os.getloadavg()[0]:.2f}")
    runs = []
    for k in range(a.repeats):
        r = once(cfg)
        runs.append(r)
        print(f"repeat {k}: mind {r['mind_us']:7.1f} us/tick/robot, floor "
              f"{r['floor_ms']:.3f} ms/tick", flush=True)
    med = {key: statistics.median(r[key] for r in runs) for key in ("mind_us", "floor_ms")}
    low = {key: min(r[key] for r in runs) for key in ("mind_us", "floor_ms")}
    print(f"median: mind {med['mind_us']:.1f} us/tick/robot, floor {med['floor_ms']:.3f} "
          f"ms/tick (fastest repeat {low['mind_us']:.1f} us, {low['floor_ms']:.3f} ms)")
    if a.json:
        Path(a.json).write_text(json.dumps({"config": vars(a), "runs": runs, "median": med,
                                            "min": low}, indent=1))


if __name__ == "__main__":
    main()
