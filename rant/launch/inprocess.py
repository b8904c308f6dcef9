"""Run a whole mission inside one OS process: every role in its own thread and session.

For fast integration tests and debugging only. Each role still has its own Zenoh session
and every message crosses the loopback transport, but the processes are threads: the
real runtime is the multi-process one started by ``launch.py``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rant.core.config import Config
from rant.net.topology import Topology


@dataclass
class InProcessRun:
    """Threads of one in-process mission and the codes they returned."""

    threads: list[threading.Thread] = field(default_factory=list)
    codes: dict[str, int] = field(default_factory=dict)
    errors: dict[str, BaseException] = field(default_factory=dict)

    def join(self, timeout: float) -> bool:
        """Wait for every role to finish; False if any is still running after ``timeout``."""
        for t in self.threads:
            t.join(timeout)
        return not any(t.is_alive() for t in self.threads)


def start(cfg: Config, sim_factory: Callable[[Config], Any] | None = None,
          mind_factory: Callable[[Config, int], Any] | None = None,
          judge_factory: Callable[[Config], Any] | None = None,
          robots: list[int] | None = None) -> InProcessRun:
    """Start world, supervisor and agents (all, or ``robots``) as threads."""
    from agent.process import main as agent_main
    from supervisor.process import main as supervisor_main
    from world.process import main as world_main

    topo = Topology.loopback()
    run = InProcessRun()

    def spawn(name: str, fn: Callable[[], int]) -> None:
        def target() -> None:
            try:
                run.codes[name] = fn()
            except BaseException as exc:  # recorded for the test to report
                run.errors[name] = exc
                raise

        th = threading.Thread(target=target, name=name, daemon=True)
        th.start()
        run.threads.append(th)

    wl, wc = topo.world_args()
    spawn("world", lambda: world_main(cfg, wl, wc, sim_factory))
    sl, sc = topo.supervisor_args()
    spawn("supervisor", lambda: supervisor_main(cfg, sl, sc, judge_factory))
    al, ac = topo.agent_args()
    for r in robots if robots is not None else range(cfg.run.robots):
        spawn(f"agent-{r}", lambda r=r: agent_main(cfg, r, al, ac, mind_factory))
    return run
