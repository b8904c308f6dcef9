"""The real multi-process runtime in lockstep against its compute floor, side by side.

For each team size N and each deployment it runs a full mission (world, supervisor, agents
as OS processes, sensors and filter as the paper's, clear weather) and prints the real-time
factor (sim seconds per wall second of the tick loop), wall ms per tick, CPU ms per tick
(counted from each process's first tick, so start-up is left out; in all and by thread:
the Python main threads, Zenoh's runtime pools and other threads, such as zenoh-python's
callback threads, from ``/proc``) and peak RSS per process kind, and the split of a tick's
wall time: the world's own phases (sense, step, publish), the agents' mind (mean per agent,
and for the slowest host), the supervisor's referee, and the rest of the barrier wait
(transport and scheduling).

It also runs the compute floor (``rant.testing.floor``: the same world, minds and referee
on the same seed, in one thread, no transport) once per N, and prints the floor's ms per
tick and real-time factor and the overhead ratio, runtime ms per tick / floor ms per tick.

A deployment is ``KIND:K``: ``run.deployment = KIND`` (``processes``, the paper's runtime,
or ``one-process``, every role on one session in one thread) with K robots to an agent host
(``run.agents_per_process = K``; in ``processes`` one OS process per host).

Usage: python benchmarks/bench_runtime.py [--robots 1,5,20,50,100]
       [--deployments processes:1,processes:5] [--per-process K]
       [--seconds 1:60,5:60,20:30,50:20,100:10] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from rant.analysis.mission import run_mission
from rant.core.config import load_config
from rant.launch.launcher import resolve
from rant.net import threadcpu

DEFAULT_SECONDS = {1: 60.0, 5: 60.0, 20: 30.0, 50: 20.0, 100: 10.0}
DEFAULT_DEPLOYMENTS = "processes:1,processes:5,one-process:1,one-process:5"
# Ticks of the same mission the floor's process runs untimed first. Its compiled kernels
# (ray cast, filter steps) are compiled at their first calls when numba's on-disk cache has
# none for this source tree (a fresh checkout or worktree), and the first floor of such a
# tree paid that inside its timed loop (2026-12-18, N = 1: 0.58 ms a tick, 0.23-0.34 warm).
# 250 ticks (8 s simulated) take the per-tick paths: GPS fixes, resampling.
FLOOR_WARMUP_TICKS = 250


def deployment_overrides(name: str) -> list[str]:
    """Config overrides of one deployment ``KIND[:K]``: ``run.deployment = KIND``
    (processes | one-process) with K robots to an agent host (``run.agents_per_process``)."""
    kind, _, per = name.partition(":")
    return [f'run.deployment="{kind}"', f"run.agents_per_process={int(per or 1)}"]


def mission_overrides(robots: int, seconds: float, seed: int) -> list[str]:
    """The benchmark's mission, whatever the deployment: never stops early on the hotspots."""
    return [f"run.robots={robots}", f"run.duration_s={seconds}", f"run.seed={seed}",
            "supervisor.hotspots_to_stop=1000", "clock.startup_timeout_s=600"]


def _proc(out: Path) -> dict[str, list[dict[str, Any]]]:
    kinds: dict[str, list[dict[str, Any]]] = {"world": [], "supervisor": [], "agent": []}
    for path in sorted((out / "proc").glob("*.json")):
        data = json.loads(path.read_text())
        kinds[data["role"]].append(data)
    return kinds


def run(robots: int, seconds: float, deployment: str, seed: int) -> dict[str, Any]:
    """One mission; returns the figures of one table row."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = resolve(load_config(overrides=[
            *mission_overrides(robots, seconds, seed), f'run.out="{tmp}"',
            *deployment_overrides(deployment)]))
        t0 = time.monotonic()
        res = run_mission(cfg, quiet=True)
        wall_total = time.monotonic() - t0
        kinds = _proc(Path(tmp))
    per_process = cfg.run.agents_per_process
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
    hosts = {tuple(a.get("hosted_with") or [a["robot"]]): a for a in agents}
    hosts_cpu = {h: a["resources"]["loop_cpu_s"] for h, a in hosts.items()}
    host_cpu_ms = sum(hosts_cpu.values()) / len(hosts_cpu) * per_tick

    # The same total by thread kind (rant.net.threadcpu: Python main thread, Zenoh's pools,
    # other threads), each process once; empty where there is no /proc.
    once = ([kinds["world"][0]] if deployment.startswith("one-process")
            else [kinds["world"][0], kinds["supervisor"][0], *hosts.values()])
    by_thread = {k: sum(r["resources"].get("loop_cpu_by_thread_s", {}).get(k, 0.0)
                        for r in once) * per_tick for k in threadcpu.KINDS}

    def rss(kind: str) -> float:
        return max(r["resources"]["peak_rss_mib"] for r in kinds[kind])

    return {
        "robots": robots, "deployment": deployment, "agents_per_process": per_process,
        "agent_processes": hosts,
        "ticks": ticks, "sim_s": res["sim_time_s"], "wall_total_s": wall_total,
        "rtf": res["sim_time_s"] / loop, "ms_per_tick": wall_ms,
        "cpu_ms_per_tick": {"world": cpu("world"), "supervisor": cpu("supervisor"),
                            "agent_host": host_cpu_ms,
                            # one-process: every role's file reports the one process
                            "all": cpu("world") if deployment.startswith("one-process")
                            else cpu("world") + cpu("supervisor")
                            + sum(hosts_cpu.values()) * per_tick,
                            "by_thread": by_thread},
        "peak_rss_mib": {"world": rss("world"), "supervisor": rss("supervisor"),
                         "agent": rss("agent")},
        "split_ms": {"world_sense": timing["sense"], "world_step": timing["step"],
                     "world_publish": timing["publish"], "barrier_wait": timing["barrier"],
                     "agent_mind_mean": mind_ms, "agent_mind_per_host": host_mind_ms,
                     "supervisor_referee": judge_ms},
        "results": {"hotspots_found": res["hotspots_found"],
                    "samples": (res.get("metrics") or {}).get("samples")},
    }


def _floor(robots: int, seconds: float, seed: int) -> dict[str, Any]:
    from rant.testing.floor import run_floor  # imports the world (numba): not in the parent

    cfg = load_config(overrides=mission_overrides(robots, seconds, seed))
    run_floor(cfg, ticks=FLOOR_WARMUP_TICKS)  # untimed: compiles; a fresh floor is timed
    f = run_floor(cfg)
    return {"robots": robots, "ticks": f.ticks, "ms_per_tick": f.ms_per_tick, "rtf": f.rtf,
            "split_ms": f.split_ms(), "hotspots_found": f.hotspots_found,
            "samples": f.samples}


def floor(robots: int, seconds: float, seed: int) -> dict[str, Any]:
    """The compute floor of the same mission (``rant.testing.floor``), in a fresh process.

    Not in this one: a child's peak RSS counts the parent it was forked from (Linux keeps
    the high-water mark across exec), so a world and minds built here would inflate every
    process's RSS of the missions that follow.
    """
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return pool.submit(_floor, robots, seconds, seed).result()


def main() -> None:
    """Print the table (and optionally write JSON)."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", default="1,5,20,50,100")
    p.add_argument("--deployments", default=DEFAULT_DEPLOYMENTS,
                   help="comma-separated: processes:K (run.agents_per_process=K) or a "
                        "run.deployment name")
    p.add_argument("--per-process", type=int, default=None,
                   help="run.agents_per_process: short for --deployments processes:K")
    p.add_argument("--seconds", default="", help="N:sim_seconds,... (defaults per N)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    secs = dict(DEFAULT_SECONDS)
    for item in filter(None, a.seconds.split(",")):
        n, s = item.split(":")
        secs[int(n)] = float(s)
    deployments = ([f"processes:{a.per_process}"] if a.per_process is not None
                   else [d for d in a.deployments.split(",") if d])
    rows = []
    print(f"# {platform.node()} {platform.machine()} python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d')}, deployments {', '.join(deployments)}")
    print(f"{'N':>4} {'deployment':<13} {'RTF':>6} {'ms/tick':>8} | floor {'ms/tick':>7} "
          f"{'RTF':>6} {'overhead':>8} | floor ms world  minds referee mind/robot us | "
          f"CPU ms/tick {'all':>7} main zenoh other | RSS MiB {'world':>5} {'agent':>5} | "
          f"run ms: wait mind/agent mind/host | floor = run")
    for n in (int(x) for x in a.robots.split(",")):
        fl = floor(n, secs.get(n, 10.0), a.seed)
        fs = fl["split_ms"]
        for dep in deployments:
            r = run(n, secs.get(n, 10.0), dep, a.seed)
            r["floor"] = fl
            r["overhead"] = r["ms_per_tick"] / fl["ms_per_tick"]
            # The floor is the same computation: its hotspots and samples are the run's.
            r["floor_same_results"] = (fl["hotspots_found"], fl["samples"]) == (
                r["results"]["hotspots_found"], r["results"]["samples"])
            rows.append(r)
            c, m, s = r["cpu_ms_per_tick"], r["peak_rss_mib"], r["split_ms"]
            bt = c["by_thread"]
            print(f"{n:>4} {dep:<13} {r['rtf']:>6.1f} {r['ms_per_tick']:>8.2f} | "
                  f"{'':5} {fl['ms_per_tick']:>7.3f} {fl['rtf']:>6.1f} {r['overhead']:>7.1f}x | "
                  f"{'':8} {fs['world']:>5.3f} {fs['minds']:>6.3f} {fs['referee']:>7.3f} "
                  f"{fs['mind_per_robot_us']:>13.1f} | {'':11} {c['all']:>7.2f} "
                  f"{bt['main']:>4.2f} {bt['zenoh']:>5.2f} {bt['other']:>5.2f} | "
                  f"{'':7} {m['world']:>5.0f} {m['agent']:>5.0f} | {'':7}"
                  f"{s['barrier_wait']:>5.2f} {s['agent_mind_mean']:>10.3f} "
                  f"{s['agent_mind_per_host']:>9.3f} | {r['floor_same_results']!s:>11}",
                  flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
