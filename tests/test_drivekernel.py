"""The compiled drive (world.drivekernel) against the numpy methods it replaces: same bits.

Two drives on the same stream, one stepped by ``update_slip`` + ``tick`` (the reference),
one by ``advance``, under random wheel commands (many past top speed and the acceleration
limit) and positions (some off the arena, so the terrain lookup clamps), for every robot
count and substep count below: speeds, encoders, wheel speeds, slip and its noise equal.
"""

from __future__ import annotations

import numpy as np
import pytest

from rant.core.config import load_config
from world.body import DiffDrive
from world.terrain import TerrainField


@pytest.mark.parametrize("weather", ["clear", "rain"])
@pytest.mark.parametrize("n,substeps", [(1, 1), (3, 2), (5, 4), (20, 3), (50, 8)])
def test_advance_is_update_slip_then_tick_bit_for_bit(n: int, substeps: int,
                                                       weather: str) -> None:
    cfg = load_config(overrides=[f'run.weather="{weather}"'])
    w = cfg.world
    terrain = TerrainField(w.arena, np.random.default_rng(7))
    ref, fast = (DiffDrive(n, w.robot, cfg.active_weather, cfg.clock.period_s, substeps,
                           np.random.default_rng(11)) for _ in range(2))
    rng = np.random.default_rng(n * 100 + substeps)
    half = w.arena.half_size_m
    for tick in range(60):
        cmds = rng.normal(0.0, 1.5 * ref.max_wheel, (n, 2))
        for i in range(n):
            if tick == 30 and i == 0:
                ref.disable(0)
                fast.disable(0)
            for d in (ref, fast):
                d.command(i, float(cmds[i, 0]), float(cmds[i, 1]))
        xy = rng.uniform(-1.2 * half, 1.2 * half, (n, 2))
        ref.update_slip(terrain.multiplier_xy(xy))
        v_ref, w_ref = ref.tick()
        state = np.ascontiguousarray(np.column_stack((xy, np.zeros(n))))
        v, w_ = fast.advance(state[:, 0], state[:, 1], terrain)  # strided, as the sim's
        assert v == v_ref and w_ == w_ref, tick
        for name in ("omega", "noise", "slip", "enc"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), name)
        if tick % 7 == 0:
            np.testing.assert_array_equal(fast.take_encoders(), ref.take_encoders())
