"""Long runs: every process's RSS and inbox depth over a long mission, in each deployment.

For each deployment it launches one mission (``python launch.py``; by default 20 robots,
rain, 3600 simulated seconds, ``supervisor.hotspots_to_stop`` raised so STOP_ALL does not
end it early) and, every ``--sample-s`` wall seconds, reads the RSS of the launcher and of
each child it started (``RUN/pids.json``; psutil) and the inbox depths the processes
themselves report (``clock.live_stats_s``: ``RUN/live/<name>.jsonl``, rant.net.livestats,
the deepest inbox since the line before). It prints a table over time (simulated and wall
time, RSS per role, the deepest inbox since the row before) and a summary: each process's
RSS growth from 10 % to 100 % of the run (the last sample in the tick loop), and the
deepest inbox of the run. ``--json`` keeps every sample; ``--png`` draws them
(rant.analysis.style), and ``--plot JSON`` redraws a kept JSON without running.

It is not a timing measurement: it runs on a shared machine without the heavy lock.

Usage: python benchmarks/soak.py [--deployments one-process,processes] [--robots 20]
       [--duration 3600] [--weather rain] [--seed 1] [--sample-s 5]
       [--json docs/performance/soak.json] [--png docs/performance/soak.png]
       [--timeout-s 5400]
       python benchmarks/soak.py --plot A.json,B.json --png FIG.png [--json MERGED.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil

from rant.core.config import load_config

ROOT = Path(__file__).resolve().parent.parent
MIB = 1024.0 * 1024.0
GROWTH_LIMIT = 0.10  # the bound: RSS growth from 10 % to 100 % of the run


def role_of(name: str) -> str:
    """The role of a process or inbox name: ``agent-7`` -> ``agent``."""
    return name.split("-")[0] if name.startswith("agent-") else name


class LiveReader:
    """Reads the new lines of every ``RUN/live/*.jsonl`` since the last call."""

    def __init__(self, folder: Path) -> None:
        """``folder``: the run's ``live`` folder (it appears once the processes run)."""
        self.folder = folder
        self.offsets: dict[Path, int] = {}

    def read(self) -> list[dict[str, Any]]:
        """The complete lines written since the last call, in no particular order."""
        lines: list[dict[str, Any]] = []
        for path in sorted(self.folder.glob("*.jsonl")):
            start = self.offsets.get(path, 0)
            with path.open("rb") as f:
                f.seek(start)
                data = f.read()
            end = data.rfind(b"\n") + 1  # a line being written is taken next time
            self.offsets[path] = start + end
            lines += [json.loads(x) for x in data[:end].splitlines() if x.strip()]
        return lines


def rss_mib(pids: dict[str, int]) -> dict[str, float]:
    """RSS (MiB) of each named process still alive."""
    out = {}
    for name, pid in pids.items():
        try:
            proc = psutil.Process(pid)
            if proc.status() != psutil.STATUS_ZOMBIE:  # exited, not yet reaped: no RSS
                out[name] = proc.memory_info().rss / MIB
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return out


def children(run: Path) -> dict[str, int]:
    """The launcher's children by name (``RUN/pids.json``; rewritten on a restart)."""
    try:
        return {str(k): int(v) for k, v in json.loads((run / "pids.json").read_text()).items()}
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def soak(deployment: str, robots: int, duration: float, weather: str, seed: int,
         sample_s: float, live_s: float, run: Path, timeout_s: float) -> dict[str, Any]:
    """One long mission in ``deployment``, sampled; returns its samples and summary."""
    sets = ["supervisor.hotspots_to_stop=1000", f"clock.live_stats_s={live_s}",
            "clock.startup_timeout_s=600"]
    cmd = [sys.executable, "launch.py", "--robots", str(robots), "--weather", weather,
           "--duration", str(duration), "--seed", str(seed), "--deployment", deployment,
           "--out", str(run), "--quiet", *[x for s in sets for x in ("--set", s)]]
    period_s = load_config(overrides=[f"run.duration_s={duration}"]).clock.period_s
    print(f"\n## {deployment}: {' '.join(cmd[1:])}", flush=True)
    log = (run.parent / f"{run.name}.launcher.log").open("w")
    t0 = time.monotonic()
    launcher = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    live = LiveReader(run / "live")
    samples: list[dict[str, Any]] = []
    tick = 0
    header = False
    next_row = 0.0
    row_inbox: dict[str, int] = {}
    try:
        while True:
            done = launcher.poll() is not None
            wall = time.monotonic() - t0
            if wall > timeout_s:
                print(f"timeout after {wall:.0f} s: stopping the launcher", flush=True)
                launcher.terminate()
                launcher.wait(60)
                break
            inbox: dict[str, int] = {}
            for line in live.read():
                if "world" in line["inbox"]:  # the world's (or the mission's) line: its tick
                    tick = max(tick, int(line["tick"]))
                for name, depth in line["inbox"].items():
                    inbox[name] = max(inbox.get(name, 0), int(depth))
            rss = {} if done else rss_mib({"launcher": launcher.pid, **children(run)})
            sample = {"wall_s": round(wall, 2), "sim_s": round(tick * period_s, 2),
                      "rss_mib": {k: round(v, 2) for k, v in rss.items()}, "inbox": inbox}
            samples.append(sample)
            for name, depth in inbox.items():
                row_inbox[name] = max(row_inbox.get(name, 0), depth)
            if len(rss) > 1 and sample["sim_s"] >= next_row:  # children up
                header = print_row(sample, row_inbox, header)
                row_inbox = {}
                next_row = sample["sim_s"] + duration / 20
            if done:
                break
            time.sleep(sample_s)
    finally:
        if launcher.poll() is None:
            launcher.kill()
        log.close()
    results = json.loads((run / "results.json").read_text()) if (
        run / "results.json").exists() else {}
    runtime = json.loads((run / "runtime.json").read_text()) if (
        run / "runtime.json").exists() else {}
    # The command as kept: the run folder named relative to the soak's --runs folder
    # (RUNS/<deployment>), never this machine's absolute path.
    kept = [f"RUNS/{run.name}" if c == str(run) else c for c in cmd[1:]]
    out = {"deployment": deployment, "command": " ".join(kept), "robots": robots,
           "duration_s": duration, "weather": weather, "seed": seed,
           "exit_code": launcher.returncode, "wall_s": round(time.monotonic() - t0, 1),
           "stop_reason": results.get("stop_reason"), "sim_time_s": results.get("sim_time_s"),
           "hotspots_found": results.get("hotspots_found"),
           "max_inbox_backlog": runtime.get("max_inbox_backlog"), "samples": samples}
    out["summary"] = summarize(out)
    return out


def print_row(sample: dict[str, Any], inbox: dict[str, int], header: bool) -> bool:
    """One table row: times, RSS per role (agents: min / median / max), deepest inbox."""
    rss = sample["rss_mib"]
    agents = [v for k, v in rss.items() if role_of(k) == "agent"]
    others = [k for k in ("launcher", "world", "supervisor", "mission") if k in rss]
    if not header:
        cols = " ".join(f"{k:>10}" for k in others)
        print(f"{'sim s':>7} {'wall s':>7} | RSS MiB {cols} {'agents min/med/max':>20} | "
              f"max inbox (since last row)", flush=True)
    deepest = max(inbox.items(), key=lambda kv: kv[1], default=("-", 0))
    ag = (f"{min(agents):.1f}/{statistics.median(agents):.1f}/{max(agents):.1f}"
          if agents else "-")
    print(f"{sample['sim_s']:>7.0f} {sample['wall_s']:>7.0f} | {'':7} "
          + " ".join(f"{rss[k]:>10.1f}" for k in others)
          + f" {ag:>20} | {deepest[1]} ({deepest[0]})", flush=True)
    return True


def in_loop(samples: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The samples taken while the tick loop ran: past tick 0, and the world's tick moved
    on after them (so none is taken while the processes write their outputs at the end)."""
    later = 0.0
    out = []
    for s in reversed(samples):
        if s["rss_mib"] and 0 < s["sim_s"] < later:
            out.append(s)
        later = max(later, s["sim_s"])
    return out[::-1]


def summarize(run: dict[str, Any]) -> dict[str, Any]:
    """RSS growth of each process from 10 % of the run to its last sample in the tick loop
    (sim time short of the limit), the deepest inbox per role and overall."""
    duration = run["duration_s"]
    loop = in_loop(run["samples"])
    if not loop:
        return {"error": "no sample in the tick loop"}
    first = next((s for s in loop if s["sim_s"] >= 0.1 * duration), loop[-1])
    last = loop[-1]
    growth = {}
    for name, start in first["rss_mib"].items():
        if name in last["rss_mib"]:
            end = last["rss_mib"][name]
            growth[name] = {"rss_10_mib": start, "rss_end_mib": end,
                            "growth": round((end - start) / start, 4)}
    roles: dict[str, dict[str, Any]] = {}
    for name, g in growth.items():
        r = roles.setdefault(role_of(name), {"processes": 0, "max_growth": -1.0})
        r["processes"] += 1
        if g["growth"] > r["max_growth"]:
            r.update(max_growth=g["growth"], worst=name, rss_10_mib=g["rss_10_mib"],
                     rss_end_mib=g["rss_end_mib"])
    inbox: dict[str, int] = {}
    for s in run["samples"]:
        for name, depth in s["inbox"].items():
            inbox[role_of(name)] = max(inbox.get(role_of(name), 0), depth)
    return {"from_sim_s": first["sim_s"], "to_sim_s": last["sim_s"],
            "reached_10pct": first["sim_s"] >= 0.1 * duration,
            "from_wall_s": first["wall_s"], "to_wall_s": last["wall_s"],
            "growth": growth, "roles": roles,
            "max_growth": max(g["growth"] for g in growth.values()),
            "growth_under_limit": all(g["growth"] < GROWTH_LIMIT for g in growth.values()),
            "max_inbox": max(inbox.values(), default=0), "max_inbox_per_role": inbox}


def print_summary(run: dict[str, Any]) -> None:
    """The summary lines of one deployment."""
    s = run["summary"]
    print(f"# {run['deployment']}: exit {run['exit_code']}, stop {run['stop_reason']}, "
          f"{run['sim_time_s']} s simulated in {run['wall_s']} s wall, "
          f"{run['hotspots_found']} hotspots", flush=True)
    if "error" in s:
        print(f"  {s['error']}")
        return
    print(f"  RSS growth from {s['from_sim_s']:.0f} s to {s['to_sim_s']:.0f} s simulated "
          f"(10 % -> last sample in the tick loop), worst process per role:")
    for role, r in sorted(s["roles"].items()):
        print(f"    {role:<11} {r['processes']:>2} process(es): {r['rss_10_mib']:.1f} -> "
              f"{r['rss_end_mib']:.1f} MiB, {100 * r['max_growth']:+.2f} % ({r['worst']})")
    per_role = ", ".join(f"{k} {v}" for k, v in sorted(s["max_inbox_per_role"].items()))
    print(f"  all under {100 * GROWTH_LIMIT:.0f} %: {s['growth_under_limit']}; deepest inbox "
          f"{s['max_inbox']} ({per_role}); "
          f"runtime.json max_inbox_backlog {run['max_inbox_backlog']}", flush=True)


def markdown(doc: dict[str, Any]) -> str:
    """The summaries as a markdown table: one row per deployment and role."""
    lines = ["| deployment | simulated s (wall s) | role | processes | RSS MiB at 10 % -> end "
             "(worst) | growth, worst process | deepest inbox |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for run in doc["runs"]:
        s = run["summary"]
        inbox = s["max_inbox_per_role"]
        for role, r in sorted(s["roles"].items()):
            deepest = (max(inbox.values()) if role == "mission" else inbox.get(role, "-"))
            if not s["reached_10pct"]:
                lines.append(f"| {run['deployment']} | stopped at {run['sim_time_s']:.0f} "
                             f"({run['wall_s']:.0f}) | {role} | {r['processes']} | "
                             f"{r['rss_10_mib']:.1f} at the end | - (before 10 %) | {deepest} |")
                continue
            lines.append(
                f"| {run['deployment']} | {s['from_sim_s']:.0f}-{s['to_sim_s']:.0f} of "
                f"{run['sim_time_s']:.0f} ({run['wall_s']:.0f}) | {role} | {r['processes']} | "
                f"{r['rss_10_mib']:.1f} -> {r['rss_end_mib']:.1f} | "
                f"{100 * r['max_growth']:+.2f} % ({r['worst']}) | {deepest} |")
    return "\n".join(lines)


def plot(doc: dict[str, Any], png: Path) -> Path:
    """RSS (top) and inbox depth (bottom) over simulated time, one column per deployment."""
    from rant.analysis import style

    @style.styled
    def build() -> Any:
        from matplotlib.figure import Figure

        runs = doc["runs"]
        fig = Figure(figsize=(style.PAGE_IN, 5.0), layout="constrained")
        axes = fig.subplots(2, len(runs), sharex="col", squeeze=False)
        colors = {"world": style.PALETTE[0], "supervisor": style.PALETTE[1],
                  "agent": "0.55", "launcher": style.PALETTE[2], "mission": style.PALETTE[3]}
        for col, run in enumerate(runs):
            loop = in_loop(run["samples"])
            top, bottom = axes[0][col], axes[1][col]
            names = sorted({k for s in loop for k in s["rss_mib"]})
            for name in names:
                xs = [s["sim_s"] / 60 for s in loop if name in s["rss_mib"]]
                ys = [s["rss_mib"][name] for s in loop if name in s["rss_mib"]]
                r = role_of(name)
                top.plot(xs, ys, color=colors.get(r, "0.3"),
                         lw=0.6 if r == "agent" else 1.2,
                         label=r if name in (r, "agent-0") else None)
            inbox_names = sorted({k for s in loop for k in s["inbox"]})
            for r in sorted({role_of(n) for n in inbox_names}):
                pts = [(s["sim_s"] / 60, max(v for k, v in s["inbox"].items()
                                             if role_of(k) == r))
                       for s in loop if any(role_of(k) == r for k in s["inbox"])]
                bottom.plot([p[0] for p in pts], [p[1] for p in pts],
                            color=colors.get(r, "0.3"), lw=0.9, drawstyle="steps-post")
            summ = run["summary"]
            for ax in (top, bottom):
                ax.axvline(run["duration_s"] * 0.1 / 60, color="0.6", ls=":", lw=0.8)
            growth = (f"RSS growth 10 % → end: at most {100 * summ['max_growth']:+.1f} %"
                      if summ.get("reached_10pct") else "stopped before 10 % of the run")
            top.set_title(f"{run['deployment']}, {run['robots']} robots, {run['weather']}\n"
                          f"{growth}")
            top.set_ylabel("RSS (MiB)")
            top.set_ylim(bottom=0)
            bottom.set_ylabel("deepest inbox since\nlast sample (samples)")
            bottom.set_xlabel("simulated time (min)")
            top.legend(loc="lower right", frameon=False, ncol=3)  # the colours of both rows
            bottom.set_ylim(bottom=0)
        return fig

    return style.save(build(), png, formats=("png",))


def main() -> None:
    """Run the soak of each deployment, print tables and summaries, write JSON and PNG."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--deployments", default="one-process,processes")
    p.add_argument("--robots", type=int, default=20)
    p.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    p.add_argument("--weather", default="rain")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--sample-s", type=float, default=5.0, help="wall seconds between samples")
    p.add_argument("--live-s", type=float, default=2.0,
                   help="clock.live_stats_s of the processes (wall seconds)")
    p.add_argument("--timeout-s", type=float, default=5400.0,
                   help="wall seconds a deployment may take before it is stopped")
    p.add_argument("--runs", default=None, help="folder for the run folders (default: temp)")
    p.add_argument("--json", default=None)
    p.add_argument("--png", default=None)
    p.add_argument("--plot", default=None,
                   help="redraw --png from these JSON files (comma-separated: their runs side "
                        "by side; with --json, also write them merged) and exit")
    a = p.parse_args()
    if a.plot:
        docs = [json.loads(Path(f).read_text()) for f in a.plot.split(",") if f]
        for d in docs:
            for r in d["runs"]:
                r["summary"] = summarize(r)  # as this version reckons it
                # A run killed before its world wrote its stats: as far as the samples saw.
                r["sim_time_s"] = r["sim_time_s"] or max(x["sim_s"] for x in r["samples"])
        doc = {**docs[0], "runs": [r for d in docs for r in d["runs"]
                                   if "error" not in r["summary"]]}  # not started
        if len(docs) > 1:
            doc["sittings"] = [{k: d[k] for k in ("date", "machine", "load_avg_start")}
                               for d in docs]
        if a.json:
            Path(a.json).write_text(json.dumps(doc, separators=(",", ":")) + "\n")
        print(markdown(doc))
        print(plot(doc, Path(a.png or Path(a.plot.split(",")[0]).with_suffix(".png"))))
        return
    runs_dir = Path(a.runs or tempfile.mkdtemp(prefix="rant-soak-"))
    runs_dir.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
                   f"{psutil.virtual_memory().total / 2**30:.0f} GiB, python "
                   f"{platform.python_version()}",
        "load_avg_start": os.getloadavg(), "runs": []}
    print(f"# {doc['date']}, {doc['machine']}, load average {doc['load_avg_start']}, "
          f"run folders under {runs_dir}", flush=True)
    for dep in filter(None, a.deployments.split(",")):
        run = soak(dep, a.robots, a.duration, a.weather, a.seed, a.sample_s, a.live_s,
                   runs_dir / dep, a.timeout_s)
        run["load_avg_end"] = os.getloadavg()
        doc["runs"].append(run)
        print_summary(run)
        if a.json:
            Path(a.json).parent.mkdir(parents=True, exist_ok=True)
            Path(a.json).write_text(json.dumps(doc, separators=(",", ":")) + "\n")
        if a.png:
            plot(doc, Path(a.png))


if __name__ == "__main__":
    main()
