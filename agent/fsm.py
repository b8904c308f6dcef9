"""Behaviour controller of one robot (paper III-C): EXPLORE / BLOB / RECOVER plus unstuck.

Pure and tick-driven: each call takes the time, the pose estimate (or None), the IR arcs
and the samples answered this tick, and returns a forward speed ``v`` (m/s) and a turn
rate ``w`` (rad/s, positive = heading grows, i.e. clockwise seen from above, the paper's
+y-towards-+x convention). Randomness (the exploratory turn term, unstuck direction)
comes from the generator handed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, NamedTuple

import numpy as np

from agent.pf import Pose
from rant.core.angles import wrap_angle
from rant.core.config import FSMSection
from rant.core.messages import Mode

EXPLORE: Final = "EXPLORE"
BLOB: Final = "BLOB"
RECOVER: Final = "RECOVER"
UNSTUCK: Final = "UNSTUCK"


class IrArcs(NamedTuple):
    """IR readings grouped by arc, each normalised to [0, 1] (1 = contact)."""

    front_left: float
    front_right: float
    left: float
    right: float


@dataclass(frozen=True)
class Sample:
    """One answered SAMPLE_REQUEST: richness and cues at the requested point."""

    x: float
    y: float
    r: float
    gx: float
    gy: float
    blocked: bool = False
    pheromone: float = 0.0
    pgx: float = 0.0
    pgy: float = 0.0


@dataclass(frozen=True)
class Disc:
    """A circular region to keep out of (own blob centre or supervisor's BLOCK), metres."""

    x: float
    y: float
    r: float


class Command(NamedTuple):
    """What the controller wants this tick; ``bullseye`` is a blob centre to announce.

    This, :class:`IrArcs` and ``Pose`` are named tuples: made every tick, they cost half
    what a frozen dataclass costs.
    """

    v: float
    w: float
    mode: Mode
    bullseye: tuple[float, float] | None = None


@dataclass
class Weather:
    """The weather-dependent gains the controller adapts to (paper III-E)."""

    speed_factor: float = 1.0
    gradient_gain: float = 1.0


def bearing(dx: float, dy: float) -> float:
    """Heading (rad, +y towards +x) of the direction (dx, dy)."""
    return math.atan2(dx, dy)




def angle_diff(a: float, b: float) -> float:
    """a - b wrapped into [-pi, pi)."""
    return wrap_angle(a - b)


@dataclass
class _Survey:
    """Spiral around a found centre before it is claimed (BLOB's local search)."""

    cx: float
    cy: float
    since_s: float
    direction: float = 0.0  # +1 clockwise (theta grows), -1 counter-clockwise; 0 = not set
    last_phi: float | None = None
    turned_rad: float = 0.0  # angle swept around the centre, in the spiral's direction
    wsum: float = 0.0  # richness-weighted sums of the survey's samples: their centroid
    wx: float = 0.0
    wy: float = 0.0

    def add(self, s: Sample, floor: float) -> None:
        """Weigh a sample by how far its richness rises above ``floor``."""
        w = max(0.0, s.r - floor)
        self.wsum, self.wx, self.wy = self.wsum + w, self.wx + w * s.x, self.wy + w * s.y

    def claim(self) -> tuple[float, float]:
        """Where the blob centre is: the weighted centroid, else the spiral's centre."""
        if self.wsum <= 0.0:
            return self.cx, self.cy
        return self.wx / self.wsum, self.wy / self.wsum


@dataclass
class _Blob:
    best: Sample
    since_s: float
    low_run: int = 0
    stall: int = 0
    last_r: float = 0.0
    survey: _Survey | None = None


@dataclass
class _Unstuck:
    until_reverse_s: float
    until_s: float
    direction: float
    resume: Mode


@dataclass
class Fsm:
    """State machine with its gains; call :meth:`step` once per tick."""

    p: FSMSection
    rng: np.random.Generator
    arena_half_m: float
    band_radius_m: float
    coordination: bool = True
    mode: Mode = EXPLORE
    forbidden: list[Disc] = field(default_factory=list)
    blocked: list[Disc] = field(default_factory=list)
    bullseyes: list[tuple[float, float]] = field(default_factory=list)
    _osc_w: float = 0.0
    _osc_next_s: float = 0.0
    _blob: _Blob | None = None
    _recover_from: tuple[float, float] | None = None
    _recover_since_s: float = 0.0
    _unstuck: _Unstuck | None = None
    _anchor: tuple[float, float] | None = None
    _anchor_s: float = 0.0
    _pher: tuple[float, float] = (0.0, 0.0)
    unstuck_count: int = 0

    # ------------------------------------------------------------------ public

    def add_block(self, x: float, y: float, r: float) -> None:
        """Remember a supervisor BLOCK disc (ignored when coordination is off)."""
        if self.coordination:
            self.blocked.append(Disc(x, y, r))

    def step(self, t: float, pose: Pose | None, ir: IrArcs, samples: list[Sample],
             weather: Weather, moved_pose: Pose | None = None) -> Command:
        """One control tick: consume samples, maybe switch mode, return (v, w).

        ``moved_pose`` is the pose used to detect being wedged (defaults to ``pose``).
        """
        bullseye = None
        for s in samples:
            bullseye = self._on_sample(t, s, pose) or bullseye
        if self.mode == BLOB and self._blob is not None and self._blob.survey is not None:
            bullseye = self._maybe_end_survey(t, pose) or bullseye
        if self.mode == RECOVER:
            self._maybe_end_recover(t, pose)
        if self._check_stuck(t, moved_pose or pose, ir):
            return Command(*self._unstuck_cmd(t, ir), UNSTUCK, bullseye)
        if self.mode == BLOB and pose is not None and self._blob is not None:
            v, w = self._blob_cmd(t, pose, ir, weather)
        elif self.mode == RECOVER:
            v, w = self._recover_cmd(pose, ir, weather)
        else:
            v, w = self._explore_cmd(t, pose, ir, weather)
        return Command(v, w, self.mode, bullseye)

    # ------------------------------------------------------------------ samples

    def _on_sample(self, t: float, s: Sample, pose: Pose | None) -> tuple[float, float] | None:
        """Update pheromone cue and BLOB state from one sample; a bullseye if one is declared."""
        if self.coordination:
            self._pher = (s.pgx, s.pgy)
        if self.mode in (EXPLORE, UNSTUCK) and self._unstuck is None:
            if s.r > self.p.blob_enter_val and not self._excluded(s.x, s.y, s.blocked):
                self.mode = BLOB
                self._blob = _Blob(best=s, since_s=t, last_r=s.r)
            return None
        if self.mode != BLOB or self._blob is None:
            return None
        b = self._blob
        b.last_r = s.r
        if s.blocked:  # the supervisor has validated this blob: nothing left to claim
            return self._leave_blob(t, pose, announce=False)
        if b.survey is not None:  # spiral in progress: only its end or timeout stops it
            if s.r > b.best.r:
                b.best = s
            b.survey.add(s, self.p.blob_enter_val)
            return None
        b.low_run = b.low_run + 1 if s.r < self.p.blob_exit_val else 0
        near = math.hypot(s.x - b.best.x, s.y - b.best.y) <= self.p.blob_reach_m
        if s.r > b.best.r + self.p.bullseye_improve_eps:
            b.best, b.stall = s, 0
        else:
            if s.r > b.best.r:
                b.best = s
            if near:
                b.stall += 1
        if b.low_run >= self.p.blob_exit_count or t - b.since_s >= self.p.blob_timeout_s:
            return self._leave_blob(t, pose, announce=b.best.r >= self.p.bullseye_min_val)
        if b.stall >= self.p.bullseye_patience:
            if self.p.survey_radius_m <= 0.0:
                if b.best.r >= self.p.bullseye_min_val:
                    return self._leave_blob(t, pose, announce=True)
            elif b.best.r >= self.p.survey_start_val:
                b.survey = _Survey(b.best.x, b.best.y, since_s=t)
                return None
        return None

    def _excluded(self, x: float, y: float, blocked: bool) -> bool:
        """True inside an own forbidden disc or (with coordination) a blocked one."""
        if self.coordination and blocked:
            return True
        return any(math.hypot(x - d.x, y - d.y) < d.r for d in self._discs())

    def _discs(self) -> list[Disc]:
        """The discs this robot keeps out of: its own blob centres (unless coordination is
        off and ``forbid_when_uncoordinated`` is false: strict OFF) and BLOCK discs (kept
        only with coordination on)."""
        own = self.forbidden if (self.coordination or self.p.forbid_when_uncoordinated) else []
        return own + self.blocked

    def _leave_blob(self, t: float, pose: Pose | None,
                    announce: bool) -> tuple[float, float] | None:
        """Forbid the blob centre, enter RECOVER; the centre if it is to be announced."""
        assert self._blob is not None
        sv = self._blob.survey
        c = sv.claim() if sv is not None else (self._blob.best.x, self._blob.best.y)
        self.forbidden.append(Disc(c[0], c[1], self.p.forbid_radius_m))
        self._blob = None
        self.mode = RECOVER
        self._recover_since_s = t
        self._recover_from = (pose.x, pose.y) if pose is not None else None
        if announce:
            self.bullseyes.append(c)
            return c
        return None

    def _survey_target_m(self, sv: _Survey) -> float:
        """Radius the spiral should be at now: one pitch further out per full turn."""
        p = self.p
        return 0.5 * p.survey_pitch_m + p.survey_pitch_m * sv.turned_rad / (2.0 * math.pi)

    def _maybe_end_survey(self, t: float, pose: Pose | None) -> tuple[float, float] | None:
        """Track the angle swept around the centre; claim it once the spiral is complete."""
        assert self._blob is not None and self._blob.survey is not None
        sv = self._blob.survey
        if pose is not None:
            dx, dy = pose.x - sv.cx, pose.y - sv.cy
            if math.hypot(dx, dy) > 1e-6:
                phi = bearing(dx, dy)
                if sv.direction == 0.0:  # turn the way the robot already faces
                    sv.direction = 1.0 if angle_diff(pose.theta, phi) >= 0.0 else -1.0
                if sv.last_phi is not None:
                    sv.turned_rad += max(0.0, sv.direction * angle_diff(phi, sv.last_phi))
                sv.last_phi = phi
        done = self._survey_target_m(sv) >= self.p.survey_radius_m
        if done or t - sv.since_s >= self.p.survey_timeout_s:
            announce = self._blob.best.r >= self.p.bullseye_min_val
            return self._leave_blob(t, pose, announce=announce)
        return None

    def _maybe_end_recover(self, t: float, pose: Pose | None) -> None:
        """RECOVER lasts until far enough from where it began, or its timeout."""
        far = (pose is not None and self._recover_from is not None and
               math.hypot(pose.x - self._recover_from[0], pose.y - self._recover_from[1])
               >= self.p.recover_min_dist_m)
        if far or t - self._recover_since_s >= self.p.recover_timeout_s:
            self.mode = EXPLORE

    # ------------------------------------------------------------------ steering terms

    def _steer(self, err: float) -> float:
        """Bounded proportional turn for heading error ``err``: in [-1, 1]."""
        x = err / self.p.steer_saturation_rad
        x = x if x < 1.0 else 1.0  # max(-1, min(1, x)) as two comparisons: a hot path
        return x if x > -1.0 else -1.0

    def _obstacle(self, ir: IrArcs) -> tuple[float, float, bool]:
        """IR avoidance: (turn rate, speed scale in [0, 1], front obstacle seen)."""
        p = self.p
        fl, fr = ir.front_left, ir.front_right
        front = fr if fr > fl else fl  # max(fl, fr)
        sl, sr = ir.left - p.ir_side_threshold, ir.right - p.ir_side_threshold
        w = p.ir_side_gain_radps * ((sl if sl > 0.0 else 0.0) - (sr if sr > 0.0 else 0.0))
        if front < p.ir_front_threshold:
            return w, 1.0, False
        strength = (front - p.ir_front_threshold) / (1.0 - p.ir_front_threshold)
        side = 1.0 if fl >= fr else -1.0  # obstacle on the left: turn right (w > 0)
        turn = p.ir_turn_gain_radps * (0.5 + 0.5 * strength)
        if (fr if fr < fl else fl) >= p.ir_corner_threshold:  # min(fl, fr)
            turn *= p.ir_corner_boost
        scale = (p.ir_hard_stop - front) / (p.ir_hard_stop - p.ir_front_threshold)
        scale = scale if scale < 1.0 else 1.0
        return w + side * turn, scale if scale > 0.0 else 0.0, True

    def _wall(self, pose: Pose | None) -> float:
        """Soft recentering towards the arena middle when within the wall margin."""
        if pose is None:
            return 0.0
        edge = self.arena_half_m - self.p.wall_margin_m
        depth = max(abs(pose.x), abs(pose.y)) - edge
        if depth <= 0.0:
            return 0.0
        err = angle_diff(bearing(-pose.x, -pose.y), pose.theta)
        return self.p.wall_gain_radps * min(1.0, depth / self.p.wall_margin_m) * self._steer(err)

    def _band(self, pose: Pose | None) -> float:
        """Small bias towards this robot's radial band, spreading the team out."""
        if pose is None:
            return 0.0
        rho = math.hypot(pose.x, pose.y)
        push = max(-1.0, min(1.0, (self.band_radius_m - rho) / self.p.band_width_m))
        err = angle_diff(bearing(pose.x, pose.y), pose.theta)  # outward direction
        return self.p.band_gain_radps * push * self._steer(err)

    def _repel(self, pose: Pose | None) -> float:
        """Repulsion from own blob centres and blocked discs (soft virtual obstacles)."""
        if pose is None:
            return 0.0
        w = 0.0
        for d in self._discs():
            dist = math.hypot(pose.x - d.x, pose.y - d.y)
            reach = d.r + self.p.repel_margin_m
            if dist >= reach:
                continue
            strength = min(1.0, (reach - dist) / self.p.repel_margin_m)
            err = angle_diff(bearing(pose.x - d.x, pose.y - d.y), pose.theta)
            w += self.p.repel_gain_radps * strength * self._steer(err)
        return w

    def _pheromone(self, pose: Pose | None) -> float:
        """Turn down the pheromone gradient (no-revisit), only with coordination on."""
        gx, gy = self._pher
        mag = math.hypot(gx, gy)
        if pose is None or not self.coordination or mag <= 0.0:
            return 0.0
        err = angle_diff(bearing(-gx, -gy), pose.theta)
        return (self.p.pheromone_gain_radps * min(1.0, mag / self.p.pheromone_grad_scale)
                * self._steer(err))

    def _clip_w(self, w: float) -> float:
        m = self.p.max_turn_radps
        w = w if w < m else m  # max(-m, min(m, w))
        return w if w > -m else -m

    # ------------------------------------------------------------------ modes

    def _explore_cmd(self, t: float, pose: Pose | None, ir: IrArcs,
                     weather: Weather) -> tuple[float, float]:
        """Biased random walk plus avoidance, recentering, dispersion and repulsion."""
        if t >= self._osc_next_s:
            self._osc_w = float(self.rng.normal(0.0, self.p.osc_sigma_radps))
            self._osc_next_s = t + self.p.osc_period_s
        w_obs, scale, front = self._obstacle(ir)
        w = w_obs + self._wall(pose) + self._repel(pose) + self._pheromone(pose)
        if not front:
            w += self._osc_w + self._band(pose)
        return self.p.base_fwd_mps * weather.speed_factor * scale, self._clip_w(w)

    def _recover_cmd(self, pose: Pose | None, ir: IrArcs,
                     weather: Weather) -> tuple[float, float]:
        """Mostly straight: only obstacle, wall and no-revisit corrections."""
        w_obs, scale, _ = self._obstacle(ir)
        w = w_obs + self._wall(pose) + self._repel(pose) + self._pheromone(pose)
        return self.p.recover_speed_mps * weather.speed_factor * scale, self._clip_w(w)

    def _blob_cmd(self, t: float, pose: Pose, ir: IrArcs,
                  weather: Weather) -> tuple[float, float]:
        """Track the best point, or climb the gradient once on it; slow with heading error."""
        assert self._blob is not None
        b, p = self._blob, self.p
        if b.survey is not None:
            return self._survey_cmd(pose, ir, weather)
        dx, dy = b.best.x - pose.x, b.best.y - pose.y
        gain = p.blob_heading_gain_radps * weather.gradient_gain
        if b.last_r < p.blob_enter_val:  # edge escape: head back in, harder
            gain *= p.blob_edge_boost
        if math.hypot(dx, dy) > p.blob_reach_m or b.last_r < p.blob_enter_val:
            target: float | None = bearing(dx, dy)
        elif math.hypot(b.best.gx, b.best.gy) > p.blob_grad_eps:
            target = bearing(b.best.gx, b.best.gy)
        else:
            target = None
        err = angle_diff(target, pose.theta) if target is not None else 0.0
        w_obs, scale, _ = self._obstacle(ir)
        w = gain * self._steer(err) + w_obs
        slow = max(p.blob_min_speed_frac, math.cos(err))
        return p.blob_speed_mps * weather.speed_factor * slow * scale, self._clip_w(w)

    def _survey_cmd(self, pose: Pose, ir: IrArcs, weather: Weather) -> tuple[float, float]:
        """Follow an outward spiral around the centre: tangent plus radial correction."""
        assert self._blob is not None and self._blob.survey is not None
        sv, p = self._blob.survey, self.p
        dx, dy = pose.x - sv.cx, pose.y - sv.cy
        rho = math.hypot(dx, dy)
        v = p.survey_speed_mps * weather.speed_factor
        d = sv.direction if sv.direction != 0.0 else 1.0
        if rho < 1e-6:
            target, ff = pose.theta, 0.0
        else:
            phi = bearing(dx, dy)
            off = math.atan((rho - self._survey_target_m(sv)) / p.survey_lookahead_m)
            target = phi + d * (0.5 * math.pi + off)  # off > 0 (outside): turn inwards
            ff = d * v / max(rho, p.survey_pitch_m)  # turn rate of the circle itself
        err = angle_diff(target, pose.theta)
        w_obs, scale, _ = self._obstacle(ir)
        w = ff + p.blob_heading_gain_radps * weather.gradient_gain * self._steer(err) + w_obs
        slow = max(p.blob_min_speed_frac, math.cos(err))
        return v * slow * scale, self._clip_w(w)

    # ------------------------------------------------------------------ unstuck

    def _check_stuck(self, t: float, pose: Pose | None, ir: IrArcs) -> bool:
        """True while an unstuck manoeuvre runs; starts one when the pose has not moved."""
        if self._unstuck is not None:
            if t < self._unstuck.until_s:
                return True
            self.mode = self._unstuck.resume
            self._unstuck = None
            self._anchor = None
        if pose is None:
            return False
        if self._anchor is None or math.hypot(pose.x - self._anchor[0],
                                              pose.y - self._anchor[1]) > self.p.stuck_pos_eps_m:
            self._anchor, self._anchor_s = (pose.x, pose.y), t
            return False
        if t - self._anchor_s < self.p.stuck_time_s:
            return False
        diff = (ir.front_left + ir.left) - (ir.front_right + ir.right)
        direction = (1.0 if diff > 0 else -1.0) if abs(diff) > 1e-9 else float(
            self.rng.choice((-1.0, 1.0)))
        self._unstuck = _Unstuck(t + self.p.unstuck_reverse_s,
                                 t + self.p.unstuck_reverse_s + self.p.unstuck_turn_s,
                                 direction, self.mode)
        self.unstuck_count += 1
        return True

    def _unstuck_cmd(self, t: float, ir: IrArcs) -> tuple[float, float]:
        """Reverse and turn, then a forward turn, overriding all other steering."""
        u = self._unstuck
        assert u is not None
        w = u.direction * self.p.unstuck_turn_radps
        if t < u.until_reverse_s:
            return -self.p.unstuck_reverse_mps, w
        return self.p.unstuck_forward_mps, w
