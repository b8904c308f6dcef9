"""Shared maps: deposit, evaporation, blocked discs."""

from __future__ import annotations

import numpy as np
import pytest

from supervisor.field import Grid
from supervisor.maps import SharedMaps


def test_deposit_updates_p_c_v() -> None:
    """Paper eq. 4: P += 1, C += 1, V = 1 at the sampled cell only."""
    m = SharedMaps(Grid(50, 5.0), 0.995)
    m.deposit(3, 7)
    m.deposit(3, 7)
    m.deposit(4, 7)
    assert m.P[7, 3] == 2.0 and m.C[7, 3] == 2 and m.V[7, 3]
    assert m.P[7, 4] == 1.0 and m.C[7, 4] == 1
    assert m.V.sum() == 2 and m.samples == 3
    assert m.P[3, 7] == 0.0  # [j, i]: row is y


def test_evaporation() -> None:
    """Paper eq. 5: P(t+1) = 0.995 P(t); C and V do not decay."""
    m = SharedMaps(Grid(50, 5.0), 0.995)
    m.deposit(10, 10)
    for _ in range(200):
        m.evaporate()
    assert m.P[10, 10] == pytest.approx(0.995**200, rel=1e-12)
    assert m.P[10, 10] == pytest.approx(0.367, abs=1e-3)
    assert m.C[10, 10] == 1 and m.V[10, 10]


def test_block_disc() -> None:
    """A disc of r = 0.8 m marks the cells whose centres are within 0.8 m (about pi r^2)."""
    m = SharedMaps(Grid(50, 5.0), 0.995)
    m.block(0.1, 0.1, 0.8)  # a cell centre
    i, j = m.grid.index(0.1, 0.1)
    assert m.blocked(i, j)
    assert not m.blocked(*m.grid.index(1.0, 0.1))
    assert m.blocked(*m.grid.index(0.85, 0.1))  # centre 0.9: 0.8 away
    n = int(m.B.sum())
    assert abs(n - np.pi * (0.8 / 0.2) ** 2) < 6
    before = m.B.copy()
    m.block(0.1, 0.1, 0.8)
    assert np.array_equal(before, m.B)


@pytest.mark.parametrize("step_s", [0.0, 1.0, 2.5])
def test_evaporation_step_sets_the_decay_per_simulated_time(step_s: float) -> None:
    """``evaporation_step_s`` = 0 keeps the factor per tick; > 0 applies it once per step_s."""
    from rant.core.config import load_config
    from supervisor.referee import evaporation_per_tick

    cfg = load_config(None, [f"supervisor.evaporation_step_s={step_s}"])
    per_tick = evaporation_per_tick(cfg)
    if step_s == 0:
        assert per_tick == cfg.supervisor.evaporation
        return
    ticks = step_s / cfg.clock.period_s  # ticks in one step (not a whole number here)
    assert per_tick ** ticks == pytest.approx(cfg.supervisor.evaporation, rel=1e-12)
    assert cfg.supervisor.evaporation < per_tick < 1.0


def test_negative_evaporation_step_is_refused() -> None:
    from rant.core.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="evaporation_step_s"):
        load_config(None, ["supervisor.evaporation_step_s=-1"])
