"""Zenoh transport: a session factory and a per-process node whose callbacks only enqueue.

Every subscription of a process feeds one thread-safe inbox; the process's own loop drains
it (no work on Zenoh's threads, DESIGN section 8 and zenoh-python's concepts). Sessions are
peers on loopback with multicast scouting off by default; a user json5 file is laid under
our settings so TLS, authentication and access control pass straight through.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import socket
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import zenoh

from rant.core.config import TransportSection


class Inbound(NamedTuple):
    """One received sample: which subscription (``topic``), its key, payload, and kind.

    A named tuple, not a frozen dataclass: one is built per sample, and a frozen
    dataclass's ``__init__`` costs about four times as much.
    """

    topic: str
    key: str
    payload: bytes
    alive: bool = True  # False only for liveliness DELETE samples


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/host:port`` endpoint on a port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    return f"tcp/{host}:{port}"


def zenoh_config_path(transport: TransportSection, role: str) -> str:
    """The json5 file for ``role``: ``{role}`` in ``transport.zenoh_config`` is replaced.

    Roles are ``world``, ``supervisor``, ``agent-K`` and ``observer``, so one pattern such
    as ``secure/{role}.json5`` gives every process its own credentials and ACL.
    """
    return transport.zenoh_config.replace("{role}", role) if transport.zenoh_config else ""


def link_lease_ms(transport: TransportSection, stall_timeout_s: float | None = None) -> int:
    """Zenoh's link lease (ms) under which a peer silent for ``stall_timeout_s`` keeps its links.

    A link ends when nothing, not even a keep-alive, came over it for one lease; a peer
    sends a keep-alive ``lease / keep_alives_per_lease`` after its last message. So a peer
    that stops right before its next keep-alive is due has been silent for that interval
    already: the lease must be ``stall / (1 - 1 / k)`` for a stall of ``stall`` to pass
    (k = 1 keep-alive per lease: twice the stall). A peer silent longer is dropped between
    ``stall_timeout_s`` and the lease (30-40 s by default). ``transport.lease_ms`` is the
    floor, and the lease when no stall timeout is given (a bare test node).
    """
    if stall_timeout_s is None:
        return transport.lease_ms
    k = transport.keep_alives_per_lease
    need = stall_timeout_s * 1000.0 * (k / (k - 1) if k > 1 else 2.0)
    return max(transport.lease_ms, math.ceil(need))


def make_config(transport: TransportSection, listen: Sequence[str] = (),
                connect: Sequence[str] = (), role: str = "observer",
                stall_timeout_s: float | None = None) -> zenoh.Config:
    """Zenoh config: the user's json5 file (if any) with our mode, endpoints and lease on top.

    ``stall_timeout_s`` (``faults.stall_timeout_s``): the link lease follows it
    (:func:`link_lease_ms`), so a paused process is waited for, not declared dead.
    """
    path = zenoh_config_path(transport, role)
    conf = zenoh.Config.from_file(path) if path else zenoh.Config()
    conf.insert_json5("mode", json.dumps(transport.mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # No gossip either: links are exactly the ones the topology asks for. With gossip on,
    # peers opened second links to each other's listeners and, under load, closing the
    # duplicate fired a liveliness DELETE for a process that was still alive.
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(link_lease_ms(transport, stall_timeout_s)))
    conf.insert_json5("transport/link/tx/keep_alive", str(transport.keep_alives_per_lease))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    elif not path:
        conf.insert_json5("listen/endpoints", "[]")
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        # Processes start together, so a peer often dials before the world listens: retry
        # quickly ([transport] connect_retry_*; Zenoh's defaults are 1 s doubling to 4 s).
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": transport.connect_retry_first_ms,
             "period_max_ms": transport.connect_retry_max_ms,
             "period_increase_factor": transport.connect_retry_factor}))
    return conf


class PolledQueryable:
    """A queryable on ``key`` whose queries wait in a FIFO channel of ``size`` until
    :meth:`drain`: the owner answers them from its own loop (never blocks), with no Zenoh
    callback thread (a callback queryable would hold a non-daemon thread)."""

    def __init__(self, session: zenoh.Session, key: str, size: int) -> None:
        self._q: zenoh.Queryable[zenoh.handlers.Handler[zenoh.Query]] | None = (
            session.declare_queryable(key, zenoh.handlers.FifoChannel(size)))

    def drain(self, answer: Callable[[zenoh.Query], None]) -> int:
        """Hand every query waiting now to ``answer``; how many there were."""
        n = 0
        while self._q is not None and (query := self._q.try_recv()) is not None:
            n += 1
            answer(query)
        return n

    def close(self) -> None:
        """Undeclare the queryable (idempotent)."""
        if self._q is not None:
            with contextlib.suppress(zenoh.ZError):
                self._q.undeclare()
            self._q = None


def answer_query(query: zenoh.Query, key: str, payload: bytes) -> None:
    """Answer ``query``; a querier gone meanwhile is not an error."""
    with contextlib.suppress(zenoh.ZError):
        query.reply(key, payload)


class Matching:
    """A publisher's "a subscriber matches" flag, set from Zenoh's matching listener."""

    def __init__(self) -> None:
        self.matching = False
        self.changed = threading.Event()  # set at every change, for whoever waits on one

    def on_status(self, status: zenoh.MatchingStatus) -> None:
        """The listener's callback (a Zenoh thread): a subscriber came or the last went."""
        self.matching = status.matching
        self.changed.set()


class Node:
    """A process's presence on the network: one session, one inbox, declared publishers.

    Use as a context manager so the session (and its callback threads) always closes.
    """

    def __init__(self, conf: zenoh.Config | None = None,
                 session: zenoh.Session | None = None, poll: bool = False,
                 channel_size: int = 65536, poll_step_s: float = 0.0005) -> None:
        """Open a session of its own from ``conf``, or share ``session`` (not closed here).

        Roles sharing one session (the one-process deployment) each get their own Node:
        their own inbox, publishers and tokens, on the same keys as ever. With ``poll``
        every subscription feeds a Zenoh FIFO channel of ``channel_size`` samples that
        :meth:`drain` empties: a put from the same session is in the channel when the put
        returns (no thread hand-off, about 1.4 us), where a Python callback runs later on
        a Zenoh thread. A channel is sized for many ticks of traffic: a full one would
        block its publisher. ``poll_step_s``: how often a polled :meth:`next` looks again
        (the one-process deployment passes ``clock.one_process_idle_s``).
        """
        self.own_session = session is None
        if session is None:
            assert conf is not None, "a Node needs a config or a session to share"
            session = zenoh.open(conf)
        self.session = session
        self.poll = poll
        self.channel_size = channel_size
        self.poll_step_s = poll_step_s
        self.inbox: queue.SimpleQueue[Inbound] = queue.SimpleQueue()
        self.max_backlog = 0  # deepest inbox seen: stays bounded when the loop keeps up
        self.window_backlog = 0  # deepest since rant.net.livestats last read it (and reset)
        self._subs: list[Any] = []
        # topic, the subscriber's try_recv, liveliness?, its key if it has no wildcard (a
        # sample on it can only carry that key: str(key_expr) costs 0.3 us a sample)
        self._channels: list[tuple[str, Any, bool, str | None]] = []
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._tokens: list[zenoh.LivelinessToken] = []

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self.session is None:
            return
        for entity in [*self._tokens, *self._subs, *self._pubs.values()]:
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        self._subs.clear()
        self._pubs.clear()
        self._tokens.clear()
        if self.own_session:
            self.session.close()
        self.session = None  # type: ignore[assignment]

    def subscribe(self, key: str, topic: str) -> None:
        """Deliver every sample on ``key`` (may hold wildcards) to the inbox as ``topic``."""
        if self.poll:
            sub = self.session.declare_subscriber(
                key, zenoh.handlers.FifoChannel(self.channel_size))
            self._subs.append(sub)
            self._channels.append((topic, sub.try_recv, False, None if "*" in key else key))
            return
        put = self.inbox.put

        def on_sample(sample: zenoh.Sample) -> None:
            put(Inbound(topic, str(sample.key_expr), sample.payload.to_bytes()))

        self._subs.append(self.session.declare_subscriber(key, on_sample))

    def watch_alive(self, key: str, topic: str = "alive") -> None:
        """Deliver liveliness PUT / DELETE of tokens matching ``key`` (history included)."""
        if self.poll:
            sub = self.session.liveliness().declare_subscriber(
                key, zenoh.handlers.FifoChannel(self.channel_size), history=True)
            self._subs.append(sub)
            self._channels.append((topic, sub.try_recv, True, None))
            return
        put = self.inbox.put
        delete = zenoh.SampleKind.DELETE

        def on_token(sample: zenoh.Sample) -> None:
            put(Inbound(topic, str(sample.key_expr), b"", sample.kind != delete))

        self._subs.append(
            self.session.liveliness().declare_subscriber(key, on_token, history=True))

    @property
    def zid(self) -> str:
        """This session's Zenoh id (hex), as :meth:`linked_to` and HELLO spell it."""
        return str(self.session.info.zid())

    def linked_to(self, zid: str) -> bool:
        """True while this session has a transport of its own to peer ``zid``.

        A peer's liveliness token can reach a session through a third peer as well as
        over its own link (Zenoh 1.10, peer mode), and then its DELETE can fail to come
        when the peer dies: the third peer's copy outlives it (docs/runtime.md, "A world's
        token held by a third peer"). A direct link closing is what this sees instead."""
        return any(str(z) == zid for z in self.session.info.peers_zid())

    def declare_alive(self, key: str) -> None:
        """Declare this process's liveliness token."""
        self._tokens.append(self.session.liveliness().declare_token(key))

    def publisher(self, key: str, express: bool = False,
                  remote_only: bool = False) -> zenoh.Publisher:
        """A publisher declared once and reused (no per-message allocation of Zenoh objects).

        ``express`` skips batching: for the tick and command traffic the barrier waits on.
        ``remote_only`` keeps the session's own subscribers from hearing it.
        """
        name = f"{key}#remote" if remote_only else key
        pub = self._pubs.get(name)
        if pub is None:
            pub = self.session.declare_publisher(
                key, express=express, congestion_control=zenoh.CongestionControl.BLOCK,
                allowed_destination=zenoh.Locality.REMOTE if remote_only else None)
            self._pubs[name] = pub
        return pub

    def matching(self, pub: zenoh.Publisher) -> Matching:
        """Whether any subscriber matches ``pub``, kept up to date by Zenoh as subscribers
        come and go: reading it costs an attribute, where ``pub.matching_status`` asks the
        session every time (about 12 us inside a run's tick)."""
        flag = Matching()
        self._subs.append(pub.declare_matching_listener(flag.on_status))  # undeclared at close
        # What it is already. The stub calls matching_status a bool; it is a MatchingStatus.
        status: Any = pub.matching_status
        flag.matching = flag.matching or bool(status.matching)
        return flag

    def next(self, timeout: float) -> Inbound | None:
        """The next inbound sample, or None after ``timeout`` seconds."""
        if self.poll:
            return self._next_polled(timeout)
        try:
            item = self.inbox.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None
        depth = self.inbox.qsize()
        if depth > self.window_backlog:  # never above max_backlog: one compare when shallow
            self.window_backlog = depth
            if depth > self.max_backlog:
                self.max_backlog = depth  # samples waiting behind this one: the backlog
        return item

    def drain(self) -> list[Inbound]:
        """Everything waiting in the inbox (or the channels) now, without blocking."""
        out: list[Inbound] = []
        if self.poll:
            while not self.inbox.empty():  # left there by next()
                out.append(self.inbox.get_nowait())
            delete = zenoh.SampleKind.DELETE
            for topic, recv, token, fixed in self._channels:
                while (s := recv()) is not None:
                    out.append(Inbound(topic, str(s.key_expr), b"", s.kind != delete) if token
                               else Inbound(topic, fixed or str(s.key_expr),
                                            s.payload.to_bytes()))
            if len(out) > self.window_backlog:
                self.window_backlog = len(out)
                if len(out) > self.max_backlog:
                    self.max_backlog = len(out)
            return out
        get = self.inbox.get_nowait
        while True:
            try:
                out.append(get())
            except queue.Empty:
                return out

    def _next_polled(self, timeout: float) -> Inbound | None:
        """:meth:`next` over channels: drain into the inbox, wait in short steps."""
        deadline = Deadline(timeout)
        while True:
            for item in self.drain():
                self.inbox.put(item)
            try:
                return self.inbox.get_nowait()
            except queue.Empty:
                if deadline.expired():
                    return None
                time.sleep(min(self.poll_step_s, deadline.left()))


class Deadline:
    """A wall-clock deadline for waits with timeouts."""

    def __init__(self, seconds: float) -> None:
        self.end = time.monotonic() + seconds

    def left(self) -> float:
        """Seconds remaining (never negative)."""
        return max(0.0, self.end - time.monotonic())

    def expired(self) -> bool:
        """True once the deadline has passed."""
        return time.monotonic() >= self.end
