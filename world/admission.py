"""Who may join the run: the config served to agents, READYs checked, who was missing.

Agents started with ``--connect`` alone fetch the run's resolved config from the world
(rant.net.runconfig); every READY carries a digest of the shared config keys, and one that
is not the run's is refused (the agent names the differing keys in its own log). At the
startup timeout the world says who never joined and who was refused.
"""

from __future__ import annotations

import logging

from rant.core.config import Config
from rant.core.keys import Keys
from rant.core.messages import Ready
from rant.net.lifecycle import run_id
from rant.net.runconfig import ConfigServer
from rant.net.transport import Node

log = logging.getLogger("rant.world")


class StartupError(RuntimeError):
    """Not every process joined within the startup timeout."""

    def __init__(self, message: str, facts: dict[str, object]) -> None:
        super().__init__(message)
        self.facts = facts  # who was missing or refused, for proc/world.json and the launcher


class Admission:
    """The world's gate: its config served, READYs held to its digest."""

    def __init__(self, cfg: Config, node: Node, keys: Keys, digest: str) -> None:
        self.limit_s = cfg.clock.startup_timeout_s
        self.digest = digest
        self.served = ConfigServer(node.session, keys, cfg, run_id(cfg))
        self.refused: dict[str, str] = {}  # "agent 3" / "supervisor" -> their digest
        self.startup: dict[str, object] = {}

    def serve(self) -> None:
        """Answer pending config queries (polled from the world's timers)."""
        self.served.serve()

    def close(self) -> None:
        """Stop serving the config."""
        self.served.close()

    def admits(self, msg: Ready) -> bool:
        """True for a READY whose shared config is the run's; refuse (and log once) others."""
        if msg.config == self.digest:
            return True
        who = "supervisor" if msg.role == "supervisor" else f"agent {msg.id}"
        if self.refused.get(who) != msg.config:
            log.error("%s refused: its config digest %s is not the run's %s (it names the "
                      "differing keys in its own log)", who, msg.config or "(none)",
                      self.digest)
        self.refused[who] = msg.config
        return False

    def startup_error(self, robots: int, joined: set[int], supervisor_ready: bool
                      ) -> StartupError:
        """Who did not join by the startup timeout, and who was refused, as an error."""
        missing = sorted(set(range(robots)) - joined)
        facts: dict[str, object] = {
            "timeout_s": self.limit_s, "supervisor_ready": supervisor_ready,
            "agents_missing": missing, "agents_joined": sorted(joined),
            "refused": dict(self.refused), "config_queries": self.served.served}
        parts = []
        if not supervisor_ready:
            parts.append("the supervisor never said READY")
        if missing:
            head = "no agent joined" if len(missing) == robots else "not every agent joined"
            parts.append(f"{head} within {self.limit_s:g} s: agent "
                         f"{', '.join(map(str, missing))} missing")
        if self.refused:
            parts.append("refused for a config that is not the run's: "
                         + ", ".join(sorted(self.refused)))
        self.startup = facts
        return StartupError("; ".join(parts) or f"not joined within {self.limit_s:g} s", facts)
