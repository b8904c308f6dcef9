"""Golden digests of whole ``WorldSim`` runs: optimisations must keep results bit for bit.

Each scenario drives a seeded swarm with scripted wheel commands (forward, reverse and
turning, so robots meet walls, obstacles and each other), and hashes every tick's true
poses, encoders, compass, GPS and IR readings, plus the vectorised ray distances. The
digests were computed before the world's per-tick speed-ups; a change that alters any
result in its last bit changes them. Update them only for a deliberate change of the
world's behaviour, and say so in the commit.
"""

from __future__ import annotations

import hashlib
import math
import struct

import numpy as np
import pytest

from rant.core.config import load_config, with_overrides
from world.sim import WorldSim

CFG = load_config()

# name: (robots, ticks, seed, overrides)
SCENARIOS: dict[str, tuple[int, int, int, tuple[str, ...]]] = {
    "5-clear": (5, 400, 3, ()),
    "8-fog-convex": (8, 300, 5, ("run.weather=fog", "world.sensors.ir_response_exponent=2.0")),
    "20-rain-dropout": (20, 300, 7, ("run.weather=rain", "world.sensors.gps_dropout=0.2")),
}

GOLDEN = {
    "5-clear": "80bdb93386e4810516ecef378e7b6d79507fab5a5b77aa346665266e0b5dc9c9",
    "8-fog-convex": "6ea9a47c938f87f83e1bddcd6fde7b52ecba6e08c835d3386bff4f224f26d9be",
    "20-rain-dropout": "6fe9a9eb4c9f487ba25fd44f7e1cbdd824c9e77bdf5e7b32466bd08277970c0e",
}


def run_digest(robots: int, ticks: int, seed: int, extra: tuple[str, ...]) -> str:
    """SHA-256 of every pose and reading of a scripted run."""
    cfg = with_overrides(CFG, [f"run.robots={robots}", *extra])
    sim = WorldSim(cfg, seed)
    rng = np.random.default_rng(seed + 1000)
    top = sim.drive.max_wheel
    h = hashlib.sha256()
    pack = struct.Struct("<d").pack
    # Two robots start nose to nose and one faces the east wall up close.
    sim.place(0, 0.0, 0.0, 0.0)
    sim.place(1, 0.0, 0.45, math.pi)
    sim.place(2, 4.6, -2.0, 0.5 * math.pi)
    for t in range(ticks):
        if t % 20 == 0:
            for i in range(robots):
                left, right = rng.uniform(-0.6 * top, 1.2 * top, size=2)
                sim.set_wheels(i, float(left), float(right))
        if t == ticks // 3:
            sim.disable(robots - 1)
        if t == 2 * ticks // 3:
            sim.enable(robots - 1)
        sim.step()
        h.update(sim.true_poses().tobytes())
        h.update(np.asarray([sim.true_pose(i) for i in range(robots)]).tobytes())
        for r in sim.sense(t):
            assert type(r.enc_l) is float and type(r.enc_r) is float
            assert type(r.compass) is float
            assert isinstance(r.ir, np.ndarray) and r.ir.shape == (16,)
            h.update(pack(r.enc_l) + pack(r.enc_r) + pack(r.compass))
            if r.gps is None:
                h.update(b"none")
            else:
                assert type(r.gps[0]) is float and type(r.gps[1]) is float
                h.update(pack(r.gps[0]) + pack(r.gps[1]))
            h.update(r.ir.tobytes())
        if t % 10 == 0:
            h.update(sim.ray_distances().tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_world_results_match_golden_digest(name: str) -> None:
    """Same seed and commands give exactly the results recorded before the speed-ups."""
    assert run_digest(*SCENARIOS[name]) == GOLDEN[name]


if __name__ == "__main__":
    for key, args in SCENARIOS.items():
        print(f'    "{key}": "{run_digest(*args)}",')
