"""The supervisor's pure core: answers radio-up messages, keeps the maps, judges hotspots.

No transport here: the supervisor process feeds :meth:`Referee.handle` with the radio
messages of one tick (already in canonical order) and publishes what it returns, then
calls :meth:`Referee.end_tick`. Given the config, the seed and the inputs, every reply
and every saved file is deterministic.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rant.core.config import Config
from rant.core.coverage import coverage_mask
from rant.core.messages import Block, Bullseye, SampleRequest, SampleResponse, StopAll, Telemetry
from rant.core.rng import stream
from supervisor.field import Field, build_field, gradient
from supervisor.maps import SharedMaps

MODES = ("EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE")
MODE_CODE = {name: k for k, name in enumerate(MODES)}

Reply = SampleResponse | Block | StopAll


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


class Referee:
    """Holds the field and maps; turns radio-up messages into radio-down replies."""

    def __init__(self, cfg: Config, seed: int) -> None:
        """Build the field from ``supervisor.field_seed`` (or ``seed``) and empty maps."""
        s = cfg.supervisor
        field_seed = s.field_seed if s.field_seed >= 0 else seed
        self.cfg = cfg
        self.seed = seed
        self.coordination = cfg.run.coordination
        self.field: Field = build_field(cfg, stream(field_seed, "supervisor", 0, "placement"),
                                        stream(field_seed, "supervisor", 0, "field"))
        self.maps = SharedMaps(self.field.grid, s.evaporation)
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
