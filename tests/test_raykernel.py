"""The compiled ray cast equals its numpy twin bit for bit (differential test, as VMAS's
lidar): same IEEE operations, no fused multiply-add, on any CPU; reach gating changes
nothing. (pymunk's per-ray query, the independent reference, is in test_world_sensors.)"""

from __future__ import annotations

import numpy as np
import pytest

from rant.core.config import load_config
from world.raykernel import cast_rays, cast_rays_numpy
from world.sensors import IR_COUNT, RayCaster
from world.sim import WorldSim


def _both(c: RayCaster, x: np.ndarray, y: np.ndarray,
          phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's and the numpy cast's distances for robots at (x, y), pymunk angle phi."""
    e = np.exp(1j * phi)
    common = (np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float),
              e.real.copy(), e.imag.copy(), c.mount_r, c.mount_i, c.head_r, c.head_i,
              c.range_m, c.half, c.cx, c.cy)
    out = np.empty((len(x), IR_COUNT))
    cast_rays(*common, c.cr2, c.circle_r2, c.robot_r2, c.hl, c.hw, out)
    return out, cast_rays_numpy(*common, c.cr, c.hl, c.hw)


def _states(kind: str, c: RayCaster, n: int,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swarm states that make rays hit: spread out, packed together, hugging obstacles or
    walls; headings random or exactly axis-aligned (zero direction components)."""
    lim = c.half - 0.2
    x, y = rng.uniform(-lim, lim, n), rng.uniform(-lim, lim, n)
    if kind == "packed":
        x, y = rng.normal(0, 0.4, n).clip(-lim, lim), rng.normal(0, 0.4, n).clip(-lim, lim)
    elif kind == "obstacles":
        k = rng.integers(0, len(c.cx), n)
        a = rng.uniform(0, 2 * np.pi, n)
        d = c.cr[k] + rng.uniform(0.0, 0.5, n)
        x = (c.cx[k] + d * np.cos(a)).clip(-lim, lim)
        y = (c.cy[k] + d * np.sin(a)).clip(-lim, lim)
    elif kind == "walls":
        x = np.where(rng.random(n) < 0.5, 1.0, -1.0) * rng.uniform(lim - 0.3, lim, n)
    if kind == "axis":
        phi = rng.integers(-2, 3, n) * (0.5 * np.pi)
    else:
        phi = rng.uniform(-np.pi, np.pi, n)
    return x, y, phi


@pytest.mark.parametrize("kind", ["spread", "packed", "obstacles", "walls", "axis"])
def test_compiled_cast_equals_the_numpy_cast_bit_for_bit(kind: str) -> None:
    rng = np.random.default_rng(sum(map(ord, kind)))
    seen = 0
    for trial in range(40):
        n = int(rng.integers(1, 51))
        c = WorldSim(load_config(overrides=[f"run.robots={n}"]), trial).caster
        fast, ref = _both(c, *_states(kind, c, n, rng))
        assert fast.tobytes() == ref.tobytes(), f"{kind} trial {trial}, {n} robots"
        seen += int(np.isfinite(fast).sum())
    assert seen > 500  # the states really make rays hit things


def test_robots_beyond_reach_are_skipped_without_changing_results() -> None:
    """Two robots just outside each other's reach: gating skips them, the full cast agrees."""
    c = WorldSim(load_config(overrides=["run.robots=2"]), 0).caster
    gap = float(np.sqrt(c.robot_r2))
    for d in (gap - 1e-6, gap + 1e-6):
        fast, ref = _both(c, np.array([-d / 2, d / 2]), np.array([0.0, 0.0]),
                          np.array([0.0, np.pi]))
        assert fast.tobytes() == ref.tobytes()


@pytest.mark.parametrize("exponent", [1.0, 1.7, 2.0, 0.5, 3.0])
def test_ir_counts_are_the_numpy_counts_bit_for_bit(exponent: float) -> None:
    """The compiled IR counts (world.raykernel.ir_counts, via ir_readings) equal the numpy
    reference on the same noise: unseen rays (inf, at or past range) read exactly 0, contact
    reads the maximum, noise is clipped into [0, max]."""
    from rant.core.config import load_config
    from world.sensors import IRLayout, ir_counts_numpy, ir_readings

    cfg = load_config(overrides=[f"world.sensors.ir_response_exponent={exponent}",
                                 "world.sensors.ir_noise_sigma=80.0"])
    s = cfg.world.sensors
    layout = IRLayout.from_config(s)
    gen = np.random.default_rng(3)
    dist = gen.uniform(0.0, 0.6, (40, 16))
    dist[gen.random((40, 16)) < 0.3] = np.inf
    dist[0, :] = layout.range_m  # exactly at range: unseen
    dist[1, :] = 0.0  # contact
    out = ir_readings(dist, layout, s, np.random.default_rng(9))
    ref = ir_counts_numpy(dist, np.random.default_rng(9).standard_normal(dist.shape), layout, s)
    np.testing.assert_array_equal(out, ref)
    assert (out[0] == 0.0).all() and (out[np.isinf(dist)] == 0.0).all()
    assert out.min() >= 0.0 and out.max() <= s.ir_max_value
