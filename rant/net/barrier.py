"""One tick of the lockstep clock as data: who must answer, what they sent, whether it is in.

Transport-free and clock-free, so tests drive it with scripted message sequences (death
mid-tick, duplicates, late messages, resync). The world keeps one :class:`Barrier` for the
tick it runs; the supervisor keeps one per tick it has heard of (:class:`Barriers`), since
an agent's radio of tick ``t`` may reach it before the world's TICK(t), which relays the
tick's commands.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from rant.core.messages import RadioUp, SupervisorDone, WheelCmd


@dataclass
class Barrier:
    """The messages of tick ``tick`` from the robots it waits for.

    ``expected`` is None until the live set of the tick is known (the supervisor learns it
    from TICK(t), with the commands).
    """

    tick: int
    expected: set[int] | None = None
    cmds: dict[int, WheelCmd] = field(default_factory=dict)
    raw: dict[int, bytes] = field(default_factory=dict)  # each command's bytes, for resync
    up: dict[int, list[RadioUp]] = field(default_factory=dict)
    done: SupervisorDone | None = None

    def expect(self, live: Iterable[int]) -> None:
        """Set the robots this tick waits for (once; later calls are ignored)."""
        if self.expected is None:
            self.expected = set(live)

    def on_cmd(self, msg: WheelCmd, payload: bytes = b"") -> bool:
        """Keep a robot's first command of this tick; False for other ticks, duplicates and
        robots the tick does not wait for."""
        if msg.tick != self.tick or msg.robot in self.cmds:
            return False
        if self.expected is not None and msg.robot not in self.expected:
            return False
        self.cmds[msg.robot] = msg
        self.raw[msg.robot] = payload
        return True

    def on_up(self, msg: RadioUp) -> bool:
        """Keep a radio-up message of this tick (in arrival order; sorted when handled)."""
        if msg.tick != self.tick:
            return False
        self.up.setdefault(msg.robot, []).append(msg)
        return True

    def on_done(self, msg: SupervisorDone) -> bool:
        """Keep the supervisor's first done of this tick."""
        if msg.tick != self.tick or self.done is not None:
            return False
        self.done = msg
        return True

    def drop(self, robot: int) -> None:
        """``robot`` died mid-tick: the tick no longer waits for it."""
        if self.expected is not None:
            self.expected.discard(robot)

    def waiting_for(self) -> list[int]:
        """Expected robots whose command is not in yet."""
        return sorted(r for r in self.expected or () if r not in self.cmds)

    def commands_in(self) -> bool:
        """Every expected robot's command is here (False while the live set is unknown)."""
        return self.expected is not None and all(r in self.cmds for r in self.expected)

    def radio_missing(self) -> dict[int, int]:
        """Per expected robot that has sent its command: radio messages still to come."""
        out = {}
        for r in sorted(self.expected or ()):
            cmd = self.cmds.get(r)
            if cmd is not None and len(self.up.get(r, ())) < cmd.n_up:
                out[r] = cmd.n_up - len(self.up.get(r, ()))
        return out

    def radio_in(self) -> bool:
        """Commands in and, from each robot, as many radio messages as its command counted."""
        if not self.commands_in():
            return False
        up, cmds = self.up, self.cmds
        # radio_missing() is empty, without sorting the robots and building its dict: this
        # runs at every pass of the supervisor over a tick.
        return all(len(up.get(r, ())) >= cmds[r].n_up for r in self.expected or ())

    def complete(self) -> bool:
        """The world's view: every command and the supervisor's done are in."""
        return self.commands_in() and self.done is not None

    def radio_in_order(self) -> list[RadioUp]:
        """This tick's radio messages in canonical order (robot id, then sequence number),
        so handling never depends on arrival order. A robot that died mid-tick still has
        its messages of the tick handled: they were sent."""
        return [m for r in sorted(self.up) for m in sorted(self.up[r], key=lambda m: m.seq)]


class Barriers:
    """The supervisor's barriers by tick: messages of ticks to come are kept, older refused."""

    def __init__(self) -> None:
        self.by_tick: dict[int, Barrier] = {}
        self.floor = 0  # ticks below this are finished: their messages are refused

    def get(self, tick: int) -> Barrier | None:
        """The barrier of ``tick`` (created), or None if that tick is finished."""
        if tick < self.floor:
            return None
        b = self.by_tick.get(tick)
        if b is None:
            b = self.by_tick[tick] = Barrier(tick)
        return b

    def started(self) -> list[int]:
        """Ticks whose live set is known (TICK heard), in order."""
        return sorted(t for t, b in self.by_tick.items() if b.expected is not None)

    def close(self, tick: int) -> Barrier:
        """Finish ``tick``: remove and return its barrier; earlier ticks go with it."""
        b = self.by_tick.pop(tick, None) or Barrier(tick, set())
        self.floor = max(self.floor, tick + 1)
        for t in [t for t in self.by_tick if t < self.floor]:
            del self.by_tick[t]
        return b
