"""The lossy radio (rant/net/radio.py): one draw per offered message, seeded, counted."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rant.core.messages import SampleRequest, encode
from rant.core.rng import stream
from rant.net.radio import Counters, Radio, counted, put, write_stats

KEY = "rant/run1/radio/up/2"


class FakePublisher:
    """Records what would have gone on the wire."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)


def _msgs(n: int) -> list[SampleRequest]:
    return [SampleRequest(robot=2, tick=k // 3, seq=k, x=0.01 * k, y=-0.02 * k)
            for k in range(n)]


def _send_all(loss: float, seed: int, msgs: list[SampleRequest],
              pub: FakePublisher | None = None) -> tuple[Radio, list[bool]]:
    radio = Radio(loss, stream(seed, "agent", 2, "radio"), Counters())
    return radio, [radio.send(pub, KEY, m) for m in msgs]  # type: ignore[arg-type]


@settings(max_examples=50, deadline=None)
@given(loss=st.floats(0.0, 0.99), n=st.integers(0, 300), seed=st.integers(0, 2**32))
def test_exactly_one_draw_per_offered_message(loss: float, n: int, seed: int) -> None:
    """After n messages the generator has made exactly n uniform draws, and message k is
    dropped iff draw k is below the loss: whatever the loss, the stream stays aligned."""
    radio, went = _send_all(loss, seed, _msgs(n))
    twin = stream(seed, "agent", 2, "radio")
    draws = twin.random(n)
    assert went == [bool(u >= loss) for u in draws]
    assert radio.rng.bit_generator.state == twin.bit_generator.state


def test_changing_the_loss_never_shifts_the_draws() -> None:
    """Two losses on one seed: every message kept at the higher loss is kept at the lower."""
    msgs = _msgs(2000)
    _, low = _send_all(0.1, 3, msgs)
    _, high = _send_all(0.5, 3, msgs)
    assert all(lo for lo, hi in zip(low, high, strict=True) if hi)
    assert sum(high) < sum(low)


def test_same_seed_same_losses_other_seed_other_losses() -> None:
    """Loss is a function of the run seed (and the stream's role and id), not of chance."""
    msgs = _msgs(1000)
    a = _send_all(0.3, 11, msgs)[1]
    assert a == _send_all(0.3, 11, msgs)[1]
    b = _send_all(0.3, 12, msgs)[1]
    assert a != b
    other_robot = Radio(0.3, stream(11, "agent", 3, "radio"), Counters())
    assert a != [other_robot.send(None, KEY, m) for m in msgs]


@pytest.mark.parametrize("loss", [0.05, 0.3, 0.7])
def test_loss_rate_matches_the_configured_probability(loss: float) -> None:
    """20 000 messages with a fixed seed: the dropped fraction lies within 4 binomial
    standard deviations of the loss (about 0.005 at 0.3)."""
    n = 20_000
    radio, went = _send_all(loss, 5, _msgs(n))
    rate = radio.counters.dropped / n
    assert abs(rate - loss) < 4 * math.sqrt(loss * (1 - loss) / n)
    # Losses are independent: the drop rate right after a drop is the same rate.
    drops = ~np.array(went)
    after = drops[1:][drops[:-1]]
    assert abs(after.mean() - loss) < 4 * math.sqrt(loss * (1 - loss) / after.size)


def test_loss_zero_sends_everything_and_loss_one_is_refused() -> None:
    """loss 0 drops nothing; loss outside [0, 1) is a configuration error."""
    radio, went = _send_all(0.0, 1, _msgs(500))
    assert all(went) and radio.counters.dropped == 0
    for bad in (1.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="radio loss"):
            Radio(bad, stream(1, "agent", 0, "radio"), Counters())


def test_counters_and_wire_agree() -> None:
    """sent counts every offer, dropped every loss; exactly the kept messages reach the
    publisher, encoded, in order; the digest folds exactly those."""
    msgs = _msgs(400)
    pub = FakePublisher()
    radio, went = _send_all(0.4, 9, msgs, pub)
    c = radio.counters
    assert c.sent == 400 and c.dropped == went.count(False) and c.dropped > 0
    kept = [m for m, w in zip(msgs, went, strict=True) if w]
    assert pub.sent == [encode(m) for m in kept]
    ref = Counters()
    for m in kept:
        counted(KEY, m, ref)
    assert c.digest == ref.digest and c.invalid == 0 and c.lost_in_transit == 0


def test_no_publisher_draws_and_counts_the_same() -> None:
    """A replaying supervisor sends with no publisher: same draws, counts and digest."""
    msgs = _msgs(300)
    live, went_live = _send_all(0.3, 2, msgs, FakePublisher())
    replay, went_replay = _send_all(0.3, 2, msgs, None)
    assert went_live == went_replay
    assert live.counters.as_dict() == replay.counters.as_dict()


def test_digest_is_an_order_sensitive_chain_without_the_run_id() -> None:
    """The digest depends on every payload, its key and the order, not on the run id."""
    a, b = _msgs(2)

    def chain(*items: tuple[str, SampleRequest]) -> bytes:
        c = Counters()
        for key, m in items:
            counted(key, m, c)
        return c.digest

    base = chain((KEY, a), (KEY, b))
    assert base == chain(("rant/other-run/radio/up/2", a), ("rant/other-run/radio/up/2", b))
    assert base != chain((KEY, b), (KEY, a))
    assert base != chain((KEY, a), ("rant/run1/radio/up/3", b))
    assert base != chain((KEY, a))
    assert Counters().digest == bytes(16)


def test_each_fold_is_the_documented_blake2b_link() -> None:
    """digest' = blake2b-128(digest + key without rant/<run_id>/ + len(payload) as 4 bytes LE
    + payload): the committed studies' digest columns were made with this very chain."""
    import hashlib

    c, digest = Counters(), bytes(16)
    for i, payload in enumerate([b"", b"x", bytes(range(256)) * 3]):
        c.record(f"rant/run1/radio/up/{i}", payload)
        digest = hashlib.blake2b(digest + f"radio/up/{i}".encode()
                                 + len(payload).to_bytes(4, "little") + payload,
                                 digest_size=16).digest()
        assert c.digest == digest


def test_put_publishes_losslessly_and_folds_the_digest() -> None:
    """Body link and clock: always on the wire, and in the digest when counters are given."""
    pub, c = FakePublisher(), Counters()
    for m in _msgs(50):
        put(pub, KEY, m, c)  # type: ignore[arg-type]
    put(pub, KEY, _msgs(1)[0])  # type: ignore[arg-type]
    assert len(pub.sent) == 51 and c.sent == 0 and c.dropped == 0
    ref = Counters()
    for m in _msgs(50):
        counted(KEY, m, ref)
    assert c.digest == ref.digest


def test_write_stats_is_whole_json_with_resources(tmp_path: Path) -> None:
    """Stats files are complete JSON, with CPU and memory added; no temporary file left."""
    path = tmp_path / "proc" / "agent-0.json"
    c = Counters(sent=3, dropped=1)
    write_stats(path, c.as_dict())
    data = json.loads(path.read_text())
    assert data["sent"] == 3 and data["dropped"] == 1 and data["digest"] == "00" * 16
    assert set(data["resources"]) >= {"cpu_s", "peak_rss_mib"}
    assert [p.name for p in path.parent.iterdir()] == ["agent-0.json"]


BIG_PARENT = """
import subprocess, sys
ballast = bytearray(300 * 1024 * 1024)  # 300 MiB touched: the parent's high-water mark
ballast[::4096] = b"x" * len(ballast[::4096])
child = ("from rant.net.radio import peak_rss_mib; import resource; "
         "print(peak_rss_mib(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
print(subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                     check=True).stdout)
"""


def test_a_child_of_a_big_parent_reports_its_own_peak_rss() -> None:
    """A process started by a 300 MiB parent (a warm sweep worker starts agents) reports
    its own peak, not the parent's high-water mark that Linux carries across exec."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", BIG_PARENT], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    own, inherited = float(out[0]), float(out[1])
    assert own < 150, (own, inherited)  # a bare interpreter with rant.net: tens of MiB
