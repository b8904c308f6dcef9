"""Behaviour FSM on scripted sensor and response sequences, plus wall avoidance in the world."""

from __future__ import annotations

import math

import numpy as np
import pytest
from agent_loop import to_sensors

from agent.brain import Brain
from agent.fsm import BLOB, EXPLORE, RECOVER, UNSTUCK, Fsm, IrArcs, Sample, Weather
from agent.pf import Pose
from rant.core.config import Config, load_config, with_overrides
from world.sim import WorldSim

CLEAR = IrArcs(0.0, 0.0, 0.0, 0.0)
W = Weather()


@pytest.fixture(scope="module")
def cfg() -> Config:
    """Default configuration with one robot."""
    return load_config(overrides=["run.robots=1"])


def make_fsm(cfg: Config, coordination: bool = True) -> Fsm:
    """A controller for robot 0 in the default arena."""
    return Fsm(cfg.agent.fsm, np.random.default_rng(5), arena_half_m=5.0, band_radius_m=2.5,
               coordination=coordination)


def sample(x: float, y: float, r: float, gx: float = 0.0, gy: float = 0.0) -> Sample:
    """A SAMPLE_RESPONSE at (x, y) with richness r."""
    return Sample(x, y, r, gx, gy)


class Clock:
    """Scripted time in control periods."""

    def __init__(self, dt: float) -> None:
        self.t, self.dt = 0.0, dt

    def __call__(self) -> float:
        self.t += self.dt
        return self.t


def enter_blob(fsm: Fsm, clock: Clock, pose: Pose) -> None:
    """One sample above BLOB_ENTER_VAL at the robot's position."""
    fsm.step(clock(), pose, CLEAR, [sample(pose.x, pose.y, fsm.p.blob_enter_val + 0.1)], W)


def test_enters_blob_only_above_enter_value(cfg: Config) -> None:
    """Samples at or below the enter value keep EXPLORE; one above it switches to BLOB."""
    fsm, clock, pose = make_fsm(cfg), Clock(0.032), Pose(0.0, 0.0, 0.0)
    fsm.step(clock(), pose, CLEAR, [sample(0, 0, cfg.agent.fsm.blob_enter_val)], W)
    assert fsm.mode == EXPLORE
    enter_blob(fsm, clock, pose)
    assert fsm.mode == BLOB


def test_leaves_blob_after_exit_run_into_recover_and_forbids(cfg: Config) -> None:
    """BLOB_EXIT_COUNT consecutive low samples end BLOB: RECOVER, centre forbidden."""
    p = cfg.agent.fsm
    fsm, clock, pose = make_fsm(cfg), Clock(0.032), Pose(1.0, 1.0, 0.0)
    enter_blob(fsm, clock, pose)
    low = sample(1.0, 1.3, p.blob_exit_val - 0.1)
    for _ in range(p.blob_exit_count - 1):
        fsm.step(clock(), pose, CLEAR, [low], W)
    fsm.step(clock(), pose, CLEAR, [sample(1.0, 1.2, p.blob_exit_val + 0.05)], W)  # run broken
    for _ in range(p.blob_exit_count - 1):
        fsm.step(clock(), pose, CLEAR, [low], W)
        assert fsm.mode == BLOB
    cmd = fsm.step(clock(), pose, CLEAR, [low], W)
    assert fsm.mode == RECOVER and cmd.mode == RECOVER
    assert cmd.bullseye is None  # best value was below the bullseye level
    assert [(d.x, d.y) for d in fsm.forbidden] == [(1.0, 1.0)]
    # the same blob is not re-entered
    fsm.mode = EXPLORE
    fsm.step(clock(), pose, CLEAR, [sample(1.1, 1.0, 0.95)], W)
    assert fsm.mode == EXPLORE


def test_bullseye_on_a_plateau_then_recover_until_min_distance(cfg: Config) -> None:
    """Survey off: near the best point without improvement -> BULLSEYE there, RECOVER."""
    cfg = with_overrides(cfg, ["agent.fsm.survey_radius_m=0.0"])
    p = cfg.agent.fsm
    fsm, clock = make_fsm(cfg), Clock(0.032)
    pose = Pose(-1.0, 2.0, 0.0)
    fsm.step(clock(), pose, CLEAR, [sample(-1.0, 2.0, 0.9)], W)
    bull = None
    for _ in range(p.bullseye_patience):
        bull = fsm.step(clock(), pose, CLEAR, [sample(-1.0, 2.05, 0.88)], W).bullseye or bull
    assert bull == (-1.0, 2.0)
    assert fsm.mode == RECOVER
    cmd = fsm.step(clock(), pose, CLEAR, [], W)
    assert cmd.v == pytest.approx(p.recover_speed_mps) and abs(cmd.w) < 1e-9
    fsm.step(clock(), Pose(-1.0, 2.0 + 0.5 * p.recover_min_dist_m, 0.0), CLEAR, [], W)
    assert fsm.mode == RECOVER
    fsm.step(clock(), Pose(-1.0, 2.0 + 1.01 * p.recover_min_dist_m, 0.0), CLEAR, [], W)
    assert fsm.mode == EXPLORE


def _peak(cx: float, cy: float, x: float, y: float) -> float:
    """A blob-like Gaussian of sigma 0.6 m and peak 1 at (cx, cy)."""
    return math.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * 0.6 ** 2))


def _on_plateau(fsm: Fsm, clock: Clock, pose: Pose) -> None:
    """Meet the bullseye criterion at ``pose``: a high best value that stops improving."""
    fsm.step(clock(), pose, CLEAR, [sample(pose.x, pose.y, 0.9)], W)
    for _ in range(fsm.p.bullseye_patience):
        assert fsm.step(clock(), pose, CLEAR, [sample(pose.x, pose.y + 0.05, 0.88)],
                        W).bullseye is None


def test_peak_starts_a_spiral_survey_and_claims_its_weighted_centre(cfg: Config) -> None:
    """On a peak the robot spirals out to survey_radius_m sampling the blob, then claims
    the richness-weighted centre of its samples (pulled towards the true centre)."""
    p = cfg.agent.fsm
    dt, period = 0.032, 16
    fsm, clock = make_fsm(cfg), Clock(dt)
    pose = Pose(1.0, 1.0, 0.3)
    _on_plateau(fsm, clock, pose)
    assert fsm.mode == BLOB
    true_c = (1.15, 0.9)  # the survey starts 0.18 m from the true centre
    bull, radii, k = None, [], 0
    while bull is None and k < int(p.survey_timeout_s / dt):
        k += 1
        samples = ([sample(pose.x, pose.y, _peak(*true_c, pose.x, pose.y))]
                   if k % period == 0 else [])
        cmd = fsm.step(clock(), pose, CLEAR, samples, W)
        bull = cmd.bullseye
        assert cmd.mode == BLOB or bull is not None
        th = pose.theta + cmd.w * dt
        pose = Pose(pose.x + cmd.v * dt * math.sin(th), pose.y + cmd.v * dt * math.cos(th), th)
        radii.append(math.hypot(pose.x - 1.0, pose.y - 1.0))
    assert bull is not None and fsm.mode == RECOVER
    t_survey = k * dt
    assert t_survey < 0.8 * p.survey_timeout_s  # finished by geometry, not by the timeout
    assert max(radii) == pytest.approx(p.survey_radius_m, abs=0.1)
    # the spiral fills the disc: rings every pitch, so every 0.2 m annulus is visited
    hist = np.histogram(radii, bins=np.arange(0.0, p.survey_radius_m, 0.2))[0]
    assert (hist > 0).all()
    err_start = math.hypot(1.0 - true_c[0], 1.0 - true_c[1])
    assert math.hypot(bull[0] - true_c[0], bull[1] - true_c[1]) < err_start
    assert fsm.forbidden[-1].x == bull[0] and fsm.forbidden[-1].y == bull[1]


def test_blocked_sample_ends_the_survey_without_a_claim(cfg: Config) -> None:
    """Another robot's validated claim (blocked response) ends BLOB at once, no BULLSEYE."""
    fsm, clock = make_fsm(cfg), Clock(0.032)
    pose = Pose(1.0, 1.0, 0.0)
    _on_plateau(fsm, clock, pose)
    assert fsm.mode == BLOB
    blocked = Sample(1.0, 1.1, 0.0, 0.0, 0.0, blocked=True)
    cmd = fsm.step(clock(), pose, CLEAR, [blocked], W)
    assert cmd.bullseye is None and fsm.mode == RECOVER and fsm.bullseyes == []


def test_recover_times_out(cfg: Config) -> None:
    """RECOVER lasts its whole timeout when the robot cannot get away, then ends in EXPLORE."""
    p = cfg.agent.fsm
    dt = 0.5
    fsm, clock, pose = make_fsm(cfg), Clock(dt), Pose(0.0, 0.0, 0.0)
    enter_blob(fsm, clock, pose)
    for _ in range(p.blob_exit_count):
        fsm.step(clock(), pose, CLEAR, [sample(0.0, 0.0, 0.0)], W)
    assert fsm.mode == RECOVER
    entered = clock.t
    # Creeping: far enough each step not to count as wedged, never recover_min_dist_m away.
    creep = 1.5 * p.stuck_pos_eps_m
    steps = int(p.recover_timeout_s / dt) + 2
    assert steps * creep < p.recover_min_dist_m
    times, modes = [], []
    for k in range(1, steps + 1):
        t = clock()
        times.append(t - entered)
        modes.append(fsm.step(t, Pose(0.0, creep * k, 0.0), CLEAR, [], W).mode)
    before = [m for s, m in zip(times, modes, strict=True) if s < p.recover_timeout_s - 1e-9]
    after = [m for s, m in zip(times, modes, strict=True) if s >= p.recover_timeout_s + 1e-9]
    assert len(before) >= 2 and after  # the script spans both sides of the timeout
    assert set(before) == {RECOVER}
    assert set(after) == {EXPLORE}


def test_blob_steers_to_best_point_and_slows_with_heading_error(cfg: Config) -> None:
    """In BLOB the robot turns towards the best point; facing away it slows down."""
    fsm, clock = make_fsm(cfg), Clock(0.032)
    fsm.step(clock(), Pose(0.0, 0.0, 0.0), CLEAR, [sample(1.0, 0.0, 0.8)], W)
    assert fsm.mode == BLOB
    ahead = fsm.step(clock(), Pose(0.0, 0.0, math.pi / 2), CLEAR, [], W)  # facing it (+x)
    aside = fsm.step(clock(), Pose(0.0, 0.0, 0.0), CLEAR, [], W)  # facing +y: turn right
    assert abs(ahead.w) < 1e-9
    assert aside.w > 0 and aside.v < ahead.v


def test_unstuck_fires_when_wedged_then_resumes(cfg: Config) -> None:
    """Pose unchanged for STUCK_TIME -> reverse-and-turn, forward turn, then back to EXPLORE."""
    p = cfg.agent.fsm
    fsm, clock = make_fsm(cfg), Clock(0.032)
    wedged = Pose(2.0, 2.0, 0.3)
    ticks = int(p.stuck_time_s / 0.032)
    modes = [fsm.step(clock(), wedged, CLEAR, [], W).mode for _ in range(ticks - 2)]
    assert UNSTUCK not in modes
    cmds = [fsm.step(clock(), wedged, IrArcs(0.6, 0.1, 0.0, 0.0), [], W) for _ in range(5)]
    assert cmds[-1].mode == UNSTUCK and cmds[-1].v < 0 and cmds[-1].w > 0  # away from left
    n_phase = int((p.unstuck_reverse_s + p.unstuck_turn_s) / 0.032) + 2
    later = [fsm.step(clock(), wedged, CLEAR, [], W) for _ in range(n_phase)]
    assert any(c.mode == UNSTUCK and c.v > 0 for c in later)
    assert later[-1].mode == EXPLORE and fsm.unstuck_count == 1


@pytest.mark.parametrize(("arcs", "sign"), [(IrArcs(0.6, 0.2, 0.0, 0.0), 1.0),
                                             (IrArcs(0.2, 0.6, 0.0, 0.0), -1.0)])
def test_obstacle_ahead_turns_away_and_slows(cfg: Config, arcs: IrArcs, sign: float) -> None:
    """A front arc above threshold turns away from the stronger side and cuts speed."""
    p = cfg.agent.fsm
    fsm, clock, pose = make_fsm(cfg), Clock(0.032), Pose(0.0, 0.0, 0.0)
    free = fsm.step(clock(), pose, CLEAR, [], W)
    cmd = fsm.step(clock(), pose, arcs, [], W)
    assert sign * cmd.w >= p.ir_turn_gain_radps * 0.5
    assert cmd.v < free.v
    stop = fsm.step(clock(), pose, IrArcs(p.ir_hard_stop, 0.9, 0.0, 0.0), [], W)
    assert stop.v == 0.0 and stop.w < 0  # corner: both arcs high, turn away from the right


def test_coordination_off_ignores_blocks(cfg: Config) -> None:
    """With coordination off a BLOCK disc neither repels nor stops BLOB entry."""
    on, off = make_fsm(cfg, True), make_fsm(cfg, False)
    for fsm in (on, off):
        fsm.add_block(0.0, 0.0, 0.8)
        fsm.step(0.1, Pose(0.0, 0.0, 0.0), CLEAR, [sample(0.0, 0.0, 0.9)], W)
    assert on.mode == EXPLORE and not on.forbidden and len(on.blocked) == 1
    assert off.mode == BLOB and not off.blocked


def test_brain_avoids_the_wall_ahead_in_the_world(cfg: Config) -> None:
    """Placed 1 m from the north wall facing it, with no pose estimate (IR only): no contact."""
    c = with_overrides(cfg, ["run.localisation=none"])
    sim, brain = WorldSim(c, 2), Brain(c, 0, 2)
    half = c.world.arena.half_size_m
    sim.place(0, 0.0, half - 1.0, 0.0)
    closest, turned = np.inf, False
    for t in range(round(15.0 / c.clock.period_s)):
        out = brain.step(to_sensors(t, 0, sim.sense(t)[0]), [], None)
        sim.set_wheels(0, out.left, out.right)
        sim.step()
        _, y, th = sim.true_pose(0)
        closest = min(closest, half - y)
        turned = turned or abs(th) > math.pi / 2
    assert turned
    assert closest > 0.5 * c.world.robot.length_m + 0.05


@pytest.mark.parametrize(("coordination", "keep_own", "avoided"), [
    (True, True, True), (True, False, True),  # coordination on: own discs always kept
    (False, True, True),  # the default OFF: BLOCK ignored, the private list kept
    (False, False, False),  # strict OFF: no long-term repulsion at all
])
def test_own_forbidden_discs_under_both_readings_of_coordination_off(
        cfg: Config, coordination: bool, keep_own: bool, avoided: bool) -> None:
    """The paper's OFF as a config choice (agent.fsm.forbid_when_uncoordinated)."""
    c = with_overrides(cfg, [f"agent.fsm.forbid_when_uncoordinated={str(keep_own).lower()}"])
    fsm = make_fsm(c, coordination=coordination)
    from agent.fsm import Disc

    fsm.forbidden.append(Disc(1.0, 1.0, c.agent.fsm.forbid_radius_m))
    assert fsm._excluded(1.1, 1.0, blocked=False) is avoided
    assert fsm._excluded(3.0, 3.0, blocked=False) is False
    near = Pose(1.0 + c.agent.fsm.forbid_radius_m + 0.1, 1.0, 0.0)  # just outside the disc
    assert (fsm._repel(near) != 0.0) is avoided
