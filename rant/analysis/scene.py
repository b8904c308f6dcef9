"""The rerun scene of a run, shared by the post-hoc recording and the live observer.

One vocabulary for both, so a live view and an ``.rrd`` of the same run look alike and a
test of one checks the other. Everything is logged on two timelines, ``tick`` (sequence)
and ``sim_time`` (duration). The entity tree (positions in metres, arena frame, y up):

- ``/arena``: a ``Transform3D`` flipping y once, because rerun's 2-D views draw y down;
  under it ``walls`` (Boxes2D), ``obstacles/rocks`` and ``obstacles/trees`` (filled
  Points2D of the obstacle's radius), ``hotspots/true`` (blob centres) and
  ``hotspots/validated``, ``blocks`` (BLOCK discs as Ellipses2D);
- ``/arena/maps/<name>``: a ``Transform3D`` from grid cells to metres; ``image`` the
  coloured map (rr.Image) and ``raw`` the values as they are (float32 rr.Tensor, dims y, x);
  the blob mask is a SegmentationImage under an AnnotationContext whose class ids are the
  paper's mask values + 1 (0 visited background, 1 background, 2 missed hotspot cell,
  3 covered hotspot cell);
- ``/arena/robots/<r>/``: ``truth`` (Points2D), ``heading`` (Arrows2D), ``trail``
  (LineStrips2D pieces, shown cumulatively by the blueprint), ``estimate`` and
  ``estimate_heading``, ``particles``; one colour and label per robot for all of them;
- ``/robots/<r>/``: ``loc_error_m``, ``neff`` (Scalars), ``mode`` (TextLog, one line per
  FSM mode change, the mode by name);
- ``/team/``: coverage, blob recall, blocked fraction, confirmed samples, hotspots found;
  ``/radio/``: message counters; ``/events``: robots lost, hotspots, the stop.

Rerun costs about 40 us a log call (DESIGN section 8), so arrays go out batched with
``send_columns``: one call per entity for many ticks.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from matplotlib import colormaps

from rant.analysis.style import robot_rgb  # the figures' palette, so views and figures agree
from rant.core.config import Config

APP_ID = "rant"

# Drawing only (nothing here feeds the run): sizes in metres, chosen to read at 10 x 10 m.
HEADING_M = 0.35  # length of a heading arrow, about a body length
ROBOT_DOT_M = 0.09  # radius of a true-pose dot
ESTIMATE_DOT_M = 0.06  # radius of an estimate dot
PARTICLE_DOT_M = 0.015  # radius of a particle
TRAIL_M = 0.012  # half-width of a trajectory line
TRAIL_TICKS = 16  # ticks per trajectory piece (0.5 s at 32 ms): one LineStrips2D row each

WALL_RGB = (150, 150, 150)
ROCK_RGB = (140, 120, 100)
TREE_RGB = (60, 150, 70)
BLOB_CENTRE_RGB = (255, 255, 255)
VALIDATED_RGB = (255, 215, 0)
BLOCK_RGB = (230, 40, 40)

# The paper's Fig. 2 mask values -1, 0, 1, 2 as segmentation classes 0..3 (class = value + 1).
MASK_CLASSES = ((0, "background, visited", (127, 178, 229)),
                (1, "background, not visited", (31, 78, 140)),
                (2, "hotspot cell, missed", (255, 255, 255)),
                (3, "hotspot cell, covered", (214, 39, 40)))

# name -> (view title, colour rule): "linear:<cmap>" scaled to [0, vmax], "log:<cmap>" for
# counts (log1p, zero transparent), "mask:r,g,b,a" for 0/1 grids (zero transparent).
MAP_STYLE: dict[str, tuple[str, str]] = {
    "richness": ("richness R (0-1)", "linear:viridis"),
    "P": ("pheromone P", "linear:magma"),
    "C": ("confirmed samples C", "log:plasma"),
    "visits": ("visits", "log:plasma"),
    "V": ("visited V", "mask:255,255,255,110"),
    "covered": ("covered", "mask:80,220,120,120"),
    "B": ("blocked B", "mask:230,40,40,120"),
}
TIME_MAPS = ("P", "C", "visits", "V", "covered", "B")  # the maps that change during a run

SERIES = {  # entity -> series name shown in the legend
    "team/world_coverage": "world coverage (fraction of cells visited)",
    "team/blob_recall": "blob recall (fraction of blob cells visited)",
    "team/blocked_fraction": "blocked fraction",
    "team/samples_confirmed": "confirmed samples",
    "team/hotspots_found": "hotspots found",
    "radio/up/telemetry": "TELEMETRY received",
    "radio/up/sample_request": "SAMPLE_REQUEST received",
    "radio/up/bullseye": "BULLSEYE received",
    "radio/down/sample_response": "SAMPLE_RESPONSE received",
    "radio/down/block": "BLOCK received",
    "radio/down/stop_all": "STOP_ALL received",
}


# ------------------------------------------------------------------ time

def times(ticks: np.ndarray, period_s: float) -> list[rr.TimeColumn]:
    """The ``tick`` and ``sim_time`` columns of ``ticks``."""
    ticks = np.asarray(ticks, dtype=np.int64)
    return [rr.TimeColumn("tick", sequence=ticks),
            rr.TimeColumn("sim_time", duration=ticks.astype(float) * period_s)]


def set_time(rec: rr.RecordingStream, tick: int, period_s: float) -> None:
    """Put the stream's clock at ``tick`` on both timelines."""
    rec.set_time("tick", sequence=int(tick))
    rec.set_time("sim_time", duration=float(tick) * period_s)


# ------------------------------------------------------------------ blueprint

def _arena_view(name: str, half: float, contents: list[str],
                overrides: Mapping[str, object] | None = None) -> rrb.Spatial2DView:
    pad = 0.4
    return rrb.Spatial2DView(
        name=name, origin="/", contents=contents, overrides=overrides,  # type: ignore[arg-type]
        visual_bounds=rrb.VisualBounds2D(x_range=[-half - pad, half + pad],
                                         y_range=[-half - pad, half + pad]))


def blueprint(robots: int, half: float, live: bool = False) -> rrb.Blueprint:
    """The default layout: the arena, the maps over time, team / per-robot series, logs.

    On the ``tick`` timeline; ``live`` follows the newest tick as it arrives.
    """
    ever = [rrb.VisibleTimeRange(tl, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())
            for tl in ("tick", "sim_time")]
    trails = {f"/arena/robots/{r}/trail": rrb.VisibleTimeRanges(ever) for r in range(robots)}
    scenery = ["+ /arena/walls", "+ /arena/obstacles/**"]
    arena = _arena_view("arena", half, ["+ /arena/**", "- /arena/maps/**",
                                        "+ /arena/maps/richness/**", "+ /arena/maps/B/**"],
                        trails)
    maps = [_arena_view(title, half, [f"+ /arena/maps/{name}/**", *scenery,
                                      "+ /arena/robots/*/truth"])
            for name, (title, _) in MAP_STYLE.items() if name != "richness"]
    maps.append(_arena_view("blob mask (paper Fig. 2)", half,
                            ["+ /arena/maps/mask/**", *scenery]))
    per_robot = [
        rrb.TimeSeriesView(name="localisation error (m)",
                           contents=[f"+ /robots/{r}/loc_error_m" for r in range(robots)]),
        rrb.TimeSeriesView(name="particle filter N_eff",
                           contents=[f"+ /robots/{r}/neff" for r in range(robots)]),
    ]
    series = rrb.Tabs(
        rrb.TimeSeriesView(name="coverage and recall",
                           contents=["+ /team/world_coverage", "+ /team/blob_recall",
                                     "+ /team/blocked_fraction"]),
        rrb.TimeSeriesView(name="hotspots and samples",
                           contents=["+ /team/hotspots_found", "+ /team/samples_confirmed"]),
        *per_robot,
        rrb.TimeSeriesView(name="radio", origin="/radio"),
    )
    logs = rrb.TextLogView(name="FSM modes and events", origin="/",
                           contents=["+ /robots/**", "+ /events"])
    return rrb.Blueprint(
        rrb.Horizontal(arena,
                       rrb.Vertical(rrb.Grid(*maps), series, logs, row_shares=[3, 3, 2]),
                       column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline="tick",
                      play_state="following" if live else None))


# ------------------------------------------------------------------ static scene

def layout(cfg: Config) -> tuple[np.ndarray, list[tuple[str, float, float, float]]]:
    """Walls (4, 4) and obstacles (kind, x, y, r) of a run, by the world's own functions.

    The layout is a pure function of the config and the seed (world/arena.py), so an
    observer that joins a run draws the same rocks and trees the world placed.
    """
    from rant.core.rng import stream
    from world.arena import place_obstacles, spawn_poses, wall_boxes

    a, robot = cfg.world.arena, cfg.world.robot
    spawn = spawn_poses(a, robot, cfg.run.robots, stream(cfg.run.seed, "world", 0, "spawn"))
    obstacles = place_obstacles(a, spawn, robot, stream(cfg.run.seed, "world", 0, "layout"))
    return wall_boxes(a), [(o.kind, o.x, o.y, o.radius) for o in obstacles]


def log_scene(rec: rr.RecordingStream, robots: int, walls: np.ndarray,
              obstacles: Iterable[Sequence[object]], mode_names: Sequence[str]) -> None:
    """Static parts: the y flip, walls ``(k, 4)`` (cx, cy, hx, hy), obstacles (kind, x, y, r),
    per-robot colours and labels, series names and the mask's annotation context."""
    rec.log("arena", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    w = np.asarray(walls, dtype=float).reshape(-1, 4)
    rec.log("arena/walls", rr.Boxes2D(centers=w[:, :2], half_sizes=w[:, 2:], colors=[WALL_RGB],
                                      radii=0.5 * float(w[:, 2:].min()), draw_order=1.0),
            static=True)
    obs = [(str(o[0]), float(o[1]), float(o[2]), float(o[3])) for o in obstacles]  # type: ignore[arg-type]
    for kind, rgb in (("rock", ROCK_RGB), ("tree", TREE_RGB)):
        sel = [o for o in obs if o[0] == kind]
        if sel:
            rec.log(f"arena/obstacles/{kind}s",
                    rr.Points2D([o[1:3] for o in sel], radii=[o[3] for o in sel],
                                colors=[rgb], labels=[kind] * len(sel), show_labels=False,
                                draw_order=2.0), static=True)
    for r in range(robots):
        rgb = robot_rgb(r)
        faint = (*rgb, 90)
        base = f"arena/robots/{r}"
        rec.log(f"{base}/truth", rr.Points2D.from_fields(
            colors=[rgb], radii=[ROBOT_DOT_M], labels=[f"robot {r}"], show_labels=True,
            draw_order=10.0), static=True)
        rec.log(f"{base}/heading", rr.Arrows2D.from_fields(
            colors=[rgb], radii=[0.02], draw_order=10.0), static=True)
        rec.log(f"{base}/trail", rr.LineStrips2D.from_fields(
            colors=[(*rgb, 170)], radii=[TRAIL_M], draw_order=5.0), static=True)
        rec.log(f"{base}/estimate", rr.Points2D.from_fields(
            colors=[(*rgb, 200)], radii=[ESTIMATE_DOT_M], show_labels=False,
            draw_order=8.0), static=True)
        rec.log(f"{base}/estimate_heading", rr.Arrows2D.from_fields(
            colors=[(*rgb, 200)], radii=[0.012], draw_order=8.0), static=True)
        rec.log(f"{base}/particles", rr.Points2D.from_fields(
            colors=[faint], radii=[PARTICLE_DOT_M], labels=[f"robot {r} particle"],
            show_labels=False, draw_order=6.0), static=True)
        for name in ("loc_error_m", "neff"):
            rec.log(f"robots/{r}/{name}", rr.SeriesLines(colors=[rgb], names=[f"robot {r}"]),
                    static=True)
    for path, name in SERIES.items():
        rec.log(path, rr.SeriesLines(names=[name]), static=True)
    rec.log("arena/maps/mask", rr.AnnotationContext(
        [rr.AnnotationInfo(id=k, label=label, color=rgb) for k, label, rgb in MASK_CLASSES]),
        static=True)
    rec.log("robots", rr.TextDocument("FSM modes: " + ", ".join(mode_names)), static=True)


def log_field(rec: rr.RecordingStream, half: float, richness: np.ndarray,
              blob_centres: np.ndarray | None) -> None:
    """Static: the hidden richness field (evaluator's view) and the true blob centres."""
    log_map(rec, "richness", richness, half, vmax=1.0)
    if blob_centres is not None and len(blob_centres):
        rec.log("arena/hotspots/true", rr.Points2D(
            np.asarray(blob_centres, dtype=float).reshape(-1, 2), radii=0.07,
            colors=[BLOB_CENTRE_RGB], labels=[f"blob {k}" for k in range(len(blob_centres))],
            show_labels=False, draw_order=7.0), static=True)


# ------------------------------------------------------------------ maps

def map_rgba(name: str, grid: np.ndarray, vmax: float) -> np.ndarray:
    """The map ``name`` coloured as (G, G, 4) uint8 by :data:`MAP_STYLE`; rows stay y."""
    rule = MAP_STYLE[name][1]
    kind, _, arg = rule.partition(":")
    g = np.nan_to_num(np.asarray(grid, dtype=float))
    if kind == "mask":
        rgba = np.array([int(v) for v in arg.split(",")], dtype=np.uint8)
        out = np.zeros((*g.shape, 4), dtype=np.uint8)
        out[g > 0] = rgba
        return out
    if kind == "log":
        top = np.log1p(max(vmax, 1.0))
        norm = np.log1p(np.clip(g, 0.0, None)) / top
        out = (colormaps[arg](np.clip(norm, 0.0, 1.0) * 0.9) * 255).astype(np.uint8)
        out[g <= 0, 3] = 0  # never: transparent
        return out
    norm = np.clip(g / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(g)
    return (colormaps[arg](norm) * 255).astype(np.uint8)


def _place(rec: rr.RecordingStream, path: str, cells: int, half: float) -> None:
    size = 2.0 * half / cells  # pixel (i, j) covers cell column i, row j: x, y in metres
    rec.log(path, rr.Transform3D(translation=[-half, -half, 0.0], scale=[size, size, 1.0]),
            static=True)


def log_map(rec: rr.RecordingStream, name: str, grid: np.ndarray, half: float,
            vmax: float, static: bool = False) -> None:
    """One map at the stream's current time: coloured image and raw values, in metres."""
    g = np.asarray(grid)
    path = f"arena/maps/{name}"
    _place(rec, path, g.shape[0], half)
    order = -20.0 if name == "richness" else -10.0
    static = static or name == "richness"
    rec.log(f"{path}/image", rr.Image(map_rgba(name, g, vmax), draw_order=order), static=static)
    rec.log(f"{path}/raw", rr.Tensor(g.astype(np.float32), dim_names=("y", "x")), static=static)


def log_mask(rec: rr.RecordingStream, visited: np.ndarray, blob_mask: np.ndarray,
             half: float) -> None:
    """The paper's blob-vs-coverage mask as segmentation classes (value + 1)."""
    from rant.core.coverage import coverage_mask

    cls = (coverage_mask(visited > 0, blob_mask) + 1).astype(np.uint8)
    _place(rec, "arena/maps/mask", cls.shape[0], half)
    rec.log("arena/maps/mask/image", rr.SegmentationImage(cls, draw_order=-10.0))


def team_metrics(maps: Mapping[str, np.ndarray],
                 blob_mask: np.ndarray | None) -> dict[str, float]:
    """Coverage, recall, blocked fraction and confirmed samples of one set of maps."""
    out: dict[str, float] = {}
    if "V" in maps:
        v = np.asarray(maps["V"]) > 0
        out["team/world_coverage"] = float(v.mean())
        if blob_mask is not None and blob_mask.any():
            out["team/blob_recall"] = float((v & blob_mask).sum() / blob_mask.sum())
    if "B" in maps:
        out["team/blocked_fraction"] = float((np.asarray(maps["B"]) > 0).mean())
    if "C" in maps:
        out["team/samples_confirmed"] = float(np.asarray(maps["C"]).sum())
    return out


def log_maps(rec: rr.RecordingStream, tick: int, period_s: float,
             maps: Mapping[str, np.ndarray], half: float, vmax: Mapping[str, float],
             blob_mask: np.ndarray | None) -> None:
    """One snapshot of the shared maps at ``tick``: images, raw values, mask, team series."""
    set_time(rec, tick, period_s)
    for name in TIME_MAPS:
        if name in maps:
            log_map(rec, name, maps[name], half, vmax.get(name, 1.0))
    if blob_mask is not None and "V" in maps:
        log_mask(rec, np.asarray(maps["V"]), blob_mask, half)
    for path, value in team_metrics(maps, blob_mask).items():
        rec.log(path, rr.Scalars(value))


# ------------------------------------------------------------------ robots

def heading_vectors(theta: np.ndarray) -> np.ndarray:
    """Arrow vectors (k, 2) of headings ``theta`` (from +y towards +x), :data:`HEADING_M` long."""
    th = np.asarray(theta, dtype=float)
    return HEADING_M * np.column_stack([np.sin(th), np.cos(th)])


def send_poses(rec: rr.RecordingStream, path: str, ticks: np.ndarray, x: np.ndarray,
               y: np.ndarray, theta: np.ndarray, period_s: float,
               labels: Sequence[str] | None = None, arrows: str | None = None) -> None:
    """Positions at ``path`` (Points2D) and headings at ``arrows`` (Arrows2D), many ticks."""
    if len(ticks) == 0:
        return
    pos = np.column_stack([x, y]).astype(float)
    idx = times(ticks, period_s)
    cols = (rr.Points2D.columns(positions=pos) if labels is None
            else rr.Points2D.columns(positions=pos, labels=list(labels)))
    rec.send_columns(path, indexes=idx, columns=cols)
    if arrows is not None:
        rec.send_columns(arrows, indexes=idx, columns=rr.Arrows2D.columns(
            origins=pos, vectors=heading_vectors(theta)))


def trail_pieces(ticks: np.ndarray, x: np.ndarray, y: np.ndarray, every: int = TRAIL_TICKS,
                 final: bool = True) -> tuple[np.ndarray, list[np.ndarray], int]:
    """A track cut into pieces of ``every`` ticks, each starting where the one before ended.

    Returns each piece's last tick, its points (k, 2), and the index where the unfinished
    last piece begins (``final`` False: that piece is left for the caller to carry into the
    next call; True: it is emitted too). Together the pieces draw the whole track with no
    gap; a break in ``ticks`` (a robot dead, then back) starts a new piece, not a jump.
    """
    t = np.asarray(ticks, dtype=np.int64)
    out_t: list[int] = []
    out_s: list[np.ndarray] = []
    n = len(t)
    breaks = [0, *(np.flatnonzero(np.diff(t) != 1) + 1).tolist(), n]
    keep = n
    for seg, (a, b) in enumerate(itertools.pairwise(breaks)):
        last_seg = seg == len(breaks) - 2
        for lo in range(a, b - 1, every):  # a piece spans [lo, lo + every], ends shared
            hi = min(lo + every, b - 1)
            if last_seg and not final and hi - lo < every:
                keep = lo  # unfinished: carried over
                break
            out_t.append(int(t[hi]))
            out_s.append(np.column_stack([x[lo:hi + 1], y[lo:hi + 1]]).astype(float))
        else:
            if last_seg and not final:
                keep = max(a, b - 1)  # the last point starts the next piece
    return np.asarray(out_t, dtype=np.int64), out_s, keep


def send_trail(rec: rr.RecordingStream, robot: int, piece_ticks: np.ndarray,
               strips: list[np.ndarray], period_s: float) -> None:
    """Trajectory pieces of ``robot`` as LineStrips2D rows (one strip per row)."""
    if len(strips):
        rec.send_columns(f"arena/robots/{robot}/trail", indexes=times(piece_ticks, period_s),
                         columns=rr.LineStrips2D.columns(strips=strips))


def send_particles(rec: rr.RecordingStream, robot: int, ticks: np.ndarray, px: np.ndarray,
                   py: np.ndarray, period_s: float) -> None:
    """Particle clouds (M, K), NaN-padded, one row of up to K points per tick."""
    if len(ticks) == 0:
        return
    px, py = np.atleast_2d(px), np.atleast_2d(py)
    keep = np.isfinite(px) & np.isfinite(py)
    pos = np.column_stack([px[keep], py[keep]])
    cols = rr.Points2D.columns(positions=pos).partition(keep.sum(axis=1))
    rec.send_columns(f"arena/robots/{robot}/particles", indexes=times(ticks, period_s),
                     columns=cols)


def send_series(rec: rr.RecordingStream, path: str, ticks: np.ndarray, values: np.ndarray,
                period_s: float) -> None:
    """A Scalars time series of many ticks in one call."""
    if len(ticks):
        rec.send_columns(path, indexes=times(ticks, period_s),
                         columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def mode_changes(modes: Sequence[str], last: str | None = None) -> list[int]:
    """Indices of ``modes`` where the FSM mode differs from the one before (``last`` first)."""
    out = []
    for k, m in enumerate(modes):
        if m != last:
            out.append(k)
            last = m
    return out


def send_modes(rec: rr.RecordingStream, robot: int, ticks: np.ndarray, modes: Sequence[str],
               period_s: float) -> None:
    """FSM mode changes of ``robot`` by name, one TextLog row each."""
    if len(ticks):
        rec.send_columns(f"robots/{robot}/mode", indexes=times(ticks, period_s),
                         columns=rr.TextLog.columns(text=[f"robot {robot}: {m}" for m in modes],
                                                    level=["INFO"] * len(modes)))


def log_blocks(rec: rr.RecordingStream, discs: Sequence[Sequence[float]]) -> None:
    """Every BLOCK disc (x, y, r) so far, at the stream's current time."""
    d = np.asarray(discs, dtype=float).reshape(-1, 3)
    rec.log("arena/blocks", rr.Ellipses2D(centers=d[:, :2], half_sizes=d[:, [2, 2]],
                                          colors=[BLOCK_RGB], draw_order=9.0))


def log_validated(rec: rr.RecordingStream, points: Sequence[Sequence[float]]) -> None:
    """Every validated hotspot claim (x, y) so far, at the stream's current time."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    rec.log("arena/hotspots/validated", rr.Points2D(
        p, radii=0.1, colors=[VALIDATED_RGB], labels=[f"hotspot {k + 1}" for k in range(len(p))],
        draw_order=9.5))
