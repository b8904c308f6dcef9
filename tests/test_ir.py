"""IR arcs (agent/ir.py): which sensors steer, grouped from their mounting bearings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.ir import ArcIndex, arc_index, ir_arcs, layout_bearings
from rant.core.config import load_config
from world.sim import WorldSim

CFG = load_config(overrides=["run.robots=1"])
FRONT = CFG.agent.fsm.ir_front_arc_rad
SIDE = CFG.agent.fsm.ir_side_arc_rad
ARCS = ("front_left", "front_right", "left", "right")
MIRROR = {"front_left": "front_right", "front_right": "front_left", "left": "right",
          "right": "left"}

bearing = st.floats(-math.pi, math.pi, allow_nan=False, exclude_max=True)
layouts = st.lists(bearing, min_size=1, max_size=24)
thresholds = st.tuples(st.floats(0.1, 1.5), st.floats(0.1, 1.5)).map(
    lambda ab: (ab[0], ab[0] + ab[1]))  # front < side < pi


def _members(index: ArcIndex) -> dict[str, list[int]]:
    return {name: getattr(index, name) for name in ARCS}


def test_default_layout_arcs() -> None:
    """The Koala's sixteen sensors: ds0-3 front right, ds12-15 front left, the side pairs
    ds4-5 and ds10-11, and the four rear sensors ds6-9 steer nothing."""
    index = arc_index(layout_bearings(CFG.world.sensors), FRONT, SIDE)
    assert _members(index) == {"front_left": [12, 13, 14, 15], "front_right": [0, 1, 2, 3],
                               "left": [10, 11], "right": [4, 5]}


def test_default_layout_is_mirror_symmetric() -> None:
    """Every sensor on the left has its mirror image (lateral offset and bearing negated)
    on the right, in the mirrored arc: avoidance turns the same way either side."""
    rows = np.asarray(CFG.world.sensors.ir_layout, dtype=float)
    index = _members(arc_index(rows[:, 2], FRONT, SIDE))
    arc_of = {i: name for name, members in index.items() for i in members}
    for i, (fwd, left, b) in enumerate(rows):
        twins = [j for j, (f2, l2, b2) in enumerate(rows)
                 if f2 == pytest.approx(fwd) and l2 == pytest.approx(-left)
                 and math.remainder(b2 + b, 2 * math.pi) == pytest.approx(0.0, abs=1e-3)]
        assert len(twins) == 1, f"ds{i} has no single mirror image"
        if i in arc_of:
            assert arc_of[twins[0]] == MIRROR[arc_of[i]]


def test_default_layout_bearings_point_the_way_the_mounts_face() -> None:
    """A sensor mounted on the left side looks left (bearing > 0) and vice versa, so the
    arcs built from bearings are on the side of the body the sensors are on."""
    for fwd, left, b in CFG.world.sensors.ir_layout:
        if abs(math.sin(b)) > 0.05:  # the rear pair looks straight back
            assert math.copysign(1.0, left) == math.copysign(1.0, math.sin(b)), (fwd, left, b)


def _near_edge(b: float, edges: tuple[float, ...]) -> bool:
    """True a rounding error from an arc boundary, where either side is right."""
    return any(abs(abs(b) - e) < 1e-9 for e in edges)


@settings(max_examples=200, deadline=None)
@given(bearings=layouts, th=thresholds)
def test_every_sensor_in_exactly_one_arc_or_none(bearings: list[float],
                                                 th: tuple[float, float]) -> None:
    """Within the side arc each sensor is in exactly one arc, by its side and angle from
    forward; beyond it (the rear) in none."""
    front, side = th
    index = _members(arc_index(np.array(bearings), front, side))
    for i, b in enumerate(bearings):
        if _near_edge(b, (0.0, front, side, math.pi)):
            continue
        inside = [name for name in ARCS if i in index[name]]
        a = abs(b)
        if a <= front:
            assert inside == ["front_left" if b > 0 else "front_right"]
        elif a <= side:
            assert inside == ["left" if b > 0 else "right"]
        else:
            assert inside == []


def test_a_sensor_dead_ahead_feeds_both_front_arcs() -> None:
    """Bearing exactly 0 is on neither side: it counts for front-left and front-right."""
    index = arc_index(np.array([0.0, 0.5, -0.5]), FRONT, SIDE)
    assert (index.front_left, index.front_right) == ([0, 1], [0, 2])


@settings(max_examples=200, deadline=None)
@given(bearings=layouts, th=thresholds)
def test_arcs_mirror_left_and_right(bearings: list[float], th: tuple[float, float]) -> None:
    """Negating every bearing swaps left and right arcs exactly."""
    front, side = th
    bearings = [b for b in bearings if not _near_edge(b, (0.0, front, side, math.pi))]
    index = _members(arc_index(np.array(bearings), front, side))
    mirrored = _members(arc_index(-np.array(bearings), front, side))
    for name in ARCS:
        assert mirrored[MIRROR[name]] == index[name]


@settings(max_examples=100, deadline=None)
@given(bearings=layouts, turns=st.integers(-3, 3))
def test_bearings_are_taken_modulo_a_turn(bearings: list[float], turns: int) -> None:
    """A bearing given as b + 2 pi k (as a layout file might) picks the same arc."""
    b = np.array([x for x in bearings if not _near_edge(x, (0.0, FRONT, SIDE, math.pi))])
    shifted = b + 2 * math.pi * turns
    assert _members(arc_index(shifted, FRONT, SIDE)) == _members(arc_index(b, FRONT, SIDE))


def test_ir_arcs_take_the_strongest_reading_normalised_and_clamped() -> None:
    """Each arc reads its strongest sensor over ir_max_value, capped at 1; rear ignored."""
    index = arc_index(layout_bearings(CFG.world.sensors), FRONT, SIDE)
    m = CFG.world.sensors.ir_max_value
    readings = [0.0] * 16
    readings[1], readings[2] = 0.25 * m, 0.5 * m  # front right: the larger counts
    readings[14] = 3 * m  # front left: above contact, capped
    readings[10] = 0.1 * m  # left side
    readings[7] = readings[8] = m  # rear: not steered by
    arcs = ir_arcs(readings, m, index)
    assert (arcs.front_left, arcs.front_right, arcs.left, arcs.right) == (1.0, 0.5, 0.1, 0.0)
    assert ir_arcs([0.0] * 16, m, ArcIndex([], [], [], [])).left == 0.0  # empty arc reads 0


@pytest.mark.parametrize(("theta", "near", "far"), [(math.pi / 2, "left", "right"),
                                                     (-math.pi / 2, "right", "left")])
def test_a_wall_beside_the_robot_lights_that_side_in_the_world(theta: float, near: str,
                                                               far: str) -> None:
    """In the world, a wall 0.1 m off the robot's left (facing east under the north wall)
    reads in the left arc and not the right; facing west, the other way round."""
    cfg = load_config(overrides=["run.robots=1", "world.arena.rocks=0", "world.arena.trees=0"])
    sim = WorldSim(cfg, 3)
    half = cfg.world.arena.half_size_m
    sim.place(0, 0.0, half - 0.5 * cfg.world.robot.width_m - 0.1, theta)
    index = arc_index(layout_bearings(cfg.world.sensors), FRONT, SIDE)
    arcs = ir_arcs(sim.sense(0)[0].ir, cfg.world.sensors.ir_max_value, index)
    assert getattr(arcs, near) > 0.5
    assert getattr(arcs, far) == 0.0
    assert arcs.front_left + arcs.front_right < getattr(arcs, near)
