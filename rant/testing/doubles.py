"""Minimal but real stand-ins for the three process cores, for clock tests and benchmarks.

They exercise the runtime (every message really crosses Zenoh) without the cost of
physics, particle filters or the field: the sim integrates wheel speeds kinematically,
the mind drives and samples on a fixed schedule, the judge answers every request. Each
subclasses its protocol of :mod:`rant.core.contract` and passes the same conformance
checks as the real core (:mod:`rant.testing.conformance`, ``tests/test_contract.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rant.core.config import Config
from rant.core.contract import Judge, Mind, MindOutput, SensorReading, Sim
from rant.core.messages import (
    EnvState,
    RadioDown,
    RadioUp,
    SampleRequest,
    SampleResponse,
    Sensors,
    Telemetry,
)
from rant.core.plain import Reader, State
from rant.core.rng import stream


class KinematicSim(Sim):
    """Unicycle integration of commanded wheel speeds; no obstacles."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.n = cfg.run.robots
        self.pose = np.zeros((self.n, 3))
        self.pose[:, 0] = np.linspace(-1, 1, self.n)
        self.wheels = np.zeros((self.n, 2))
        self.enabled = np.ones(self.n, bool)
        self.rng = stream(cfg.run.seed, "world", 0, "test")

    def set_wheels(self, robot: int, left: float, right: float) -> None:
        """Hold wheel speeds (rad/s); ignored for a disabled robot."""
        if self.enabled[robot]:
            self.wheels[robot] = (left, right)

    def disable(self, robot: int) -> None:
        """Stop the robot's wheels until it is enabled again."""
        self.enabled[robot] = False
        self.wheels[robot] = 0.0

    def enable(self, robot: int) -> None:
        """Let the robot's wheels obey commands again."""
        self.enabled[robot] = True

    def step(self) -> None:
        """Integrate one period: heading, then position along the new heading."""
        r = self.cfg.world.robot
        dt = self.cfg.clock.period_s
        v = (self.wheels[:, 0] + self.wheels[:, 1]) / 2 * r.wheel_radius_m
        w = (self.wheels[:, 0] - self.wheels[:, 1]) * r.wheel_radius_m / r.track_m
        self.pose[:, 2] += w * dt
        self.pose[:, 0] += v * dt * np.sin(self.pose[:, 2])
        self.pose[:, 1] += v * dt * np.cos(self.pose[:, 2])
        np.clip(self.pose[:, :2], -4.8, 4.8, out=self.pose[:, :2])

    def sense(self, tick: int) -> list[SensorReading]:
        """Encoders from the held speeds, noisy heading, exact GPS, IR seeing nothing."""
        dt = self.cfg.clock.period_s
        sigma = self.cfg.world.sensors.compass_sigma_rad
        return [SensorReading(float(self.wheels[i, 0] * dt), float(self.wheels[i, 1] * dt),
                              float(self.pose[i, 2] + self.rng.normal(0, sigma)),
                              (float(self.pose[i, 0]), float(self.pose[i, 1])), np.zeros(16))
                for i in range(self.n)]

    def true_pose(self, robot: int) -> tuple[float, float, float]:
        """Pose with the heading wrapped to [-pi, pi), as the contract asks."""
        x, y, th = self.pose[robot]
        return float(x), float(y), (float(th) + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class EchoMind(Mind):
    """Drives in a gentle curve, samples every 4 ticks, records what it saw."""

    cfg: Config
    robot: int
    ticks: list[int] = field(default_factory=list)
    responses: list[int] = field(default_factory=list)
    seq: int = 0

    def step(self, sensors: Sensors, radio_in: list[RadioDown],
             env: EnvState | None) -> MindOutput:
        """Record the tick and the answers; request a sample every 4 ticks, telemetry every 10."""
        self.ticks.append(sensors.tick)
        self.responses.extend(m.seq for m in radio_in if isinstance(m, SampleResponse))
        out: list[RadioUp] = []
        if sensors.tick % 4 == 0 and sensors.gps is not None:
            x, y = sensors.gps
            out.append(SampleRequest(robot=self.robot, tick=sensors.tick, seq=self.seq,
                                     x=x, y=y))
            self.seq += 1
        if sensors.tick % 10 == 0:
            out.append(Telemetry(robot=self.robot, tick=sensors.tick, seq=self.seq, x=0.0,
                                 y=0.0, theta=sensors.compass, mode="EXPLORE"))
            self.seq += 1
        return MindOutput(3.0 + 0.1 * self.robot, 3.0, out)


@dataclass
class EchoJudge(Judge):
    """Answers every SAMPLE_REQUEST of a live robot with a value derived from its position."""

    cfg: Config
    stop_reason: str = ""
    hotspots_found: int = 0
    seen: list[tuple[int, int, int]] = field(default_factory=list)
    stop_at_tick: int = -1

    def handle(self, tick: int, msgs: list[RadioUp], live: list[int]) -> list[RadioDown]:
        """Record every message as (tick, robot, seq); answer the live robots' requests."""
        replies: list[RadioDown] = []
        alive = set(live)
        for m in msgs:
            self.seen.append((tick, m.robot, m.seq))
            if isinstance(m, SampleRequest) and m.robot in alive:
                r = 0.5 + 0.5 * math.sin(m.x) * math.cos(m.y)
                replies.append(SampleResponse(robot=m.robot, tick=tick, seq=m.seq, x=m.x,
                                              y=m.y, r=r, gx=0.0, gy=0.0))
        if tick == self.stop_at_tick:
            self.stop_reason = "all_hotspots"
        return replies

    def end_tick(self, tick: int) -> None:
        """Nothing to close."""

    def maps_state(self) -> dict[str, np.ndarray]:
        """Empty maps: the double keeps none."""
        n = self.cfg.supervisor.grid_cells
        return {"P": np.zeros((n, n)), "V": np.zeros((n, n), bool),
                "B": np.zeros((n, n), bool), "C": np.zeros((n, n), np.int64)}

    def state(self) -> State:
        """What it saw and whether it stopped."""
        return {"seen": np.array(self.seen, dtype=np.int64).reshape(-1, 3),
                "stop_reason": self.stop_reason, "hotspots_found": self.hotspots_found}

    def restore(self, state: State) -> None:
        """Carry on from :meth:`state`."""
        r = Reader(state, "judge")
        r.keys(("seen", "stop_reason", "hotspots_found"))
        seen = r.array("seen", "i", (None, 3))
        self.stop_reason = r.string("stop_reason", ("", "all_hotspots"))
        self.hotspots_found = r.integer("hotspots_found", 0)
        self.seen = [(int(t), int(rb), int(q)) for t, rb, q in seen.tolist()]
