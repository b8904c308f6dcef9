"""The whole contract between the process loops and the cores they step: Sim, Mind, Judge.

The world loop steps a :class:`Sim`, each agent loop a :class:`Mind`, the supervisor loop a
:class:`Judge`; the loops are written against these protocols and nothing else. The real
cores (``world.sim.WorldSim``, ``agent.brain.Brain``, ``supervisor.referee.Referee``) and
the doubles of ``rant.testing.doubles`` subclass them to declare conformance, and
``rant.testing.conformance`` checks it by driving an instance through the contract.

Every member is named here. Required members have ``...`` bodies. Optional ones carry a
documented default (a no-op, or no obstacles) that a subclass inherits, so a loop calls
them unconditionally and never asks ``getattr``. A class that only matches the protocols
structurally, without subclassing them, must define the optional members too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Protocol, TypeAlias, runtime_checkable

import numpy as np

from rant.core.messages import EnvState, RadioDown, RadioUp, Sensors
from rant.core.plain import State, StateError

__all__ = ["Judge", "Mind", "MindOutput", "Obstacle", "Pose", "SensorReading", "Sim",
           "State", "StateError"]

Pose: TypeAlias = tuple[float, float, float]  # x, y (m), theta (rad, from +y towards +x)
Obstacle: TypeAlias = tuple[str, float, float, float]  # kind, x, y, radius (m)


class SensorReading(NamedTuple):
    """One robot's sensors at one tick: encoders (rad since last sense), compass, GPS, IR.

    ``compass`` is the heading (rad, paper convention) with noise; ``gps`` is (x, y) in m,
    or None on ticks without a fix; ``ir`` holds the sixteen IR counts, 0 = nothing seen.
    A named tuple, not a frozen dataclass: the world builds one per robot and tick, and a
    frozen dataclass's ``__init__`` costs several times as much (3 % of a 100-robot tick).
    """

    enc_l: float
    enc_r: float
    compass: float
    gps: tuple[float, float] | None
    ir: np.ndarray


@dataclass
class MindOutput:
    """What a mind decides in one tick: wheel angular speeds (rad/s), radio messages to
    send (all its own, stamped with the tick, sequence numbers increasing), its FSM mode."""

    left: float
    right: float
    radio_out: list[RadioUp] = field(default_factory=list)
    mode: str = "EXPLORE"


@runtime_checkable
class Sim(Protocol):
    """What the world loop steps: the only true poses, and every robot's sensors.

    Per tick ``t`` the loop calls ``sense(t)`` (before any step for ``t = 0``), reads
    ``true_pose`` of the live robots, then ``set_wheels`` for each command and ``step()``
    once. ``disable``/``enable`` follow robots that die and rejoin. Every random draw comes
    from the seed the sim was built with: two sims built alike and driven alike agree bit
    for bit.
    """

    def set_wheels(self, robot: int, left: float, right: float) -> None:
        """Hold wheel angular speeds (rad/s) until changed; ignored for a disabled robot."""
        ...

    def step(self) -> None:
        """Advance one control period (``cfg.clock.period_s``)."""
        ...

    def sense(self, tick: int) -> Sequence[SensorReading]:
        """Every robot's sensors now, indexed by robot id; encoders count since last sense."""
        ...

    def true_pose(self, robot: int) -> Pose:
        """True pose of ``robot``: x, y in m, theta in [-pi, pi) from +y towards +x."""
        ...

    def disable(self, robot: int) -> None:
        """The robot's process died: its wheels stop and ignore commands; its body stays."""
        ...

    def enable(self, robot: int) -> None:
        """The robot's process rejoined: its wheels obey commands again."""
        ...

    @property
    def obstacles(self) -> Sequence[Obstacle]:
        """Optional. Static obstacles as (kind, x, y, radius), m, for world.json and plots.

        Default: none.
        """
        return ()


@runtime_checkable
class Mind(Protocol):
    """What an agent loop steps once per tick: one robot's mind.

    ``step`` never blocks and never waits for a reply; it sees only its own body link
    (``sensors``), the radio messages that reached it (``radio_in``, sent to it in the
    previous tick) and the published weather (``env``, None until it is known).
    """

    def step(self, sensors: Sensors, radio_in: list[RadioDown],
             env: EnvState | None) -> MindOutput:
        """One control tick: wheel speeds and the radio messages to send."""
        ...

    def save(self, out_dir: Path) -> None:
        """Optional. Write the mind's outputs under ``out_dir`` at the end of the run.

        Default: nothing to write.
        """
        return None


@runtime_checkable
class Judge(Protocol):
    """What the supervisor loop steps once per tick: the referee of the shared field.

    Per tick ``t`` the loop calls ``handle(t, msgs, live)`` with the tick's radio-up
    messages in canonical order (robot id, then sequence number), publishes the replies
    (each to its ``robot``, only ever a robot in ``live``), then calls ``end_tick(t)``.
    Given the config, the seed and the inputs, every reply is deterministic. ``state()``
    and ``restore()`` let a restarted supervisor carry on: a judge restored from another's
    state answers every later message exactly as that one would have.
    """

    @property
    def stop_reason(self) -> str:
        """"" while the mission goes on, "all_hotspots" once the judge ended it; then fixed."""
        ...

    @property
    def hotspots_found(self) -> int:
        """Hotspots validated so far (never decreases)."""
        ...

    def handle(self, tick: int, msgs: list[RadioUp], live: list[int]) -> list[RadioDown]:
        """Judge one tick's radio-up messages; return the replies to send."""
        ...

    def end_tick(self, tick: int) -> None:
        """Close tick ``tick`` (after ``handle``), e.g. evaporate the pheromone."""
        ...

    def state(self) -> State:
        """Everything that changes while the judge runs, as plain data (rant.core.plain):
        no objects, so a checkpoint of it can be stored without pickle."""
        ...

    def restore(self, state: State) -> None:
        """Continue from ``state`` (made by ``state()`` of a judge built from the same
        config and seed); refuse a malformed one with StateError naming the bad item."""
        ...

    def save(self, run_dir: Path) -> None:
        """Optional. Write the judge's outputs (maps, logs) into ``run_dir`` at the end.

        Default: nothing to write.
        """
        return None

    def maps_state(self) -> dict[str, np.ndarray]:
        """The shared maps now: ``P`` (float), ``V``, ``B`` (bool), ``C`` (int), each n x n
        (views: the supervisor's timeline copies them between ticks)."""
        ...
