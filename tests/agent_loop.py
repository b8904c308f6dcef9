"""Closed loop for agent tests: the world's simulation and one Brain, no Zenoh, no supervisor.

The brain drives itself (EXPLORE with IR avoidance, no samples answered); each tick its
pose estimate is compared with the world's true pose.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agent.brain import Brain
from rant.core.config import Config
from rant.core.messages import Sensors
from world.sim import SensorReading, WorldSim


@dataclass
class LoopResult:
    """Per-tick position errors (m, NaN before the first estimate), N_eff and modes."""

    err: np.ndarray
    neff: np.ndarray
    modes: list[str]
    brain: Brain

    @property
    def mae(self) -> float:
        """Mean absolute position error over ticks with an estimate."""
        return float(np.nanmean(self.err))

    @property
    def rmse(self) -> float:
        """Root mean square position error."""
        return float(np.sqrt(np.nanmean(self.err ** 2)))

    @property
    def max(self) -> float:
        """Largest position error."""
        return float(np.nanmax(self.err))


def to_sensors(tick: int, robot: int, r: SensorReading, gps: bool = True,
               truth: tuple[float, float, float] | None = None) -> Sensors:
    """The world's reading as the SENSORS message the agent receives (``gps`` False: no fix)."""
    fix = [r.gps[0], r.gps[1]] if (gps and r.gps is not None) else None
    return Sensors(tick=tick, robot=robot, enc_l=r.enc_l, enc_r=r.enc_r, compass=r.compass,
                   ir=[float(v) for v in r.ir], n_down=0, gps=fix,
                   truth=list(truth) if truth is not None else None)


def run_loop(cfg: Config, seed: int, duration_s: float, gps: bool = True,
             on_tick: Callable[[int, Brain], None] | None = None) -> LoopResult:
    """Drive robot 0 for ``duration_s`` with its own brain; errors of its estimate per tick.

    ``gps`` False removes every GPS fix after the first (which initialises the filter).
    """
    sim = WorldSim(cfg, seed)
    brain = Brain(cfg, 0, seed)
    ticks = round(duration_s / cfg.clock.period_s)
    err = np.full(ticks, np.nan)
    neff = np.zeros(ticks)
    modes = []
    for t in range(ticks):
        reading = sim.sense(t)[0]
        truth = sim.true_pose(0) if cfg.run.localisation == "truth" else None
        fix = gps or brain.pose is None
        out = brain.step(to_sensors(t, 0, reading, fix, truth), [], None)
        sim.set_wheels(0, out.left, out.right)
        x, y, _ = sim.true_pose(0)
        if brain.pose is not None:
            err[t] = np.hypot(brain.pose.x - x, brain.pose.y - y)
        neff[t] = brain.localiser.neff()
        modes.append(out.mode)
        if on_tick is not None:
            on_tick(t, brain)
        sim.step()
    return LoopResult(err, neff, modes, brain)
