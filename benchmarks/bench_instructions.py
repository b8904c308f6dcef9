"""Instructions a tick, counted by valgrind: a speed measure this machine's noise cannot move.

Wall time on the project's shared 2-core VM moves by up to 1.5x between runs minutes apart
(docs/performance.md), so a change worth 3 % needs eight or more interleaved mission pairs
to be seen. The number of machine instructions a tick executes does not move: two runs of
the same tree agree to 0.03 %. This script runs the compute floor (``rant.testing.floor``)
and the one-process deployment (``rant.launch.oneprocess``: every role on one Zenoh session,
one thread) under callgrind with counting off, switches it on at tick ``--from`` and reads
the count at tick ``--to``, so start-up, joining and the end are left out. It prints
instructions a tick for each, the floor's share and their ratio (the overhead ratio of
``bench_runtime.py``, counted in instructions instead of milliseconds).

Instructions are not time: cache misses, branch mispredictions and the Zenoh threads'
waits do not show, and a call that costs 3-10 times its micro-benchmark inside a run
(docs/performance.md) costs its instructions only. Use it to compare two trees, and the wall
time benchmarks (``bench_runtime.py``, interleaved) to say what a change is worth.

Needs valgrind (``callgrind_control`` beside it). A run takes about 40 s for 500 ticks at
five robots: valgrind runs the counted ticks about 60 times slower.

Usage: python -m benchmarks.bench_instructions [--robots 5] [--per-process 5]
       [--from 200] [--to 700] [--weather clear] [--seed 1] [--what floor,one-process]
       [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TARGETS = ("floor", "one-process")


def _callgrind(*args: str) -> None:
    """Send callgrind (running this very process) one command: zero, dump, on or off."""
    subprocess.run(["callgrind_control", *args, str(os.getpid())], check=True,
                   capture_output=True)


def _count_on() -> None:
    _callgrind("-z")
    _callgrind("-i", "on")


def _count_off() -> None:
    _callgrind("-d")  # the dump holds what was counted since the zeroing
    _callgrind("-i", "off")


def child(target: str, overrides: list[str], first: int, last: int) -> None:
    """Run ``target``'s mission under callgrind, counting ticks [first, last) only."""
    from rant.core.config import load_config, with_overrides

    cfg = with_overrides(load_config(), overrides)
    if target == "floor":
        from rant.testing.floor import Floor

        floor = Floor(cfg)
        floor.run(first)
        _count_on()
        floor.run(last)
        _count_off()
        return
    import world.ticker
    from rant.launch import oneprocess

    start = world.ticker.Ticker.start

    def counted_start(self: world.ticker.Ticker, live: list[int],
                      host_of: dict[int, int]) -> Any:
        # Each tick begins here; the mission is the real one, only the counting is added.
        if self.tick == first:
            _count_on()
        elif self.tick == last:
            _count_off()
        return start(self, live, host_of)

    world.ticker.Ticker.start = counted_start  # type: ignore[method-assign]
    oneprocess.main(cfg)


def read_count(folder: Path) -> int:
    """Instructions in the one dump callgrind wrote at ``--to`` (file ``cg.<pid>.1``)."""
    dumps = sorted(folder.glob("cg.*.1"))
    if len(dumps) != 1:
        raise RuntimeError(f"expected one callgrind dump in {folder}, found {len(dumps)}")
    for line in dumps[0].read_text().splitlines():
        if line.startswith("summary:"):
            return int(line.split()[1])
    raise RuntimeError(f"no summary line in {dumps[0]}")


def measure(target: str, args: argparse.Namespace, work: Path) -> dict[str, Any]:
    """Run one target under valgrind; its instructions a tick."""
    folder = work / target
    folder.mkdir(parents=True)
    from rant.core.config import load_config

    seconds = (args.last + 50) * load_config().clock.period_s  # outlives the counted ticks
    overrides = [f"run.robots={args.robots}", f"run.duration_s={seconds}",
                 f"run.seed={args.seed}", f'run.weather="{args.weather}"',
                 "supervisor.hotspots_to_stop=1000", "clock.startup_timeout_s=600",
                 f"run.agents_per_process={args.per_process}",
                 f'run.out="{folder / "run"}"']
    cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no",
           f"--callgrind-out-file={folder}/cg.%p", sys.executable, "-m",
           "benchmarks.bench_instructions", "--child", target,
           "--from", str(args.first), "--to", str(args.last),
           *[a for o in overrides for a in ("--set", o)]]
    t0 = time.monotonic()
    log = folder / "valgrind.log"
    with log.open("w") as out:
        code = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT,
                              cwd=Path(__file__).resolve().parent.parent).returncode
    if code != 0:
        raise RuntimeError(f"{target} under valgrind exited {code}; see {log}")
    ticks = args.last - args.first
    count = read_count(folder)
    return {"target": target, "ticks": ticks, "instructions": count,
            "per_tick": count / ticks, "wall_s": time.monotonic() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=5)
    parser.add_argument("--per-process", type=int, default=5,
                        help="run.agents_per_process of the one-process mission")
    parser.add_argument("--from", dest="first", type=int, default=200,
                        help="first counted tick (the robots have left their spawn rows)")
    parser.add_argument("--to", dest="last", type=int, default=700,
                        help="the tick at which counting stops (not counted)")
    parser.add_argument("--weather", default="clear")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--what", default=",".join(TARGETS),
                        help="comma-separated: floor, one-process")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--set", action="append", default=[], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child, args.set, args.first, args.last)
        return
    what = [w.strip() for w in args.what.split(",") if w.strip()]
    bad = [w for w in what if w not in TARGETS]
    if bad or not what:
        parser.error(f"--what takes {', '.join(TARGETS)}; got {args.what!r}")
    if not 0 <= args.first < args.last:
        parser.error(f"--from must be >= 0 and below --to; got {args.first} and {args.last}")
    if args.robots < 1 or args.per_process < 1:
        parser.error("--robots and --per-process must be at least 1")
    missing = [t for t in ("valgrind", "callgrind_control") if shutil.which(t) is None]
    if missing:
        parser.error(f"needs {' and '.join(missing)} on PATH (apt install valgrind)")
    print(f"# {platform.machine()} python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, {args.robots} robots "
          f"({args.per_process} to a host in one-process), {args.weather}, seed {args.seed}, "
          f"ticks [{args.first}, {args.last})")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="rant-ir-") as tmp:
        for target in what:
            row = measure(target, args, Path(tmp))
            rows.append(row)
            print(f"{target:12s} {row['per_tick'] / 1e6:8.3f} M instructions a tick "
                  f"({row['ticks']} ticks; {row['wall_s']:.0f} s under valgrind)", flush=True)
    per = {r["target"]: r["per_tick"] for r in rows}
    summary: dict[str, Any] = {"robots": args.robots, "per_process": args.per_process,
                               "weather": args.weather, "seed": args.seed,
                               "first": args.first, "last": args.last, "rows": rows}
    if "floor" in per and "one-process" in per:
        summary["overhead_ratio"] = per["one-process"] / per["floor"]
        print(f"overhead ratio (one-process / floor, instructions): "
              f"{summary['overhead_ratio']:.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
