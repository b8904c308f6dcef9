"""The shape every process shell has, and the blocking loop that serves one.

A role (world, supervisor, agent host) is a reactor: ``handle`` routes one inbound
sample, ``advance`` moves the role on as far as the messages in hand allow (True if it
moved), ``idle`` runs its wall-clock timers (``timed_out``: the last wait brought
nothing), ``wait_s`` says how long it may block. :func:`serve` is the loop of a process of
its own; rant.launch.oneprocess steps several reactors from one thread instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from rant.net.livestats import LiveStats
from rant.net.transport import Inbound, Node


class Reactor(Protocol):
    """A process shell that can be stepped: see the module docstring."""

    node: Node

    def handle(self, item: Inbound) -> None: ...
    def advance(self) -> bool: ...
    def idle(self, timed_out: bool) -> None: ...
    def wait_s(self) -> float: ...


def serve(role: Reactor, finished: Callable[[], bool], live: LiveStats | None = None) -> None:
    """Block for samples, hand them to ``role``, move it on, run its timers, until
    ``finished()``; ``live`` (``clock.live_stats_s``) gets a look after every pass."""
    while not finished():
        item = role.node.next(role.wait_s())
        if item is not None:
            role.handle(item)
            for more in role.node.drain():
                role.handle(more)
        while role.advance():
            pass
        role.idle(item is None)
        if live is not None:
            live.poll(time.monotonic())
