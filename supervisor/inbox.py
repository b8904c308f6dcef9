"""The supervisor's inbox: clock and radio payloads validated, journaled, kept by tick.

Every payload the supervisor keeps is appended to its journal before it is used, so a
restarted supervisor replays exactly what the lost one had (supervisor.checkpoint). An
agent's radio of tick ``t`` may come before the world's TICK(t), which carries the tick's
commands: each tick's messages wait in its :class:`rant.net.barrier.Barrier` until it is
handled.
"""

from __future__ import annotations

from typing import get_args

from rant.core.messages import Codec, RadioUp, Resync, TickCommands, WheelCmd, encode
from rant.net.barrier import Barrier, Barriers
from supervisor.checkpoint import KIND_TICK, KIND_UP, Journal

_TYPE_OF_KIND = {KIND_UP: RadioUp, KIND_TICK: TickCommands}
# What a kept message may be, as a tuple built once: ``A | B | C`` makes a union object at
# every call (this runs for every radio message of every tick).
_KEPT = (*get_args(RadioUp), TickCommands)


class TickInbox:
    """Accepted messages of the ticks to come, and the journal they go to first."""

    def __init__(self, codec: Codec) -> None:
        self.codec = codec
        self.barriers = Barriers()
        self.journal: Journal | None = None  # None while replaying: records exist already

    def accept(self, kind: int, payload: bytes, sender: int | None) -> None:
        """Keep a clock or radio payload of a tick to come; journal it if kept."""
        tp = _TYPE_OF_KIND.get(kind)
        if tp is None:  # a journal record of no kind this supervisor keeps
            self.codec.invalid += 1
            return
        msg = self.codec.decode(tp, payload, sender if kind != KIND_TICK else None)
        if msg is None or not isinstance(msg, _KEPT):
            return
        b = self.barriers.get(msg.tick)
        if b is None:
            return  # a tick already handled
        if isinstance(msg, TickCommands):
            if not self._tick(b, msg):
                return  # nothing new (the world resyncs a restarted supervisor)
        else:
            b.on_up(msg)
        if self.journal is not None:
            self.journal.add(kind, payload)

    def _tick(self, b: Barrier, msg: TickCommands) -> bool:
        """The tick's live set (first one kept) and its commands; True if any was new.

        Each command is checked like one that came on its robot's key: a valid WHEEL_CMD of
        this tick, of a robot the tick waits for, first of its robot.
        """
        new = b.expected is None
        b.expect(msg.live)
        for payload in msg.cmds:
            cmd = self.codec.decode(WheelCmd, payload)
            if isinstance(cmd, WheelCmd) and b.on_cmd(cmd, payload):
                new = True
        return new

    def accept_resync(self, payload: bytes) -> Resync | None:
        """A RESYNC from the world: the tick in progress and its commands so far (kept as
        a TICK would be); the message, or None if it was invalid."""
        msg = self.codec.decode(Resync, payload)
        if not isinstance(msg, Resync):
            return None
        self.accept(KIND_TICK, encode(TickCommands(tick=msg.tick, live=msg.live,
                                                   cmds=msg.cmds)), None)
        return msg
