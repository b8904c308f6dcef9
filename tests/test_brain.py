"""Brain: the interface the agent loop calls, its radio behaviour, and a blob found in the loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from agent_loop import run_loop, to_sensors

from agent.brain import Brain
from rant.core.config import Config, load_config, with_overrides
from rant.core.messages import (
    Block,
    Bullseye,
    Codec,
    EnvState,
    RadioUp,
    SampleRequest,
    SampleResponse,
    Sensors,
    StopAll,
    Telemetry,
    encode,
)
from world.sim import WorldSim

SEED = 4


@pytest.fixture(scope="module")
def cfg() -> Config:
    """Default configuration with one robot."""
    return load_config(overrides=["run.robots=1"])


def still(tick: int, gps: list[float] | None = None, ir: float = 0.0) -> Sensors:
    """Sensors of a robot standing at the origin facing +y (GPS every 8 ticks)."""
    if gps is None and tick % 8 == 0:
        gps = [0.0, 0.0]
    return Sensors(tick=tick, robot=0, enc_l=0.0, enc_r=0.0, compass=0.0, ir=[ir] * 16,
                   n_down=0, gps=gps)


def response(req: SampleRequest, r: float, tick: int) -> SampleResponse:
    """The supervisor's answer to ``req``."""
    return SampleResponse(robot=0, tick=tick, seq=req.seq, x=req.x, y=req.y, r=r, gx=0.0, gy=0.0)


def run_still(brain: Brain, ticks: int) -> list[list]:
    """Step a standing robot; radio_out of every tick."""
    return [brain.step(still(t), [], None).radio_out for t in range(ticks)]


def test_requests_telemetry_and_sequence_numbers(cfg: Config) -> None:
    """SAMPLE_REQUEST every sample period, TELEMETRY every telemetry period, seq 0, 1, 2, ..."""
    brain = Brain(cfg, 0, SEED)
    outs = [m for tick in run_still(brain, 64) for m in tick]
    reqs = [m for m in outs if isinstance(m, SampleRequest)]
    tele = [m for m in outs if isinstance(m, Telemetry)]
    period = round(cfg.active_weather.sample_period_s / cfg.clock.period_s)
    assert [m.tick for m in reqs] == list(range(0, 64, period))
    assert [m.tick for m in tele] == list(range(0, 64, brain.telemetry_every))
    assert [m.seq for m in outs] == list(range(len(outs)))
    assert all(m.robot == 0 for m in outs)
    assert len(tele[-1].particles) == 2 * cfg.agent.telemetry_particles
    assert 0.0 < tele[-1].neff <= cfg.agent.pf.particles
    assert abs(tele[-1].x) < 0.05 and abs(tele[-1].y) < 0.05


def test_weather_from_env_changes_sample_period(cfg: Config) -> None:
    """An ENV state with a longer sample period spaces the requests out."""
    brain = Brain(cfg, 0, SEED)
    env = EnvState(weather="fog", speed_factor=0.78, slip_sigma=0.015, motion_noise_factor=1.3,
                   sample_period_s=1.0, gradient_gain=1.0, radio_loss=0.05)
    ticks = [m.tick for t in range(100) for m in brain.step(still(t), [], env).radio_out
             if isinstance(m, SampleRequest)]
    assert np.diff(ticks).min() == round(1.0 / cfg.clock.period_s)


def test_localisation_none_never_requests_and_stays_explore(cfg: Config) -> None:
    """The PF-off ablation: no estimate, no samples, no telemetry, never BLOB."""
    brain = Brain(with_overrides(cfg, ["run.localisation=none"]), 0, SEED)
    rolling = [Sensors(tick=t, robot=0, enc_l=0.2, enc_r=0.2, compass=0.0, ir=[0.0] * 16,
                       n_down=0, gps=[0.0, 0.01 * t]) for t in range(100)]
    stray = SampleResponse(robot=0, tick=5, seq=0, x=0.0, y=0.0, r=0.99, gx=0.0, gy=0.0)
    outs = [brain.step(s, [stray] if s.tick == 5 else [], None) for s in rolling]
    assert all(o.radio_out == [] for o in outs)
    assert {o.mode for o in outs} == {"EXPLORE"}
    assert brain.pose is None


def test_gps_mode_is_as_good_as_one_fix(cfg: Config) -> None:
    """gps holds the last raw fix: on fix ticks the error is the GPS noise (per-axis sigma
    recovered from the 2-D error), in between it is staler."""
    c = with_overrides(cfg, ["run.localisation=gps"])
    err = run_loop(c, SEED, 40.0).err
    assert not np.isnan(err).any()  # an estimate from the first tick on
    every = round(c.world.sensors.gps_period_s / c.clock.period_s)
    fixes = np.zeros(err.size, dtype=bool)
    fixes[::every] = True
    sigma = c.world.sensors.gps_sigma_m
    # E[e^2] = 2 sigma^2 for N(0, sigma^2) on each axis; ~150 fixes give sigma within ~6 %.
    assert np.sqrt(np.mean(err[fixes] ** 2) / 2) == pytest.approx(sigma, rel=0.2)
    assert err[~fixes].mean() > err[fixes].mean()


def test_odometry_mode_starts_on_a_fix_and_drifts(cfg: Config) -> None:
    """odometry dead-reckons from the first fix: near the truth at first, then its error
    grows with the distance driven (slip is never corrected)."""
    c = with_overrides(cfg, ["run.localisation=odometry"])
    err = run_loop(c, SEED, 40.0).err
    assert not np.isnan(err).any()
    sigma = c.world.sensors.gps_sigma_m
    assert err[0] < 4 * sigma  # the first GPS fix
    first = err[: round(2.0 / c.clock.period_s)].mean()
    assert err[err.size // 2:].mean() > max(3 * first, 5 * sigma)


def test_truth_mode_is_exact(cfg: Config) -> None:
    """truth (the oracle) is the world's true pose at every tick, bit for bit."""
    c = with_overrides(cfg, ["run.localisation=truth"])
    err = run_loop(c, SEED, 10.0).err
    assert err.size == round(10.0 / c.clock.period_s) and np.all(err == 0.0)
    brain = Brain(c, 0, SEED)
    brain.step(Sensors(tick=0, robot=0, enc_l=0.0, enc_r=0.0, compass=0.0, ir=[0.0] * 16,
                       n_down=0, gps=[3.0, 3.0], truth=[0.1, 0.2, 0.3]), [], None)
    assert brain.pose is not None
    assert (brain.pose.x, brain.pose.y) == (0.1, 0.2)  # the truth, not the (wrong) GPS fix
    assert brain.pose.theta == pytest.approx(0.3, abs=1e-12)


@pytest.mark.parametrize("mode", ["pf", "odometry", "gps", "truth"])
def test_every_mode_sends_what_the_wire_accepts(cfg: Config, mode: str) -> None:
    """Each mode's radio messages encode and decode back equal: plain floats, no numpy
    scalars (odometry's numpy-built pose once made every agent of that mode die at its
    first TELEMETRY)."""
    brain = Brain(with_overrides(cfg, [f"run.localisation={mode}"]), 0, SEED)
    codec = Codec(1)
    sent = []
    for t in range(40):
        s = Sensors(tick=t, robot=0, enc_l=0.2, enc_r=0.1, compass=0.01 * t, ir=[0.0] * 16,
                    n_down=0, gps=[0.0, 0.01 * t] if t % 8 == 0 else None,
                    truth=[0.0, 0.01 * t, 0.01 * t] if mode == "truth" else None)
        sent += brain.step(s, [], None).radio_out
    assert any(isinstance(m, Telemetry) for m in sent)
    for m in sent:
        assert codec.decode(RadioUp, encode(m), 0) == m
    assert codec.invalid == 0


def test_lost_and_late_responses_never_block(cfg: Config) -> None:
    """Requests keep going while answers are lost; an answer after the timeout is ignored."""
    brain = Brain(cfg, 0, SEED)
    first = brain.step(still(0), [], None).radio_out
    req = next(m for m in first if isinstance(m, SampleRequest))
    timeout = round(cfg.agent.response_timeout_s / cfg.clock.period_s)
    outs = run_still_from(brain, 1, timeout + 2)
    assert sum(isinstance(m, SampleRequest) for m in outs) >= 3
    assert req.seq not in brain.pending
    brain.step(still(timeout + 3), [response(req, 0.9, timeout + 3)], None)
    assert brain.responses_late == 1 and brain.fsm.mode == "EXPLORE"
    assert brain.belief.counts.sum() == 0


def run_still_from(brain: Brain, start: int, stop: int) -> list:
    """Radio messages of a standing robot from tick ``start`` to ``stop``."""
    return [m for t in range(start, stop) for m in brain.step(still(t), [], None).radio_out]


def test_answered_sample_feeds_belief_and_fsm(cfg: Config) -> None:
    """A timely answer above the enter value updates the belief grid and enters BLOB."""
    brain = Brain(cfg, 0, SEED)
    req = next(m for m in brain.step(still(0), [], None).radio_out if isinstance(m, SampleRequest))
    out = brain.step(still(1), [response(req, 0.75, 1)], None)
    assert out.mode == "BLOB"
    assert brain.belief.counts.sum() == 1
    j, i = np.argwhere(brain.belief.counts)[0]
    assert brain.belief.means[j, i] == pytest.approx(0.75)


def test_stop_all_zeroes_wheels_and_block_is_kept(cfg: Config) -> None:
    """BLOCK is remembered (coordination on); STOP_ALL stops the wheels at once, for good."""
    brain = Brain(cfg, 0, SEED)
    moving = Sensors(tick=0, robot=0, enc_l=0.1, enc_r=0.1, compass=0.0, ir=[0.0] * 16,
                     n_down=0, gps=[0.0, 0.0])
    for t in range(20):
        out = brain.step(moving, [], None) if t == 0 else brain.step(still(t), [], None)
    assert out.left > 0 and out.right > 0
    brain.step(still(20), [Block(robot=0, tick=20, x=1.0, y=1.0, r=0.8)], None)
    assert len(brain.fsm.blocked) == 1
    out = brain.step(still(21), [StopAll(robot=0, tick=21, reason="done", hotspots=4)], None)
    assert brain.stopped and (out.left, out.right, out.radio_out) == (0.0, 0.0, [])
    assert brain.step(still(22), [], None).mode == "IDLE"


def test_wheel_commands_are_acceleration_limited_and_finite(cfg: Config) -> None:
    """Wheel speed changes per tick stay within the body's acceleration limit, never NaN."""
    brain = Brain(cfg, 0, SEED)
    limit = cfg.world.robot.max_wheel_accel_radps2 * cfg.clock.period_s + 1e-9
    prev = (0.0, 0.0)
    for t in range(200):
        gps = [30.0, -30.0] if t == 100 else None  # a wild fix mid-run: re-seeded, not NaN
        out = brain.step(still(t, gps=gps, ir=900.0 if 50 < t < 60 else 0.0), [], None)
        assert abs(out.left - prev[0]) <= limit and abs(out.right - prev[1]) <= limit
        assert math.isfinite(out.left) and math.isfinite(out.right)
        for m in out.radio_out:
            assert all(math.isfinite(v) for v in (getattr(m, "x", 0.0), getattr(m, "y", 0.0)))
        prev = (out.left, out.right)


def test_same_seed_same_commands_and_save(cfg: Config, tmp_path: Path) -> None:
    """Two brains with one seed agree tick by tick; save() writes the belief grid."""
    a, b = Brain(cfg, 0, SEED), Brain(cfg, 0, SEED)
    for t in range(150):
        oa, ob = a.step(still(t), [], None), b.step(still(t), [], None)
        assert (oa.left, oa.right, oa.radio_out) == (ob.left, ob.right, ob.radio_out)
    a.save(tmp_path)
    data = np.load(tmp_path / "belief_robot0.npz")
    assert data["counts"].shape == (40, 40) and data["trajectory_est"].shape[1] == 4


def test_finds_a_blob_and_announces_its_centre(cfg: Config) -> None:
    """Closed loop with the world and a scripted richness blob, 30 % of answers lost:
    the robot climbs it and sends a BULLSEYE within the validation radius of its centre."""
    centre, sigma = (0.3, -2.6), 0.6
    rng = np.random.default_rng(9)
    sim, brain = WorldSim(cfg, SEED), Brain(cfg, 0, SEED)
    inbox: list = []
    bulls: list[Bullseye] = []
    for t in range(round(60.0 / cfg.clock.period_s)):
        out = brain.step(to_sensors(t, 0, sim.sense(t)[0]), inbox, None)
        inbox = []
        for m in out.radio_out:
            if isinstance(m, Bullseye):
                bulls.append(m)
            if isinstance(m, SampleRequest) and rng.random() > 0.3:
                dx, dy = m.x - centre[0], m.y - centre[1]
                r = math.exp(-(dx * dx + dy * dy) / (2 * sigma * sigma))
                g = -r / (sigma * sigma)
                inbox.append(SampleResponse(robot=0, tick=t, seq=m.seq, x=m.x, y=m.y,
                                            r=r + 0.05 * rng.standard_normal(),
                                            gx=g * dx, gy=g * dy))
        sim.set_wheels(0, out.left, out.right)
        sim.step()
        if bulls:
            break
    assert bulls, "no BULLSEYE in 60 s"
    b = bulls[0]
    assert math.hypot(b.x - centre[0], b.y - centre[1]) < cfg.supervisor.bullseye_radius_m
    assert brain.fsm.mode == "RECOVER"
