"""The supervisor's side of joining: ENV and HELLO until the world starts, READY on hello.

A supervisor restarted with ``--resume`` holds its READY back until the agents of the last
tick it knew are linked to it (their liveliness tokens seen), so the world's resync does
not outrun their links; a robot gone for good only delays it by ``clock.message_timeout_s``.
"""

from __future__ import annotations

import time

from rant.core.config import Config, config_digest
from rant.core.keys import Keys
from rant.core.messages import EnvState, Hello, Ready
from rant.net.radio import put
from rant.net.transport import Deadline, Node


class Handshake:
    """ENV, HELLO and READY of the supervisor, and when to send them."""

    def __init__(self, cfg: Config, node: Node, keys: Keys, env: EnvState) -> None:
        self.clock = cfg.clock
        self.robots = cfg.run.robots
        self.digest = config_digest(cfg)  # the world admits only a READY with its own digest
        self.env = env
        self.pub_hello = node.publisher(keys.hello("supervisor"))
        self.pub_ready = node.publisher(keys.ready("supervisor"))
        self.pub_env = node.publisher(keys.env())
        self.starting = Deadline(cfg.clock.startup_timeout_s)
        self.next_hello = 0.0
        self.rejoin_expect: set[int] = set()  # after --resume: agents of the last tick
        self.rejoin_wait: Deadline | None = None

    def announce(self) -> None:
        """ENV then HELLO (agents wait for both before they say READY)."""
        put(self.pub_env, "", self.env)
        put(self.pub_hello, "", Hello(role="supervisor", robots=self.robots,
                                            config=self.digest))

    def until_first_tick(self) -> None:
        """Before tick 0: announce every ``clock.hello_period_s``; fail past the timeout."""
        if self.starting.expired():
            raise TimeoutError("the world never started within the startup timeout")
        if time.monotonic() >= self.next_hello:
            self.announce()
            self.next_hello = time.monotonic() + self.clock.hello_period_s

    def wait_s(self) -> float:
        """Seconds to the next announcement."""
        return max(0.0, min(self.clock.hello_period_s, self.next_hello - time.monotonic()))

    def expect_rejoin(self, robots: set[int]) -> None:
        """After a resume: hold READY until these robots' tokens are seen."""
        self.rejoin_expect = robots
        self.rejoin_wait = Deadline(self.clock.message_timeout_s)

    def on_world_hello(self, tokens: set[int]) -> None:
        """The world's HELLO: announce, and say READY once the agents are linked."""
        self.announce()
        if self.rejoin_wait is not None and not (
                self.rejoin_expect <= tokens or self.rejoin_wait.expired()):
            return
        self.rejoin_wait = None
        put(self.pub_ready, "", Ready(role="supervisor", id=0, config=self.digest))
