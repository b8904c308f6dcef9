"""Particle filter: motion model convention, robustness, and the closed loop with the world's
sensor models (no Zenoh): accuracy with GPS, drift without it, degeneracy without resampling.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from agent_loop import LoopResult, run_loop

from agent.pf import ParticleFilter
from rant.core.config import Config, load_config, with_overrides

SEED = 3


@pytest.fixture(scope="module")
def cfg() -> Config:
    """One robot in the default (clear) world."""
    return load_config(overrides=["run.robots=1"])


@pytest.fixture(scope="module")
def clear_run(cfg: Config) -> LoopResult:
    """The 300 s closed-loop drive in clear weather, shared by the tests that read it."""
    return run_loop(cfg, SEED, 300.0)


def _quiet_pf(cfg: Config, **changes: float) -> ParticleFilter:
    params = cfg.agent.pf
    fields = {**params.__dict__, "motion_k_d": 0.0, "motion_k_theta": 0.0,
              "motion_k_theta_per_m": 0.0, "motion_floor_xy_m": 0.0,
              "motion_floor_theta_rad": 0.0, **changes}
    return ParticleFilter(type(params)(**fields), np.random.default_rng(0))


@pytest.mark.parametrize(("theta", "dx", "dy"), [(0.0, 0.0, 1.0), (math.pi / 2, 1.0, 0.0),
                                                 (math.pi, 0.0, -1.0)])
def test_motion_model_follows_paper_heading(cfg: Config, theta: float, dx: float,
                                            dy: float) -> None:
    """theta from +y towards +x: x' = x + d sin theta, y' = y + d cos theta."""
    pf = _quiet_pf(cfg, init_sigma_xy_m=0.0, init_sigma_theta_rad=0.0)
    pf.initialise((1.0, 2.0), theta)
    pf.predict(1.0, 0.0)
    est = pf.estimate()
    assert est.x == pytest.approx(1.0 + dx, abs=1e-9)
    assert est.y == pytest.approx(2.0 + dy, abs=1e-9)


def test_heading_mean_is_circular(cfg: Config) -> None:
    """Headings either side of +-pi average to +-pi, not to 0."""
    pf = _quiet_pf(cfg)
    pf.initialise((0.0, 0.0), 0.0)
    pf.particles[:, 2] = np.where(np.arange(pf.n) % 2 == 0, math.pi - 0.01, -math.pi + 0.01)
    assert abs(abs(pf.estimate().theta) - math.pi) < 1e-6


def test_far_fix_reinitialises_and_nan_never_escapes(cfg: Config) -> None:
    """A fix no particle explains re-seeds the cloud at it; NaN weights recover to finite."""
    pf = ParticleFilter(cfg.agent.pf, np.random.default_rng(1))
    pf.initialise((0.0, 0.0), 0.0)
    pf.update((3.0, -2.0), 0.0)
    est = pf.estimate()
    assert pf.reinits == 1
    assert math.hypot(est.x - 3.0, est.y + 2.0) < 0.05
    pf.log_w[:] = np.nan
    pf.update(None, None)
    est = pf.estimate()
    assert all(math.isfinite(v) for v in (est.x, est.y, est.theta))
    assert pf.neff() == pytest.approx(pf.n)


def test_same_seed_same_cloud(cfg: Config) -> None:
    """The filter is a pure function of its generator's seed."""
    outs = []
    for _ in range(2):
        pf = ParticleFilter(cfg.agent.pf, np.random.default_rng(42))
        pf.initialise((0.5, 0.5), 0.3)
        for k in range(50):
            pf.step(0.01, 0.002, (0.5, 0.5 + 0.01 * k) if k % 8 == 0 else None, 0.3)
        outs.append(pf.particles.copy())
    np.testing.assert_array_equal(outs[0], outs[1])


def test_closed_loop_clear_300s_accuracy(clear_run: LoopResult) -> None:
    """Paper-level accuracy on a 300 s drive in clear weather: MAE < 5 cm, max < 30 cm."""
    assert np.isfinite(clear_run.err[1:]).all()
    assert clear_run.mae < 0.05
    assert clear_run.max < 0.3
    moved = sum(m == "EXPLORE" for m in clear_run.modes)
    assert moved == len(clear_run.modes)


def test_without_gps_the_error_grows(cfg: Config, clear_run: LoopResult) -> None:
    """Only the first fix: odometry and compass alone drift well past the GPS-aided error."""
    n = round(120.0 / cfg.clock.period_s)
    blind = run_loop(cfg, SEED, 120.0, gps=False)
    third = n // 3
    assert blind.mae > 5.0 * float(np.nanmean(clear_run.err[:n]))
    assert blind.max > 0.1
    assert np.nanmean(blind.err[-third:]) > 2.0 * np.nanmean(blind.err[:third])


def test_never_resampling_degenerates(cfg: Config, clear_run: LoopResult) -> None:
    """alpha = 0 never resamples: the weights pile onto one particle (N_eff about 1)."""
    run = run_loop(with_overrides(cfg, ["agent.pf.alpha=0.0"]), SEED, 30.0)
    late = run.neff[round(10.0 / cfg.clock.period_s):]
    assert np.median(late) < 1.5
    assert run.brain.localiser.pf.resamples == 0
    healthy = clear_run.neff[round(20.0 / cfg.clock.period_s):]
    assert healthy.min() >= cfg.agent.pf.alpha * cfg.agent.pf.particles * 0.5


def test_closed_loop_rain_stays_accurate(cfg: Config) -> None:
    """Rain (6 % slip, 1.6x motion noise, half speed): still centimetre-level with GPS."""
    run = run_loop(with_overrides(cfg, ["run.weather=rain"]), SEED, 60.0)
    assert np.isfinite(run.err[1:]).all()
    assert run.mae < 0.05
    assert run.max < 0.3


class PlainPF:
    """The filter's arithmetic written plainly (the expressions of agent/pf.py's docstrings,
    as the filter was before its in-place rewrite): the reference the real one must equal
    bit for bit. Same generator, same draws, same order."""

    def __init__(self, params, rng: np.random.Generator) -> None:
        self.p, self.rng, self.n = params, rng, params.particles
        self.state = np.zeros((3, self.n))
        self.log_w = np.full(self.n, -np.log(self.n))
        self.w = np.full(self.n, 1.0 / self.n)

    @staticmethod
    def wrap(a):
        return (a + np.pi) % (2.0 * np.pi) - np.pi

    def initialise(self, gps, heading) -> None:
        p = self.p
        self.state[0] = gps[0] + self.rng.normal(0.0, p.init_sigma_xy_m, self.n)
        self.state[1] = gps[1] + self.rng.normal(0.0, p.init_sigma_xy_m, self.n)
        self.state[2] = self.wrap(heading + self.rng.normal(0.0, p.init_sigma_theta_rad, self.n))
        self.log_w[:], self.w[:] = -np.log(self.n), 1.0 / self.n

    def step(self, d, dtheta, gps, heading, f):
        p, st = self.p, self.state
        ad, adt = abs(d), abs(dtheta)
        sigma_t = f * (p.motion_k_theta * adt + p.motion_k_theta_per_m * ad
                       + p.motion_floor_theta_rad)
        sigma_d = f * (p.motion_k_d * ad + p.motion_floor_xy_m)
        noise = self.rng.standard_normal((3, self.n))
        theta = st[2] + dtheta + sigma_t * noise[0]
        st[0] += d * np.sin(theta) + sigma_d * noise[1]
        st[1] += d * np.cos(theta) + sigma_d * noise[2]
        st[2] = self.wrap(theta)
        if gps is not None:
            d2 = ((st[0] - gps[0]) ** 2 + (st[1] - gps[1]) ** 2) / (p.gps_sigma_m * p.gps_sigma_m)
            if float(np.min(d2)) > p.reinit_gate_sigma ** 2:
                st[0] = gps[0] + self.rng.normal(0.0, p.init_sigma_xy_m, self.n)
                st[1] = gps[1] + self.rng.normal(0.0, p.init_sigma_xy_m, self.n)
                self.log_w[:], self.w[:] = -np.log(self.n), 1.0 / self.n
                d2 = np.zeros(self.n)
            self.log_w -= 0.5 * d2
        if heading is not None:
            e = self.wrap(st[2] - heading) / p.heading_sigma_rad
            self.log_w -= 0.5 * e * e
        top = float(np.max(self.log_w))
        w = np.exp(self.log_w - top)
        total = float(w.sum())
        self.log_w -= top + np.log(total)
        self.w = w / total
        if float(1.0 / np.sum(self.w * self.w)) < p.alpha * self.n:
            from agent.resample import systematic_resample

            self.state = st = st[:, systematic_resample(self.w, self.rng)]
            self.log_w[:], self.w[:] = -np.log(self.n), 1.0 / self.n
        x, y = float(self.w @ st[0]), float(self.w @ st[1])
        s, c = float(self.w @ np.sin(st[2])), float(self.w @ np.cos(st[2]))
        return x, y, float(np.arctan2(s, c))


@pytest.mark.parametrize("seed", range(6))
def test_filter_equals_its_plain_arithmetic_bit_for_bit(cfg: Config, seed: int) -> None:
    """Predict, GPS and heading updates, normalisation, resampling, a kidnap's re-seeding and
    the estimate give exactly the plain expressions' bits, tick after tick."""
    inputs = np.random.default_rng(100 + seed)
    pf = ParticleFilter(cfg.agent.pf, np.random.default_rng(seed))
    ref = PlainPF(cfg.agent.pf, np.random.default_rng(seed))
    pf.initialise((1.0, -2.0), 0.4)
    ref.initialise((1.0, -2.0), 0.4)
    x, y, th = 1.0, -2.0, 0.4
    factor = (1.0, 1.6)[seed % 2]
    for k in range(400):
        d, dth = inputs.normal(0.0096, 0.004), inputs.normal(0.0, 0.05)
        th = (th + dth + math.pi) % (2 * math.pi) - math.pi
        x, y = x + d * math.sin(th), y + d * math.cos(th)
        gps = (x + inputs.normal(0, 0.02), y + inputs.normal(0, 0.02)) if k % 8 == 0 else None
        if k == 200:
            gps = (x + 1.5, y - 1.0)  # a false fix no particle explains
        heading = th + inputs.normal(0.0, 0.05) if k % 5 else None
        est = pf.step(d, dth, gps, heading, factor)
        assert (est.x, est.y, est.theta) == ref.step(d, dth, gps, heading, factor)
        np.testing.assert_array_equal(pf.state, ref.state)
        np.testing.assert_array_equal(pf.log_w, ref.log_w)
        np.testing.assert_array_equal(pf.weights, ref.w)
    assert pf.resamples > 10 and pf.reinits == 2  # the false fix, then the next true one


def _drive(pf: ParticleFilter, inputs: np.random.Generator, ticks: int) -> list:
    """Estimates, clouds and weights of ``ticks`` ticks of noisy motion, fixes every 8 ticks,
    a false fix, a NaN weight and an infinite particle on the way."""
    out = []
    pf.initialise((0.2, 0.1), 3.0)  # facing about pi: headings wrap at once
    for k in range(ticks):
        d, dth = inputs.normal(0.0096, 0.004), inputs.normal(0.0, 0.1)
        gps = (0.2 + inputs.normal(0, 0.05), 0.1 + 0.0096 * k) if k % 8 == 0 else None
        gps = (2.0, -2.0) if k == 150 else gps
        heading = 3.0 + inputs.normal(0.0, 0.3) if k % 7 else None
        if k == 90:
            pf.log_w[3] = np.nan
        if k == 120:
            pf.state[0, 5] = np.inf
        est = pf.step(d, dth, gps, heading, (1.0, 1.6)[k % 2])
        out.append(((est.x, est.y, est.theta), pf.state.copy(), pf.log_w.copy(), pf.neff()))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_compiled_steps_equal_the_numpy_steps(cfg: Config, seed: int) -> None:
    """agent.pfkernel's loops give the numpy filter's bits, tick for tick, through resampling,
    re-seeding, NaN recovery and headings wrapping round +-pi."""
    import numba  # noqa: F401 - the compiled steps are offered only where numba is loaded

    plain = ParticleFilter(cfg.agent.pf, np.random.default_rng(seed), compiled=False)
    fast = ParticleFilter(cfg.agent.pf, np.random.default_rng(seed), compiled=True)
    assert fast.kernel is not None and plain.kernel is None
    a = _drive(plain, np.random.default_rng(50 + seed), 250)
    b = _drive(fast, np.random.default_rng(50 + seed), 250)
    for (ea, sa, wa, na), (eb, sb, wb, nb) in zip(a, b, strict=True):
        assert ea == eb and na == nb
        np.testing.assert_array_equal(sa, sb)
        np.testing.assert_array_equal(wa, wb)
    assert plain.resamples == fast.resamples > 10 and plain.reinits == fast.reinits >= 3


def test_an_agent_never_loads_numba_for_its_filter() -> None:
    """Where numba is not loaded already, the filter runs in numpy: numba would cost an agent
    process about 100 MB of RSS."""
    import subprocess
    import sys

    code = ("import sys; from rant.core.config import load_config; from agent.brain import Brain;"
            "b = Brain(load_config(), 0, 1); print(b.localiser.pf.kernel, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    assert out == ["None", "False"]
