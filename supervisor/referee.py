"""The supervisor's pure core: answers radio-up messages, keeps the maps, judges hotspots.

No transport here: the supervisor process feeds :meth:`Referee.handle` with the radio
messages of one tick (already in canonical order) and publishes what it returns, then
calls :meth:`Referee.end_tick`. Given the config, the seed and the inputs, every reply
and every saved file is deterministic. It implements :class:`rant.core.contract.Judge`,
``state``/``restore`` included: a checkpoint holds plain data only (docs/supervisor.md).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rant.core.config import Config
from rant.core.contract import Judge
from rant.core.coverage import coverage_mask
from rant.core.messages import Block, Bullseye, SampleRequest, SampleResponse, StopAll, Telemetry
from rant.core.plain import Reader, State
from rant.core.rng import stream
from supervisor.field import Field, build_field, gradient
from supervisor.maps import SharedMaps

MODES = ("EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE")
MODE_CODE = {name: k for k, name in enumerate(MODES)}

Reply = SampleResponse | Block | StopAll


def evaporation_per_tick(cfg: Config) -> float:
    """The pheromone factor of one tick: ``evaporation`` per ``evaporation_step_s`` (0 = a tick)."""
    s = cfg.supervisor
    if s.evaporation_step_s == 0:
        return s.evaporation
    return float(s.evaporation ** (cfg.clock.period_s / s.evaporation_step_s))


@dataclass
class _TelemetryLog:
    """Columns of every TELEMETRY received, plus its raw particle subsample."""

    rows: list[tuple[int, int, float, float, float, int, float]] = field(default_factory=list)
    particles: list[list[float]] = field(default_factory=list)

    def add(self, m: Telemetry) -> None:
        """Append one TELEMETRY message."""
        self.rows.append((m.robot, m.tick, m.x, m.y, m.theta, MODE_CODE[m.mode], m.neff))
        self.particles.append(list(m.particles))

    def particle_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Snapshots with particles as robot, tick (M,) and px, py (M, K), NaN-padded.

        TELEMETRY carries the particles flattened as x0, y0, x1, y1, ...
        """
        keep = [k for k, p in enumerate(self.particles) if len(p) >= 2]
        width = max((len(self.particles[k]) // 2 for k in keep), default=0)
        px = np.full((len(keep), width), np.nan)
        py = np.full((len(keep), width), np.nan)
        for row, k in enumerate(keep):
            xy = np.asarray(self.particles[k][: 2 * (len(self.particles[k]) // 2)])
            px[row, : xy.size // 2] = xy[0::2]
            py[row, : xy.size // 2] = xy[1::2]
        robot = np.array([self.rows[k][0] for k in keep], dtype=np.int64)
        tick = np.array([self.rows[k][1] for k in keep], dtype=np.int64)
        return robot, tick, px, py

    def state(self) -> State:
        """The log as columns plus the particles flattened with their counts."""
        cols = list(zip(*self.rows, strict=True)) if self.rows else [()] * 7
        return {"robot": np.array(cols[0], dtype=np.int64),
                "tick": np.array(cols[1], dtype=np.int64),
                "x": np.array(cols[2], dtype=float), "y": np.array(cols[3], dtype=float),
                "theta": np.array(cols[4], dtype=float),
                "mode": np.array(cols[5], dtype=np.int64),
                "neff": np.array(cols[6], dtype=float),
                "particles": np.fromiter(itertools.chain.from_iterable(self.particles), float,
                                         sum(map(len, self.particles))),
                "particle_counts": np.array([len(p) for p in self.particles], dtype=np.int64)}

    @classmethod
    def restore(cls, r: Reader) -> _TelemetryLog:
        """The log of :meth:`state`, every column checked."""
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
        log = cls()
        log.rows = list(zip(robot.tolist(), tick.tolist(), x.tolist(), y.tolist(),
                            theta.tolist(), mode.tolist(), neff.tolist(), strict=True))
        ends = np.cumsum(counts).tolist()
        values = flat.tolist()
        log.particles = [values[e - c:e] for e, c in zip(ends, counts.tolist(), strict=True)]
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
        telemetry = _TelemetryLog.restore(r.child("telemetry"))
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
        rows = self._telemetry.rows
        cols = list(zip(*rows, strict=True)) if rows else [()] * 7
        np.savez_compressed(
            run_dir / "telemetry.npz",
            robot=np.array(cols[0], dtype=np.int64), tick=np.array(cols[1], dtype=np.int64),
            x=np.array(cols[2], dtype=float), y=np.array(cols[3], dtype=float),
            theta=np.array(cols[4], dtype=float), mode=np.array(cols[5], dtype=np.int8),
            neff=np.array(cols[6], dtype=float), mode_names=np.array(MODES))
        robot, tick, px, py = self._telemetry.particle_arrays()
        np.savez_compressed(run_dir / "particles.npz", robot=robot, tick=tick, px=px, py=py)
        (run_dir / "hotspots.json").write_text(json.dumps(self.hotspots_record(), indent=2)
                                               + "\n", encoding="utf-8")
