"""``results.json`` of a run: the facts every process wrote, plus the evaluator's metrics.

Assembled by the launcher after its children exit, from the run folder alone, so it is
written on every ending (completed, interrupted, failed). Its shape is
:class:`rant.launch.schema.Results`: the dict is validated through that one definition
before it is written, so writer and readers cannot drift apart.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from rant import provenance
from rant.core.config import Config
from rant.launch.schema import SCHEMA_VERSION, Results, dropped_keys

log = logging.getLogger("rant.launch.results")


def _read(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def _clean(obj: Any) -> Any:
    """Replace NaN/inf by None so the JSON stays standard."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


Evaluator = Callable[[Path], dict[str, Any]]


COUNTS = ("sent", "dropped", "invalid", "lost_in_transit")


def assemble_results(cfg: Config, out: Path, wall_time_s: float, *, interrupted: bool = False,
                     error: str | None = None, evaluate: Evaluator | None = None,
                     supervisor_restarts: list[dict[str, Any]] | None = None,
                     ) -> dict[str, Any]:
    """The run's results dict (the shape of :class:`Results`) from the per-process stats
    files and the evaluator."""
    proc = out / "proc"
    world = _read(proc / "world.json")
    supervisor = _read(proc / "supervisor.json")
    agents = {p.stem: _read(p) for p in sorted(proc.glob("agent-*.json"))}
    everyone = {"world": world, "supervisor": supervisor, **agents}
    stop_reason = world.get("stop_reason") or "interrupted"
    if interrupted or error is not None:
        stop_reason = "interrupted"
    results: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "rant_version": provenance.version(),
        "git_commit": provenance.git_commit(),
        "robots": cfg.run.robots,
        "seed": cfg.run.seed,
        "weather": cfg.run.weather,
        "localisation_mode": cfg.run.localisation,
        "coordination": cfg.run.coordination,
        "clock": cfg.clock.mode,
        "stop_reason": stop_reason,
        "ticks": world.get("ticks", 0),
        "sim_time_s": world.get("sim_time_s", 0.0),
        "wall_time_s": wall_time_s,
        "robots_lost": world.get("robots_lost", []),
        "robots_joined": world.get("robots_joined", []),
        "supervisor_events": world.get("supervisor_events", []),
        "supervisor_resumed": supervisor.get("resumed"),
        "supervisor_restarts": list(supervisor_restarts or []),
        "messages": {
            **{k: sum(p.get(k, 0) for p in everyone.values()) for k in COUNTS},
            "per_process": {name: {k: p.get(k) for k in COUNTS}
                            for name, p in everyone.items() if p},
        },
        # Digests are identity, not measures: kept apart from the counts and the metrics.
        "digests": {name: p["digest"] for name, p in everyone.items() if p.get("digest")},
        "hotspots_found": supervisor.get("hotspots", world.get("hotspots", 0)),
        "time_to_stop_all_s": None,
        "metrics": {},
        "localisation": {},
        "agent_outputs": agent_outputs(out, cfg.run.robots, world),
    }
    if error is not None:
        results["error"] = error
    if evaluate is not None:
        try:
            results.update(evaluate(out))
        except Exception as exc:  # results must be written whatever the evaluator thinks
            log.warning("evaluation failed: %s", exc)
            results["evaluation_error"] = f"{type(exc).__name__}: {exc}"
    return typed(_clean(results))


def agent_outputs(out: Path, robots: int, world: dict[str, Any]) -> dict[str, Any]:
    """Whose outputs the run folder holds and why any are missing (``AgentOutputs``).

    The folder is the judge: a robot's outputs are there when ``proc/agent-K.json`` is
    (the agent, and the world receiving them, write it last). The world's account
    (``agent_outputs`` in ``proc/world.json``, world.outputs) says how they came or why
    they did not; without it (the world was killed, or an older world) the reason says so.
    """
    account = world.get("agent_outputs")
    told = account if isinstance(account, dict) else {}
    local, received, missing = [], [], []
    for r in range(robots):
        entry = told.get(str(r))
        entry = entry if isinstance(entry, dict) else {}
        if (out / "proc" / f"agent-{r}.json").is_file():
            (received if entry.get("status") == "received" else local).append(r)
            continue
        reason = entry.get("reason") if entry.get("status") == "missing" else None
        if not reason and entry:
            reason = (f"the world recorded them as {entry.get('status')}, but "
                      f"proc/agent-{r}.json is not in the run folder")
        if not reason:
            reason = ("not in the run folder, and the world gave no account of them (it "
                      "ended before collecting them: killed, or it never ran)")
        missing.append({"robot": r, "reason": str(reason)})
    return {"complete": not missing, "local": local, "received": received,
            "missing": missing}


def typed(results: dict[str, Any]) -> dict[str, Any]:
    """``results`` through :class:`Results`: validated, complete, in the schema's shape.

    A key the schema does not know is dropped with a warning (add it to the schema).
    """
    res = Results.from_dict(results)
    lost = dropped_keys(results, res)
    if lost:
        log.warning("results.json: keys not in rant.launch.schema.Results dropped: %s",
                    ", ".join(lost))
    return res.to_dict()


def runtime_facts(out: Path) -> dict[str, Any]:
    """How the run ran (CPU, RSS, inbox backlog, tick timing): machine-dependent, so kept
    out of ``results.json``, which the same seed must reproduce exactly."""
    proc = out / "proc"
    per = {p.stem: _read(p) for p in sorted(proc.glob("*.json"))}
    world = per.get("world", {})
    return {
        "max_inbox_backlog": max((d.get("inbox_max", 0) for d in per.values()), default=0),
        "tick_timing_ms": world.get("timing", {}),
        "loop_wall_s": world.get("loop_wall_s"),
        "per_process": {name: {"inbox_max": d.get("inbox_max"), "wall_time_s":
                               d.get("wall_time_s"), **d.get("resources", {})}
                        for name, d in per.items()},
    }


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{100 * v:.1f} %" if pct else f"{v:.3f}"
    return str(v)


def _outputs_line(block: Any) -> str:
    """"all 5 in the run folder (2 received)" or "missing: robot 3 (why)"."""
    if not isinstance(block, dict):
        return "-"
    missing = block.get("missing") or []
    if missing:
        return "missing: " + "; ".join(f"robot {m['robot']} ({m['reason']})" for m in missing)
    n = len(block.get("local") or []) + len(block.get("received") or [])
    got = len(block.get("received") or [])
    return f"all {n} in the run folder" + (f" ({got} received over Zenoh)" if got else "")


def print_summary(results: dict[str, Any], out: Path, stream: TextIO) -> None:
    """One screen of what the run did."""
    m = results.get("metrics") or {}
    loc = results.get("localisation") or {}
    msg = results.get("messages") or {}
    rows = [
        ("robots / weather / seed",
         f"{results['robots']} / {results['weather']} / {results['seed']}"),
        ("stop reason", results["stop_reason"]),
        ("time to STOP_ALL (s)", _fmt(results.get("time_to_stop_all_s"))),
        ("hotspots found", _fmt(results.get("hotspots_found"))),
        ("sim time / wall time (s)",
         f"{results['sim_time_s']:.1f} / {results['wall_time_s']:.1f}"),
        ("world coverage", _fmt(m.get("world_coverage"), True)),
        ("blob recall", _fmt(m.get("blob_recall"), True)),
        ("precision", _fmt(m.get("precision"), True)),
        ("F1", _fmt(m.get("f1"))),
        ("accuracy", _fmt(m.get("accuracy"), True)),
        ("blobs detected", _fmt(m.get("blobs_detected"))),
        ("redundancy", _fmt(m.get("redundancy"))),
        ("samples", _fmt(m.get("samples"))),
        ("localisation MAE / RMSE / max (m)",
         f"{_fmt(loc.get('mae_m'))} / {_fmt(loc.get('rmse_m'))} / {_fmt(loc.get('max_m'))}"),
        ("radio sent / dropped / invalid",
         f"{msg.get('sent')} / {msg.get('dropped')} / {msg.get('invalid')}"),
        ("robots lost", ", ".join(f"{x['robot']}@{x['tick']}"
                                  for x in results.get("robots_lost", [])) or "none"),
        ("agent outputs", _outputs_line(results.get("agent_outputs"))),
    ]
    width = max(len(k) for k, _ in rows)
    stream.write("\n".join(f"  {k:<{width}}  {v}" for k, v in rows) + "\n")
    stream.write(f"  results: {out / 'results.json'}\n")
