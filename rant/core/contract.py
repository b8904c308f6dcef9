"""The typed contract between the process shells and their transport-free cores.

``Sim`` is what the world loop steps, ``Mind`` what an agent loop steps, ``Judge`` what the
supervisor loop feeds. The real cores (world.sim.WorldSim, agent.brain.Brain,
supervisor.referee.Referee) and the doubles (rant.testing.doubles) implement them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rant.core.messages import EnvState, Sensors


class Sim(Protocol):
    """What the world loop needs of a simulation."""

    @property
    def obstacles(self) -> list[tuple[str, float, float, float]]: ...

    def set_wheels(self, robot: int, left: float, right: float) -> None: ...
    def step(self) -> None: ...
    def sense(self, tick: int) -> list[Any]: ...
    def true_pose(self, robot: int) -> tuple[float, float, float]: ...
    def disable(self, robot: int) -> None: ...
    def enable(self, robot: int) -> None: ...


class Mind(Protocol):
    """What the agent loop needs of a robot's mind."""

    def step(self, sensors: Sensors, radio_in: list[Any], env: EnvState | None) -> Any: ...
    def save(self, out_dir: Path) -> None: ...


class Judge(Protocol):
    """What the supervisor loop needs of the referee."""

    @property
    def stop_reason(self) -> str: ...
    @property
    def hotspots_found(self) -> int: ...

    def handle(self, tick: int, msgs: list[Any], live: list[int]) -> list[Any]: ...
    def end_tick(self, tick: int) -> None: ...
    def save(self, run_dir: Path) -> None: ...
    def maps_state(self) -> dict[str, np.ndarray]: ...
