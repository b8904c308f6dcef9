"""A sweep's cost per run, cold (fresh interpreters) against warm (forked from a server).

Runs the same small sweep (N robots, one-process deployment, SECONDS simulated, seeds
1..RUNS, --jobs JOBS) with :class:`~rant.experiments.runner.SubprocessExecutor` and with
:class:`~rant.experiments.runner.WarmExecutor`, interleaved for ROUNDS rounds, and prints
for each: the sweep's wall time, a run's mean wall time, the part of it inside the tick
loop (``runtime.json``'s ``loop_wall_s``) and the part outside it (start-up, outputs,
evaluation), then warm / cold ratios. Every run's results must be equal between the two
(checked: the seed, not the start-up, decides them).

Usage: python benchmarks/bench_sweep.py [--runs 6] [--seconds 30] [--robots 5] [--jobs 2]
       [--rounds 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rant.experiments import RunSpec, SubprocessExecutor, WarmExecutor, run_specs


def sweep(kind: str, specs: list[RunSpec], out: Path, jobs: int) -> dict[str, Any]:
    """Run ``specs`` with the ``kind`` executor; its wall time and per-run figures."""
    ex = (WarmExecutor if kind == "warm" else SubprocessExecutor)(timeout_s=600, tag="bench")
    t0 = time.perf_counter()
    try:
        records = run_specs(specs, out, ex, jobs=jobs, progress=None)
    finally:
        getattr(ex, "close", lambda: None)()
    wall = time.perf_counter() - t0
    bad = [r for r in records if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"bench_sweep: {kind} run {bad[0]['name']} failed: {bad[0]['error']}")
    loops, results = [], {}
    for spec in specs:
        folder = out / "runs" / spec.name
        loops.append(json.loads((folder / "runtime.json").read_text())["loop_wall_s"])
        res = json.loads((folder / "results.json").read_text())
        results[spec.name] = {k: v for k, v in res.items() if k != "wall_time_s"}
    per_run = [float(r["wall_s"]) for r in records]
    return {"kind": kind, "sweep_wall_s": wall, "run_wall_s": statistics.mean(per_run),
            "loop_wall_s": statistics.mean(loops),
            "outside_loop_s": statistics.mean(per_run) - statistics.mean(loops),
            "results": results}


def main(argv: list[str] | None = None) -> int:
    """Run the rounds, print the table and the ratios."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    over = (f"run.robots={args.robots}", f"run.duration_s={args.seconds}",
            'run.deployment="one-process"')
    specs = [RunSpec("bench", "c", 0, s, f"s{s:03d}", (f"run.seed={s}", *over))
             for s in range(1, args.runs + 1)]
    print(f"# {platform.machine()} python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, {args.runs} runs of {args.robots} robots, "
          f"{args.seconds:g} s simulated, one-process, --jobs {args.jobs}")
    print(f"{'round':>5} {'kind':>5} {'sweep s':>8} {'run s':>7} {'loop s':>7} {'outside s':>9}")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        for rnd in range(args.rounds):
            for kind in ("cold", "warm"):
                row = sweep(kind, specs, Path(tmp) / f"{kind}{rnd}", args.jobs)
                row["round"] = rnd
                rows.append(row)
                print(f"{rnd:>5} {kind:>5} {row['sweep_wall_s']:8.2f} {row['run_wall_s']:7.2f} "
                      f"{row['loop_wall_s']:7.2f} {row['outside_loop_s']:9.2f}", flush=True)
    same = all(r["results"] == rows[0]["results"] for r in rows)
    print(f"results equal across every round and kind: {same}")
    for rnd in range(args.rounds):
        cold, warm = (next(r for r in rows if r["round"] == rnd and r["kind"] == k)
                      for k in ("cold", "warm"))
        ratio = warm["sweep_wall_s"] / cold["sweep_wall_s"]
        print(f"round {rnd}: warm / cold sweep wall {ratio:.2f}"
              f", outside the loop {warm['outside_loop_s'] / cold['outside_loop_s']:.2f}"
              f" ({cold['outside_loop_s']:.2f} -> {warm['outside_loop_s']:.2f} s a run)")
    if args.json:
        args.json.write_text(json.dumps([{k: v for k, v in r.items() if k != "results"}
                                         for r in rows], indent=1))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
