"""Compiled steps of the particle filter (numba), bit for bit the numpy filter's arithmetic.

At 150 particles the numpy filter's cost is its 35 or so numpy calls a tick, not the
arithmetic, so the elementwise work of a tick is three compiled loops here. What numpy
computes with its own code stays in numpy, called from :mod:`agent.pf` between the loops:
the normal draws, ``exp``, ``log``, the BLAS dot products of the estimate and ``arctan2``
(their bits differ from libm's, which a compiled loop would call). What is compiled is
the same operations in the same order: ``+ - * /``, ``sin`` and ``cos`` (numpy's float64
``sin``/``cos`` are libm's; :func:`agrees_with_numpy` checks it before the kernel is
used), Python's ``%`` (numpy's ``remainder``), ``min``/``max`` with numpy's NaN rule, and
numpy's pairwise summation. No fastmath, no fused multiply-add (numba's default).

:mod:`agent.pf` uses these only where numba is loaded anyway and only after checking them
against its numpy steps on this machine: an agent process never imports numba for them,
because numba costs an agent about 100 MB of RSS.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config as numba_config
from numba import njit

# Intel's vector maths (SVML) would change the bits of sin and cos.
USING_SVML = bool(getattr(numba_config, "USING_SVML", False))

PI = math.pi
TWO_PI = 2.0 * math.pi
PW_BLOCK = 128  # numpy's pairwise summation block (PW_BLOCKSIZE)

@njit(inline="always")
def _wrap(a: float) -> float:
    """``(a + pi) % (2 pi) - pi`` as numpy computes it; the remainder only when needed."""
    x = a + PI
    if not (x >= 0.0 and x < TWO_PI):  # fmod(x, 2 pi) is x itself in [0, 2 pi)
        x = x % TWO_PI
    return x - PI


@njit(inline="always")
def _val(a: np.ndarray, i: int, square: bool) -> float:
    v = a[i]
    return v * v if square else v


@njit(inline="always")
def _block(a: np.ndarray, lo: int, n: int, square: bool) -> float:
    """numpy's sum of at most PW_BLOCK values: eight accumulators, then the rest in turn."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += _val(a, i, square)
        return res
    r0, r1, r2, r3 = (_val(a, lo, square), _val(a, lo + 1, square), _val(a, lo + 2, square),
                      _val(a, lo + 3, square))
    r4, r5, r6, r7 = (_val(a, lo + 4, square), _val(a, lo + 5, square),
                      _val(a, lo + 6, square), _val(a, lo + 7, square))
    i = lo + 8
    end = lo + n - (n % 8)
    while i < end:
        r0 += _val(a, i, square)
        r1 += _val(a, i + 1, square)
        r2 += _val(a, i + 2, square)
        r3 += _val(a, i + 3, square)
        r4 += _val(a, i + 4, square)
        r5 += _val(a, i + 5, square)
        r6 += _val(a, i + 6, square)
        r7 += _val(a, i + 7, square)
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < lo + n:
        res += _val(a, i, square)
        i += 1
    return res


@njit(cache=True, nogil=True, error_model="numpy")
def _pairwise(a: np.ndarray, lo: int, n: int, square: bool) -> float:
    """numpy's pairwise sum of ``a[lo:lo + n]`` (of its squares with ``square``).

    numpy halves a range longer than PW_BLOCK (the first half a multiple of 8) and adds the
    halves' sums; the recursion is unrolled onto a stack here (a cached recursive numba
    function crashes when loaded from the cache).
    """
    if n <= PW_BLOCK:
        return _block(a, lo, n, square)
    los = np.empty(64, np.int64)
    ns = np.empty(64, np.int64)
    stage = np.zeros(64, np.int64)
    left = np.empty(64)
    top = 0
    los[0], ns[0] = lo, n
    ret = 0.0
    while top >= 0:
        m = ns[top]
        if m <= PW_BLOCK:
            ret = _block(a, los[top], m, square)
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if stage[top] == 0:  # sum the first half
            stage[top] = 1
            los[top + 1], ns[top + 1], stage[top + 1] = los[top], half, 0
            top += 1
        elif stage[top] == 1:  # first half done: sum the second
            left[top] = ret
            stage[top] = 2
            los[top + 1], ns[top + 1], stage[top + 1] = los[top] + half, m - half, 0
            top += 1
        else:  # both done
            ret = left[top] + ret
            top -= 1
    return ret


@njit(cache=True, nogil=True, error_model="numpy")
def total(w: np.ndarray) -> float:
    """``w.sum()``, numpy's way."""
    return _pairwise(w, 0, w.shape[0], False)


@njit(cache=True, nogil=True, error_model="numpy")
def predict(st: np.ndarray, noise: np.ndarray, d: float, dtheta: float, sigma_t: float,
            sigma_d: float, has_gps: bool, gx: float, gy: float, s2: float,
            d2: np.ndarray) -> float:
    """Motion model in place on ``st`` (3, n); with a fix, ``d2`` and its min (else inf).

    ``theta = st[2] + dtheta + noise[0] sigma_t``, ``st[0] += d sin theta + noise[1] sigma_d``,
    ``st[1] += d cos theta + noise[2] sigma_d``, ``st[2] = wrap(theta)``;
    ``d2 = ((st[0] - gx)^2 + (st[1] - gy)^2) / s2``.
    """
    low = np.inf
    for i in range(st.shape[1]):
        th = (st[2, i] + dtheta) + noise[0, i] * sigma_t
        sx = math.sin(th) * d
        cx = math.cos(th) * d
        st[0, i] += sx + noise[1, i] * sigma_d
        st[1, i] += cx + noise[2, i] * sigma_d
        st[2, i] = _wrap(th)
        if has_gps:
            dx = st[0, i] - gx
            dy = st[1, i] - gy
            v = (dx * dx + dy * dy) / s2
            d2[i] = v
            if low == low and (v < low or v != v):  # numpy's min: NaN wins
                low = v
    return low


@njit(cache=True, nogil=True, error_model="numpy")
def weigh(st: np.ndarray, log_w: np.ndarray, w: np.ndarray, d2: np.ndarray, use_gps: bool,
          has_heading: bool, heading: float, heading_sigma: float) -> float:
    """Likelihoods into ``log_w``; then ``w = log_w - top``. Returns ``top`` (the max, NaN
    if any weight is NaN) or NaN if a particle is not finite, leaving ``w`` untouched.

    ``log_w -= d2 * 0.5``; ``e = wrap(st[2] - heading) / sigma``, ``log_w -= (e * 0.5) * e``.
    """
    n = st.shape[1]
    top = -np.inf
    for i in range(n):
        lw = log_w[i]
        if use_gps:
            lw -= d2[i] * 0.5
        if has_heading:
            e = _wrap(st[2, i] - heading) / heading_sigma
            lw -= (e * 0.5) * e
        log_w[i] = lw
        if top == top and (lw > top or lw != lw):  # numpy's max: NaN wins
            top = lw
    # numpy's filter tests isfinite(state.sum()): the same as every particle being finite,
    # as no sum of finite poses here (metres, radians) can overflow.
    for k in range(3):
        for i in range(n):
            if not math.isfinite(st[k, i]):
                return np.nan
    if math.isfinite(top):
        for i in range(n):
            w[i] = log_w[i] - top
    return top


@njit(cache=True, nogil=True, error_model="numpy")
def predict_weigh(st: np.ndarray, noise: np.ndarray, d: float, dtheta: float,
                  sigma_t: float, sigma_d: float, scratch: np.ndarray, log_w: np.ndarray,
                  w: np.ndarray, has_heading: bool, heading: float,
                  heading_sigma: float) -> float:
    """:func:`predict` then :func:`weigh` in one call, for a tick without a fix."""
    predict(st, noise, d, dtheta, sigma_t, sigma_d, False, 0.0, 0.0, 1.0, scratch)
    return weigh(st, log_w, w, scratch, False, has_heading, heading, heading_sigma)


@njit(cache=True, nogil=True, error_model="numpy")
def finish(log_w: np.ndarray, w: np.ndarray, shift: float, tot: float, st: np.ndarray,
           sc: np.ndarray) -> float:
    """``log_w -= shift``, ``w /= tot``, ``sc = sin, cos of st[2]``; returns N_eff."""
    n = w.shape[0]
    for i in range(n):
        log_w[i] -= shift
        w[i] /= tot
        sc[0, i] = math.sin(st[2, i])
        sc[1, i] = math.cos(st[2, i])
    return 1.0 / _pairwise(w, 0, n, True)
