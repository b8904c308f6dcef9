"""Who takes part in a run: live, pending, lost and joined robots, from messages alone.

Transport-free: the world and the supervisor feed it READY messages and liveliness
changes and ask it who is live. A robot is *pending* from its READY until the world admits
it at a tick boundary, *live* until its liveliness token goes, then *lost* (its body stays
in the arena as an obstacle) and pending again when it comes back.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Roster:
    """Robots of one run as the world (or the supervisor) sees them."""

    live: set[int] = field(default_factory=set)
    pending: set[int] = field(default_factory=set)
    ever_joined: set[int] = field(default_factory=set)
    lost: list[dict[str, int]] = field(default_factory=list)  # {"robot", "tick"} per loss
    joined: list[dict[str, int]] = field(default_factory=list)  # {"robot", "tick"} per join
    host_of: dict[int, int] = field(default_factory=dict)  # bundled body link: robot -> host
    tokens: set[int] = field(default_factory=set)  # robots whose liveliness token is up
    gone: set[int] = field(default_factory=set)  # robots whose token went and did not return

    def on_ready(self, robot: int, host: int = -1) -> None:
        """A robot's READY: it is pending unless already live; remember how it is hosted."""
        if robot in self.live:
            return
        self.pending.add(robot)
        if host >= 0:
            self.host_of[robot] = host
        else:
            self.host_of.pop(robot, None)

    def on_token(self, robot: int, alive: bool, tick: int) -> bool:
        """A liveliness change of ``robot``; True if a live robot was lost by it."""
        if alive:
            self.tokens.add(robot)
            self.gone.discard(robot)
            return False
        self.tokens.discard(robot)
        self.gone.add(robot)
        self.pending.discard(robot)
        if robot in self.live:
            self.live.discard(robot)
            self.lost.append({"robot": robot, "tick": tick})
            return True
        return False

    def admit(self, tick: int) -> list[int]:
        """Make every pending robot live from ``tick``; returns those that were live before
        (rejoining: their bodies drive on)."""
        back = []
        for r in sorted(self.pending):
            if r in self.ever_joined:
                back.append(r)
            self.live.add(r)
            self.ever_joined.add(r)
            self.joined.append({"robot": r, "tick": tick})
        self.pending.clear()
        return back

    def all_pending(self, robots: int) -> bool:
        """Every one of ``robots`` robots has said READY (the start of a run)."""
        return len(self.pending) == robots

    def bundled_hosts(self) -> dict[str, list[int]]:
        """Robots whose body link went bundled, by host: {lowest id: [robots]}."""
        return {str(h): sorted(r for r, g in self.host_of.items() if g == h)
                for h in sorted(set(self.host_of.values()))}
