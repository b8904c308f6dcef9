"""The real multi-process runtime in lockstep: speed, cost per process kind, and where a tick goes.

For each team size N it runs a full mission (world, supervisor, agents as OS processes,
sensors and filter as the paper's, clear weather) and prints the real-time factor (sim
seconds per wall second of the tick loop), wall ms per tick, CPU ms per tick (counted from
each process's first tick, so start-up is left out) and peak RSS per process kind, and
the split of a tick's wall time: the world's own phases (sense, step, publish), the
agents' mind (mean per agent, and for the slowest host), the supervisor's referee, and the
rest of the barrier wait (transport and scheduling).

Usage: python benchmarks/bench_runtime.py [--robots 1,5,20,50,100] [--per-process 1]
       [--seconds 1:60,5:60,20:30,50:20,100:10] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from rant.analysis.mission import run_mission
from rant.core.config import load_config
from rant.launch.launcher import resolve

DEFAULT_SECONDS = {1: 60.0, 5: 60.0, 20: 30.0, 50: 20.0, 100: 10.0}


def _proc(out: Path) -> dict[str, list[dict[str, Any]]]:
    kinds: dict[str, list[dict[str, Any]]] = {"world": [], "supervisor": [], "agent": []}
    for path in sorted((out / "proc").glob("*.json")):
        data = json.loads(path.read_text())
        kinds[data["role"]].append(data)
    return kinds


def run(robots: int, seconds: float, per_process: int, seed: int) -> dict[str, Any]:
    """One mission; returns the figures of one table row."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = resolve(load_config(overrides=[
            f"run.robots={robots}", f"run.duration_s={seconds}", f"run.seed={seed}",
            f'run.out="{tmp}"', f"run.agents_per_process={per_process}",
            # Benchmarks measure the tick loop: never stop early on the hotspots.
            "supervisor.hotspots_to_stop=1000", "clock.startup_timeout_s=600"]))
        t0 = time.monotonic()
        res = run_mission(cfg, quiet=True)
        wall_total = time.monotonic() - t0
        kinds = _proc(Path(tmp))
    world = kinds["world"][0]
    ticks = world["ticks"]
    loop = world["loop_wall_s"]
    per_tick = 1e3 / ticks
    timing = {k: v["mean_ms"] for k, v in world["timing"].items()}
    agents = kinds["agent"]
    mind_ms = sum(a["mind_s"] for a in agents) / len(agents) * per_tick
    hosts = max(1, -(-robots // per_process))
    host_mind_ms = mind_ms * min(per_process, robots)
    judge_ms = kinds["supervisor"][0]["judge_s"] * per_tick
    wall_ms = 1e3 * loop / ticks

    def cpu(kind: str) -> float:
        rows = kinds[kind]
        return sum(r["resources"]["loop_cpu_s"] for r in rows) / len(rows) * per_tick

    # Robots sharing a process each report that whole process's resources: count each
    # host once.
    hosts_cpu = {tuple(a.get("hosted_with") or [a["robot"]]): a["resources"]["loop_cpu_s"]
                 for a in agents}
    host_cpu_ms = sum(hosts_cpu.values()) / len(hosts_cpu) * per_tick

    def rss(kind: str) -> float:
        return max(r["resources"]["peak_rss_mib"] for r in kinds[kind])

    return {
        "robots": robots, "agents_per_process": per_process, "agent_processes": hosts,
        "ticks": ticks, "sim_s": res["sim_time_s"], "wall_total_s": wall_total,
        "rtf": res["sim_time_s"] / loop, "ms_per_tick": wall_ms,
        "cpu_ms_per_tick": {"world": cpu("world"), "supervisor": cpu("supervisor"),
                            "agent_host": host_cpu_ms,
                            "all": cpu("world") + cpu("supervisor")
                            + sum(hosts_cpu.values()) * per_tick},
        "peak_rss_mib": {"world": rss("world"), "supervisor": rss("supervisor"),
                         "agent": rss("agent")},
        "split_ms": {"world_sense": timing["sense"], "world_step": timing["step"],
                     "world_publish": timing["publish"], "barrier_wait": timing["barrier"],
                     "agent_mind_mean": mind_ms, "agent_mind_per_host": host_mind_ms,
                     "supervisor_referee": judge_ms},
    }


def main() -> None:
    """Print the table (and optionally write JSON)."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", default="1,5,20,50,100")
    p.add_argument("--per-process", type=int, default=1, help="run.agents_per_process")
    p.add_argument("--seconds", default="", help="N:sim_seconds,... (defaults per N)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    secs = dict(DEFAULT_SECONDS)
    for item in filter(None, a.seconds.split(",")):
        n, s = item.split(":")
        secs[int(n)] = float(s)
    rows = []
    print(f"# {platform.node()} {platform.machine()} python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d')}, agents_per_process={a.per_process}")
    print(f"{'N':>4} {'RTF':>6} {'ms/tick':>8} | CPU ms/tick {'world':>6} {'sup':>6} "
          f"{'agent':>6} {'all':>7} | RSS MiB {'world':>5} {'agent':>5} | split ms: sense "
          f"step  pub  wait mind/agent mind/host referee")
    for n in (int(x) for x in a.robots.split(",")):
        r = run(n, secs.get(n, 10.0), a.per_process, a.seed)
        rows.append(r)
        c, m, s = r["cpu_ms_per_tick"], r["peak_rss_mib"], r["split_ms"]
        print(f"{n:>4} {r['rtf']:>6.1f} {r['ms_per_tick']:>8.2f} | {'':11} {c['world']:>6.2f} "
              f"{c['supervisor']:>6.2f} {c['agent_host']:>6.2f} {c['all']:>7.2f} | "
              f"{'':7} {m['world']:>5.0f} {m['agent']:>5.0f} | {'':9}{s['world_sense']:>5.2f} "
              f"{s['world_step']:>5.2f} {s['world_publish']:>4.2f} {s['barrier_wait']:>5.2f} "
              f"{s['agent_mind_mean']:>10.3f} {s['agent_mind_per_host']:>9.3f} "
              f"{s['supervisor_referee']:>7.3f}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
