"""Scripted ``WorldSim`` runs: stored trajectories at a stated tolerance, twins bit for bit.

Each scenario drives a seeded swarm with scripted wheel commands (forward, reverse and
turning, so robots meet walls, obstacles and each other; one robot disabled and enabled
again) and records every tick's true poses and every robot's encoders, compass, GPS and
IR readings. Two guards:

- **Twin runs** (same config and seed, twice in one process) give identical arrays, bit
  for bit, every tick: the world is deterministic run to run.
- **Stored trajectories** (``tests/data/world_trajectories.npz``: poses every
  ``POSE_EVERY`` ticks, readings every ``SENSE_EVERY``) are matched within ``TOLERANCE``:
  a change of the world's behaviour fails, the last bits of another CPU's or library's
  floating point do not. Regenerate them only for a deliberate change of the world's
  behaviour, and say so in the commit::

      python -m tests.test_world_regression --regen

Why these tolerances. A difference in the last bit (about 1e-15 m at 5 m) is what another
CPU's SIMD or libm, or a reordered but equivalent formula, can make; the scenarios barely
amplify it: moving a robot that collides at once by 1e-12 m and 1e-12 rad moved no pose
by more than 8.4e-12 m over 400 ticks (about x10), perturbing the terrain by one ulp by
less than 1e-15 m. So such differences stay below 1e-13 m, and 1e-9 m (and rad) leaves
four orders of margin. Behaviour changes sit far above it: a 1 % change of
``contact_push_out``, ``collision_slop_m`` or ``slip_mean_ratio`` moves poses by 1.4e-5
to 9.8e-4 m (``test_a_one_percent_change_of_the_contacts_is_caught``). IR counts fall by
``ir_max_value / range`` = 2048 counts per metre, so 1e-9 m of ray length is 2e-6 counts;
with a heading error of 1e-9 rad on a 0.2 m lever, 1e-5 counts. Encoders count commanded
wheel rotation, untouched by contacts, and get the pose tolerance.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rant.core.config import load_config, with_overrides
from world.sim import WorldSim

CFG = load_config()
DATA = Path(__file__).parent / "data" / "world_trajectories.npz"
POSE_EVERY = 10  # ticks between stored poses
SENSE_EVERY = 20  # ticks between stored readings (GPS present on every other one)
# Absolute tolerances (see the module docstring): m, rad, rad, m, counts.
TOLERANCE = {"poses": 1e-9, "compass": 1e-9, "enc": 1e-9, "gps": 1e-9, "ir": 1e-5}
ANGLES = {"compass"}  # compared modulo 2 pi; poses' third column too

# name: (robots, ticks, seed, overrides)
SCENARIOS: dict[str, tuple[int, int, int, tuple[str, ...]]] = {
    "5-clear": (5, 400, 3, ()),
    "8-fog-convex": (8, 300, 5, ("run.weather=fog", "world.sensors.ir_response_exponent=2.0")),
    "20-rain-dropout": (20, 300, 7, ("run.weather=rain", "world.sensors.gps_dropout=0.2")),
}


def record(robots: int, ticks: int, seed: int, extra: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Every tick's true poses (ticks, n, 3), encoders (ticks, n, 2), compass (ticks, n),
    GPS (ticks, n, 2; NaN without a fix), IR (ticks, n, 16), and the ray distances every
    10th tick, of one scripted run."""
    cfg = with_overrides(CFG, [f"run.robots={robots}", *extra])
    sim = WorldSim(cfg, seed)
    rng = np.random.default_rng(seed + 1000)  # the script's commands, not the world's draws
    top = sim.drive.max_wheel
    # Two robots start nose to nose and one faces the east wall up close.
    sim.place(0, 0.0, 0.0, 0.0)
    sim.place(1, 0.0, 0.45, math.pi)
    sim.place(2, 4.6, -2.0, 0.5 * math.pi)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("poses", "pose_each", "enc",
                                                         "compass", "gps", "ir", "rays")}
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
        out["poses"].append(sim.true_poses())
        out["pose_each"].append(np.array([sim.true_pose(i) for i in range(robots)]))
        readings = sim.sense(t)
        out["enc"].append(np.array([(r.enc_l, r.enc_r) for r in readings]))
        out["compass"].append(np.array([r.compass for r in readings]))
        out["gps"].append(np.array([(np.nan, np.nan) if r.gps is None else r.gps
                                    for r in readings]))
        out["ir"].append(np.stack([r.ir for r in readings]))
        if t % 10 == 0:
            out["rays"].append(sim.ray_distances())
    return {k: np.stack(v) for k, v in out.items()}


def stored_part(rec: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What the data file keeps of a record: poses and readings, subsampled."""
    part = {"poses": rec["poses"][::POSE_EVERY]}
    part.update({k: rec[k][::SENSE_EVERY] for k in ("enc", "compass", "gps", "ir")})
    return part


def regenerate(path: Path = DATA) -> None:
    """Write the stored trajectories of every scenario (a deliberate change only)."""
    arrays: dict[str, np.ndarray] = {}
    for name, args in SCENARIOS.items():
        for key, a in stored_part(record(*args)).items():
            arrays[f"{name}/{key}"] = a
    meta = {"scenarios": {k: [r, t, s, list(e)] for k, (r, t, s, e) in SCENARIOS.items()},
            "pose_every": POSE_EVERY, "sense_every": SENSE_EVERY,
            "numpy": np.__version__}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)


def deviations(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> dict[str, float]:
    """Largest absolute difference per quantity (angles modulo 2 pi); inf where the
    shapes or the missing-GPS pattern differ."""
    out = {}
    for key, w in want.items():
        g = got[key]
        if g.shape != w.shape or not np.array_equal(np.isnan(g), np.isnan(w)):
            out[key] = math.inf
            continue
        d = np.abs(g - w)
        if key in ANGLES:
            d = np.abs((g - w + np.pi) % (2 * np.pi) - np.pi)
        elif key == "poses":
            d[..., 2] = np.abs((g[..., 2] - w[..., 2] + np.pi) % (2 * np.pi) - np.pi)
        out[key] = float(np.nanmax(d)) if d.size else 0.0
    return out


def _stored(name: str) -> dict[str, np.ndarray]:
    with np.load(DATA) as z:
        meta = json.loads(str(z["meta"]))
        robots, ticks, seed, extra = SCENARIOS[name]
        assert meta["scenarios"][name] == [robots, ticks, seed, list(extra)], (
            "the scenario table changed: regenerate (python -m tests.test_world_regression "
            "--regen)")
        assert (meta["pose_every"], meta["sense_every"]) == (POSE_EVERY, SENSE_EVERY)
        return {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(name + "/")}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_world_follows_the_stored_trajectories(name: str) -> None:
    """Same seed and commands: poses and readings within TOLERANCE of the stored ones."""
    dev = deviations(stored_part(record(*SCENARIOS[name])), _stored(name))
    over = {k: v for k, v in dev.items() if not v <= TOLERANCE[k]}
    assert not over, f"beyond tolerance {TOLERANCE}: {over}"


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_twin_runs_are_bit_identical(name: str) -> None:
    """The same scenario twice in one process: every array equal bit for bit."""
    a, b = record(*SCENARIOS[name]), record(*SCENARIOS[name])
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), key
    # The per-robot and the whole-team pose readers agree exactly, too.
    assert a["poses"].tobytes() == a["pose_each"].tobytes()


def test_a_one_percent_change_of_the_contacts_is_caught() -> None:
    """The tolerance is not so loose that a small behaviour change passes."""
    robots, ticks, seed, extra = SCENARIOS["5-clear"]
    changed = record(robots, ticks, seed, (*extra, "world.contact_push_out=0.303"))
    dev = deviations(stored_part(changed), _stored("5-clear"))
    assert dev["poses"] > 1e4 * TOLERANCE["poses"], dev


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--regen", action="store_true", help=f"rewrite {DATA}")
    if parser.parse_args().regen:
        regenerate()
        print(f"wrote {DATA}")
    else:
        parser.print_help()
