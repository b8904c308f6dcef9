"""Particle filter for one robot's pose (x, y, theta), paper section III-B.

Heading convention of the paper: theta is measured from +y towards +x, so a forward
move ``d`` gives ``x += d sin theta``, ``y += d cos theta``. The filter fuses wheel
odometry (predict), GPS fixes and compass headings (update), estimates by weighted mean
(circular for heading) and resamples systematically when ``N_eff < alpha N``. Every
random draw comes from the generator handed to it; weights are kept in log space so
they never underflow, and a fix that no particle can explain re-initialises the cloud.

At 150 particles a tick's cost is the number of numpy calls (0.3-2 us each here), not the
arithmetic, so each step works in place on preallocated rows, stacks x and y where they
get the same operations, and N_eff is computed once per set of weights. Every operation is
the one the plain expressions in the docstrings do, in the same order, so the results are
bit for bit those of the plain version (``tests/test_pf.py`` keeps it as a reference).
Where numba is loaded anyway (the world runs in the same process: the compute floor, a
one-process deployment), a tick's elementwise work runs compiled (:mod:`agent.pfkernel`),
again with the same bits: which path runs never changes a result.
"""

from __future__ import annotations

import math
import sys
import types
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from agent.resample import systematic_resample
from rant.core.angles import wrap_angle
from rant.core.config import PFSection

TWO_PI = 2.0 * np.pi


def _wrap_into(a: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """``out[:] = wrap_angle(a)`` with no temporaries (``a`` is overwritten)."""
    a += np.pi
    np.remainder(a, TWO_PI, out=a)
    np.subtract(a, np.pi, out=out)


class Pose(NamedTuple):
    """A pose estimate in the paper's frame: metres, and radians from +y towards +x.

    A named tuple rather than a frozen dataclass: one is made every tick, at half the cost.
    """

    x: float
    y: float
    theta: float


_KERNEL: list[types.ModuleType | None] = []  # the compiled steps, once decided


def compiled_steps() -> types.ModuleType | None:
    """:mod:`agent.pfkernel` if numba is loaded in this process already and the compiled
    steps give the numpy steps' bits on this machine (checked once), else None."""
    if not _KERNEL:
        if "numba" not in sys.modules:
            return None  # never load numba for this: it costs an agent about 100 MB of RSS
        from agent import pfkernel

        _KERNEL.append(None if pfkernel.USING_SVML or not _agrees(pfkernel) else pfkernel)
    return _KERNEL[0]


def load_compiled_steps() -> bool:
    """Load numba so that filters made from now on run compiled; True if they will.

    For a process that hosts several minds and can afford numba's RSS (about 100 MB): the
    one-robot agent process of the paper's deployment must not call it (80 MB limit).
    """
    import numba  # noqa: F401

    return compiled_steps() is not None


def _agrees(kernel: types.ModuleType) -> bool:
    """Both paths, default parameters, over 64 ticks that wrap headings, re-seed on a false
    fix and resample."""
    from rant.core.config import load_config

    params = load_config().agent.pf
    ref = ParticleFilter(params, np.random.default_rng(7), compiled=False)
    fast = ParticleFilter(params, np.random.default_rng(7), compiled=False)
    fast.kernel = kernel
    inputs = np.random.default_rng(8)
    for f in (ref, fast):
        f.initialise((0.5, -0.5), 3.1)
    for k in range(64):
        d, dtheta = 0.01 * inputs.random(), 0.3 * inputs.standard_normal()
        gps = (0.5 + 0.05 * inputs.standard_normal(), -0.5) if k % 4 == 0 else None
        gps = (3.0, 3.0) if k == 40 else gps
        heading = 3.1 + 0.2 * inputs.standard_normal() if k % 3 else None
        a, b = ref.step(d, dtheta, gps, heading), fast.step(d, dtheta, gps, heading)
        if a != b or not (np.array_equal(ref.state, fast.state)
                          and np.array_equal(ref.log_w, fast.log_w)
                          and np.array_equal(ref.weights, fast.weights)):
            return False
    return ref.resamples > 0 and ref.reinits > 0


class ParticleFilter:
    """N weighted pose hypotheses; predict from odometry, update from GPS and compass."""

    def __init__(self, params: PFSection, rng: np.random.Generator,
                 compiled: bool | None = None) -> None:
        """``compiled``: None uses the compiled steps where they are available
        (:func:`compiled_steps`), False never, True requires them."""
        self.p = params
        self.rng = rng
        self.n = params.particles
        self.state = np.zeros((3, self.n))  # rows x, y, theta (Fortran-ordered once resampled)
        self.log_w = np.full(self.n, -np.log(self.n))
        self._w = np.full(self.n, 1.0 / self.n)
        self._neff: float | None = None  # N_eff of _w, computed when first asked
        self._row = np.empty(self.n)  # scratch: a heading row
        self._pair = np.empty((2, self.n))  # scratch: sin and cos rows
        self.initialised = False
        self.resamples = 0
        self.reinits = 0
        self._gps_var = params.gps_sigma_m * params.gps_sigma_m
        self._gate2 = params.reinit_gate_sigma ** 2
        self.kernel = None if compiled is False else compiled_steps()
        if compiled and self.kernel is None:
            raise RuntimeError("compiled PF steps unavailable (numba not loaded, or not "
                               "bit-identical to numpy here)")

    @property
    def particles(self) -> NDArray[np.float64]:
        """The cloud as an (N, 3) view, rows (x, y, theta)."""
        return self.state.T

    @particles.setter
    def particles(self, value: NDArray[np.float64]) -> None:
        self.state = np.ascontiguousarray(np.asarray(value, dtype=np.float64).T)

    def _uniform(self) -> None:
        self.log_w[:] = -np.log(self.n)
        self._w[:] = 1.0 / self.n
        self._neff = None

    # ------------------------------------------------------------------ lifecycle

    def initialise(self, gps: tuple[float, float], heading: float) -> None:
        """Gaussian cloud around the first GPS fix and compass heading, uniform weights."""
        self.state[0] = gps[0] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self.state[1] = gps[1] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self.state[2] = wrap_angle(
            heading + self.rng.normal(0.0, self.p.init_sigma_theta_rad, self.n))
        self._uniform()
        self.initialised = True

    def _reinit_position(self, gps: tuple[float, float]) -> None:
        """Scatter positions around ``gps`` again (headings kept): the cloud lost the robot."""
        self.state[0] = gps[0] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self.state[1] = gps[1] + self.rng.normal(0.0, self.p.init_sigma_xy_m, self.n)
        self._uniform()
        self.reinits += 1

    # ------------------------------------------------------------------ predict

    def _sigmas(self, d: float, dtheta: float, noise_factor: float) -> tuple[float, float]:
        """Motion noise (heading rad, position m) of a move ``d`` after a turn ``dtheta``."""
        p = self.p
        ad, adt = abs(d), abs(dtheta)
        sigma_t = noise_factor * (p.motion_k_theta * adt + p.motion_k_theta_per_m * ad
                                  + p.motion_floor_theta_rad)
        return sigma_t, noise_factor * (p.motion_k_d * ad + p.motion_floor_xy_m)

    def predict(self, d: float, dtheta: float, noise_factor: float = 1.0) -> None:
        """Motion model: theta' = theta + dtheta + N, then move ``d`` along theta' plus N.

        Noise grows with |d| and |dtheta| (slip, unmodelled dynamics), scaled by weather.
        As ``theta = st[2] + dtheta + sigma_t * noise[0]``,
        ``st[0] += d * sin(theta) + sigma_d * noise[1]``, ``st[1]`` likewise with cos, and
        ``st[2] = wrap_angle(theta)``.
        """
        sigma_t, sigma_d = self._sigmas(d, dtheta, noise_factor)
        noise = self.rng.standard_normal((3, self.n))
        st, theta, sc = self.state, self._row, self._pair
        np.add(st[2], dtheta, out=theta)
        noise[0] *= sigma_t
        theta += noise[0]
        np.sin(theta, out=sc[0])
        np.cos(theta, out=sc[1])
        sc *= d
        xy_noise = noise[1:]
        xy_noise *= sigma_d
        sc += xy_noise
        st[:2] += sc
        _wrap_into(theta, st[2])

    # ------------------------------------------------------------------ update

    def update(self, gps: tuple[float, float] | None, heading: float | None) -> None:
        """Multiply weights by the GPS and heading likelihoods that are present this tick.

        As ``log_w -= 0.5 * d2`` with ``d2 = (dx * dx + dy * dy) / (sigma * sigma)`` and
        ``log_w -= 0.5 * e * e`` with ``e = wrap_angle(st[2] - heading) / sigma``.
        """
        p = self.p
        if gps is not None:
            dx = self.state[0] - gps[0]
            dy = self.state[1] - gps[1]
            dx *= dx
            dy *= dy
            dx += dy
            dx /= p.gps_sigma_m * p.gps_sigma_m
            if float(dx.min()) > p.reinit_gate_sigma ** 2:
                self._reinit_position(gps)  # d2 = 0: the likelihood is then flat
            else:
                dx *= 0.5
                self.log_w -= dx
        if heading is not None:
            e, half = self._row, self._pair[0]
            np.subtract(self.state[2], heading, out=e)
            _wrap_into(e, e)
            e /= p.heading_sigma_rad
            np.multiply(e, 0.5, out=half)
            half *= e
            self.log_w -= half
        self._normalise(gps)

    def _normalise(self, gps: tuple[float, float] | None) -> None:
        """Renormalise log weights; on NaN or collapse fall back to GPS or uniform weights.

        As ``w = exp(log_w - top)``, ``log_w -= top + log(sum w)``, ``w = w / sum w``.
        """
        top = float(self.log_w.max())  # NaN if any weight is NaN
        if not math.isfinite(top) or not math.isfinite(float(self.state.sum())):
            self._recover(gps)
            return
        w = self._w
        np.subtract(self.log_w, top, out=w)
        np.exp(w, out=w)
        total = float(w.sum())
        self.log_w -= top + np.log(total)
        w /= total
        self._neff = None

    def _recover(self, gps: tuple[float, float] | None) -> None:
        """Weights or particles became unusable: restart from GPS, else from the cloud mean."""
        ok = np.isfinite(self.particles).all(axis=1)
        if gps is not None or not ok.any():
            centre = gps if gps is not None else (0.0, 0.0)
            heading = float(np.arctan2(np.mean(np.sin(self.particles[ok, 2])),
                                       np.mean(np.cos(self.particles[ok, 2])))) if ok.any() else 0.0
            self.initialise(centre, heading)
        else:
            good = self.particles[ok]
            self.particles = good[self.rng.integers(0, good.shape[0], self.n)]
            self._uniform()
        self.reinits += 1

    # ------------------------------------------------------------------ resample

    @property
    def weights(self) -> NDArray[np.float64]:
        """Normalised weights (sum 1)."""
        return self._w

    def neff(self) -> float:
        """Effective particle count 1 / sum w^2, between 1 and N."""
        if self._neff is None:
            w = self._w
            self._neff = float(1.0 / (w * w).sum())
        return self._neff

    def maybe_resample(self) -> bool:
        """Systematic resampling when N_eff < alpha N; True if it resampled."""
        return self._resample() is not None

    def _resample(self) -> NDArray[np.intp] | None:
        """The indices drawn if N_eff < alpha N (the cloud is resampled), else None."""
        if self.neff() >= self.p.alpha * self.n:
            return None
        idx = systematic_resample(self.weights, self.rng)
        # Fancy indexing makes the cloud Fortran-ordered (rows strided), and the estimate's
        # BLAS dots then sum x and y in the strided kernel's order: kept, as those are the bits.
        self.state = self.state[:, idx]
        self._uniform()
        self.resamples += 1
        return idx

    # ------------------------------------------------------------------ estimate

    def estimate(self) -> Pose:
        """Weighted mean position and circular weighted mean heading."""
        sc = self._pair
        np.sin(self.state[2], out=sc[0])
        np.cos(self.state[2], out=sc[1])
        return self._estimate(sc)

    def _estimate(self, sc: NDArray[np.float64]) -> Pose:
        """The estimate, with ``sc`` the sines and cosines of the headings."""
        w, st = self._w, self.state
        dot = w.dot  # the BLAS dot of np.dot and @, without their dispatch
        x = float(dot(st[0]))
        y = float(dot(st[1]))
        s = float(dot(sc[0]))
        c = float(dot(sc[1]))
        return Pose(x, y, float(np.arctan2(s, c)))

    def step(self, d: float, dtheta: float, gps: tuple[float, float] | None,
             heading: float | None, noise_factor: float = 1.0) -> Pose:
        """One control cycle: predict, update, resample if needed; returns the estimate."""
        if self.kernel is not None:
            return self._step_compiled(d, dtheta, gps, heading, noise_factor)
        self.predict(d, dtheta, noise_factor)
        self.update(gps, heading)
        self.maybe_resample()
        return self.estimate()

    def _step_compiled(self, d: float, dtheta: float, gps: tuple[float, float] | None,
                       heading: float | None, noise_factor: float) -> Pose:
        """:meth:`step` with the elementwise work compiled (same draws, same bits)."""
        k, p, st = self.kernel, self.p, self.state
        assert k is not None
        sigma_t, sigma_d = self._sigmas(d, dtheta, noise_factor)
        noise = self.rng.standard_normal((3, self.n))
        has_heading, h = heading is not None, 0.0 if heading is None else heading
        if gps is None:  # nothing to decide between the two: one call
            top = k.predict_weigh(st, noise, d, dtheta, sigma_t, sigma_d, self._row,
                                  self.log_w, self._w, has_heading, h, p.heading_sigma_rad)
        else:
            low = k.predict(st, noise, d, dtheta, sigma_t, sigma_d, True, gps[0], gps[1],
                            self._gps_var, self._row)
            use_gps = True
            if low > self._gate2:
                self._reinit_position(gps)
                use_gps = False
            top = k.weigh(st, self.log_w, self._w, self._row, use_gps, has_heading, h,
                          p.heading_sigma_rad)
        if not math.isfinite(top):
            self._recover(gps)
            self.maybe_resample()
            return self.estimate()
        w = self._w
        np.exp(w, out=w)
        total = float(k.total(w))
        self._neff = float(k.finish(self.log_w, w, top + np.log(total), total, st, self._pair))
        idx = self._resample()
        if idx is not None:
            # The sines and cosines of the resampled cloud, kept in their C-ordered rows: BLAS
            # sums a strided row in another order than a contiguous one.
            self._pair[...] = self._pair[:, idx]
        return self._estimate(self._pair)
