"""What the world announces beside the barrier: hellos, progress and the final STOP.

Hellos go out every ``clock.hello_period_s`` while the run gathers and every
``clock.rejoin_hello_period_s`` once it runs (so a restarted process can join a run in
progress), each with the digest of the world's shared config keys; PROGRESS reaches the
launcher at most every ``clock.progress_period_s``.
"""

from __future__ import annotations

from rant.core.config import Config, config_digest
from rant.core.keys import Keys
from rant.core.messages import Hello, Progress, Stop
from rant.net.radio import put
from rant.net.transport import Node


class Announcer:
    """The world's lossless announcements, each at its own pace."""

    def __init__(self, cfg: Config, node: Node, keys: Keys) -> None:
        self.clock = cfg.clock
        self.robots = cfg.run.robots
        self.digest = config_digest(cfg)  # agents compare it with their own (handshake check)
        self.zid = node.zid  # agents linked to the world watch that link (agent.process)
        self.pub_hello = node.publisher(keys.hello("world"))
        self.pub_progress = node.publisher(keys.progress())
        self.pub_stop = node.publisher(keys.stop(), express=True)
        self.next_hello = 0.0
        self.next_progress = 0.0

    def hello(self, now: float, tick: int = -1) -> None:
        """HELLO if its period has passed; ``tick``: the world's tick once its run is going
        (then hellos are only for rejoiners, at the slower period), -1 while joining."""
        if now >= self.next_hello:
            put(self.pub_hello, "", Hello(role="world", robots=self.robots,
                                            config=self.digest, tick=tick, zid=self.zid))
            self.next_hello = now + (self.clock.rejoin_hello_period_s if tick >= 0
                                     else self.clock.hello_period_s)

    def progress(self, now: float, tick: int, total: int, live: int, hotspots: int) -> None:
        """PROGRESS if its period has passed."""
        if now >= self.next_progress:
            put(self.pub_progress, "", Progress(tick=tick, total=total, live=live,
                                                hotspots=hotspots))
            self.next_progress = now + self.clock.progress_period_s

    def stop(self, tick: int, reason: str) -> None:
        """STOP: every process writes its outputs and leaves."""
        put(self.pub_stop, "", Stop(tick=tick, reason=reason))  # type: ignore[arg-type]
