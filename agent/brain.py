"""One robot's mind: localisation, behaviour FSM, belief grid and radio, called once a tick.

``Brain.step`` takes the tick's sensors, the radio messages that reached the robot and the
weather state, and returns wheel speeds plus the radio messages to send. It never blocks
and never waits for a reply: lost SAMPLE_RESPONSEs are forgotten after a timeout. It
implements the :class:`rant.core.contract.Mind` protocol.
"""

from __future__ import annotations

import math
from array import array
from math import isfinite
from pathlib import Path
from typing import Union

import numpy as np

from agent.belief import BeliefGrid
from agent.fsm import Command, Fsm, Sample, Weather
from agent.ir import arc_index, ir_arcs, layout_bearings
from agent.localisation import DeadReckoning, make_localiser, wheel_motion
from agent.pf import Pose
from rant.core.config import Config
from rant.core.contract import Mind, MindOutput
from rant.core.messages import (
    Block,
    Bullseye,
    EnvState,
    Mode,
    SampleRequest,
    SampleResponse,
    Sensors,
    StopAll,
    Telemetry,
)
from rant.core.rng import stream

RadioIn = Union[SampleResponse, Block, StopAll]  # noqa: UP007 - kept readable as a runtime alias
RadioOut = Union[SampleRequest, Bullseye, Telemetry]  # noqa: UP007


# Wheel angular speeds (rad/s), radio messages to send this tick, and the FSM mode: the
# contract's output type, under the name this module always used.
BrainOutput = MindOutput


class Brain(Mind):
    """Mind of robot ``robot``; all its randomness from ``stream(seed, "agent", robot, ...)``."""

    def __init__(self, cfg: Config, robot: int, seed: int) -> None:
        self.cfg = cfg
        self.robot = robot
        a, rb = cfg.agent, cfg.world.robot
        self.dt = cfg.clock.period_s
        self.localiser = make_localiser(cfg, stream(seed, "agent", robot, "pf"))
        n = cfg.run.robots
        f = a.fsm
        band = f.band_inner_m + (robot % n + 0.5) / n * (f.band_outer_m - f.band_inner_m)
        self.fsm = Fsm(a.fsm, stream(seed, "agent", robot, "fsm"),
                       arena_half_m=cfg.world.arena.half_size_m, band_radius_m=band,
                       coordination=cfg.run.coordination)
        self.belief = BeliefGrid(a.belief_cells, a.belief_cell_m, cfg.world.arena.half_size_m)
        w = cfg.active_weather
        self.weather = Weather(w.speed_factor, w.gradient_gain)
        self.sample_period_s = w.sample_period_s
        self.noise_factor = w.motion_noise_factor
        self._env: EnvState | None = None  # the EnvState adopted last
        self.stopped = False
        self.seq = 0
        self.pending: dict[int, int] = {}  # request seq -> tick sent
        self.next_sample_tick = 0
        self.telemetry_every = max(1, round(a.telemetry_period_s / self.dt))
        self.timeout_ticks = max(1, round(a.response_timeout_s / self.dt))
        # Dead reckoning from the origin: wedge detection when there is no estimate.
        self.odo = DeadReckoning(Pose(0.0, 0.0, 0.0))
        self.pose: Pose | None = None
        self.wheels = (0.0, 0.0)
        self.wheel_radius_m = rb.wheel_radius_m
        self.track_m = rb.track_m
        self.max_wheel = rb.max_speed_mps / rb.wheel_radius_m
        self.max_dw = rb.max_wheel_accel_radps2 * self.dt
        self.ir_max_value = cfg.world.sensors.ir_max_value
        self.samples_used = 0
        self.responses_late = 0
        # tick, x, y, theta of every telemetry tick, packed (32 bytes a row where a tuple of
        # Python numbers took about 180): a long run keeps one every telemetry period.
        self.trajectory = array("d")
        self.arcs = arc_index(layout_bearings(cfg.world.sensors), a.fsm.ir_front_arc_rad,
                              a.fsm.ir_side_arc_rad)

    # ------------------------------------------------------------------ helpers

    def _next_seq(self) -> int:
        s = self.seq
        self.seq += 1
        return s

    def _apply_env(self, env: EnvState | None) -> None:
        """Adopt the weather the supervisor published (speed, sampling, gains, noise)."""
        if env is None or env is self._env:
            return  # the agent loop hands the same EnvState every tick until a new one
        self._env = env
        self.weather = Weather(env.speed_factor, env.gradient_gain)
        self.sample_period_s = env.sample_period_s
        self.noise_factor = env.motion_noise_factor

    def _radio(self, tick: int, radio_in: list[RadioIn]) -> list[Sample]:
        """Handle STOP_ALL and BLOCK; return the answered samples we still wait for."""
        samples: list[Sample] = []
        for m in radio_in:
            if isinstance(m, StopAll):
                self.stopped = True
            elif isinstance(m, Block):
                self.fsm.add_block(m.x, m.y, m.r)
            elif isinstance(m, SampleResponse) and self.pending.pop(m.seq, None) is not None:
                vals = (m.x, m.y, m.r, m.gx, m.gy, m.pheromone, m.pgx, m.pgy)
                if not all(math.isfinite(v) for v in vals):
                    continue
                coord = self.cfg.run.coordination
                samples.append(Sample(m.x, m.y, m.r, m.gx, m.gy, m.blocked and coord,
                                      m.pheromone if coord else 0.0,
                                      m.pgx if coord else 0.0, m.pgy if coord else 0.0))
                self.belief.add(m.x, m.y, m.r)
            elif isinstance(m, SampleResponse):
                self.responses_late += 1
        for seq in [s for s, t in self.pending.items() if tick - t > self.timeout_ticks]:
            del self.pending[seq]
        self.samples_used += len(samples)
        return samples

    def _wheels(self, cmd: Command) -> tuple[float, float]:
        """(v, w) to wheel angular speeds, saturated at top speed, acceleration limited."""
        half = 0.5 * cmd.w * self.track_m
        r = self.wheel_radius_m
        left, right = (cmd.v + half) / r, (cmd.v - half) / r
        top = self.max_wheel * self.weather.speed_factor
        al, ar = abs(left), abs(right)
        big = ar if ar > al else al
        if big > top:
            left, right = left * top / big, right * top / big
        lo, ro = self.wheels
        m = self.max_dw
        # lo + min(m, max(-m, left - lo)), written as comparisons: this runs every tick.
        dl, dr = left - lo, right - ro
        dl = dl if dl > -m else -m
        dr = dr if dr > -m else -m
        return lo + (dl if dl < m else m), ro + (dr if dr < m else m)

    # ------------------------------------------------------------------ the tick

    def step(self, sensors: Sensors, radio_in: list[RadioIn],
             env: EnvState | None) -> BrainOutput:
        """One control tick: localise, read the radio, run the FSM, command the wheels."""
        tick, t = sensors.tick, sensors.tick * self.dt
        if env is not self._env:
            self._apply_env(env)
        samples = self._radio(tick, radio_in) if radio_in or self.pending else []
        if self.stopped:
            self.wheels = (0.0, 0.0)
            return BrainOutput(0.0, 0.0, [], "IDLE")
        motion = wheel_motion(sensors.enc_l, sensors.enc_r, self.wheel_radius_m, self.track_m)
        pose = self.localiser.update(sensors, self.noise_factor, motion)
        if pose is not None and not (isfinite(pose.x) and isfinite(pose.y)
                                     and isfinite(pose.theta)):
            pose = None
        self.pose = pose
        self.odo.advance(*motion)
        if pose is not None and self.belief.origin is None:
            self.belief.anchor(pose.x, pose.y)
        ir = ir_arcs(sensors.ir, self.ir_max_value, self.arcs)
        cmd = self.fsm.step(t, pose, ir, samples, self.weather,
                            moved_pose=pose if pose is not None else self.odo.pose)
        out: list[RadioOut] = []
        if cmd.bullseye is not None:
            out.append(Bullseye(robot=self.robot, tick=tick, seq=self._next_seq(),
                                x=cmd.bullseye[0], y=cmd.bullseye[1]))
        if pose is not None and tick >= self.next_sample_tick:
            seq = self._next_seq()
            self.pending[seq] = tick
            out.append(SampleRequest(robot=self.robot, tick=tick, seq=seq, x=pose.x, y=pose.y))
            self.next_sample_tick = tick + max(1, round(self.sample_period_s / self.dt))
        if pose is not None and tick % self.telemetry_every == 0:
            out.append(self._telemetry(tick, pose, cmd.mode))
            self.trajectory.extend((tick, pose.x, pose.y, pose.theta))
        self.wheels = self._wheels(cmd)
        return BrainOutput(self.wheels[0], self.wheels[1], out, cmd.mode)

    def _telemetry(self, tick: int, pose: Pose, mode: Mode) -> Telemetry:
        """Pose estimate, mode, N_eff and a particle subsample for the supervisor."""
        k = self.cfg.agent.telemetry_particles
        return Telemetry(robot=self.robot, tick=tick, seq=self._next_seq(), x=pose.x, y=pose.y,
                         theta=pose.theta, mode=mode, neff=self.localiser.neff(),
                         particles=self.localiser.particles_xy(k))

    def save(self, out_dir: Path) -> None:
        """Write the belief grid, forbidden list, bullseyes and estimated trajectory (.npz)."""
        out_dir.mkdir(parents=True, exist_ok=True)
        forb = np.array([(d.x, d.y, d.r) for d in self.fsm.forbidden]).reshape(-1, 3)
        bull = np.array(self.fsm.bullseyes).reshape(-1, 2)
        traj = np.array(self.trajectory, dtype=float).reshape(-1, 4)  # a copy of the doubles
        self.belief.save(out_dir / f"belief_robot{self.robot}.npz", forbidden=forb,
                         bullseyes=bull, trajectory_est=traj)
