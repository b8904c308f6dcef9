"""An agent sees its world go by its own link to it, not only by the world's token.

A peer's liveliness token can reach an agent through a third peer as well as over the
agent's own link (Zenoh 1.10, peer mode), and that copy can outlive the world: SIGKILLing
the world at tick 200 of a 3-robot launch, an agent in 2 runs of 25 never saw its DELETE (seen
with a per-agent log of ``peers_zid()``: the world's session was gone from the agent's
links, its token was not), and sat until the launcher's grace ran out. The world's HELLO
names its session; an agent that has seen that link up handles its closing as the world's
loss (docs/runtime.md, "A world's token held by a third peer").
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh
from runtime_helpers import free_port_pair

from rant.core.config import config_digest, load_config
from rant.core.keys import Keys
from rant.core.messages import Hello, encode
from rant.net.transport import Deadline, Inbound, Node, make_config
from rant.testing.doubles import EchoMind


def _until(cond: Callable[[], bool], timeout: float) -> bool:
    """Wait for ``cond`` (looked at every 10 ms), at most ``timeout`` wall seconds."""
    done, deadline = threading.Event(), Deadline(timeout)
    while not cond():
        if deadline.expired():
            return False
        done.wait(0.01)
    return True


def _host(cfg, node: Node, zid: str):  # type: ignore[no-untyped-def]
    from agent.process import AgentHost

    host = AgentHost(cfg, [1], node, {1: EchoMind(cfg, 1)})
    k = Keys("link")
    host.handle(Inbound("hello", k.hello("world"), encode(
        Hello(role="world", robots=2, config=config_digest(cfg), zid=zid))))
    return host


def test_the_world_is_lost_when_the_agents_own_link_to_it_closes() -> None:
    cfg = load_config(overrides=["run.robots=2", "run.run_id=link"])
    ep = f"tcp/127.0.0.1:{free_port_pair()}"
    world = zenoh.open(make_config(cfg.transport, [ep], [], "world"))
    zid = str(world.info.zid())
    with Node(make_config(cfg.transport, [], [ep], "agent-1")) as node:
        host = _host(cfg, node, zid)
        assert _until(lambda: node.linked_to(zid), 20.0)
        host.check_link()
        assert host.world_alive and host.world_linked and host.world_lost is None
        host.need_ready = False  # as once admitted
        world.close()  # no token DELETE reaches the host: only its link closes
        assert _until(lambda: not node.linked_to(zid), 20.0)
        host.check_link()
        assert not host.world_alive and host.world_lost is not None and host.need_ready


def test_a_world_never_linked_directly_is_left_to_its_token() -> None:
    """Through a router (or in one session) the agent has no link of its own to the
    world: not seeing one is no loss."""
    cfg = load_config(overrides=["run.robots=2", "run.run_id=link"])
    with Node(make_config(cfg.transport, [], [], "agent-1")) as node:
        host = _host(cfg, node, "0123456789abcdef0123456789abcdef")
        host.check_link()
        assert host.world_alive and not host.world_linked and host.world_lost is None
        host.handle(Inbound("alive", Keys("link").alive("world"), b"", False))
        assert not host.world_alive and host.world_lost is not None  # the token still counts
