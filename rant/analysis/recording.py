"""Write one rerun recording (.rrd) of a whole run, post hoc, from its run folder.

Built after the run from the files the run wrote, so recording never slows the lockstep
loop. Everything is logged on two timelines: ``tick`` (sequence) and ``sim_time``
(duration, ``tick * clock.period_s``). Positions are in metres in the arena frame under
``arena/``; per-robot time series under ``robots/<id>/``; final maps as images under
``maps/``; radio counters under ``radio/``. Optional extra files are used when present:
``map_snapshots.npz`` (``ticks`` (S,), ``P V B`` (S,G,G)) for time-resolved maps and
``messages.npz`` (``tick sent dropped``, cumulative) for radio counters over time.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import rerun as rr
from matplotlib import colormaps

from rant.analysis.rundata import RunData, load_run, localisation_error

APP_ID = "rant"


def _times(ticks: np.ndarray, period_s: float) -> list[rr.TimeColumn]:
    ticks = np.asarray(ticks, dtype=np.int64)
    return [rr.TimeColumn("tick", sequence=ticks),
            rr.TimeColumn("sim_time", duration=ticks.astype(float) * period_s)]


def _set_time(rec: rr.RecordingStream, tick: int, period_s: float) -> None:
    rec.set_time("tick", sequence=int(tick))
    rec.set_time("sim_time", duration=float(tick) * period_s)


def _rgb(grid: np.ndarray, cmap: str) -> np.ndarray:
    g = np.asarray(grid, dtype=float)
    span = float(np.nanmax(g) - np.nanmin(g)) if g.size else 0.0
    norm = (g - np.nanmin(g)) / span if span > 0 else np.zeros_like(g)
    # flip rows: image row 0 is drawn at the top, grid row 0 is y = -h (the bottom)
    return (colormaps[cmap](norm[::-1])[..., :3] * 255).astype(np.uint8)


def _cells(mask: np.ndarray, h: float) -> tuple[np.ndarray, float]:
    """Centres (k,2) in metres of the cells where ``mask`` is set, and the cell size."""
    g = mask.shape[0]
    size = 2 * h / g
    j, i = np.nonzero(mask)
    return np.column_stack([-h + (i + 0.5) * size, -h + (j + 0.5) * size]), size


def _log_cells(rec: rr.RecordingStream, entity: str, mask: np.ndarray, h: float,
               colour: tuple[int, int, int, int]) -> None:
    centres, size = _cells(mask > 0, h)
    rec.log(entity, rr.Boxes2D(centers=centres, sizes=np.full((len(centres), 2), size),
                               colors=[colour]))


def _log_static(rec: rr.RecordingStream, run: RunData) -> None:
    if run.maps is None:
        return
    h, R = run.half_size_m, run.maps["R"]
    centres, size = _cells(np.ones_like(R, dtype=bool), h)
    colours = (colormaps["viridis"](R[np.ones_like(R, dtype=bool)]) * 255).astype(np.uint8)
    rec.log("arena/richness", rr.Boxes2D(centers=centres, sizes=[[size, size]] * len(centres),
                                         colors=colours, draw_order=-10), static=True)
    rec.log("maps/richness", rr.Image(_rgb(R, "viridis")), static=True)
    if "blob_centers" in run.maps:
        rec.log("arena/blob_centers", rr.Points2D(run.maps["blob_centers"], radii=0.08,
                                                  colors=[[255, 255, 255]]), static=True)


def _log_robots(rec: rr.RecordingStream, run: RunData) -> None:
    p = run.period_s
    if run.truth is not None:
        ticks = run.truth["ticks"]
        for r in range(run.truth["x"].shape[0]):
            ok = np.isfinite(run.truth["x"][r])
            if ok.any():
                pos = np.column_stack([run.truth["x"][r][ok], run.truth["y"][r][ok]])
                rec.send_columns(f"arena/robots/{r}/true", indexes=_times(ticks[ok], p),
                                 columns=rr.Points2D.columns(positions=pos))
    tel = run.telemetry
    if tel is not None and tel["robot"].size:
        for r in np.unique(tel["robot"]).astype(int):
            rows = tel["robot"] == r
            tk = tel["tick"][rows]
            pos = np.column_stack([tel["x"][rows], tel["y"][rows]])
            rec.send_columns(f"arena/robots/{r}/estimate", indexes=_times(tk, p),
                             columns=rr.Points2D.columns(positions=pos))
            modes = tel["mode"][rows].astype(int)
            rec.send_columns(f"robots/{r}/mode", indexes=_times(tk, p),
                             columns=rr.Scalars.columns(scalars=modes.astype(float)))
            change = np.flatnonzero(np.r_[True, modes[1:] != modes[:-1]])
            names = [run.mode_names[m] if 0 <= m < len(run.mode_names) else str(m)
                     for m in modes[change]]
            rec.send_columns(f"robots/{r}/mode_changes", indexes=_times(tk[change], p),
                             columns=rr.TextLog.columns(text=names))
            if "neff" in tel:
                rec.send_columns(f"robots/{r}/neff", indexes=_times(tk, p),
                                 columns=rr.Scalars.columns(scalars=tel["neff"][rows]))
    for r, (tk, err) in localisation_error(run).items():
        if tk.size:
            rec.send_columns(f"robots/{r}/loc_error_m", indexes=_times(tk, p),
                             columns=rr.Scalars.columns(scalars=err))


def _log_particles(rec: rr.RecordingStream, run: RunData) -> None:
    pt = run.particles
    if pt is None:
        return
    for r in np.unique(pt.robot).astype(int):
        rows = np.flatnonzero(pt.robot == r)
        xs, ys = pt.px[rows], pt.py[rows]
        keep = np.isfinite(xs) & np.isfinite(ys)
        pos = np.column_stack([xs[keep], ys[keep]])
        cols = rr.Points2D.columns(positions=pos).partition(keep.sum(axis=1))
        rec.send_columns(f"arena/robots/{r}/particles", indexes=_times(pt.tick[rows],
                                                                        run.period_s),
                         columns=cols)


def _last_tick(run: RunData) -> int:
    if run.truth is not None and run.truth["ticks"].size:
        return int(np.max(run.truth["ticks"]))
    return int(run.results.get("ticks", 1)) - 1


def _log_maps(rec: rr.RecordingStream, run: RunData) -> None:
    h, p = run.half_size_m, run.period_s
    snaps = run.path / "map_snapshots.npz"
    if snaps.exists():
        with np.load(snaps) as s:
            for k, tick in enumerate(s["ticks"]):
                _set_time(rec, int(tick), p)
                rec.log("maps/pheromone", rr.Image(_rgb(s["P"][k], "magma")))
                _log_cells(rec, "arena/visited", s["V"][k], h, (255, 255, 255, 60))
                _log_cells(rec, "arena/blocked", s["B"][k], h, (255, 0, 0, 90))
    if run.maps is None:
        return
    _set_time(rec, _last_tick(run), p)
    rec.log("maps/pheromone", rr.Image(_rgb(run.maps["P"], "magma")))
    rec.log("maps/visits", rr.Image(_rgb(run.maps["C"], "inferno")))
    rec.log("maps/blob_mask", rr.Image(_rgb(run.maps["mask"], "coolwarm")))
    _log_cells(rec, "arena/visited", run.maps["V"], h, (255, 255, 255, 60))
    _log_cells(rec, "arena/blocked", run.maps["B"], h, (255, 0, 0, 90))
    for b in run.results.get("blocks", []):  # optional: [{tick, x, y, r}] from the supervisor
        _set_time(rec, int(b["tick"]), p)
        rec.log("arena/blocked_discs", rr.Ellipses2D(centers=[[b["x"], b["y"]]],
                                                     half_sizes=[[b["r"], b["r"]]]))


def _log_radio_and_events(rec: rr.RecordingStream, run: RunData) -> None:
    p = run.period_s
    msg_file = run.path / "messages.npz"
    if msg_file.exists():
        with np.load(msg_file) as m:
            for key in ("sent", "dropped"):
                rec.send_columns(f"radio/{key}", indexes=_times(m["tick"], p),
                                 columns=rr.Scalars.columns(scalars=m[key].astype(float)))
    else:
        msgs = run.results.get("messages", {})
        _set_time(rec, _last_tick(run), p)
        for key in ("sent", "dropped", "invalid"):
            if key in msgs:
                rec.log(f"radio/{key}", rr.Scalars(float(msgs[key])))
    for lost in run.results.get("robots_lost", []):
        _set_time(rec, int(lost["tick"]), p)
        rec.log("events", rr.TextLog(f"robot {lost['robot']} lost", level="WARN"))
    _set_time(rec, _last_tick(run), p)
    rec.log("events", rr.TextLog(f"stop: {run.results.get('stop_reason', '?')}, "
                                 f"{run.results.get('hotspots_found', '?')} hotspots"))


def write_recording(run_dir: str | Path, path: str | Path | None = None,
                    recording_id: str | None = None) -> Path:
    """Write ``run_dir``'s whole run as one .rrd at ``path`` (default run_dir/run.rrd)."""
    run = load_run(run_dir)
    out = Path(path) if path is not None else run.path / "run.rrd"
    out.parent.mkdir(parents=True, exist_ok=True)
    rid = recording_id or str(run.results.get("run_id") or run.path.name)
    rec = rr.RecordingStream(APP_ID, recording_id=rid)
    rec.save(out)
    try:
        rec.send_recording_name(f"RANT {run.path.name}")
        _log_static(rec, run)
        _log_robots(rec, run)
        _log_particles(rec, run)
        _log_maps(rec, run)
        _log_radio_and_events(rec, run)
        rec.flush()
    finally:
        rec.disconnect()
    return out


def open_viewer(path: str | Path) -> bool:
    """Open the rerun viewer on ``path`` if a display is available; False (and why) if not."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            or sys.platform in ("darwin", "win32")):
        print(f"no display: open the recording elsewhere with `rerun {path}`", file=sys.stderr)
        return False
    exe = shutil.which("rerun")
    cmd = [exe, str(path)] if exe else [sys.executable, "-m", "rerun", str(path)]
    subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL)
    return True
