"""Write one rerun recording (.rrd) of a whole run, post hoc, from its run folder.

Built after the run from the files the run wrote, so recording never slows the lockstep
loop; the live observer (:mod:`rant.analysis.live`) draws the same scene while a run goes
(:mod:`rant.analysis.scene`: entity tree, colours, blueprint). Sources in the folder:

- ``trajectories_true.npz``: true poses every tick -> dots, heading arrows, trajectories;
- ``telemetry.npz``, ``particles.npz``: estimates, FSM modes by name, N_eff, particle
  clouds; matched to the truth by tick for the localisation error;
- ``maps_timeline.npz`` (``tick sim_time_s`` (K,), ``P V B C visits covered`` (K, G, G),
  written by the supervisor every snapshot period): the maps over time, the blob mask and
  the team series (coverage, recall, blocked fraction, confirmed samples); ``maps.npz``
  adds the final maps and the hidden field (richness, blob mask, blob centres);
- ``hotspots.json``: validated hotspots and BLOCK discs over time;
- ``proc/world.json``: rocks and trees (else placed again from the config);
- ``results.json``: robots lost and joined, the stop, final radio counters.

Every file but ``results.json`` is optional.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from rant.analysis import scene
from rant.analysis.rundata import RunData, load_run, localisation_error
from rant.core.config import Config, ConfigError, load_config

APP_ID = scene.APP_ID
TIMELINE = "maps_timeline.npz"


def _config(run: RunData) -> Config:
    """The run's config, strictly parsed; the defaults (with the run's team size and arena)
    when the folder's config is missing or from another version of RANT."""
    path = run.path / "config.toml"
    try:
        return load_config(path if path.exists() else None)
    except ConfigError:
        return load_config(overrides=[f"run.robots={max(run.robots, 1)}",
                                      f"world.arena.half_size_m={run.half_size_m}"])


def _obstacles(run: RunData, cfg: Config) -> tuple[np.ndarray, list[Any]]:
    walls, placed = scene.layout(cfg)
    world = run.path / "proc" / "world.json"
    if world.exists():
        listed = json.loads(world.read_text(encoding="utf-8")).get("obstacles")
        if listed is not None:
            placed = listed
    return walls, placed


def load_timeline(run_dir: Path) -> dict[str, np.ndarray] | None:
    """``maps_timeline.npz`` as arrays, or None when the run has none."""
    path = Path(run_dir) / TIMELINE
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _last_tick(run: RunData) -> int:
    if run.truth is not None and run.truth["ticks"].size:
        return int(np.max(run.truth["ticks"]))
    return max(int(run.results.get("ticks", 1)) - 1, 0)


def _log_truth(rec: rr.RecordingStream, run: RunData) -> None:
    if run.truth is None:
        return
    tr, p = run.truth, run.period_s
    ticks = np.asarray(tr["ticks"], dtype=np.int64)
    for r in range(tr["x"].shape[0]):
        ok = np.isfinite(tr["x"][r]) & np.isfinite(tr["y"][r])
        x, y, th = tr["x"][r][ok], tr["y"][r][ok], tr["theta"][r][ok]
        base = f"arena/robots/{r}"
        scene.send_poses(rec, f"{base}/truth", ticks[ok], x, y, th, p, arrows=f"{base}/heading")
        pt, strips, _ = scene.trail_pieces(ticks[ok], x, y)
        scene.send_trail(rec, r, pt, strips, p)


def _log_telemetry(rec: rr.RecordingStream, run: RunData) -> None:
    tel, p = run.telemetry, run.period_s
    if tel is not None and tel["robot"].size:
        names = run.mode_names
        # what reached the supervisor (the radio's losses are never on the wire), over time
        ticks, counts = np.unique(np.asarray(tel["tick"], dtype=np.int64), return_counts=True)
        scene.send_series(rec, "radio/up/telemetry", ticks, np.cumsum(counts), p)
        for r in np.unique(tel["robot"]).astype(int):
            rows = np.flatnonzero(tel["robot"] == r)
            rows = rows[np.argsort(tel["tick"][rows], kind="stable")]
            tk = tel["tick"][rows].astype(np.int64)
            modes = [names[m] if 0 <= m < len(names) else str(m)
                     for m in tel["mode"][rows].astype(int)]
            labels = [f"robot {r} estimate: {m}" for m in modes]
            base = f"arena/robots/{r}"
            scene.send_poses(rec, f"{base}/estimate", tk, tel["x"][rows], tel["y"][rows],
                             tel["theta"][rows], p, labels=labels,
                             arrows=f"{base}/estimate_heading")
            change = scene.mode_changes(modes)
            scene.send_modes(rec, r, tk[change], [modes[k] for k in change], p)
            if "neff" in tel:
                scene.send_series(rec, f"robots/{r}/neff", tk, tel["neff"][rows], p)
    for r, (tk, err) in localisation_error(run).items():
        scene.send_series(rec, f"robots/{r}/loc_error_m", tk, err, p)
    pt = run.particles
    if pt is not None:
        for r in np.unique(pt.robot).astype(int):
            rows = np.flatnonzero(pt.robot == r)
            scene.send_particles(rec, r, pt.tick[rows], pt.px[rows], pt.py[rows], p)


def _vmax(frames: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """One colour scale per map over the whole run, so colours compare across time."""
    out: dict[str, float] = {}
    for name in scene.TIME_MAPS:
        vals = [float(np.nanmax(f[name])) for f in frames if name in f and f[name].size]
        out[name] = max(vals) if vals and max(vals) > 0 else 1.0
    return out


def _log_maps(rec: rr.RecordingStream, run: RunData) -> None:
    h, p = run.half_size_m, run.period_s
    blob = None if run.maps is None else np.asarray(run.maps["blob_mask"], dtype=bool)
    frames: list[tuple[int, dict[str, np.ndarray]]] = []
    tl = load_timeline(run.path)
    if tl is not None:
        for k, tick in enumerate(np.asarray(tl["tick"], dtype=np.int64)):
            frames.append((int(tick), {n: tl[n][k] for n in scene.TIME_MAPS if n in tl}))
    last = _last_tick(run)
    if run.maps is not None and (not frames or frames[-1][0] < last):
        frames.append((last, {n: run.maps[n] for n in scene.TIME_MAPS if n in run.maps}))
    vmax = _vmax([f for _, f in frames])
    for tick, maps in frames:
        scene.log_maps(rec, tick, p, maps, h, vmax, blob)


def _log_hotspots(rec: rr.RecordingStream, run: RunData, cfg: Config) -> None:
    p = run.period_s
    path = run.path / "hotspots.json"
    hot = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    centres = np.asarray(hot.get("blob_centers_m", [] if run.maps is None
                                 else run.maps.get("blob_centers", [])), dtype=float)
    found = sorted(hot.get("validated", []), key=lambda v: int(v["tick"]))
    scene.set_time(rec, 0, p)
    rec.log("team/hotspots_found", rr.Scalars(0.0))
    points: list[list[float]] = []
    discs: list[list[float]] = []
    for k, v in enumerate(found):
        blob = int(v.get("blob", -1))
        centre = v.get("center_m") or (centres[blob].tolist() if 0 <= blob < len(centres)
                                       else None)
        claim = [v["x"], v["y"]] if "x" in v else centre
        scene.set_time(rec, int(v["tick"]), p)
        if claim is not None:
            points.append([float(claim[0]), float(claim[1])])
            scene.log_validated(rec, points)
        if centre is not None and v.get("blocked", cfg.run.coordination):
            discs.append([float(centre[0]), float(centre[1]), cfg.supervisor.block_radius_m])
            scene.log_blocks(rec, discs)
        rec.log("team/hotspots_found", rr.Scalars(float(k + 1)))
        who = f" by robot {v['robot']}" if "robot" in v else ""
        where = f" at ({claim[0]:.2f}, {claim[1]:.2f}) m" if claim is not None else ""
        rec.log("events", rr.TextLog(f"hotspot {k + 1} validated{who}{where}", level="INFO"))


def _log_events(rec: rr.RecordingStream, run: RunData) -> None:
    p, res = run.period_s, run.results
    for lost in res.get("robots_lost", []):
        scene.set_time(rec, int(lost["tick"]), p)
        rec.log("events", rr.TextLog(f"robot {lost['robot']} lost", level="WARN"))
    for back in res.get("robots_joined", []):
        scene.set_time(rec, int(back["tick"]), p)
        rec.log("events", rr.TextLog(f"robot {back['robot']} joined", level="INFO"))
    scene.set_time(rec, _last_tick(run), p)
    msgs = res.get("messages", {})
    counters = ", ".join(f"{k} {msgs[k]}" for k in ("sent", "dropped", "invalid",
                                                    "lost_in_transit") if k in msgs)
    rec.log("events", rr.TextLog(
        f"stop: {res.get('stop_reason', '?')}, {res.get('hotspots_found', '?')} hotspots; "
        f"radio: {counters or 'no counters'}", level="INFO"))


def write_recording(run_dir: str | Path, path: str | Path | None = None,
                    recording_id: str | None = None) -> Path:
    """Write ``run_dir``'s whole run as one .rrd at ``path`` (default run_dir/run.rrd)."""
    run = load_run(run_dir)
    cfg = _config(run)
    out = Path(path) if path is not None else run.path / "run.rrd"
    out.parent.mkdir(parents=True, exist_ok=True)
    rid = recording_id or str(run.results.get("run_id") or run.path.name)
    robots = max(run.robots, cfg.run.robots)
    rec = rr.RecordingStream(APP_ID, recording_id=rid)
    rec.save(out, default_blueprint=scene.blueprint(robots, run.half_size_m))
    try:
        rec.send_recording_name(f"RANT {run.path.name}")
        walls, obstacles = _obstacles(run, cfg)
        scene.log_scene(rec, robots, walls, obstacles, run.mode_names)
        if run.maps is not None:
            scene.log_field(rec, run.half_size_m, run.maps["R"], run.maps.get("blob_centers"))
        _log_truth(rec, run)
        _log_telemetry(rec, run)
        _log_maps(rec, run)
        _log_hotspots(rec, run, cfg)
        _log_events(rec, run)
        rec.flush()
    finally:
        rec.disconnect()
    return out


def has_display() -> bool:
    """True where a native viewer window can open (X11, Wayland, macOS, Windows)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
                or sys.platform in ("darwin", "win32"))


def open_viewer(path: str | Path) -> bool:
    """Open the rerun viewer on ``path`` if a display is available; False (and why) if not."""
    if not has_display():
        print(f"no display: open the recording elsewhere with `rerun {path}`", file=sys.stderr)
        return False
    exe = shutil.which("rerun")
    cmd = [exe, str(path)] if exe else [sys.executable, "-m", "rerun", str(path)]
    subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL)
    return True
