"""Groups the sixteen IR readings into the arcs the controller steers by (paper III-C).

The arcs come from each sensor's mounting bearing (rad, counter-clockwise from forward,
the ``bearing`` column of ``world.sensors.ir_layout``): front-left and front-right
within ``front_arc_rad`` of forward, left and right sides beyond that up to
``side_arc_rad``; rear sensors are not used for steering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent.fsm import IrArcs
from rant.core.angles import wrap_angle
from rant.core.config import SensorSection


@dataclass(frozen=True)
class ArcIndex:
    """Sensor indices of each arc."""

    front_left: list[int]
    front_right: list[int]
    left: list[int]
    right: list[int]


def arc_index(bearings: NDArray[np.float64], front_arc_rad: float,
              side_arc_rad: float) -> ArcIndex:
    """Which sensors form each arc, from their bearings (CCW from forward, rad)."""
    b = wrap_angle(np.asarray(bearings, dtype=float))
    a = np.abs(b)
    front = a <= front_arc_rad
    side = (a > front_arc_rad) & (a <= side_arc_rad)
    def pick(mask: NDArray[np.bool_]) -> list[int]:
        return [int(i) for i in np.flatnonzero(mask)]

    return ArcIndex(pick(front & (b >= 0)), pick(front & (b <= 0)), pick(side & (b > 0)),
                    pick(side & (b < 0)))


def _arc(v: list[float], idx: list[int]) -> float:
    return max(v[i] for i in idx) if idx else 0.0


def ir_arcs(readings: list[float] | NDArray[np.float64], max_value: float,
            index: ArcIndex) -> IrArcs:
    """Strongest normalised reading (0 nothing .. 1 contact) in each arc."""
    v = [min(1.0, float(r) / max_value) for r in readings]  # validated >= 0 on receipt
    return IrArcs(_arc(v, index.front_left), _arc(v, index.front_right),
                  _arc(v, index.left), _arc(v, index.right))


def layout_bearings(sensors_cfg: SensorSection) -> NDArray[np.float64]:
    """Sensor bearings from the body spec's ``ir_layout`` rows (fwd, left, bearing)."""
    rows = np.asarray(sensors_cfg.ir_layout, dtype=np.float64)
    return rows[:, 2]
