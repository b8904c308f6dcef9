"""Keys.parse_alive: the one reading of liveliness keys, the inverse of Keys.alive."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from rant.core.keys import Keys

chunk = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789_-", min_size=1, max_size=12)


@given(chunk, chunk | st.integers(0, 10**6), chunk)
def test_parse_alive_inverts_alive(run: str, ident: str | int, role: str) -> None:
    k = Keys(run)
    assert k.parse_alive(k.alive(role, ident)) == (role, str(ident))


def test_default_ident_and_the_watched_expression() -> None:
    k = Keys("r1")
    assert k.parse_alive(k.alive("world")) == ("world", "0")
    assert k.alive_any() == "rant/r1/alive/**"
    assert k.alive("agent", 3).startswith(k.alive_any()[:-2])


def test_other_keys_are_not_tokens() -> None:
    k = Keys("r1")
    other = Keys("r2")
    for key in [other.alive("agent", 1),    # another run
                k.sensors(1), k.cmd(1),      # not under alive/
                "rant/r1/alive/agent",       # no ident
                "rant/r1/alive/agent/",      # empty ident
                "rant/r1/alive//1",          # empty role
                "rant/r1/alive/agent/1/x",   # too deep
                "rant/r1/aliveagent/1",
                "x/rant/r1/alive/agent/1"]:
        assert k.parse_alive(key) is None, key
