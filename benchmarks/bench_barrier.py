"""Bare lockstep barrier: ticks per second and per-tick barrier latency for 1, 5, 20 agents.

Every role is its own OS process running the real loops with trivial cores, so this is the
runtime's floor: Zenoh transport, msgpack, validation and the counted barrier.
Usage: python benchmarks/bench_barrier.py [--ticks 2000] [--agents 1,5,20] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from rant.core.config import load_config
from rant.net.topology import Topology

HERE = Path(__file__).resolve().parent


def run(agents: int, ticks: int, loss: float) -> dict[str, float]:
    """One bare run; returns ticks/s and barrier latency figures."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        cfg = load_config(overrides=[
            f"run.robots={agents}", f"run.duration_s={ticks * 0.032}",
            f'run.run_id="bench{agents}"', f'run.out="{out}"',
            f"weather.clear.radio_loss={loss}"])
        (out / "config.toml").write_text(cfg.to_toml())
        topo = Topology.loopback()
        base = [sys.executable, str(HERE / "barrier_roles.py")]
        conf = ["--config", str(out / "config.toml")]
        procs = [subprocess.Popen([*base, "world", *conf, "--listen", topo.world])]
        procs.append(subprocess.Popen([*base, "supervisor", *conf, "--listen", topo.supervisor,
                                       "--connect", topo.world]))
        for r in range(agents):
            procs.append(subprocess.Popen([*base, "agent", "--robot-id", str(r), *conf,
                                           "--connect", topo.world, "--connect",
                                           topo.supervisor]))
        for p in procs:
            p.wait(timeout=600)
        world = json.loads((out / "proc" / "world.json").read_text())
        sup = json.loads((out / "proc" / "supervisor.json").read_text())
        agent_cpu = [json.loads((out / "proc" / f"agent-{r}.json").read_text())["resources"]
                     ["cpu_s"] for r in range(agents)]
    timing = world["timing"]
    per_tick = 1e3 / world["ticks"]
    return {"agents": agents, "ticks": world["ticks"],
            "ticks_per_s": world["ticks"] / world["loop_wall_s"],
            "ms_per_tick": 1e3 * world["loop_wall_s"] / world["ticks"],
            "barrier_median_ms": timing["barrier"]["median_ms"],
            "barrier_p99_ms": timing["barrier"]["p99_ms"],
            "cpu_ms_per_tick": {"world": world["resources"]["cpu_s"] * per_tick,
                                "supervisor": sup["resources"]["cpu_s"] * per_tick,
                                "agent_mean": sum(agent_cpu) / agents * per_tick}}


def main() -> None:
    """Print the table (and optionally write JSON)."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--ticks", type=int, default=2000)
    p.add_argument("--agents", default="1,5,20")
    p.add_argument("--loss", type=float, default=0.0)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    rows = [run(int(n), a.ticks, a.loss) for n in a.agents.split(",")]
    print(f"{'agents':>6} {'ticks/s':>9} {'ms/tick':>8} {'barrier med ms':>15} "
          f"{'barrier p99 ms':>15} {'x real time':>12}  CPU ms/tick world/sup/agent")
    for r in rows:
        c = r["cpu_ms_per_tick"]
        print(f"{r['agents']:>6} {r['ticks_per_s']:>9.0f} {r['ms_per_tick']:>8.3f} "
              f"{r['barrier_median_ms']:>15.3f} {r['barrier_p99_ms']:>15.3f} "
              f"{r['ticks_per_s'] * 0.032:>12.1f}  {c['world']:.2f} / {c['supervisor']:.2f}"
              f" / {c['agent_mean']:.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
