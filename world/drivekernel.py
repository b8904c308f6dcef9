"""Compiled differential drive (numba): terrain, slip and the substeps of every robot at once.

For a handful of robots :meth:`world.body.DiffDrive.update_slip` and
:meth:`~world.body.DiffDrive.tick` with the terrain lookup cost a dozen numpy calls a tick
(about 10 % of a one-process 5-robot tick, py-spy, 2026-12-22), not arithmetic, so the same
formulas run here in one compiled call. Plain IEEE arithmetic in numpy's order (numba's
default: no fastmath, so nothing fused or reordered): the results are bit for bit those of
the numpy methods, which stay as the reference (``tests/test_drivekernel.py``). The slip's
normal draws are still made by numpy, before the call, from the same stream.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

_F = types.float64
_V = types.float64[:]
_M = types.float64[:, ::1]
_SIGNATURE = types.void(_V, _V, _M, _F, _F, _M, _M, _M, _M, _F, _F, _F, _F, _F, _M, _V, _M,
                        _F, _F, _F, _V, _V)


@njit(_SIGNATURE, cache=True, error_model="numpy", nogil=True)
def drive_tick(x: np.ndarray, y: np.ndarray, grid: np.ndarray, half: float, cell_m: float,
               cmd: np.ndarray, omega: np.ndarray, noise: np.ndarray, z: np.ndarray,
               keep: float, keep_c: float, slip_sigma: float, slip_mean: float,
               slip_max: float, slip: np.ndarray, ramp: np.ndarray, enc: np.ndarray,
               dt: float, r: float, track: float, v: np.ndarray, w: np.ndarray) -> None:
    """One control period of ``n`` robots at (x, y), in place on the (n, 2) wheel arrays.

    Per wheel: terrain multiplier ``m`` of the robot's patch of ``grid`` (cells of
    ``cell_m`` from ``-half``, clamped to the edge); ``noise = keep noise + keep_c z``;
    ``slip = clip((slip_sigma m) (slip_mean + noise), -slip_max, slip_max)``; then for
    each substep q ``om_q = omega + clip(cmd - omega, -ramp[q], ramp[q])``, summed in
    substep order into ``tot``; ``enc += tot dt``, ``omega = om_last``; ground travel
    ``g = tot (r (1 - slip) / S)``; ``v = 0.5 (g_l + g_r)``, ``w = (g_r - g_l) / track``.
    """
    n = x.shape[0]
    last = grid.shape[0] - 1
    steps = ramp.shape[0]
    g = np.empty(2)
    for i in range(n):
        ci = int((x[i] + half) / cell_m)  # truncation, as numpy's astype(intp)
        cj = int((y[i] + half) / cell_m)
        ci = min(max(ci, 0), last)
        cj = min(max(cj, 0), last)
        sigma = slip_sigma * grid[ci, cj]
        for k in range(2):
            nz = keep * noise[i, k] + keep_c * z[i, k]
            noise[i, k] = nz
            s = sigma * (slip_mean + nz)
            if s < -slip_max:  # np.maximum then np.minimum: NaN stays NaN
                s = -slip_max
            if s > slip_max:
                s = slip_max
            slip[i, k] = s
            o0 = omega[i, k]
            d = cmd[i, k] - o0
            tot = 0.0
            om = o0
            for q in range(steps):
                c = d
                if c < -ramp[q]:
                    c = -ramp[q]
                if c > ramp[q]:
                    c = ramp[q]
                om = o0 + c
                tot = om if q == 0 else tot + om
            enc[i, k] += tot * dt
            omega[i, k] = om
            g[k] = tot * (r * (1.0 - s) / steps)
        v[i] = 0.5 * (g[0] + g[1])
        w[i] = (g[1] - g[0]) / track
