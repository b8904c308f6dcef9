"""The supervisor's inbox on the world's TICK, which relays the agents' wheel commands.

No Zenoh: payloads as the world and the agents encode them, fed to ``TickInbox`` as the
supervisor's shell does (supervisor/inbox.py), with a real journal in a temporary folder.
"""

from __future__ import annotations

from pathlib import Path

from rant.core.messages import (
    Codec,
    Resync,
    SampleRequest,
    TickCommands,
    WheelCmd,
    encode,
)
from supervisor.checkpoint import KIND_DONE, KIND_TICK, KIND_UP, Journal, recover
from supervisor.inbox import TickInbox


def cmd(tick: int, robot: int, n_up: int = 0) -> bytes:
    return encode(WheelCmd(tick=tick, robot=robot, left=1.0, right=-1.0, n_up=n_up))


def tick(t: int, live: list[int], cmds: list[bytes]) -> bytes:
    return encode(TickCommands(tick=t, live=live, cmds=cmds))


def up(t: int, robot: int, seq: int) -> bytes:
    return encode(SampleRequest(robot=robot, tick=t, seq=seq, x=1.0, y=2.0))


def inbox(tmp_path: Path) -> TickInbox:
    box = TickInbox(Codec(3))
    box.journal = Journal(tmp_path)
    return box


def test_a_tick_brings_its_live_set_and_every_command(tmp_path: Path) -> None:
    box = inbox(tmp_path)
    box.accept(KIND_UP, up(4, 1, 0), 1)  # radio may come before the world's TICK
    box.accept(KIND_TICK, tick(4, [0, 1, 2], [cmd(4, 0), cmd(4, 1, n_up=1), cmd(4, 2)]), None)
    b = box.barriers.by_tick[4]
    assert b.expected == {0, 1, 2} and b.commands_in() and b.radio_in()
    assert b.cmds[1].n_up == 1 and b.raw[1] == cmd(4, 1, n_up=1)  # the bytes as sent
    assert box.codec.invalid == 0


def test_a_relayed_command_is_checked_like_one_on_its_own_key(tmp_path: Path) -> None:
    box = inbox(tmp_path)
    relayed = [cmd(4, 0), b"\xc1junk", cmd(5, 1), cmd(4, 7), cmd(4, 2), cmd(4, 2)]
    box.accept(KIND_TICK, tick(4, [0, 1, 2], relayed), None)
    b = box.barriers.by_tick[4]
    # robot 0 and 2 kept (2 once); junk and robot 7 (not of this run) invalid; tick 5's
    # command is not of this tick, robot 1 is then still missing
    assert sorted(b.cmds) == [0, 2] and b.waiting_for() == [1]
    assert box.codec.invalid == 2


def test_a_resync_adds_what_the_tick_lacked_and_journals_only_news(tmp_path: Path) -> None:
    box = inbox(tmp_path)
    box.accept(KIND_TICK, tick(9, [0, 1], [cmd(9, 0)]), None)
    again = encode(Resync(tick=9, live=[0, 1, 2], cmds=[cmd(9, 0)]))
    assert box.accept_resync(again) is not None  # nothing new: the first live set stays
    more = encode(Resync(tick=9, live=[0, 1], cmds=[cmd(9, 0), cmd(9, 1)]))
    box.accept_resync(more)
    b = box.barriers.by_tick[9]
    assert b.expected == {0, 1} and b.commands_in()
    assert box.journal is not None
    box.journal.flush()
    kinds = [kind for kind, _, _ in recover(tmp_path).records]
    assert kinds == [KIND_TICK, KIND_TICK]  # the first TICK and the resync that added one


def test_a_replayed_journal_rebuilds_the_same_ticks(tmp_path: Path) -> None:
    box = inbox(tmp_path)
    box.accept(KIND_TICK, tick(3, [0, 2], [cmd(3, 0, n_up=1), cmd(3, 2)]), None)
    box.accept(KIND_UP, up(3, 0, 5), 0)
    assert box.journal is not None
    box.journal.add(KIND_DONE, b"", 3)
    box.journal.flush()
    replay = TickInbox(Codec(3))  # journal None: replaying, as recovery does
    for kind, _, payload in recover(tmp_path).records:
        if kind != KIND_DONE:
            replay.accept(kind, payload, None)
    a, b = box.barriers.by_tick[3], replay.barriers.by_tick[3]
    assert (a.expected, a.cmds, a.raw, a.up) == (b.expected, b.cmds, b.raw, b.up)
    assert b.radio_in()


def test_a_record_of_an_unknown_kind_is_counted_not_raised(tmp_path: Path) -> None:
    box = inbox(tmp_path)
    box.accept(2, cmd(1, 0), None)  # kind 2, a lone command, is no longer kept
    assert box.codec.invalid == 1 and box.barriers.by_tick == {}
