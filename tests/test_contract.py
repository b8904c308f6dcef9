"""The contract of rant.core.contract: real cores and doubles pass the same conformance
checks (one parametrize table), and the checks catch cores that break it."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from agent.brain import Brain
from rant.core.config import Config, load_config
from rant.core.contract import Judge, Mind, MindOutput, SensorReading, Sim
from rant.core.messages import EnvState, RadioDown, RadioUp, SampleRequest, Sensors
from rant.core.plain import State
from rant.testing.conformance import ContractError, check_judge, check_mind, check_sim
from rant.testing.doubles import EchoJudge, EchoMind, KinematicSim
from supervisor.referee import Referee
from world.sim import WorldSim

CFG = load_config(overrides=["run.robots=4", "run.seed=11"])
CHECKS: dict[str, Callable[..., None]] = {"sim": check_sim, "mind": check_mind,
                                          "judge": check_judge}

# kind, factory: every core of the runtime and every double, through the same checks.
CORES = [
    pytest.param("sim", lambda c: WorldSim(c, c.run.seed), id="WorldSim"),
    pytest.param("sim", KinematicSim, id="KinematicSim"),
    pytest.param("mind", lambda c, r: Brain(c, r, c.run.seed), id="Brain"),
    pytest.param("mind", EchoMind, id="EchoMind"),
    pytest.param("judge", lambda c: Referee(c, c.run.seed), id="Referee"),
    pytest.param("judge", EchoJudge, id="EchoJudge"),
]


@pytest.mark.parametrize(("kind", "factory"), CORES)
def test_core_conforms_to_the_contract(kind: str, factory: Callable[..., object]) -> None:
    CHECKS[kind](factory, CFG)


@pytest.mark.parametrize("overrides", [("run.weather=rain", "world.sensors.gps_dropout=0.3"),
                                       ("run.robots=1",)])
def test_world_sim_conforms_in_rain_with_dropouts_and_alone(overrides: tuple[str, ...]) -> None:
    check_sim(lambda c: WorldSim(c, c.run.seed), load_config(overrides=list(overrides)))


@pytest.mark.parametrize("to_stop", [1, 2])
def test_referee_conforms_through_stop_all_before_and_after_the_checkpoint(
        to_stop: int) -> None:
    """The scripted claims validate 3 hotspots; stopping at 1 (tick 3) or 2 (tick 27)
    puts STOP_ALL before or after the restore at tick 20."""
    cfg = load_config(overrides=["run.robots=4", "run.seed=11",
                                 f"supervisor.hotspots_to_stop={to_stop}"])
    check_judge(lambda c: Referee(c, c.run.seed), cfg)


def test_echo_judge_conforms_when_it_stops() -> None:
    check_judge(lambda c: EchoJudge(c, stop_at_tick=7), CFG)


@pytest.mark.parametrize("mode", ["none", "odometry", "gps"])
def test_brain_of_another_robot_in_other_localisation_modes_conforms(mode: str) -> None:
    """(odometry failed here: its numpy-float poses could not be encoded on the wire.)"""
    cfg = load_config(overrides=["run.robots=3", f"run.localisation={mode}",
                                 "run.coordination=false"])
    check_mind(lambda c, r: Brain(c, r, c.run.seed), cfg, robot=2)


# ---------------------------------------------------------------- the checks can fail


class UnseededSim(KinematicSim):
    """Compass noise from a generator nobody seeded: twins differ."""

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg)
        self.rng = np.random.default_rng()


class PymunkHeadingSim(KinematicSim):
    """Reports pymunk's angle (pi/2 - theta) as the compass: the wrong convention."""

    def sense(self, tick: int) -> list[SensorReading]:
        return [SensorReading(r.enc_l, r.enc_r, 0.5 * math.pi - r.compass, r.gps, r.ir)
                for r in super().sense(tick)]


class DeafSim(KinematicSim):
    """Keeps driving a disabled robot."""

    def disable(self, robot: int) -> None:
        pass


class ForgingMind(EchoMind):
    """Sends its requests in the name of another robot."""

    def step(self, sensors: Sensors, radio_in: list[RadioDown],
             env: EnvState | None) -> MindOutput:
        out = super().step(sensors, radio_in, env)
        out.radio_out = [SampleRequest(robot=self.robot + 1, tick=sensors.tick, seq=m.seq,
                                       x=0.0, y=0.0) for m in out.radio_out]
        return out


@dataclass
class DeadAnsweringJudge(EchoJudge):
    """Answers robots that are no longer live (the old EchoJudge did)."""

    def handle(self, tick: int, msgs: list[RadioUp], live: list[int]) -> list[RadioDown]:
        return super().handle(tick, msgs, sorted({m.robot for m in msgs} | set(live)))


@dataclass
class ForgetfulJudge(EchoJudge):
    """Its restore accepts the state but keeps nothing of it."""

    def restore(self, state: State) -> None:
        pass


@dataclass
class LaxJudge(EchoJudge):
    """Its restore lets a KeyError out instead of a StateError."""

    def restore(self, state: State) -> None:
        state["seen"]  # a KeyError for a state without it
        super().restore(state)


class StubbornJudge(Referee):
    """Withdraws its stop once given."""

    def end_tick(self, tick: int) -> None:
        super().end_tick(tick)
        self.stop_reason = "all_hotspots" if tick == 10 else ""


BROKEN = [
    pytest.param(check_sim, UnseededSim, "twin sims", id="unseeded-sim"),
    pytest.param(check_sim, PymunkHeadingSim, "compass", id="pymunk-heading"),
    pytest.param(check_sim, DeafSim, "disabled", id="disabled-robot-drives"),
    pytest.param(check_mind, ForgingMind, "stamped robot", id="forging-mind"),
    pytest.param(check_judge, DeadAnsweringJudge, "not live", id="answers-the-dead"),
    pytest.param(check_judge, ForgetfulJudge, "restored", id="forgetful-restore"),
    pytest.param(check_judge, LaxJudge, "not StateError", id="keyerror-restore"),
    pytest.param(check_judge, lambda c: StubbornJudge(c, c.run.seed), "changed once set",
                 id="stop-withdrawn"),
]


@pytest.mark.parametrize(("check", "factory", "message"), BROKEN)
def test_conformance_check_catches_a_broken_core(check: Callable[..., None],
                                                 factory: Callable[..., object],
                                                 message: str) -> None:
    with pytest.raises(ContractError, match=message):
        check(factory, CFG)


def test_protocols_name_every_member_the_loops_use() -> None:
    """The loops' calls, optional ones included, are all declared (none found by getattr)."""
    sim = {"set_wheels", "step", "sense", "true_pose", "disable", "enable", "obstacles"}
    mind = {"step", "save"}
    judge = {"stop_reason", "hotspots_found", "handle", "end_tick", "state", "restore", "save",
             "maps_state"}
    for proto, names in ((Sim, sim), (Mind, mind), (Judge, judge)):
        declared = {k for k in vars(proto) if not k.startswith("_")}
        assert declared == names, proto.__name__
    # Optional members have defaults a subclass inherits.
    assert tuple(KinematicSim(CFG).obstacles) == ()
    assert EchoMind(CFG, 0).save is not None and EchoJudge(CFG).save is not None
