"""Key expressions (rant/core/keys.py) and ``robot_of``, on which the anti-forgery check of
world and supervisor rests: a payload may speak only for the robot its key names."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rant.core.keys import Keys
from rant.core.messages import Codec, SampleRequest, WheelCmd, encode

ROBOTS = 5
K = Keys("run7")
robot_id = st.integers(0, 999_999)

# Every key that names one robot (or one agent host), as the processes spell them.
PER_ROBOT = {
    "sensors": K.sensors, "cmd": K.cmd, "host_sensors": K.host_sensors,
    "host_cmd": K.host_cmd, "radio_up": K.radio_up, "radio_down": K.radio_down,
    "ready": lambda r: K.ready("agent", r), "alive": lambda r: K.alive("agent", r),
}


@pytest.mark.parametrize("bad", ["", "a/b", "run*", "$x", "what?", "#1"])
def test_run_id_that_is_not_one_key_chunk_is_refused(bad: str) -> None:
    """A run id must be one plain chunk: no separators, wildcards or reserved characters."""
    with pytest.raises(ValueError, match="run id"):
        Keys(bad)


def test_every_key_lives_under_the_run_root_and_runs_do_not_overlap() -> None:
    """All keys of run ``run7`` start with ``rant/run7/``; none is a key of run ``run70``."""
    other = Keys("run70")
    keys = [K.tick(), K.supervisor_done(), K.stop(), K.truth(), K.env(), K.progress(),
            K.hello("world"), K.ready("supervisor"), K.alive("world"),
            *(f(3) for f in PER_ROBOT.values())]
    assert len(set(keys)) == len(keys)
    for key in keys:
        assert key.startswith("rant/run7/")
        assert not key.startswith(other.root + "/")


@given(r=robot_id, kind=st.sampled_from(sorted(PER_ROBOT)))
def test_robot_of_reads_back_the_robot_every_per_robot_key_names(r: int, kind: str) -> None:
    """robot_of inverts every per-robot key, ids up to six digits."""
    assert K.robot_of(PER_ROBOT[kind](r)) == r


@given(r=st.integers(1_000_000, 10**12))
def test_robot_of_refuses_ids_beyond_six_digits(r: int) -> None:
    """Seven digits and more name no robot (the largest team is 100 000): the key speaks
    for none (-1), so any robot claimed on it is refused."""
    assert K.robot_of(K.radio_up(r)) == -1
    assert K.robot_of(K.cmd(r)) == -1


@pytest.mark.parametrize("chunk", ["x", "-1", "+1", "1.0", "1e3", " 1", "1 ", "0x1", "", "*",
                                   "**"])
def test_robot_of_refuses_chunks_that_are_not_decimal_ids(chunk: str) -> None:
    """Signs, spaces, floats, hex, wildcards and empty chunks name no robot (-1)."""
    assert K.robot_of(f"{K.root}/radio/up/{chunk}") == -1
    assert K.robot_of(f"{K.root}/robot/{chunk}/cmd") == -1


def test_keys_without_a_robot_name_none() -> None:
    """Clock and broadcast keys carry no robot id."""
    for key in (K.tick(), K.supervisor_done(), K.stop(), K.env(), K.progress(), K.truth(),
                K.hello("world"), f"{K.root}/robot/sensors", f"{K.root}/cmd"):
        assert K.robot_of(key) is None, key


@pytest.mark.parametrize("chunk", ["²", "①", "3²"])
def test_robot_of_never_raises_on_hostile_chunks(chunk: str) -> None:
    """A hostile chunk names no robot (-1: the key speaks for none); it must not raise."""
    assert K.robot_of(f"{K.root}/robot/{chunk}/cmd") == -1
    assert K.robot_of(f"{K.root}/radio/up/{chunk}") == -1


@pytest.mark.parametrize("key", ["rant/run7/radio/up/\u0661", "rant/run7/robot/01/cmd",
                                 "rant/run8/radio/up/1", "rant/run7/robot/\u0661/cmd"])
def test_only_the_key_keys_spells_names_a_robot(key: str) -> None:
    """Robot 1 is named by ``rant/run7/.../1`` only, as Keys spells it."""
    assert K.robot_of(key) != 1


def _cmd(robot: int) -> bytes:
    return encode(WheelCmd(tick=3, robot=robot, left=0.0, right=0.0, n_up=0))


def _up(robot: int) -> bytes:
    return encode(SampleRequest(robot=robot, tick=3, seq=0, x=0.0, y=0.0))


@pytest.mark.parametrize(("key", "payload"), [(K.cmd(1), _cmd(1)), (K.radio_up(1), _up(1))])
def test_a_payload_on_its_own_robots_key_is_accepted(key: str, payload: bytes) -> None:
    """The composition world and supervisor use: decode with robot_of(key) as sender."""
    codec = Codec(ROBOTS)
    assert codec.decode(WheelCmd | SampleRequest, payload, K.robot_of(key)) is not None
    assert codec.invalid == 0


@pytest.mark.parametrize(("key", "payload"), [
    (K.cmd(0), _cmd(1)),  # robot 0 speaking for robot 1
    (K.radio_up(0), _up(1)),
    (K.cmd(7), _cmd(7)),  # a robot beyond the team, on its own key
    (K.radio_up(999_999), _up(999_999)),
])
def test_forged_or_out_of_range_robot_is_refused(key: str, payload: bytes) -> None:
    """A payload claiming another robot than its key, or a robot beyond the team, is
    refused and counted invalid."""
    codec = Codec(ROBOTS)
    assert codec.decode(WheelCmd | SampleRequest, payload, K.robot_of(key)) is None
    assert codec.invalid == 1


@pytest.mark.parametrize(("key", "payload"), [(f"{K.root}/robot/x/cmd", _cmd(1)),
                                              (f"{K.root}/radio/up/x", _up(1))])
def test_a_key_that_names_no_robot_can_speak_for_none(key: str, payload: bytes) -> None:
    """No robot can be read from the key, so no robot's message may come on it."""
    codec = Codec(ROBOTS)
    assert codec.decode(WheelCmd | SampleRequest, payload, K.robot_of(key)) is None


def test_robot_of_answers_the_same_from_its_cache_and_forged_keys_cannot_grow_it() -> None:
    from rant.core.keys import ROBOT_OF_CACHE

    k = Keys("cache")
    for _ in range(2):  # the second pass answers from the cache
        assert k.robot_of(k.cmd(3)) == 3
        assert k.robot_of(k.cmd("03")) == -1
        assert k.robot_of("rant/other/robot/3/cmd") is None
    for i in range(ROBOT_OF_CACHE + 500):  # a flood of forged ids, each key new
        assert k.robot_of(k.cmd(f"x{i}")) == -1
    assert len(k._robot_of) == ROBOT_OF_CACHE
    assert k.robot_of(k.radio_up(7)) == 7  # past the bound: still answered, not kept
