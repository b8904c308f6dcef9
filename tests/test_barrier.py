"""The lockstep barrier and the roster on scripted message sequences: no Zenoh, no clock.

Death mid-tick, duplicates, late and early messages, a rejoin and a supervisor's resync,
as the world's and the supervisor's shells feed them (rant/net/barrier.py, roster.py).
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from rant.core.messages import SampleRequest, SupervisorDone, Telemetry, WheelCmd
from rant.net.barrier import Barrier, Barriers
from rant.net.roster import Roster


def cmd(tick: int, robot: int, n_up: int = 0) -> WheelCmd:
    return WheelCmd(tick=tick, robot=robot, left=1.0, right=1.0, n_up=n_up)


def req(tick: int, robot: int, seq: int) -> SampleRequest:
    return SampleRequest(robot=robot, tick=tick, seq=seq, x=0.0, y=0.0)


def done(tick: int) -> SupervisorDone:
    return SupervisorDone(tick=tick, n_down=[0, 0, 0])


def test_a_tick_completes_only_with_every_live_command_and_the_done() -> None:
    b = Barrier(4, {0, 1, 2})
    assert not b.commands_in() and b.waiting_for() == [0, 1, 2]
    assert b.on_cmd(cmd(4, 1)) and b.on_cmd(cmd(4, 0))
    assert not b.commands_in() and b.waiting_for() == [2]
    assert b.on_cmd(cmd(4, 2)) and b.commands_in() and not b.complete()
    assert b.on_done(done(4)) and b.complete()


def test_duplicates_late_and_foreign_messages_are_refused() -> None:
    b = Barrier(4, {0, 1})
    assert b.on_cmd(cmd(4, 0), b"first")
    again = WheelCmd(tick=4, robot=0, left=9.0, right=9.0)
    assert not b.on_cmd(again, b"second")  # a duplicate: the first command stands
    assert b.cmds[0].left == 1.0 and b.raw[0] == b"first"
    assert not b.on_cmd(cmd(3, 1))  # late: a tick already over
    assert not b.on_cmd(cmd(5, 1))  # early: a tick not started
    assert not b.on_cmd(cmd(4, 2))  # a robot the tick does not wait for (not live)
    assert not b.on_done(done(3)) and b.on_done(done(4)) and not b.on_done(done(4))
    assert b.waiting_for() == [1]


def test_a_robot_dying_mid_tick_no_longer_holds_it() -> None:
    b = Barrier(7, {0, 1, 2})
    b.on_cmd(cmd(7, 0))
    b.on_cmd(cmd(7, 2, n_up=1))
    assert not b.commands_in()
    b.drop(1)  # robot 1's liveliness token went
    assert b.commands_in() and b.waiting_for() == []
    assert b.radio_missing() == {2: 1} and not b.radio_in()
    b.drop(2)  # dying robots' radio is waited for no longer either
    assert b.radio_in()


def test_radio_counts_and_canonical_order_whatever_the_arrival() -> None:
    b = Barrier(2)
    b.on_up(req(2, 1, 5))  # before the live set and the command are known
    b.on_up(req(2, 0, 3))
    b.on_up(req(2, 1, 4))
    assert not b.on_up(req(3, 0, 9))  # another tick's message
    b.expect([0, 1])
    b.expect([0])  # the live set is set once
    assert b.expected == {0, 1}
    b.on_cmd(cmd(2, 1, n_up=3))
    b.on_cmd(cmd(2, 0, n_up=1))
    assert b.commands_in() and b.radio_missing() == {1: 1}
    b.on_up(Telemetry(robot=1, tick=2, seq=6, x=0.0, y=0.0, theta=0.0, mode="EXPLORE"))
    assert b.radio_in()
    assert [(m.robot, m.seq) for m in b.radio_in_order()] == [(0, 3), (1, 4), (1, 5), (1, 6)]


def test_supervisor_barriers_keep_future_ticks_and_refuse_finished_ones() -> None:
    bs = Barriers()
    future = bs.get(3)
    assert future is not None and future.on_cmd(cmd(3, 0))  # before TICK(3)
    assert bs.started() == []
    future.expect([0])
    assert bs.started() == [3]
    closed = bs.close(3)
    assert closed is future and bs.floor == 4
    assert bs.get(2) is None and bs.get(3) is None  # late: refused, not re-opened
    assert bs.get(4) is not None


def test_resync_after_a_restart_is_idempotent() -> None:
    """A restarted supervisor may get the tick's commands twice (live and resynced)."""
    bs = Barriers()
    b = bs.get(10)
    assert b is not None
    b.expect([0, 1])
    assert b.on_cmd(cmd(10, 0), b"c0")
    # RESYNC repeats TICK(10) and the command of robot 0, then robot 1's comes.
    b.expect([0, 1, 2])
    assert not b.on_cmd(cmd(10, 0), b"c0")
    assert b.on_cmd(cmd(10, 1), b"c1") and b.commands_in()
    assert b.expected == {0, 1}


def test_roster_admits_at_tick_boundaries_and_counts_losses_and_rejoins() -> None:
    r = Roster()
    for robot in (0, 1, 2):
        r.on_ready(robot, host=-1)
        r.on_token(robot, True, 0)
    assert r.all_pending(3) and r.admit(0) == [] and r.live == {0, 1, 2}
    r.on_ready(1)  # a repeated READY of a live robot changes nothing
    assert r.pending == set()
    assert r.on_token(1, False, 40)  # robot 1 dies at tick 40
    assert r.live == {0, 2} and r.lost == [{"robot": 1, "tick": 40}] and 1 in r.gone
    assert not r.on_token(1, False, 41)  # the same loss is counted once
    r.on_token(1, True, 90)  # it comes back ...
    r.on_ready(1, host=-1)
    assert r.pending == {1} and 1 not in r.live and 1 not in r.gone
    assert r.admit(95) == [1]  # ... and drives on: admitted, known before
    assert r.live == {0, 1, 2}
    assert r.joined[-1] == {"robot": 1, "tick": 95} and len(r.joined) == 4


def test_roster_forgets_a_pending_robot_that_dies_and_tracks_hosts() -> None:
    r = Roster()
    r.on_ready(3, host=2)
    r.on_ready(2, host=2)
    assert r.bundled_hosts() == {"2": [2, 3]}
    r.on_token(3, False, 0)  # died before admission: nothing lost, not pending
    assert r.pending == {2} and r.lost == []
    r.on_ready(3, host=-1)  # back in a process of its own: no longer bundled
    assert r.bundled_hosts() == {"2": [2]}


@settings(max_examples=200, deadline=None)
@given(live=st.sets(st.integers(0, 5), max_size=6),
       cmds=st.dictionaries(st.integers(0, 7), st.integers(0, 3), max_size=8),
       ups=st.dictionaries(st.integers(0, 7), st.integers(0, 4), max_size=8),
       known=st.booleans())
def test_radio_in_is_every_command_in_and_nothing_missing(
        live: set[int], cmds: dict[int, int], ups: dict[int, int], known: bool) -> None:
    """The supervisor's quick test equals its definition: commands in, no radio missing."""
    b = Barrier(3)
    if known:
        b.expect(live)
    for r, n_up in cmds.items():
        b.on_cmd(cmd(3, r, n_up))
    for r, n in ups.items():
        for seq in range(n):
            b.on_up(req(3, r, seq))
    assert b.radio_in() == (b.commands_in() and not b.radio_missing())
