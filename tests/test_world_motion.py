"""Differential drive in the physics: heading convention, limits, slip, walls, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rant.core.config import load_config, with_overrides
from world.sim import WorldSim

CFG = load_config()
R = CFG.world.robot
H = CFG.world.arena.half_size_m
T = CFG.clock.period_s
# Straight-line odometry tolerance: 3 % of the distance. Clear-weather slip has mean
# slip_sigma (1 %) times a terrain multiplier (~0.5-1.7); rain's 6 % mean is well beyond.
ODO_TOL = 0.03


def _sim(robots: int, *extra: str, seed: int = 1) -> WorldSim:
    """World without rocks and trees: these tests are about motion, not layout."""
    cfg = with_overrides(CFG, [f"run.robots={robots}", "world.arena.rocks=0",
                               "world.arena.trees=0", *extra])
    return WorldSim(cfg, seed)


def _run(sim: WorldSim, seconds: float) -> None:
    for _ in range(round(seconds / T)):
        sim.step()


def test_heading_convention_of_the_paper() -> None:
    """theta = 0 drives +y, theta = pi/2 drives +x; left wheel faster turns theta up."""
    sim = _sim(3)
    sim.place(0, 0.0, 0.0, 0.0)
    sim.place(1, -2.0, 2.0, math.pi / 2)
    sim.place(2, 2.0, 2.0, 0.0)
    sim.set_wheels(0, 5.0, 5.0)
    sim.set_wheels(1, 5.0, 5.0)
    sim.set_wheels(2, 3.0, 1.0)
    _run(sim, 1.0)
    x0, y0, t0 = sim.true_pose(0)
    x1, y1, t1 = sim.true_pose(1)
    assert y0 > 0.1 and abs(x0) < 0.02 and abs(t0) < 0.05
    assert x1 > -1.9 and abs(y1 - 2.0) < 0.02 and abs(t1 - math.pi / 2) < 0.05
    assert sim.true_pose(2)[2] > 0.2


def test_speed_clipped_to_weather_top_speed_and_acceleration_limited() -> None:
    """Huge commands give the weather's top speed, reached no faster than the wheel limit."""
    for weather in ("clear", "rain"):
        sim = _sim(1, f"run.weather={weather}", "world.robot.slip_max_ratio=0.0")
        sim.place(0, 0.0, -3.0, 0.0)
        sim.set_wheels(0, 1e3, 1e3)
        sim.step()
        first = sim.true_pose(0)[1] + 3.0
        assert first <= R.max_wheel_accel_radps2 * T * T * R.wheel_radius_m + 1e-9
        _run(sim, 1.0)
        y_a = sim.true_pose(0)[1]
        for _ in range(25):
            sim.step()
        speed = (sim.true_pose(0)[1] - y_a) / (25 * T)
        top = R.max_speed_mps * CFG.weather.get(weather).speed_factor
        assert speed == pytest.approx(top, rel=1e-6)


def _odometry_error(weather: str) -> np.ndarray:
    """Relative error of encoder distance vs true displacement, five robots driving north."""
    sim = _sim(5, f"run.weather={weather}", seed=7)
    for i in range(5):
        sim.place(i, -3.0 + 1.5 * i, -3.5, 0.0)
    start = sim.true_poses()[:, :2]
    sim.sense(0)
    top = sim.drive.max_wheel
    for i in range(5):
        sim.set_wheels(i, top, top)
    odo = np.zeros(5)
    seconds = 2.5 / (R.max_speed_mps * CFG.weather.get(weather).speed_factor)
    for t in range(round(seconds / T)):
        sim.step()
        for i, r in enumerate(sim.sense(t + 1)):
            odo[i] += 0.5 * R.wheel_radius_m * (r.enc_l + r.enc_r)
    true = np.hypot(*(sim.true_poses()[:, :2] - start).T)
    assert np.all(true > 2.0)
    return (odo - true) / true


def test_encoders_integrate_to_true_displacement_in_clear_weather() -> None:
    """Clear: odometry distance within ODO_TOL of the true displacement, for every robot."""
    err = _odometry_error("clear")
    assert np.all(np.abs(err) < ODO_TOL), err
    assert np.all(err > 0)  # slip: wheels turn a little more than the ground moves


def test_rain_slip_makes_odometry_drift() -> None:
    """Rain: odometry over-reads the distance by more than ODO_TOL (slip mean ~6 %)."""
    err = _odometry_error("rain")
    assert np.all(err > ODO_TOL), err


def test_no_slip_means_exact_odometry() -> None:
    """With slip switched off, encoders give the true displacement to rounding error."""
    sim = _sim(1, "world.robot.slip_max_ratio=0.0")
    sim.place(0, 0.0, -3.0, 0.0)
    sim.set_wheels(0, 6.0, 6.0)
    _run(sim, 3.0)
    r = sim.sense(1)[0]
    assert sim.true_pose(0)[1] + 3.0 == pytest.approx(0.5 * R.wheel_radius_m
                                                      * (r.enc_l + r.enc_r), rel=1e-9)


@pytest.mark.parametrize("theta", [0.0, 0.4, -0.8])
def test_robot_driven_into_wall_at_top_speed_stops_at_it(theta: float) -> None:
    """No tunnelling: the body's corners never go more than a few mm past the wall face."""
    sim = _sim(1)
    sim.place(0, 0.0, H - 0.6, theta)
    top = sim.drive.max_wheel
    sim.set_wheels(0, top, top)
    half = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * (0.5 * R.length_m, 0.5 * R.width_m)
    deepest = -math.inf
    for _ in range(round(6.0 / T)):
        sim.step()
        _, y, th = sim.true_pose(0)
        phi = math.pi / 2 - th
        cy = y + half[:, 0] * math.sin(phi) + half[:, 1] * math.cos(phi)
        deepest = max(deepest, float(cy.max()) - H)
    assert -0.01 < deepest < 0.005
    assert sim.true_pose(0)[1] < H


def test_robots_collide_instead_of_passing_through() -> None:
    """Two robots driven head-on stay at least a body length apart (boxes, within slop)."""
    sim = _sim(2)
    sim.place(0, 0.0, -1.0, 0.0)
    sim.place(1, 0.0, 1.0, math.pi)
    top = sim.drive.max_wheel
    for i in range(2):
        sim.set_wheels(i, top, top)
    closest = math.inf
    for _ in range(round(8.0 / T)):
        sim.step()
        p = sim.true_poses()
        closest = min(closest, float(np.hypot(*(p[0, :2] - p[1, :2]))))
    assert closest > R.length_m - 0.005
    assert sim.true_pose(0)[1] < sim.true_pose(1)[1]


def test_disabled_robot_stops_and_stays_an_obstacle() -> None:
    """After disable: wheels zero whatever is commanded, encoders still, body seen by others."""
    sim = _sim(2)
    sim.place(0, 0.0, 0.0, 0.0)
    sim.place(1, 0.0, 0.6, 0.0)
    sim.set_wheels(1, 5.0, 5.0)
    sim.step()
    sim.disable(1)
    sim.set_wheels(1, 5.0, 5.0)
    before = sim.true_pose(1)
    sim.sense(1)
    _run(sim, 1.0)
    assert sim.true_pose(1) == pytest.approx(before, abs=1e-9)
    r = sim.sense(2)
    assert r[1].enc_l == 0.0 and r[1].enc_r == 0.0
    assert r[0].ir[0] > 0.0


def test_non_finite_wheel_command_is_refused() -> None:
    """A NaN command would poison the physics: refuse it loudly."""
    with pytest.raises(ValueError, match="finite"):
        _sim(1).set_wheels(0, math.nan, 0.0)
