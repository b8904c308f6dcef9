"""One role of a bare lockstep run: the real process loops with trivial cores.

Started by bench_barrier.py as separate OS processes, so the figures are the transport
and barrier cost alone (kinematic sim, echo mind, echo judge from rant.testing.doubles).
"""

from __future__ import annotations

import argparse
import sys

from rant.net.flags import load_or_exit
from rant.net.lifecycle import install_signal_handlers
from rant.testing.doubles import EchoJudge, EchoMind, KinematicSim


def cli() -> int:
    """Run the role named on the command line."""
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=["world", "supervisor", "agent"])
    p.add_argument("--robot-id", type=int, default=0)
    p.add_argument("--config", required=True)
    p.add_argument("--listen", action="append", default=[])
    p.add_argument("--connect", action="append", default=[])
    a = p.parse_args()
    cfg = load_or_exit(a.config, [], "barrier_roles")
    install_signal_handlers()
    if a.role == "world":
        from world.process import main as world_main

        return world_main(cfg, a.listen, a.connect, KinematicSim)
    if a.role == "supervisor":
        from supervisor.process import main as supervisor_main

        return supervisor_main(cfg, a.listen, a.connect, EchoJudge)
    from agent.process import main as agent_main

    return agent_main(cfg, a.robot_id, a.listen, a.connect, EchoMind)


if __name__ == "__main__":
    sys.exit(cli())
