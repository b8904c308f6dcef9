"""An agent's way back into a run: when what looked like its admission was not one.

A restarted agent whose world had not yet seen the old process go could receive one
SENSORS meant for that process, take it for its admission and stop answering the world's
hellos with READY, while the world dropped the robot and went on without it: the robot
never came back (1 run in 20 of the old ``test_killed_agent_restarts_and_rejoins`` under
load, 2026-12-18). The world's running HELLO carries its tick, and an agent that sees the
world past a tick it has not stepped asks to rejoin.
"""

from __future__ import annotations

import zenoh

from rant.core.config import config_digest, load_config
from rant.core.keys import Keys
from rant.core.messages import Codec, EnvState, Hello, Ready, Sensors, encode
from rant.net.transport import Inbound, Node, make_config
from rant.testing.doubles import EchoMind

ENV = EnvState(weather="clear", speed_factor=1.0, slip_sigma=0.01, motion_noise_factor=1.0,
               sample_period_s=0.5, gradient_gain=1.0, radio_loss=0.0)


def _readies(sub: zenoh.Subscriber) -> list[Ready]:
    """READYs the host put since the last look (same session: in the channel at once)."""
    out, codec = [], Codec(2)
    while (s := sub.try_recv()) is not None:
        msg = codec.decode(Ready, s.payload.to_bytes())
        assert isinstance(msg, Ready)
        out.append(msg)
    return out


def test_an_agent_the_world_left_behind_asks_to_rejoin() -> None:
    cfg = load_config(overrides=["run.robots=2", "run.run_id=rejoin"])
    k, digest = Keys("rejoin"), config_digest(cfg)
    with Node(make_config(cfg.transport, [], [], "agent-1")) as node:
        from agent.process import AgentHost

        host = AgentHost(cfg, [1], node, {1: EchoMind(cfg, 1)})
        sub = node.session.declare_subscriber(k.ready("agent", 1),
                                              zenoh.handlers.FifoChannel(64))

        def hello(role: str, tick: int = -1) -> None:
            host.next_ready = 0.0  # READY's repeat period is wall time: not under test here
            host.handle(Inbound("hello", k.hello(role), encode(
                Hello(role=role, robots=2, config=digest, tick=tick))))

        host.handle(Inbound("env", k.env(), encode(ENV)))
        hello("supervisor")
        hello("world")
        assert [r.id for r in _readies(sub)] == [1]  # joining: READY
        # One SENSORS (tick 187) arrives, as it did for the previous process of robot 1.
        host.handle(Inbound("sensors/1", k.sensors(1), encode(Sensors(
            tick=187, robot=1, enc_l=0.0, enc_r=0.0, compass=0.0, ir=[0.0] * 16,
            n_down=0))))
        host.advance()
        assert host.cores[1].ticks == 188 and not host.need_ready
        hello("world", tick=188)  # the world waits for tick 188 of ours: we are in its run
        hello("world", tick=187)
        assert _readies(sub) == []
        hello("world", tick=189)  # it started 189 without our 188: we are not
        assert host.need_ready and [r.id for r in _readies(sub)] == [1]
        sub.undeclare()
