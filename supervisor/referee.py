"""The supervisor's pure core: answers radio-up messages, keeps the maps, judges hotspots.

No transport here: the supervisor process feeds :meth:`Referee.handle` with the radio
messages of one tick (already in canonical order) and publishes what it returns, then
calls :meth:`Referee.end_tick`. Given the config, the seed and the inputs, every reply
and every saved file is deterministic. It implements :class:`rant.core.contract.Judge`,
``state``/``restore`` included: a checkpoint holds plain data only (docs/supervisor.md).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from rant.core.config import Config
from rant.core.contract import Judge
from rant.core.coverage import coverage_mask
from rant.core.files import npz_bytes, write_atomic
from rant.core.messages import Block, Bullseye, SampleRequest, SampleResponse, StopAll, Telemetry
from rant.core.plain import Reader, State, StateError
from rant.core.rng import stream
from supervisor.field import Field, build_field, gradient
from supervisor.maps import SharedMaps
from supervisor.spill import RecordLog

MODES = ("EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE")
MODE_CODE = {name: k for k, name in enumerate(MODES)}

Reply = SampleResponse | Block | StopAll


def evaporation_per_tick(cfg: Config) -> float:
    """The pheromone factor of one tick: ``evaporation`` per ``evaporation_step_s`` (0 = a tick)."""
    s = cfg.supervisor
    if s.evaporation_step_s == 0:
        return s.evaporation
    return float(s.evaporation ** (cfg.clock.period_s / s.evaporation_step_s))


# One TELEMETRY as a record of the log (its particles go to a second log of floats).
_ROW = np.dtype([("robot", "<i8"), ("tick", "<i8"), ("x", "<f8"), ("y", "<f8"),
                 ("theta", "<f8"), ("mode", "<i8"), ("neff", "<f8"), ("count", "<i8")])
_ROW_NAMES = ("robot", "tick", "x", "y", "theta", "mode", "neff", "count")
TELEMETRY_LOG = "telemetry_log.bin"  # in the run folder: the rows, then the particles
PARTICLES_LOG = "telemetry_particles.bin"


class _TelemetryLog:
    """Columns of every TELEMETRY received, plus its raw particle subsample.

    Kept in two :class:`supervisor.spill.RecordLog` s: in files of the run folder once
    :meth:`Referee.spill_to` is called (a checkpoint then keeps only their lengths), in
    memory otherwise (a checkpoint carries the columns).
    """

    def __init__(self, spill: Path | None = None) -> None:
        """``spill``: the run folder for the log files, or None to keep it in memory."""
        self.spill = spill
        self.rows = RecordLog(spill / TELEMETRY_LOG if spill else None, _ROW)
        self.particles = RecordLog(spill / PARTICLES_LOG if spill else None, "<f8")

    def add(self, m: Telemetry) -> None:
        """Append one TELEMETRY message."""
        self.rows.append(np.array([(m.robot, m.tick, m.x, m.y, m.theta, MODE_CODE[m.mode],
                                    m.neff, len(m.particles))], dtype=_ROW))
        self.particles.append(np.array(m.particles, dtype="<f8"))

    def columns(self) -> dict[str, np.ndarray]:
        """Each column of the rows, contiguous (robot, tick, x, y, theta, mode, neff)."""
        rows = self.rows.array()
        return {k: np.ascontiguousarray(rows[k]) for k in _ROW_NAMES}

    def particle_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Snapshots with particles as robot, tick (M,) and px, py (M, K), NaN-padded.

        TELEMETRY carries the particles flattened as x0, y0, x1, y1, ...
        """
        cols, flat = self.columns(), self.particles.array()
        counts = cols["count"]
        starts = np.cumsum(counts) - counts
        keep = np.flatnonzero(counts >= 2)
        width = int((counts[keep] // 2).max()) if keep.size else 0
        px = np.full((len(keep), width), np.nan)
        py = np.full((len(keep), width), np.nan)
        for row, k in enumerate(keep.tolist()):
            pairs = int(counts[k]) // 2
            xy = flat[starts[k]:starts[k] + 2 * pairs]
            px[row, :pairs] = xy[0::2]
            py[row, :pairs] = xy[1::2]
        return cols["robot"][keep], cols["tick"][keep], px, py

    def state(self) -> State:
        """In files: how many rows and particle values they hold. In memory: the log as
        columns plus the particles flattened with their counts."""
        if self.spill is not None:
            return {"rows": self.rows.count(), "particles": self.particles.count()}
        c = self.columns()
        return {"robot": c["robot"], "tick": c["tick"], "x": c["x"], "y": c["y"],
                "theta": c["theta"], "mode": c["mode"], "neff": c["neff"],
                "particles": self.particles.array().copy(), "particle_counts": c["count"]}

    @classmethod
    def restore(cls, r: Reader, spill: Path | None = None) -> _TelemetryLog:
        """The log of :meth:`state`, every column checked; with ``spill``, a state of
        lengths cuts the files there back to them."""
        log = cls(spill)
        if "rows" in r.tree:
            r.keys(("rows", "particles"))
            if spill is None:
                raise r.error("rows", "a checkpoint of a supervisor that logged to files "
                                      "(its run folder) cannot be resumed in memory")
            n_rows, n_values = r.integer("rows", 0), r.integer("particles", 0)
            try:  # checked before the files are cut back
                counts = log.rows.peek(n_rows)["count"]
                log.particles.peek(n_values)
            except StateError as exc:
                raise r.error("rows", str(exc)) from None
            if int(counts.sum()) != n_values:
                raise r.error("particles", "differs from the sum of the rows' particle counts")
            log.rows.truncate(n_rows)
            log.particles.truncate(n_values)
            return log
        r.keys(("robot", "tick", "x", "y", "theta", "mode", "neff", "particles",
                "particle_counts"))
        n = r.array("robot", "i", (None,)).shape[0]
        robot, tick, mode, counts = (r.array(k, "i", (n,)) for k in
                                     ("robot", "tick", "mode", "particle_counts"))
        x, y, theta, neff = (r.array(k, "f", (n,)) for k in ("x", "y", "theta", "neff"))
        flat = r.array("particles", "f", (None,))
        if (robot < 0).any() or (tick < 0).any() or (counts < 0).any():
            raise r.error("robot", "robot ids, ticks and particle counts are non-negative")
        if ((mode < 0) | (mode >= len(MODES))).any():
            raise r.error("mode", f"mode codes are 0..{len(MODES) - 1}")
        if int(counts.sum()) != flat.shape[0]:
            raise r.error("particles", "length differs from the sum of particle_counts")
        rows = np.zeros(n, dtype=_ROW)
        for key, col in (("robot", robot), ("tick", tick), ("x", x), ("y", y),
                         ("theta", theta), ("mode", mode), ("neff", neff), ("count", counts)):
            rows[key] = col
        log.rows.append(rows)
        log.particles.append(np.asarray(flat, dtype="<f8"))
        return log


# Items of a validated hotspot claim in hotspots.json, with their types.
_CLAIM_INTS = ("blob", "tick", "robot", "seq")
_CLAIM_FLOATS = ("x", "y", "error_m")
_STATE_VERSION = 1  # of Referee.state(); a checkpoint of another version is refused


class Referee(Judge):
    """Holds the field and maps; turns radio-up messages into radio-down replies."""

    stop_reason: str = ""  # a plain attribute, where the Judge protocol asks a readable one

    def __init__(self, cfg: Config, seed: int) -> None:
        """Build the field from ``supervisor.field_seed`` (or ``seed``) and empty maps."""
        s = cfg.supervisor
        field_seed = s.field_seed if s.field_seed >= 0 else seed
        self.cfg = cfg
        self.seed = seed
        self.coordination = cfg.run.coordination
        self.field: Field = build_field(cfg, stream(field_seed, "supervisor", 0, "placement"),
                                        stream(field_seed, "supervisor", 0, "field"))
        self.maps = SharedMaps(self.field.grid, evaporation_per_tick(cfg))
        self._noise = stream(seed, "supervisor", 0, "sample")
        self.discovered = np.zeros(len(self.field.centres_m), dtype=bool)
        self.validated: list[dict[str, Any]] = []
        self.rejected = {"duplicate": 0, "false": 0}
        self.stop_reason = ""
        self.stop_tick: int | None = None
        self.counts = {"sample_requests": 0, "blocked_samples": 0, "bullseyes": 0,
                       "telemetry": 0}
        self._telemetry = _TelemetryLog()
        self._spill: Path | None = None

    def spill_to(self, run_dir: Path) -> None:
        """Log TELEMETRY to files in ``run_dir`` instead of memory (the supervisor process
        does: a long run's log would grow its memory without bound, supervisor.spill)."""
        self._spill = Path(run_dir)
        self._telemetry = _TelemetryLog(self._spill)

    @property
    def hotspots_found(self) -> int:
        """Number of validated hotspots so far."""
        return len(self.validated)

    # ------------------------------------------------------------------ one tick

    def handle(self, tick: int, msgs: list[SampleRequest | Bullseye | Telemetry],
               live: list[int]) -> list[Reply]:
        """Process one tick's radio-up messages; return replies (each to ``robot``)."""
        live_sorted = sorted(set(live))
        live_set = set(live_sorted)
        replies: list[Reply] = []
        for m in msgs:
            if isinstance(m, SampleRequest):
                resp = self._sample(tick, m)
                if m.robot in live_set:
                    replies.append(resp)
            elif isinstance(m, Bullseye):
                disc = self._bullseye(tick, m)
                if disc is not None and self.coordination:
                    x, y, r = disc
                    replies.extend(Block(robot=k, tick=tick, x=x, y=y, r=r)
                                   for k in live_sorted)
            elif isinstance(m, Telemetry):
                self.counts["telemetry"] += 1
                self._telemetry.add(m)
        if not self.stop_reason and self.hotspots_found >= self.cfg.supervisor.hotspots_to_stop:
            self.stop_reason = "all_hotspots"
            self.stop_tick = tick
            replies.extend(StopAll(robot=k, tick=tick, reason=self.stop_reason,
                                   hotspots=self.hotspots_found) for k in live_sorted)
        return replies

    def end_tick(self, tick: int) -> None:
        """Close tick ``tick``: the pheromone evaporates once (paper eq. 5)."""
        self.maps.evaporate()

    # ------------------------------------------------------------------ checkpoint

    def state(self) -> State:
        """Everything a run changes, as plain data: maps, hotspot state, counts, telemetry
        log, the sample-noise stream; plus the field, so a restore can check it is this one."""
        return {"version": _STATE_VERSION, "field": dict(self.field.arrays()),
                "maps": self.maps.state(), "noise_rng": dict(self._noise.bit_generator.state),
                "discovered": self.discovered.copy(),
                "validated": [{**v, "center_m": list(v["center_m"])} for v in self.validated],
                "rejected": dict(self.rejected), "stop_reason": self.stop_reason,
                "stop_tick": self.stop_tick, "counts": dict(self.counts),
                "telemetry": self._telemetry.state()}

    def restore(self, state: State) -> None:
        """Carry on from :meth:`state` of a referee of the same config and seed.

        Everything is checked before anything is changed; a field other than this run's
        (another config, seed or field seed) is refused.
        """
        r = Reader(state, "judge")
        r.keys(("version", "field", "maps", "noise_rng", "discovered", "validated",
                "rejected", "stop_reason", "stop_tick", "counts", "telemetry"))
        r.integer("version", _STATE_VERSION, _STATE_VERSION)
        fr = r.child("field")
        fr.keys(self.field.arrays())
        for key, mine in self.field.arrays().items():
            theirs = fr.array(key, mine.dtype.kind, mine.shape, mine.dtype.itemsize)
            if not np.array_equal(theirs, mine):
                raise fr.error(key, "differs from this run's field (another config or seed)")
        maps = SharedMaps(self.field.grid, self.maps.evaporation)
        maps.restore(r.child("maps"))
        noise = r.generator("noise_rng")
        k = len(self.field.centres_m)
        discovered = r.array("discovered", "b", (k,))
        validated = []
        for c in r.children("validated"):
            c.keys((*_CLAIM_INTS, *_CLAIM_FLOATS, "center_m", "blocked"))
            claim: dict[str, Any] = {name: c.integer(name, 0) for name in _CLAIM_INTS}
            claim.update({name: c.real(name) for name in _CLAIM_FLOATS})
            centre = c.sequence("center_m")
            if len(centre) != 2 or not all(type(v) is float for v in centre):
                raise c.error("center_m", "expected two floats")
            if claim["blob"] >= k or not discovered[claim["blob"]]:
                raise c.error("blob", "not a discovered blob")
            claim["center_m"] = list(centre)
            claim["blocked"] = c.boolean("blocked")
            validated.append({key: claim[key] for key in (
                "blob", "tick", "robot", "seq", "x", "y", "center_m", "error_m", "blocked")})
        if len(validated) != int(discovered.sum()):
            raise r.error("validated", "one validated claim per discovered blob")
        rr = r.child("rejected")
        rr.keys(self.rejected)
        rejected = {key: rr.integer(key, 0) for key in self.rejected}
        cr = r.child("counts")
        cr.keys(self.counts)
        counts = {key: cr.integer(key, 0) for key in self.counts}
        stop_reason = r.string("stop_reason", ("", "all_hotspots"))
        stop_tick = r.optional_integer("stop_tick", 0)
        if (stop_tick is None) != (stop_reason == ""):
            raise r.error("stop_tick", "set exactly when stop_reason is")
        telemetry = _TelemetryLog.restore(r.child("telemetry"), self._spill)
        # All checked: now take it.
        self.maps = maps
        self._noise.bit_generator.state = noise
        self.discovered = discovered.copy()
        self.validated = validated
        self.rejected = rejected
        self.counts = counts
        self.stop_reason = stop_reason
        self.stop_tick = stop_tick
        self._telemetry = telemetry

    # ------------------------------------------------------------------ messages

    def _sample(self, tick: int, m: SampleRequest) -> SampleResponse:
        """Noisy R and grad R at the requested (estimated) pose; then record the sample."""
        s = self.cfg.supervisor
        self.counts["sample_requests"] += 1
        i, j = self.field.grid.index(m.x, m.y)
        # Three draws per request whatever the outcome, so the noise stream stays aligned.
        nr, ngx, ngy = self._noise.normal(0.0, 1.0, size=3)
        blocked = self.maps.blocked(i, j)
        if blocked:
            self.counts["blocked_samples"] += 1
            r = gx = gy = 0.0
        else:
            gx0, gy0 = self.field.grad(i, j)
            r = self.field.value(i, j) + s.sample_noise_sigma * float(nr)
            gx = gx0 + s.gradient_noise_sigma * float(ngx)
            gy = gy0 + s.gradient_noise_sigma * float(ngy)
        pher = pgx = pgy = 0.0
        if self.coordination:
            pher = float(self.maps.P[j, i])
            pgx, pgy = gradient(self.maps.P, i, j, self.field.grid.cell_m)
        self.maps.deposit(i, j)
        return SampleResponse(robot=m.robot, tick=tick, seq=m.seq, x=m.x, y=m.y, r=r,
                              gx=gx, gy=gy, blocked=blocked, pheromone=pher, pgx=pgx, pgy=pgy)

    def _bullseye(self, tick: int, m: Bullseye) -> tuple[float, float, float] | None:
        """Validate a claim against the true centres; the new disc (x, y, r) or None."""
        s = self.cfg.supervisor
        self.counts["bullseyes"] += 1
        centres = self.field.centres_m
        d = np.hypot(centres[:, 0] - m.x, centres[:, 1] - m.y)
        near = d <= s.bullseye_radius_m
        if not near.any():
            self.rejected["false"] += 1
            return None
        fresh = near & ~self.discovered
        if not fresh.any():
            self.rejected["duplicate"] += 1
            return None
        k = int(np.argmin(np.where(fresh, d, np.inf)))
        self.discovered[k] = True
        cx, cy = float(centres[k, 0]), float(centres[k, 1])
        if self.coordination:
            self.maps.block(cx, cy, s.block_radius_m)
        self.validated.append({"blob": k, "tick": tick, "robot": m.robot, "seq": m.seq,
                               "x": m.x, "y": m.y, "center_m": [cx, cy],
                               "error_m": float(d[k]), "blocked": self.coordination})
        return cx, cy, s.block_radius_m

    # ------------------------------------------------------------------ output

    def hotspots_record(self) -> dict[str, Any]:
        """What hotspots.json holds: validated claims, rejections, the STOP_ALL tick."""
        return {"hotspots_found": self.hotspots_found,
                "hotspots_to_stop": self.cfg.supervisor.hotspots_to_stop,
                "validated": self.validated,
                "rejected": dict(self.rejected),
                "stop_reason": self.stop_reason,
                "stop_tick": self.stop_tick,
                "counts": dict(self.counts),
                "blob_centers_m": self.field.centres_m.tolist()}

    def maps_state(self) -> dict[str, np.ndarray]:
        """The shared maps now (views: copy before keeping them)."""
        mp = self.maps
        return {"P": mp.P, "V": mp.V, "B": mp.B, "C": mp.C}

    def save(self, run_dir: Path) -> None:
        """Write maps.npz, telemetry.npz, particles.npz, hotspots.json (read by
        rant.analysis.rundata)."""
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        f, mp = self.field, self.maps
        h = f.grid.half_size_m
        np.savez_compressed(run_dir / "maps.npz", R=f.R, blob_mask=f.blob_mask,
                            blob_labels=f.blob_labels, P=mp.P, V=mp.V, B=mp.B, C=mp.C,
                            mask=coverage_mask(mp.V, f.blob_mask), blob_centers=f.centres_m,
                            extent=np.array([-h, h, -h, h]))
        c = self._telemetry.columns()
        np.savez_compressed(
            run_dir / "telemetry.npz", robot=c["robot"], tick=c["tick"], x=c["x"], y=c["y"],
            theta=c["theta"], mode=c["mode"].astype(np.int8), neff=c["neff"],
            mode_names=np.array(MODES))
        robot, tick, px, py = self._telemetry.particle_arrays()
        # Stored, not deflated: particle positions are float noise that zlib shrinks by about
        # 9 % (4.65 -> 4.24 MB in a 600-s mission) for 0.25 s of CPU, a run's largest write.
        write_atomic(run_dir / "particles.npz",
                     npz_bytes({"robot": robot, "tick": tick, "px": px, "py": py},
                               compress=False))
        (run_dir / "hotspots.json").write_text(json.dumps(self.hotspots_record(), indent=2)
                                               + "\n", encoding="utf-8")
