"""A supervisor's state as a checkpoint, and its resumption from one.

``snapshot`` is everything a restarted supervisor needs to carry on from the next tick;
``resume`` restores it, then replays the journal through the same code as a live tick
(rant.net.barrier, the judge, the seeded radio), so every confirmed sample survives and the
replay draws the same random numbers.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import numpy as np

from rant.net.radio import Counters
from supervisor.checkpoint import KIND_DONE, Recovered

if TYPE_CHECKING:
    from supervisor.process import SupervisorProcess

log = logging.getLogger("rant.supervisor")


def snapshot(proc: SupervisorProcess) -> dict[str, Any]:
    """Everything a restarted supervisor needs to carry on from the next tick."""
    return {"tick": proc.tick, "judge": proc.judge.state(),
            "counters": dict(vars(proc.counters)),
            "radio_rng": dict(proc.radio.rng.bit_generator.state),
            "invalid": proc.codec.invalid, "timeline": proc.timeline.state()}


def resume(proc: SupervisorProcess, rec: Recovered) -> None:
    """Restore the last snapshot, then replay the journal through the same code."""
    if rec.state is not None:
        st = rec.state  # checked by supervisor.checkpoint.load_snapshot
        rec.restore_judge(proc.judge)  # the judge checks its own part
        proc.tick = proc.ticks_done = st["tick"]
        proc.counters = Counters(**st["counters"])
        proc.radio.counters = proc.counters
        proc.radio.rng.bit_generator.state = st["radio_rng"]
        proc.codec.invalid = st["invalid"]
        proc.timeline.restore(st["timeline"])
    proc.inbox.barriers.floor = proc.tick
    journal, proc.inbox.journal = proc.inbox.journal, None  # records are journaled already
    replayed = 0
    for kind, tick, payload in rec.records:
        if kind == KIND_DONE and tick == proc.tick:
            proc.finish(tick, np.frombuffer(payload, "<i4").tolist(), publish=False)
            replayed += 1
        elif kind != KIND_DONE:
            proc.inbox.accept(kind, payload, None)
    proc.inbox.journal = journal
    started = proc.inbox.barriers.started()
    if started:
        proc.handshake.expect_rejoin(set(proc.inbox.barriers.by_tick[started[-1]].expected
                                         or ()))
    proc.resumed = {"from_tick": rec.state["tick"] if rec.state else 0,
                    "replayed_ticks": replayed, "resumed_at_tick": proc.tick}
    log.warning("resumed at tick %d (%d ticks replayed from the journal)", proc.tick,
                replayed)
