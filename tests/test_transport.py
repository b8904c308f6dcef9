"""Transport (rant/net/transport.py) over real Zenoh sessions on loopback: config, inbox,
callbacks that only enqueue, liveliness, publishers, deadlines, free ports."""

from __future__ import annotations

import json
import queue
import socket
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from rant.core.config import load_config
from rant.net.transport import (
    Deadline,
    Inbound,
    Node,
    free_tcp_endpoint,
    make_config,
    zenoh_config_path,
)

TRANSPORT = load_config().transport
WAIT_S = 10.0  # s (wall) ; generous bound on loopback deliveries, never reached when healthy


def _get(conf: zenoh.Config, key: str) -> Any:
    return json.loads(conf.get_json(key))


def _until(node: Node, done: Callable[[Inbound], bool], timeout: float = WAIT_S) -> list[Inbound]:
    """Inbound items up to and including the first for which ``done`` holds."""
    seen: list[Inbound] = []
    deadline = Deadline(timeout)
    while True:
        item = node.next(deadline.left())
        if item is None:
            raise TimeoutError(f"not seen within {timeout} s; got {seen[-5:]}")
        seen.append(item)
        if done(item):
            return seen


@pytest.fixture
def pair() -> Iterator[tuple[Node, Node]]:
    """Two linked nodes: ``a`` listens on a free loopback port, ``b`` connects to it."""
    ep = free_tcp_endpoint()
    a = Node(make_config(TRANSPORT, [ep], []))
    b = Node(make_config(TRANSPORT, [], [ep]))
    try:
        yield a, b
    finally:
        b.close()
        a.close()


def _linked(a: Node, b: Node, key: str = "t/ready/a") -> None:
    """Block until ``b`` sees a token ``a`` declares after its subscriptions: then the
    subscriptions reached ``b`` too (declarations travel in order on the link)."""
    b.watch_alive(key)
    a.declare_alive(key)
    _until(b, lambda i: i.topic == "alive" and i.alive)


def test_free_tcp_endpoint_is_a_bindable_loopback_port() -> None:
    """``tcp/127.0.0.1:P`` with P free right after: a listener can take it."""
    ep = free_tcp_endpoint()
    proto, rest = ep.split("/", 1)
    host, port = rest.rsplit(":", 1)
    assert (proto, host) == ("tcp", "127.0.0.1") and 0 < int(port) < 65536
    with socket.socket() as s:
        s.bind((host, int(port)))


def test_make_config_sets_mode_endpoints_lease_and_no_scouting() -> None:
    """Our settings: the configured mode and lease, no multicast, no gossip, the given
    listen and connect endpoints, and quick connect retries."""
    conf = make_config(TRANSPORT, ["tcp/127.0.0.1:7001"], ["tcp/127.0.0.1:7002"])
    assert _get(conf, "mode") == TRANSPORT.mode
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "scouting/gossip/enabled") is False
    assert _get(conf, "transport/link/tx/lease") == TRANSPORT.lease_ms
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7001"]
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7002"]
    assert _get(conf, "connect/retry")["period_max_ms"] > 0
    # A process that only connects listens nowhere (agents never mesh).
    assert _get(make_config(TRANSPORT, [], ["tcp/127.0.0.1:7002"]), "listen/endpoints") == []


def test_user_file_per_role_is_laid_under_our_settings(tmp_path: Path) -> None:
    """``{role}`` picks each process's json5 file; its settings pass through, ours win."""
    (tmp_path / "world.json5").write_text('{ mode: "client", metadata: { name: "w1" } }')
    pattern = str(tmp_path / "{role}.json5")
    t = load_config(overrides=[f'transport.zenoh_config="{pattern}"']).transport
    assert zenoh_config_path(t, "world") == str(tmp_path / "world.json5")
    assert zenoh_config_path(t, "agent-3") == str(tmp_path / "agent-3.json5")
    assert zenoh_config_path(TRANSPORT, "world") == ""  # no file configured
    conf = make_config(t, [], [], "world")
    assert _get(conf, "metadata") == {"name": "w1"}
    assert _get(conf, "mode") == t.mode


def test_samples_arrive_in_order_as_plain_data(pair: tuple[Node, Node]) -> None:
    """Every sample of one publisher arrives once, in order, tagged with the subscription's
    topic and the concrete key, payload as bytes."""
    a, b = pair
    a.subscribe("t/data/*", "data")
    _linked(a, b)
    pub = b.publisher("t/data/7")
    n = 300
    for k in range(n):
        pub.put(k.to_bytes(4, "little"))
    got = [a.next(WAIT_S) for _ in range(n)]
    assert all(isinstance(i, Inbound) for i in got)
    assert [i.topic for i in got] == ["data"] * n
    assert {i.key for i in got} == {"t/data/7"}
    assert all(type(i.payload) is bytes for i in got)
    assert [int.from_bytes(i.payload, "little") for i in got] == list(range(n))
    assert a.next(0.05) is None  # nothing more, nothing twice


class _RecordingQueue(queue.SimpleQueue):
    """An inbox that notes which thread put each item."""

    def __init__(self) -> None:
        super().__init__()
        self.putters: list[int] = []

    def put(self, item: Inbound, block: bool = True, timeout: float | None = None) -> None:
        self.putters.append(threading.get_ident())
        super().put(item, block, timeout)


def test_callbacks_only_enqueue_and_the_loop_drains_in_its_own_thread(
        pair: tuple[Node, Node]) -> None:
    """Zenoh's threads only put plain items into the inbox; nothing reaches the process
    until its own thread calls next() or drain()."""
    a, b = pair
    a.inbox = _RecordingQueue()
    a.subscribe("t/x", "x")
    _linked(a, b)
    for k in range(50):
        b.publisher("t/x").put(bytes([k]))
    got = _until(a, lambda i: i.payload == bytes([49]))
    assert [i.payload for i in got if i.topic == "x"] == [bytes([k]) for k in range(50)]
    main = threading.get_ident()
    assert a.inbox.putters and main not in a.inbox.putters  # put by Zenoh's threads
    assert a.drain() == [] and a.next(0.0) is None


def test_a_remote_only_publisher_is_not_heard_by_its_own_session(
        pair: tuple[Node, Node]) -> None:
    """remote_only keeps a session's own subscribers from hearing it; peers still do."""
    a, b = pair
    a.subscribe("t/r", "r")
    b.subscribe("t/r", "r")
    _linked(a, b)
    _linked(b, a, "t/ready/b")
    a.publisher("t/r", remote_only=True).put(b"remote")
    a.publisher("t/r").put(b"both")
    seen_a = _until(a, lambda i: i.payload == b"both")
    assert [i.payload for i in seen_a if i.topic == "r"] == [b"both"]
    seen_b = _until(b, lambda i: i.payload == b"both")
    assert [i.payload for i in seen_b if i.topic == "r"] == [b"remote", b"both"]


def test_publishers_are_declared_once_per_key_and_kind(pair: tuple[Node, Node]) -> None:
    """publisher() returns the same declared publisher for a key, another for remote_only."""
    a, _ = pair
    p = a.publisher("t/p")
    assert a.publisher("t/p") is p
    q = a.publisher("t/p", remote_only=True)
    assert q is not p and a.publisher("t/p", remote_only=True) is q


def test_matching_follows_a_remote_subscriber_as_it_comes_and_goes(
        pair: tuple[Node, Node]) -> None:
    """Node.matching: false with no subscriber, true once a peer's subscription reaches the
    publisher's session, false again when it is undeclared (the world skips its TRUTH while
    no viewer listens, so a missed change would starve a viewer or waste every tick)."""
    a, b = pair
    pub = a.publisher("t/m")
    flag = a.matching(pub)
    assert flag.matching is False
    sub = b.session.declare_subscriber("t/*", lambda _s: None)
    assert flag.changed.wait(10) and flag.matching is True
    assert a.matching(pub).matching is True  # declared after the fact: the status as it is
    flag.changed.clear()
    sub.undeclare()
    assert flag.changed.wait(10) and flag.matching is False
    assert a.matching(pub).matching is False


def test_liveliness_history_put_and_delete(pair: tuple[Node, Node]) -> None:
    """A token declared before the watch is reported (history); closing its session
    reports it gone."""
    a, b = pair
    b.declare_alive("t/alive/agent/3")
    a.watch_alive("t/alive/**")
    first = _until(a, lambda i: i.topic == "alive")
    assert (first[-1].key, first[-1].alive, first[-1].payload) == ("t/alive/agent/3", True, b"")
    b.close()
    gone = _until(a, lambda i: i.topic == "alive" and not i.alive)
    assert gone[-1].key == "t/alive/agent/3"


def test_next_times_out_with_none_and_drain_never_blocks() -> None:
    """An empty inbox: next() gives None after its timeout, drain() an empty list."""
    with Node(make_config(TRANSPORT, [free_tcp_endpoint()], [])) as node:
        assert node.next(0.05) is None
        assert node.next(-1.0) is None  # a negative timeout is no wait, not an error
        assert node.drain() == []


def test_close_is_idempotent_and_the_context_manager_closes() -> None:
    """Leaving ``with`` closes the session; closing again is harmless."""
    with Node(make_config(TRANSPORT, [free_tcp_endpoint()], [])) as node:
        node.subscribe("t/c", "c")
        node.declare_alive("t/alive/c")
        node.publisher("t/c")
    assert node.session is None
    node.close()
    assert node.session is None


def test_deadline_counts_down_and_never_goes_negative() -> None:
    """left() is within (0, seconds] while running and 0 once expired."""
    long = Deadline(3600.0)
    assert 0.0 < long.left() <= 3600.0 and not long.expired()
    done = Deadline(0.0)
    assert done.expired() and done.left() == 0.0
    past = Deadline(-5.0)
    assert past.expired() and past.left() == 0.0
