"""The supervisor's inbox: clock and radio payloads validated, journaled, kept by tick.

Every payload the supervisor keeps is appended to its journal before it is used, so a
restarted supervisor replays exactly what the lost one had (supervisor.checkpoint). An
agent's command and radio of tick ``t`` may come before the world's TICK(t): each tick's
messages wait in its :class:`rant.net.barrier.Barrier` until it is handled.
"""

from __future__ import annotations

from typing import get_args

from rant.core.messages import Codec, RadioUp, Resync, TickStart, WheelCmd, encode
from rant.net.barrier import Barriers
from supervisor.checkpoint import KIND_CMD, KIND_TICK, KIND_UP, Journal

_TYPE_OF_KIND = {KIND_UP: RadioUp, KIND_CMD: WheelCmd, KIND_TICK: TickStart}
# What a kept message may be, as a tuple built once: ``A | B | C`` makes a union object at
# every call (this runs for every command and radio message of every tick).
_KEPT = (*get_args(RadioUp), WheelCmd, TickStart)


class TickInbox:
    """Accepted messages of the ticks to come, and the journal they go to first."""

    def __init__(self, codec: Codec) -> None:
        self.codec = codec
        self.barriers = Barriers()
        self.journal: Journal | None = None  # None while replaying: records exist already

    def accept(self, kind: int, payload: bytes, sender: int | None) -> None:
        """Keep a clock or radio payload of a tick to come; journal it if kept."""
        msg = self.codec.decode(_TYPE_OF_KIND[kind], payload,
                                sender if kind != KIND_TICK else None)
        if msg is None or not isinstance(msg, _KEPT):
            return
        b = self.barriers.get(msg.tick)
        if b is None:
            return  # a tick already handled
        if isinstance(msg, TickStart):
            if b.expected is not None:
                return
            b.expect(msg.live)
        elif isinstance(msg, WheelCmd):
            if not b.on_cmd(msg, payload):
                return  # a duplicate (the world resyncs a restarted supervisor)
        else:
            b.on_up(msg)
        if self.journal is not None:
            self.journal.add(kind, payload)

    def accept_resync(self, payload: bytes) -> Resync | None:
        """A RESYNC from the world: the tick in progress and its commands so far (kept like
        any other); the message, or None if it was invalid."""
        msg = self.codec.decode(Resync, payload)
        if not isinstance(msg, Resync):
            return None
        self.accept(KIND_TICK, encode(TickStart(tick=msg.tick, live=msg.live)), None)
        for cmd in msg.cmds:
            self.accept(KIND_CMD, cmd, None)
        return msg
