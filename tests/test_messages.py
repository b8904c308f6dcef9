"""Wire messages: round trips, plain-msgpack readability, and hostile input."""

from __future__ import annotations

import math

import msgpack
import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rant.core import messages as m

ROBOTS = 5
coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-1000, 1000, allow_nan=False)
robot = st.integers(0, ROBOTS - 1)
tick = st.integers(0, 2**40)
count = st.integers(0, 1_000_000)
value = st.floats(-1e6, 1e6, allow_nan=False)

MESSAGES = st.one_of(
    st.builds(m.Sensors, tick=tick, robot=robot, enc_l=angle, enc_r=angle, compass=angle,
              ir=st.lists(st.floats(0, 1e5), min_size=16, max_size=16), n_down=count,
              gps=st.none() | st.lists(coord, min_size=2, max_size=2),
              truth=st.none() | st.lists(angle, min_size=3, max_size=3)),
    st.builds(m.WheelCmd, tick=tick, robot=robot, left=angle, right=angle, n_up=count),
    st.builds(m.SampleRequest, robot=robot, tick=tick, seq=count, x=coord, y=coord),
    st.builds(m.Bullseye, robot=robot, tick=tick, seq=count, x=coord, y=coord),
    st.builds(m.Telemetry, robot=robot, tick=tick, seq=count, x=coord, y=coord, theta=angle,
              mode=st.sampled_from(["EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE"]),
              neff=st.floats(0, 1e6), particles=st.lists(coord, max_size=40)),
    st.builds(m.SampleResponse, robot=robot, tick=tick, seq=count, x=coord, y=coord, r=value,
              gx=value, gy=value, blocked=st.booleans(), pheromone=value, pgx=value,
              pgy=value),
    st.builds(m.Block, robot=robot, tick=tick, x=coord, y=coord, r=st.floats(0.01, 100)),
    st.builds(m.StopAll, robot=robot, tick=tick, reason=st.text(max_size=64),
              hotspots=count),
    st.builds(m.SupervisorDone, tick=tick,
              n_down=st.lists(count, min_size=ROBOTS, max_size=ROBOTS),
              stop=st.sampled_from(["", "all_hotspots"]), hotspots=count),
    st.builds(m.TickCommands, tick=tick, live=st.lists(robot, max_size=ROBOTS),
              cmds=st.lists(st.binary(max_size=64), max_size=ROBOTS)),
)

ALL = (m.Sensors | m.WheelCmd | m.SampleRequest | m.Bullseye | m.Telemetry | m.SampleResponse
       | m.Block | m.StopAll | m.SupervisorDone | m.TickCommands)


@given(MESSAGES)
def test_round_trip_and_plain_msgpack(msg) -> None:
    data = m.encode(msg)
    codec = m.Codec(ROBOTS)
    assert codec.decode(type(msg), data) == msg
    assert codec.decode(ALL, data) == msg
    plain = msgpack.unpackb(data)
    assert plain["type"] == msg.__struct_config__.tag
    assert set(plain) == {"type", *msg.__struct_fields__}


@settings(max_examples=300)
@given(st.binary(max_size=300))
def test_random_bytes_never_raise(data: bytes) -> None:
    codec = m.Codec(ROBOTS)
    for tp in (ALL, m.RadioUp, m.RadioDown, m.Sensors, m.Hello, m.Stop, m.EnvState):
        out = codec.decode(tp, data)
        assert out is None or isinstance(out, msgspec.Struct)


json_like = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=20)


@settings(max_examples=300)
@given(MESSAGES, st.sampled_from(["tick", "robot", "x", "r", "n_down", "ir", "gps", "seq",
                                  "left", "live", "type"]), json_like)
def test_hostile_well_formed_payloads_are_refused_or_valid(msg, field, junk) -> None:
    plain = msgpack.unpackb(m.encode(msg))
    plain[field] = junk
    data = msgpack.packb(plain)
    codec = m.Codec(ROBOTS)
    out = codec.decode(ALL, data)
    if out is None:
        assert codec.invalid == 1
        return
    # Anything accepted satisfies the schema: finite numbers, known robot ids.
    for name in out.__struct_fields__:
        v = getattr(out, name)
        if isinstance(v, float):
            assert math.isfinite(v)
    if hasattr(out, "robot"):
        assert 0 <= out.robot < ROBOTS


@pytest.mark.parametrize("bad", [
    {"type": "SAMPLE_REQUEST", "robot": 7, "tick": 0, "seq": 0, "x": 0.0, "y": 0.0},
    {"type": "SAMPLE_REQUEST", "robot": 0, "tick": 0, "seq": 0, "x": float("inf"), "y": 0.0},
    {"type": "SAMPLE_REQUEST", "robot": 0, "tick": -1, "seq": 0, "x": 0.0, "y": 0.0},
    {"type": "SAMPLE_REQUEST", "robot": 0, "tick": 0, "seq": 0, "x": 0.0, "y": 0.0, "z": 1},
    {"type": "BLOCK", "robot": 0, "tick": 0, "x": 0.0, "y": 0.0, "r": 0.0},
    {"type": "SUPERVISOR_DONE", "tick": 0, "n_down": [0, 0]},
])
def test_specific_hostile_payloads_are_refused(bad: dict) -> None:
    codec = m.Codec(ROBOTS)
    assert codec.decode(ALL, msgpack.packb(bad)) is None
    assert codec.invalid == 1


def test_sender_must_match_key() -> None:
    codec = m.Codec(ROBOTS)
    data = m.encode(m.SampleRequest(robot=2, tick=0, seq=0, x=0.0, y=0.0))
    assert codec.decode(m.RadioUp, data, sender=2) is not None
    assert codec.decode(m.RadioUp, data, sender=3) is None
